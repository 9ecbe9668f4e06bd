//! The narrow phase and the cheap tests before it: bounding spheres against boxes and planes,
//! oriented boxes against each other, and the exact parry3d queries ("within `margin`") on convex
//! shapes and triangle meshes.

use glam::{Mat3, Vec3};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::Pose as ParryPose;
use parry3d::query::{ClosestPoints, DefaultQueryDispatcher, QueryDispatcher};
use parry3d::shape::{Shape, SharedShape, TriMesh};

/// How a static body is bounded for the broad phase.
#[derive(Debug, Clone, Copy)]
pub(super) enum Bound {
    /// A world-frame box.
    Aabb(Aabb),
    /// The half-space `normal · x ≤ offset`.
    Plane { normal: Vec3, offset: f32 },
}

impl Bound {
    /// Whether a ball at `center` of radius `radius` can reach the body.
    #[inline]
    pub(super) fn reaches(&self, center: Vec3, radius: f32) -> bool {
        match self {
            Bound::Aabb(aabb) => {
                let nearest = center.clamp(aabb.mins, aabb.maxs);
                (center - nearest).length_squared() <= radius * radius
            }
            Bound::Plane { normal, offset } => normal.dot(center) - offset <= radius,
        }
    }
}

/// Whether two oriented boxes (centre, axes as columns, half extents) overlap: the separating
/// axis test on their 15 candidate axes (Gottschalk, Lin & Manocha 1996).
#[inline]
pub(super) fn boxes_overlap(ca: Vec3, a: &Mat3, ha: Vec3, cb: Vec3, b: &Mat3, hb: Vec3) -> bool {
    // B's axes and the centre offset in A's frame.
    let r = a.transpose() * *b;
    let t = a.transpose() * (cb - ca);
    let eps = 1e-6;
    let abs = Mat3::from_cols(
        r.x_axis.abs() + Vec3::splat(eps),
        r.y_axis.abs() + Vec3::splat(eps),
        r.z_axis.abs() + Vec3::splat(eps),
    );
    let rows = abs.transpose();
    // A's axes.
    for i in 0..3 {
        if t[i].abs() > ha[i] + hb.dot(rows.col(i)) {
            return false;
        }
    }
    // B's axes.
    for j in 0..3 {
        if t.dot(r.col(j)).abs() > ha.dot(abs.col(j)) + hb[j] {
            return false;
        }
    }
    // Cross products A_i × B_j.
    for i in 0..3 {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        for j in 0..3 {
            let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
            let ra = ha[i1] * abs.col(j)[i2] + ha[i2] * abs.col(j)[i1];
            let rb = hb[j1] * abs.col(j2)[i] + hb[j2] * abs.col(j1)[i];
            let distance = (t[i2] * r.col(j)[i1] - t[i1] * r.col(j)[i2]).abs();
            if distance > ra + rb {
                return false;
            }
        }
    }
    true
}

/// Whether two convex shapes are within `margin` of each other (an unsupported pair counts as
/// colliding, to stay safe).
#[inline]
pub(super) fn within(
    p1: &ParryPose,
    s1: &dyn Shape,
    p2: &ParryPose,
    s2: &dyn Shape,
    margin: f32,
) -> bool {
    let pos12 = p1.inv_mul(p2);
    if margin <= 0.0 {
        DefaultQueryDispatcher
            .intersection_test(&pos12, s1, s2)
            .map_or(true, |hit| hit.intersecting)
    } else {
        !matches!(
            DefaultQueryDispatcher.closest_points(&pos12, s1, s2, margin),
            Ok(ClosestPoints::Disjoint)
        )
    }
}

/// The first triangle of `mesh` (at `mesh_pose`) within `margin` of `shape` (at `shape_pose`).
pub(super) fn mesh_within(
    mesh: &TriMesh,
    mesh_pose: &ParryPose,
    shape: &dyn Shape,
    shape_pose: &ParryPose,
    margin: f32,
) -> Option<u32> {
    let local = mesh_pose.inv_mul(shape_pose);
    let aabb = shape.compute_aabb(&local).loosened(margin);
    let identity = ParryPose::IDENTITY;
    mesh.bvh()
        .intersect_aabb(&aabb)
        .find(|&tri| within(&identity, &mesh.triangle(tri), &local, shape, margin))
}

/// Whether a static shape (convex, or a triangle mesh: then which triangle) is within `margin`
/// of a convex mover: `Some(triangle or 0)` when it is.
#[inline]
pub(super) fn static_within(
    body_pose: &ParryPose,
    body: &SharedShape,
    pose: &ParryPose,
    shape: &dyn Shape,
    margin: f32,
) -> Option<usize> {
    match body.as_trimesh() {
        Some(mesh) => mesh_within(mesh, body_pose, shape, pose, margin).map(|t| t as usize),
        None => within(body_pose, body.as_ref(), pose, shape, margin).then_some(0),
    }
}
