//! Robot models: named links joined by URDF-style joints, with forward kinematics, analytic
//! Jacobians, reach spheres and the built-in robots (see [`builtin`]).
//!
//! Kinematics run in f64 ([`glam::DAffine3`] rigid transforms named `world_from_link`, so that
//! `world_from_link.transform_point3(point_in_link)` is the point in the world); the shared f32
//! [`Pose`] is used at the boundaries. [`SplitMix64`] is the seeded, platform-independent random
//! generator used for sampling configurations and IK restarts.

pub mod chain;
pub mod geometry;
pub mod iiwa14;
pub mod urdf;

use glam::{DAffine3, DMat3, DQuat, DVec3};

use crate::math::Pose;

pub use chain::{Joint, JointKind, JointLimits, Link, ReachSphere, RobotError, RobotModel};

/// The names [`builtin`] knows.
pub const BUILTIN_ROBOTS: &[&str] = &[iiwa14::NAME];

/// A built-in robot by name (`"iiwa14"`), or `None` for an unknown name (see [`BUILTIN_ROBOTS`]).
pub fn builtin(name: &str) -> Option<RobotModel> {
    match name {
        iiwa14::NAME => Some(iiwa14::model()),
        _ => None,
    }
}

/// The rotation of a URDF `rpy` triple (rad): `R = Rz(yaw) · Ry(pitch) · Rx(roll)`. Entries
/// within 1e-15 of 0 or ±1 are snapped to them, so that quarter turns written as `1.5707963…`
/// give exact axis permutations (cos(π/2) would otherwise leave 6e-17 everywhere).
pub fn rotation_from_rpy(roll: f64, pitch: f64, yaw: f64) -> DMat3 {
    let r =
        DMat3::from_rotation_z(yaw) * DMat3::from_rotation_y(pitch) * DMat3::from_rotation_x(roll);
    let snap = |x: f64| {
        let rounded = x.round();
        if (x - rounded).abs() < 1e-15 {
            rounded + 0.0
        } else {
            x
        }
    };
    DMat3::from_cols_array(&r.to_cols_array().map(snap))
}

/// A URDF `<origin xyz=".." rpy=".."/>` as the transform `parent_from_joint` (xyz in m, rpy in rad).
pub fn origin_from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> DAffine3 {
    DAffine3::from_mat3_translation(
        rotation_from_rpy(rpy[0], rpy[1], rpy[2]),
        DVec3::from_array(xyz),
    )
}

/// The f32 [`Pose`] of a rigid f64 transform (the rotation part must be orthonormal).
pub fn pose_from_affine(transform: &DAffine3) -> Pose {
    let rotation = DQuat::from_mat3(&transform.matrix3).normalize();
    Pose::new(transform.translation.as_vec3(), rotation.as_quat())
}

/// The f64 rigid transform of a [`Pose`] (its quaternion renormalised in f64).
pub fn affine_from_pose(pose: &Pose) -> DAffine3 {
    DAffine3::from_rotation_translation(
        pose.rotation.as_dquat().normalize(),
        pose.position.as_dvec3(),
    )
}

/// SplitMix64 (Steele, Lea & Flood 2014): a tiny, fast, seeded generator whose sequence is the same
/// on every platform. Not cryptographic. Used for random configurations and IK restarts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator seeded with `seed` (every seed, including 0, is fine).
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform number in `[0, 1)` with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A uniform number in `[low, high)`.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.next_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn splitmix_matches_reference_sequence() {
        // Reference values of SplitMix64 seeded with 0.
        let mut rng = SplitMix64::new(0);
        assert_eq!(rng.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(rng.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        let mut a = SplitMix64::new(42);
        let mut b = SplitMix64::new(42);
        for _ in 0..100 {
            let x = a.uniform(-2.0, 3.0);
            assert_eq!(x.to_bits(), b.uniform(-2.0, 3.0).to_bits());
            assert!((-2.0..3.0).contains(&x));
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn rpy_follows_urdf_convention() {
        let (roll, pitch, yaw) = (0.3, -0.7, 1.1);
        let r = rotation_from_rpy(roll, pitch, yaw);
        let expected = DQuat::from_rotation_z(yaw)
            * DQuat::from_rotation_y(pitch)
            * DQuat::from_rotation_x(roll);
        let v = DVec3::new(0.2, -0.5, 0.9);
        assert!((r * v - expected * v).length() < 1e-12);
        // Roll alone turns y into z.
        let roll_only = rotation_from_rpy(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        assert!((roll_only * DVec3::Y - DVec3::Z).length() < 1e-12);
        let origin = origin_from_xyz_rpy([1.0, 2.0, 3.0], [0.0, 0.0, std::f64::consts::PI]);
        assert!((origin.transform_point3(DVec3::X) - DVec3::new(0.0, 2.0, 3.0)).length() < 1e-12);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn pose_conversions_round_trip() {
        let transform = DAffine3::from_rotation_translation(
            DQuat::from_rotation_x(0.4) * DQuat::from_rotation_z(-1.2),
            DVec3::new(0.1, -0.2, 0.3),
        );
        let back = affine_from_pose(&pose_from_affine(&transform));
        assert!(back.abs_diff_eq(transform, 1e-6));
        assert!(builtin("iiwa14").is_some());
        assert!(builtin("ur5").is_none());
    }
}
