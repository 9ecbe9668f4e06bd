//! The built-in KUKA LBR iiwa 14 R820: seven revolute joints about their own z axes, with the joint
//! origins, limits and link names of the commonly used URDF, plus a fixed `flange` tool frame.
//!
//! Links are `link0` (the base) … `link7` and `flange` (0.045 m along link7's z); joints `joint1`
//! … `joint7` and the fixed `joint_flange`. At q = 0 the arm stands straight up and every link
//! frame is aligned with the base; the flange is then at (0, 0, 1.306) m.

use std::f64::consts::{FRAC_PI_2, PI};

use glam::{DAffine3, DVec3};

use super::{Joint, JointLimits, Link, RobotModel, origin_from_xyz_rpy};

/// The name [`super::builtin`] knows it by.
pub const NAME: &str = "iiwa14";

/// Degrees of freedom.
pub const DOF: usize = 7;

/// Home configuration (rad): elbow bent, flange pointing down-forward, away from singularities.
/// Also the fixed start of `flexgrasp bench ik`.
pub const HOME: [f64; DOF] = [0.0, 0.4, 0.0, -1.3, 0.0, 0.9, 0.0];

/// Distance of the tool flange from the link7 frame along its z axis (m).
pub const FLANGE_OFFSET_M: f64 = 0.045;

/// Symmetric position limits of joints 1–7 (degrees).
pub const POSITION_LIMITS_DEG: [f64; DOF] = [170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0];

/// Velocity limits of joints 1–7 (degrees per second).
pub const VELOCITY_LIMITS_DEG_S: [f64; DOF] = [85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0];

/// Link names, base first; `flange` is the last.
pub const LINK_NAMES: [&str; DOF + 2] = [
    "link0", "link1", "link2", "link3", "link4", "link5", "link6", "link7", "flange",
];

/// Joint origins (parent → child): xyz (m) and rpy (rad), as in the URDF.
const ORIGINS: [([f64; 3], [f64; 3]); DOF] = [
    ([0.0, 0.0, 0.1575], [0.0, 0.0, 0.0]),
    ([0.0, 0.0, 0.2025], [FRAC_PI_2, 0.0, PI]),
    ([0.0, 0.2045, 0.0], [FRAC_PI_2, 0.0, PI]),
    ([0.0, 0.0, 0.2155], [FRAC_PI_2, 0.0, 0.0]),
    ([0.0, 0.1845, 0.0], [-FRAC_PI_2, PI, 0.0]),
    ([0.0, 0.0, 0.2155], [FRAC_PI_2, 0.0, 0.0]),
    ([0.0, 0.081, 0.0], [-FRAC_PI_2, PI, 0.0]),
];

/// The iiwa 14 model (links `link0` … `link7`, `flange`; home [`HOME`]).
pub fn model() -> RobotModel {
    let links = LINK_NAMES.iter().map(|&name| Link::new(name)).collect();
    let mut joints: Vec<Joint> = ORIGINS
        .iter()
        .enumerate()
        .map(|(i, &(xyz, rpy))| {
            let limit = POSITION_LIMITS_DEG[i].to_radians();
            Joint::revolute(
                format!("joint{}", i + 1),
                i,
                i + 1,
                origin_from_xyz_rpy(xyz, rpy),
                DVec3::Z,
                JointLimits::new(-limit, limit, VELOCITY_LIMITS_DEG_S[i].to_radians()),
            )
        })
        .collect();
    joints.push(Joint::fixed(
        "joint_flange",
        DOF,
        DOF + 1,
        DAffine3::from_translation(DVec3::new(0.0, 0.0, FLANGE_OFFSET_M)),
    ));
    // The data above is constant and covered by the tests, so this cannot fail.
    match RobotModel::new(NAME, links, joints).and_then(|robot| robot.with_home(&HOME)) {
        Ok(robot) => robot,
        Err(error) => unreachable!("the built-in iiwa14 model is invalid: {error}"),
    }
}

/// Collision and visual shapes of the iiwa 14's links (see
/// [`iiwa14_geometry`](super::geometry::iiwa14_geometry) for the sizes and their source).
pub fn geometry() -> super::geometry::RobotGeometry {
    super::geometry::iiwa14_geometry()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{JointKind, SplitMix64};
    use glam::DMat3;

    const LINK7: usize = 7;
    const FLANGE: usize = 8;

    fn frame(q: [f64; DOF], link: usize) -> DAffine3 {
        model().world_from_link(&q, link).expect("fk")
    }

    fn assert_frame(actual: DAffine3, position: DVec3, rotation: DMat3) {
        assert!(
            (actual.translation - position).length() < 1e-12,
            "position {} != {position}",
            actual.translation
        );
        assert!(
            actual.matrix3.abs_diff_eq(rotation, 1e-12),
            "rotation {} != {rotation}",
            actual.matrix3
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn model_matches_the_urdf_data() {
        let robot = model();
        assert_eq!(robot.name(), "iiwa14");
        assert_eq!(robot.dof(), 7);
        assert_eq!(robot.links().len(), 9);
        assert_eq!(robot.link_index("link7"), Some(LINK7));
        assert_eq!(robot.link_index("flange"), Some(FLANGE));
        assert_eq!(robot.home(), &HOME);
        for (v, joint) in robot.joints().iter().take(DOF).enumerate() {
            assert_eq!(joint.kind, JointKind::Revolute);
            assert_eq!((joint.parent, joint.child), (v, v + 1));
            assert_eq!(robot.joint_variable(v), Some(v));
            let limits = joint.limits;
            assert!((limits.upper - POSITION_LIMITS_DEG[v].to_radians()).abs() < 1e-15);
            assert_eq!(limits.lower, -limits.upper);
            assert!((limits.velocity - VELOCITY_LIMITS_DEG_S[v] * PI / 180.0).abs() < 1e-15);
        }
        assert!((robot.joints()[1].limits.upper - 2.0944).abs() < 1e-4);
        assert!((robot.joints()[6].limits.velocity - 2.3562).abs() < 1e-4);
        assert_eq!(robot.joints()[7].kind, JointKind::Fixed);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn zero_configuration_stands_upright() {
        let q = [0.0; DOF];
        let heights = [0.0, 0.1575, 0.36, 0.5645, 0.78, 0.9645, 1.18, 1.261, 1.306];
        let robot = model();
        let frames = robot.forward_kinematics(&q).expect("fk");
        for (link, &z) in heights.iter().enumerate() {
            assert!((frames[link].translation - DVec3::new(0.0, 0.0, z)).length() < 1e-12);
        }
        assert_frame(frames[LINK7], DVec3::new(0.0, 0.0, 1.261), DMat3::IDENTITY);
        assert_frame(frames[FLANGE], DVec3::new(0.0, 0.0, 1.306), DMat3::IDENTITY);
        // Joint axes at q = 0 (hand-derived from the rpy origins): z, +y, z, -y, z, +y, z.
        let axes = [
            DVec3::Z,
            DVec3::Y,
            DVec3::Z,
            DVec3::NEG_Y,
            DVec3::Z,
            DVec3::Y,
            DVec3::Z,
        ];
        for (v, axis) in axes.iter().enumerate() {
            assert!((frames[v + 1].matrix3 * DVec3::Z - *axis).length() < 1e-12);
        }
        let pose = robot.link_pose(&q, FLANGE).expect("pose");
        assert!((pose.position - glam::Vec3::new(0.0, 0.0, 1.306)).length() < 1e-6);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn single_joint_configurations_match_hand_derivation() {
        let half = FRAC_PI_2;
        // q2 = π/2: everything above the shoulder (0, 0, 0.36) turns about +y, z → x.
        let q2 = [0.0, half, 0.0, 0.0, 0.0, 0.0, 0.0];
        let about_y = DMat3::from_rotation_y(half);
        assert_frame(frame(q2, FLANGE), DVec3::new(0.946, 0.0, 0.36), about_y);
        assert_frame(frame(q2, LINK7), DVec3::new(0.901, 0.0, 0.36), about_y);
        // q4 = π/2: above the elbow (0, 0, 0.78) turns about -y, z → -x.
        let q4 = [0.0, 0.0, 0.0, half, 0.0, 0.0, 0.0];
        let about_neg_y = DMat3::from_rotation_y(-half);
        assert_frame(
            frame(q4, FLANGE),
            DVec3::new(-0.526, 0.0, 0.78),
            about_neg_y,
        );
        // q6 = π/2: above the wrist (0, 0, 1.18) turns about +y.
        let q6 = [0.0, 0.0, 0.0, 0.0, 0.0, half, 0.0];
        assert_frame(frame(q6, FLANGE), DVec3::new(0.126, 0.0, 1.18), about_y);
        // q1 and q7 spin the upright arm about z.
        let q1 = [half, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let about_z = DMat3::from_rotation_z(half);
        assert_frame(frame(q1, FLANGE), DVec3::new(0.0, 0.0, 1.306), about_z);
        let q7 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.3];
        assert_frame(
            frame(q7, LINK7),
            DVec3::new(0.0, 0.0, 1.261),
            DMat3::from_rotation_z(-0.3),
        );
        // q2 = q4 = π/2: upper arm horizontal along +x, forearm straight up from the elbow at
        // (0.42, 0, 0.36) (the two turns about +y and -y cancel).
        let bent = [0.0, half, 0.0, half, 0.0, 0.0, 0.0];
        assert_frame(
            frame(bent, FLANGE),
            DVec3::new(0.42, 0.0, 0.36 + 0.526),
            DMat3::IDENTITY,
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn flange_is_offset_along_link7_z() {
        let robot = model();
        let mut rng = SplitMix64::new(5);
        for _ in 0..20 {
            let q = robot.random_configuration(&mut rng);
            let frames = robot.forward_kinematics(&q).expect("fk");
            let expected = frames[LINK7].transform_point3(DVec3::new(0.0, 0.0, FLANGE_OFFSET_M));
            assert!((frames[FLANGE].translation - expected).length() < 1e-12);
            assert!(
                frames[FLANGE]
                    .matrix3
                    .abs_diff_eq(frames[LINK7].matrix3, 1e-12)
            );
        }
    }
}
