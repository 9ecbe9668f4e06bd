//! The pad check: a finger touches the object with a flat pad, not a point, so a candidate is
//! rejected when any forbidden face lies under a pad, not only when the contact face is.
//!
//! Before the rotation about the contact line is chosen the pad's outline is unknown, so the
//! footprint checked here is the disc every orientation of the pad covers (radius: half the pad's
//! smaller side), from [`PAD_CONTACT_TOLERANCE_M`] below the contact plane to the pad's thickness
//! above it (a forbidden face sticking out into the pad counts too). The exact rectangle of a
//! chosen TCP pose is checked by the gripper's closing model ([`crate::gripper::Closure`]'s
//! `faces_under_pad`).

use glam::DVec3;

use super::GraspMesh;
use crate::gripper::{Gripper, PAD_CONTACT_TOLERANCE_M};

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
///
/// The forbidden faces near the footprint come from a hierarchy of the forbidden faces alone
/// (built with the [`GraspMesh`]); each is tested exactly against the footprint's solid cylinder
/// (`cylinder_meets_triangle`).
pub fn forbidden_under_pad(
    mesh: &GraspMesh<'_>,
    point: DVec3,
    outward: DVec3,
    pad: &PadFootprint,
) -> bool {
    let Some(forbidden) = mesh.forbidden_bvh() else {
        return false;
    };
    if pad.radius_m.is_nan() || pad.radius_m <= 0.0 {
        return false;
    }
    let n = outward.normalize_or_zero();
    if n == DVec3::ZERO {
        return false;
    }
    let below = PAD_CONTACT_TOLERANCE_M;
    let half_height = 0.5 * (pad.thickness_m + below);
    let centre = point + n * (0.5 * (pad.thickness_m - below));
    // Conservative box of the cylinder: along each axis, the axis' extent plus the disc's, and a
    // margin for the rounding to f32.
    let half: DVec3 = DVec3::from_array(std::array::from_fn(|k| {
        let along = n[k].abs();
        half_height * along + pad.radius_m * (1.0 - along * along).max(0.0).sqrt()
    }));
    let margin = 1e-6 * (centre.abs().max_element() + half.max_element()) + 1e-9;
    let (min, max) = (centre - half - margin, centre + half + margin);
    let cylinder = PadCylinder {
        centre,
        axis: n,
        half_height_m: half_height,
        radius_m: pad.radius_m,
    };
    let triangles = mesh.mesh();
    forbidden.any_overlapping(min.as_vec3(), max.as_vec3(), |face| {
        cylinder_meets_triangle(
            &cylinder,
            triangles.face_vertices(face).map(|v| v.as_dvec3()),
        )
    })
}

/// A solid cylinder: the points within `radius_m` of the axis line through `centre` along the
/// unit `axis`, and within `half_height_m` of `centre` along it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PadCylinder {
    pub(crate) centre: DVec3,
    pub(crate) axis: DVec3,
    pub(crate) half_height_m: f64,
    pub(crate) radius_m: f64,
}

/// Whether the triangle `[a, b, c]` meets the solid cylinder (touching counts): the triangle is
/// clipped to the cylinder's slab, and the clipped polygon, seen along the axis, meets the disc
/// when the disc's centre lies inside it or one of its edges comes within the radius.
pub(crate) fn cylinder_meets_triangle(cylinder: &PadCylinder, triangle: [DVec3; 3]) -> bool {
    let (u, v) = cylinder.axis.any_orthonormal_pair();
    let local = triangle.map(|p| {
        let d = p - cylinder.centre;
        DVec3::new(d.dot(u), d.dot(v), d.dot(cylinder.axis))
    });
    // Clip to -h ≤ z ≤ h (Sutherland–Hodgman; a triangle clipped by two planes has at most five
    // corners).
    let h = cylinder.half_height_m;
    let mut polygon = [DVec3::ZERO; 5];
    let mut count = 0;
    let mut clipped = [DVec3::ZERO; 5];
    polygon[..3].copy_from_slice(&local);
    let mut size = 3;
    for (sign, limit) in [(1.0, h), (-1.0, h)] {
        count = 0;
        for i in 0..size {
            let (p, q) = (polygon[i], polygon[(i + 1) % size]);
            let (dp, dq) = (sign * p.z - limit, sign * q.z - limit);
            if dp <= 0.0 {
                clipped[count] = p;
                count += 1;
            }
            if (dp < 0.0 && dq > 0.0) || (dp > 0.0 && dq < 0.0) {
                clipped[count] = p + (q - p) * (dp / (dp - dq));
                count += 1;
            }
            if count == clipped.len() {
                break;
            }
        }
        if count == 0 {
            return false;
        }
        polygon = clipped;
        size = count;
    }
    let r2 = cylinder.radius_m * cylinder.radius_m;
    let corners = &polygon[..count];
    // A corner or an edge within the radius of the axis.
    let mut positive = false;
    let mut negative = false;
    for (i, p) in corners.iter().enumerate() {
        let q = corners[(i + 1) % count];
        let (p2, e) = (p.truncate(), (q - *p).truncate());
        let length2 = e.length_squared();
        let t = if length2 > 0.0 {
            (-p2.dot(e) / length2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        if (p2 + t * e).length_squared() <= r2 {
            return true;
        }
        let side = p2.perp_dot(e);
        positive |= side > 0.0;
        negative |= side < 0.0;
    }
    // Else the axis must pass through the polygon (all edges turn the same way around it; a
    // polygon seen edge-on has no sides of either sign and was decided by its edges).
    positive != negative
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
    mesh.bvh().hits_any(
        start.as_vec3(),
        outward.as_vec3(),
        reach_m as f32,
        crate::bvh::Culling::None,
    )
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

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_cylinder_test_agrees_with_sampling_the_triangle() {
        let mut state = 3u64;
        let mut next = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        const STEPS: usize = 100;
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..2000 {
            let axis = DVec3::new(next(), next(), next()).normalize_or(DVec3::Z);
            let cylinder = PadCylinder {
                centre: DVec3::new(next(), next(), next()) * 0.02,
                axis,
                half_height_m: 0.002 + 0.01 * (next() + 0.5),
                radius_m: 0.002 + 0.01 * (next() + 0.5),
            };
            let [a, b, c]: [DVec3; 3] =
                std::array::from_fn(|_| DVec3::new(next(), next(), next()) * 0.06);
            // How far outside the cylinder a point is (negative inside): 1-Lipschitz, so its
            // smallest value over a grid of spacing `step` is within `step` of the true one.
            let outside = |p: DVec3| {
                let d = p - cylinder.centre;
                let along = d.dot(axis);
                ((d - along * axis).length() - cylinder.radius_m)
                    .max(along.abs() - cylinder.half_height_m)
            };
            let mut smallest = f64::INFINITY;
            for i in 0..=STEPS {
                for j in 0..=STEPS - i {
                    let (u, v) = (i as f64 / STEPS as f64, j as f64 / STEPS as f64);
                    smallest = smallest.min(outside(a + u * (b - a) + v * (c - a)));
                }
            }
            let step = [b - a, c - a, c - b]
                .iter()
                .map(|e| e.length())
                .fold(0.0, f64::max)
                / STEPS as f64;
            let ours = cylinder_meets_triangle(&cylinder, [a, b, c]);
            if smallest <= 0.0 {
                assert!(ours, "{cylinder:?} {a} {b} {c}: a sample is inside");
                hits += 1;
            } else if smallest > step {
                assert!(!ours, "{cylinder:?} {a} {b} {c}: {smallest} m outside");
                misses += 1;
            }
        }
        assert!(hits > 200 && misses > 200, "{hits} / {misses}");
    }
}
