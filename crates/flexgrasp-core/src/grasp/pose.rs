//! From a candidate to gripper frames: TCP poses in the object frame that put the fingers of a
//! mode on the candidate's contacts (thesis 4.3.2, "Unwrapping the Heap").
//!
//! A pair fixes only the closing axis (the contact line), so the rotation about it is sampled at
//! `steps` angles; a triple fixes the whole frame up to which side of the contacts' plane the
//! gripper comes from. The poses are not checked against the scene here: the planner drops
//! approaches that hit the terrain and runs IK; [`verify`] runs the gripper's closing model on
//! the object.

use glam::{DAffine3, DMat3, DVec3};

use super::{CandidateLayout, Contact, GraspCandidate, GraspMesh};
use crate::gripper::{ClosingError, Closure, GraspObject, Gripper};

/// A TCP frame for a candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct TcpPose {
    /// The TCP frame in the object (mesh) frame.
    pub object_from_tcp: DAffine3,
    /// For each finger of the mode, the index of the candidate contact it touches.
    pub finger_contacts: Vec<usize>,
}

/// The rotation taking the orthonormal frame (`x_from`, `z_from`) to (`x_to`, `z_to`).
fn rotation_between(x_from: DVec3, z_from: DVec3, x_to: DVec3, z_to: DVec3) -> DMat3 {
    let from = DMat3::from_cols(x_from, z_from.cross(x_from), z_from);
    let to = DMat3::from_cols(x_to, z_to.cross(x_to), z_to);
    to * from.transpose()
}

/// Each finger's open position and unit closing direction in the TCP frame.
type FingerLines = Vec<(DVec3, DVec3)>;

/// The mode's finger frame: (unit "outward" direction of finger 0 = minus its closing direction,
/// the approach axis made perpendicular to it), in the TCP frame.
fn finger_frame(gripper: &Gripper, mode: usize) -> Option<(DVec3, DVec3, FingerLines)> {
    let fingers = &gripper.spec().modes.get(mode)?.fingers;
    let out = -DVec3::from_array(fingers.first()?.closing_direction).normalize();
    let approach = gripper.approach_axis();
    let z = (approach - out * approach.dot(out)).normalize();
    let placed = fingers
        .iter()
        .map(|f| {
            (
                DVec3::from_array(f.open_position),
                DVec3::from_array(f.closing_direction).normalize(),
            )
        })
        .collect();
    Some((out, z, placed))
}

/// TCP poses for `candidate` with `mode` of `gripper`: for a pair `steps` rotations about the
/// contact line (from the one approaching along the object's −z, i.e. from above, when the line
/// is not vertical), for a triple one or two poses. Empty when the mode's finger count does not
/// match the candidate.
pub fn tcp_poses(
    candidate: &GraspCandidate,
    gripper: &Gripper,
    mode: usize,
    steps: usize,
) -> Vec<TcpPose> {
    let Some((out_tcp, z_tcp, fingers)) = finger_frame(gripper, mode) else {
        return Vec::new();
    };
    if fingers.len() != candidate.contacts.len() {
        return Vec::new();
    }
    let c = &candidate.contacts;
    match candidate.layout {
        CandidateLayout::Pair => {
            // Finger 0 sits on contact 0's side: its outward direction is from contact 1 to 0.
            let axis = (c[0] - c[1]).normalize_or_zero();
            if axis == DVec3::ZERO {
                return Vec::new();
            }
            let down = -DVec3::Z;
            let start = down - axis * down.dot(axis);
            let start = if start.length() > 1e-6 {
                start.normalize()
            } else {
                axis.any_orthonormal_vector()
            };
            let side = axis.cross(start);
            // The contacts' midpoint goes where the two fingers' open positions' midpoint is.
            let middle_tcp = 0.5 * (fingers[0].0 + fingers[1].0);
            let middle = 0.5 * (c[0] + c[1]);
            (0..steps.max(1))
                .map(|k| {
                    let angle = std::f64::consts::TAU * k as f64 / steps.max(1) as f64;
                    let z = angle.cos() * start + angle.sin() * side;
                    let rotation = rotation_between(out_tcp, z_tcp, axis, z);
                    TcpPose {
                        object_from_tcp: DAffine3::from_mat3_translation(
                            rotation,
                            middle - rotation * middle_tcp,
                        ),
                        finger_contacts: vec![0, 1],
                    }
                })
                .collect()
        }
        CandidateLayout::Radial { centre, axis } => {
            let n0 = candidate.normals[0];
            let out = (n0 - axis * n0.dot(axis)).normalize_or_zero();
            [axis, -axis]
                .into_iter()
                .map(|z| {
                    let rotation = rotation_between(out_tcp, z_tcp, out, z);
                    // Each finger takes the contact its outward direction points at.
                    let finger_contacts = fingers
                        .iter()
                        .map(|&(_, closing)| {
                            let outward = -(rotation * closing);
                            (0..c.len())
                                .max_by(|&a, &b| {
                                    (c[a] - centre).normalize_or_zero().dot(outward).total_cmp(
                                        &(c[b] - centre).normalize_or_zero().dot(outward),
                                    )
                                })
                                .unwrap_or(0)
                        })
                        .collect();
                    TcpPose {
                        object_from_tcp: DAffine3::from_mat3_translation(rotation, centre),
                        finger_contacts,
                    }
                })
                .collect()
        }
        CandidateLayout::Opposed { lateral } => {
            // TCP on the lone finger's line, halfway across; the pair's lateral offset in the
            // TCP frame decides which side each of them goes.
            let out = candidate.normals[0];
            let gaps: Vec<f64> = c[1..].iter().map(|p| (c[0] - *p).dot(out)).collect();
            let mean_gap = gaps.iter().sum::<f64>() / gaps.len().max(1) as f64;
            let origin = c[0] - out * (0.5 * mean_gap);
            let y_tcp = z_tcp.cross(out_tcp);
            [1.0, -1.0]
                .into_iter()
                .map(|sign| {
                    // The TCP's y goes along ±lateral; z = x × y.
                    let y = sign * lateral;
                    let z = out.cross(y);
                    let rotation = rotation_between(out_tcp, z_tcp, out, z);
                    let finger_contacts = fingers
                        .iter()
                        .enumerate()
                        .map(|(k, &(position, _))| {
                            if k == 0 {
                                0
                            } else if position.dot(y_tcp) * sign >= 0.0 {
                                1
                            } else {
                                2
                            }
                        })
                        .collect();
                    TcpPose {
                        object_from_tcp: DAffine3::from_mat3_translation(
                            rotation,
                            origin
                                - rotation * (fingers[0].0 - out_tcp * fingers[0].0.dot(out_tcp)),
                        ),
                        finger_contacts,
                    }
                })
                .collect()
        }
    }
}

/// Runs the gripper's closing model for `mode` at `pose` on the object and checks that no pad
/// lies over a forbidden face; the closure (contacts, joint values) on success.
pub fn verify(
    gripper: &Gripper,
    mode: usize,
    mesh: &GraspMesh<'_>,
    object: &GraspObject,
    pose: &TcpPose,
) -> Result<Closure, VerifyError> {
    let closure = gripper.close(mode, object, &pose.object_from_tcp)?;
    if closure.touches_forbidden(mesh.mesh()) {
        return Err(VerifyError::Forbidden);
    }
    Ok(closure)
}

/// How far (m) a closed pad may stop off the plane of the candidate contact it was put on: the
/// pad still lies on that face, or on its curved neighbours.
pub const CONTACT_PLANE_TOLERANCE_M: f64 = 0.002;

/// The first pad of `closure` (closed at `pose` for a candidate with `contacts` on `faces`) that
/// stopped off its contact, and how far (m) from the contact point; `None` when every pad lies on
/// its contact. A pad lies on its contact when the contact's face is under it (the closing
/// model's `faces_under_pad`), or when it stopped within [`CONTACT_PLANE_TOLERANCE_M`] of the
/// face's plane and within `pad_reach_m` (the pad's half-diagonal) of the contact point, so that
/// the contact may be under it: a pad pulled back along the approach can press on a curved
/// neighbour of the face, but one pulled past the contact presses elsewhere. Another part of the
/// object in a pad's way stops it early: a pad put on a light bulb's 1.5 mm contact eyelet meets
/// the cap's thread first, and then the grasp closed is not the candidate that was scored. A pad
/// goes with the contact `pose.finger_contacts` names or, when the pose names none, the contact
/// nearest to where it stopped.
pub fn off_contact(
    closure: &Closure,
    pose: &TcpPose,
    contacts: &[Contact],
    faces: &[usize],
    pad_reach_m: f64,
) -> Option<(usize, f64)> {
    closure
        .fingers
        .iter()
        .enumerate()
        .find_map(|(finger, pad)| {
            let point = pad.point.as_dvec3();
            let k = contact_of_finger(pose, contacts, finger, point)?;
            let contact = &contacts[k];
            if let Some(&face) = faces.get(k)
                && (pad.face == face || pad.faces_under_pad.binary_search(&face).is_ok())
            {
                return None;
            }
            let along = (point - contact.point).dot(contact.outward_normal);
            let across = ((point - contact.point).length_squared() - along * along)
                .max(0.0)
                .sqrt();
            let on = along.abs() <= CONTACT_PLANE_TOLERANCE_M && across <= pad_reach_m;
            (!on).then(|| (finger, point.distance(contact.point)))
        })
}

/// The index of the candidate contact (of `contacts`) that `finger`, closed at `point`, was put
/// on: the one `pose.finger_contacts` names or, when the pose names none, the one nearest to
/// `point`; `None` for no contacts.
pub fn contact_of_finger(
    pose: &TcpPose,
    contacts: &[Contact],
    finger: usize,
    point: DVec3,
) -> Option<usize> {
    let nearest = || {
        (0..contacts.len()).min_by(|&a, &b| {
            contacts[a]
                .point
                .distance(point)
                .total_cmp(&contacts[b].point.distance(point))
        })
    };
    pose.finger_contacts
        .get(finger)
        .copied()
        .filter(|&k| k < contacts.len())
        .or_else(nearest)
}

/// The largest half-diagonal (m) of the pads of `mode` of `gripper` (0 for an unknown mode): how
/// far from its centre a pad covers.
pub fn pad_reach_m(gripper: &Gripper, mode: usize) -> f64 {
    gripper.spec().modes.get(mode).map_or(0.0, |m| {
        m.fingers
            .iter()
            .map(|f| 0.5 * f.pad.size[1].hypot(f.pad.size[2]))
            .fold(0.0, f64::max)
    })
}

/// Why a TCP pose failed the closing check.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VerifyError {
    /// The fingers could not close on the object.
    #[error(transparent)]
    Closing(#[from] ClosingError),
    /// A pad lies over a forbidden face.
    #[error("a pad lies over a forbidden face")]
    Forbidden,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::{GraspOptions, find_candidates};
    use crate::shapes::BuiltinObject;

    /// Closes the gripper at the candidates' poses: the pads land on the contacts.
    fn check(object: BuiltinObject, gripper_name: &str, mode: usize) {
        let gripper = Gripper::builtin(gripper_name).expect("built-in");
        let triangles = object.mesh();
        let mesh = GraspMesh::new(&triangles).expect("mesh");
        let grasp_object = GraspObject::new(&triangles).expect("object");
        let fingers = gripper.spec().modes[mode].fingers.len();
        let found = find_candidates(&mesh, &gripper, mode, &GraspOptions::for_fingers(fingers))
            .expect("candidates");
        let mut closed = 0;
        for candidate in found.candidates.iter().take(5) {
            for pose in tcp_poses(candidate, &gripper, mode, 8) {
                let Ok(closure) = verify(&gripper, mode, &mesh, &grasp_object, &pose) else {
                    continue;
                };
                closed += 1;
                for (finger, &contact) in closure.fingers.iter().zip(&pose.finger_contacts) {
                    let expected = candidate.contacts[contact];
                    // The pad touches the contact's face plane.
                    let off_plane = (finger.point.as_dvec3() - expected)
                        .dot(candidate.normals[contact])
                        .abs();
                    assert!(off_plane < 2e-3, "{object:?}: {off_plane}");
                }
            }
        }
        assert!(closed > 0, "{object:?} with {gripper_name}: no pose closes");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn poses_close_on_the_contacts() {
        check(BuiltinObject::Cube, "two_finger_adaptive", 0);
        check(BuiltinObject::Bottle, "two_finger_adaptive", 0);
        check(BuiltinObject::Cylinder, "three_finger_parallel", 0);
        check(BuiltinObject::Bottle, "robotiq_three_finger", 0);
    }

    /// The light bulb's two-finger candidates pinch its 1.5 mm contact eyelet (the low-resolution
    /// thread has no faces the pads could pair on): closed there, a pad stops on the cap's
    /// thread, 9 mm off the eyelet's side, and `off_contact` says which and how far; on the
    /// cube's faces no pad does.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn pads_stopped_off_their_contacts_are_told() {
        let gripper = Gripper::builtin("two_finger_adaptive").expect("built-in");
        let closed_off = |object: BuiltinObject| {
            let triangles = object.mesh();
            let mesh = GraspMesh::new(&triangles).expect("mesh");
            let grasp_object = GraspObject::new(&triangles).expect("object");
            let found =
                find_candidates(&mesh, &gripper, 0, &GraspOptions::two_finger()).expect("found");
            let mut closed = 0;
            let mut off = Vec::new();
            for candidate in &found.candidates {
                let contacts = Contact::zip(&candidate.contacts, &candidate.normals);
                let reach = pad_reach_m(&gripper, 0);
                for pose in tcp_poses(candidate, &gripper, 0, 8) {
                    if let Ok(closure) = verify(&gripper, 0, &mesh, &grasp_object, &pose) {
                        closed += 1;
                        off.extend(off_contact(
                            &closure,
                            &pose,
                            &contacts,
                            &candidate.faces,
                            reach,
                        ));
                    }
                }
            }
            assert!(closed > 0, "{object:?}");
            off
        };
        let bulb = closed_off(BuiltinObject::LightBulb);
        assert!(bulb.iter().any(|&(_, off_m)| off_m > 0.005), "{bulb:?}");
        assert_eq!(closed_off(BuiltinObject::Cube), []);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn pair_poses_turn_about_the_contact_line() {
        let gripper = Gripper::builtin("two_finger_adaptive").expect("built-in");
        let triangles = BuiltinObject::Cube.mesh();
        let mesh = GraspMesh::new(&triangles).expect("mesh");
        let found = find_candidates(&mesh, &gripper, 0, &GraspOptions::two_finger()).expect("ok");
        let candidate = &found.candidates[0];
        let poses = tcp_poses(candidate, &gripper, 0, 6);
        assert_eq!(poses.len(), 6);
        let line = (candidate.contacts[0] - candidate.contacts[1]).normalize();
        for pose in &poses {
            // TCP x (finger 0's side) along the line, origin at the midpoint.
            assert!((pose.object_from_tcp.matrix3 * DVec3::X).dot(line) > 1.0 - 1e-9);
            let middle = 0.5 * (candidate.contacts[0] + candidate.contacts[1]);
            assert!(pose.object_from_tcp.translation.distance(middle) < 1e-9);
        }
    }
}
