//! The pad check: a finger touches the object with a flat pad, not a point, so a candidate is
//! rejected when any forbidden face lies under a pad, not only when the contact face is.
//!
//! Before the rotation about the contact line is chosen the pad's outline is unknown, so the
//! footprint checked here is the disc every orientation of the pad covers (radius: half the pad's
//! smaller side), from [`PAD_CONTACT_TOLERANCE_M`] below the contact plane to the pad's thickness
//! above it (a forbidden face sticking out into the pad counts too). The exact rectangle of a
//! chosen TCP pose is checked by the gripper's closing model ([`crate::gripper::Closure`]'s
//! `faces_under_pad`).

use glam::{DAffine3, DQuat, DVec3};
use parry3d::bounding_volume::Aabb;
use parry3d::math::Pose as ParryPose;
use parry3d::shape::Cylinder;

use super::GraspMesh;
use crate::gripper::{Gripper, PAD_CONTACT_TOLERANCE_M};
use crate::robot::geometry::parry_pose;

/// The region checked around a contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PadFootprint {
    /// Radius (m) of the disc about the contact.
    pub radius_m: f64,
    /// Pad thickness (m) above the contact plane.
    pub thickness_m: f64,
}

impl PadFootprint {
    /// The largest footprint among the fingers of `mode` (a candidate does not yet know which
    /// finger takes which contact); `None` for an unknown mode.
    pub fn for_mode(gripper: &Gripper, mode: usize) -> Option<PadFootprint> {
        let fingers = &gripper.spec().modes.get(mode)?.fingers;
        let radius_m = fingers
            .iter()
            .map(|f| 0.5 * f.pad.size[1].min(f.pad.size[2]))
            .fold(0.0, f64::max);
        let thickness_m = fingers.iter().map(|f| f.pad.size[0]).fold(0.0, f64::max);
        Some(PadFootprint {
            radius_m,
            thickness_m,
        })
    }
}

/// Whether a forbidden face of `mesh` lies in the footprint of a pad pressed on `point` with the
/// object's outward normal `outward` there.
pub fn forbidden_under_pad(
    mesh: &GraspMesh<'_>,
    point: DVec3,
    outward: DVec3,
    pad: &PadFootprint,
) -> bool {
    if !mesh.any_forbidden() || pad.radius_m <= 0.0 {
        return false;
    }
    let n = outward.normalize_or_zero();
    if n == DVec3::ZERO {
        return false;
    }
    let below = PAD_CONTACT_TOLERANCE_M;
    let half_height = 0.5 * (pad.thickness_m + below);
    let centre = point + n * (0.5 * (pad.thickness_m - below));
    // Conservative box of the cylinder: along each axis, the axis' extent plus the disc's.
    let half: DVec3 = DVec3::from_array(std::array::from_fn(|k| {
        let along = n[k].abs();
        half_height * along + pad.radius_m * (1.0 - along * along).max(0.0).sqrt()
    }));
    let bounds = Aabb::new((centre - half).as_vec3(), (centre + half).as_vec3());
    let cylinder = Cylinder::new(half_height as f32, pad.radius_m as f32);
    let pose = parry_pose(&DAffine3::from_rotation_translation(
        DQuat::from_rotation_arc(DVec3::Y, n),
        centre,
    ));
    let trimesh = mesh.trimesh();
    let identity = ParryPose::IDENTITY;
    trimesh
        .bvh()
        .intersect_aabb(&bounds)
        .filter(|&face| mesh.forbidden(face as usize))
        .any(|face| {
            let triangle = trimesh.triangle(face);
            parry3d::query::intersection_test(&pose, &cylinder, &identity, &triangle)
                .is_ok_and(|result| result.intersecting)
        })
}

/// Whether a finger coming from outside along `outward` onto `point` is blocked by another part
/// of the object within `reach_m` (a ray from just outside the contact outwards hits a face).
pub(crate) fn approach_blocked(
    mesh: &GraspMesh<'_>,
    point: DVec3,
    outward: DVec3,
    reach_m: f64,
) -> bool {
    let start = point + outward * 1e-5;
    mesh.bvh()
        .cast(
            start.as_vec3(),
            outward.as_vec3(),
            reach_m as f32,
            super::bvh::Culling::None,
        )
        .is_some()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::DEFAULT_MESH_COLOR;
    use crate::shapes::BuiltinObject;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_forbidden_neighbour_under_the_pad_is_found() {
        let mut cube = BuiltinObject::Cube.mesh();
        // Paint one +x face red; check at the centre of a neighbouring +x cell.
        let faces: Vec<usize> = (0..cube.face_count())
            .filter(|&f| cube.normals()[f].x > 0.99)
            .collect();
        let red = faces[0];
        cube.set_forbidden(red, true, DEFAULT_MESH_COLOR);
        let mesh = GraspMesh::new(&cube).expect("mesh");
        let pad = PadFootprint {
            radius_m: 0.01,
            thickness_m: 0.008,
        };
        // At the red face: found; a 5 cm disc on a neighbouring cell covers it too; the
        // opposite side is clean.
        assert!(forbidden_under_pad(
            &mesh,
            cube.centroids()[red].as_dvec3(),
            DVec3::X,
            &pad
        ));
        let other = faces.iter().copied().find(|&f| f != red).expect("other");
        let wide = PadFootprint {
            radius_m: 0.05,
            ..pad
        };
        assert!(forbidden_under_pad(
            &mesh,
            cube.centroids()[other].as_dvec3(),
            DVec3::X,
            &wide
        ));
        let back = (0..cube.face_count())
            .find(|&f| cube.normals()[f].x < -0.99)
            .expect("back");
        assert!(!forbidden_under_pad(
            &mesh,
            cube.centroids()[back].as_dvec3(),
            -DVec3::X,
            &wide
        ));
    }
}
