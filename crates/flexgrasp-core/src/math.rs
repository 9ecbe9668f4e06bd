//! Small math types shared by every module: rigid poses in SI units.
//!
//! Transforms are named `world_from_object`, so that `world_from_object * point_in_object` gives the
//! point in the world frame. Positions are metres, rotations unit quaternions.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

/// A rigid transform (rotation then translation), serialised as
/// `{"position": [x, y, z], "quaternion_xyzw": [x, y, z, w]}` — the format the CLI and the page share.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Translation in metres.
    #[serde(with = "vec3_array")]
    pub position: Vec3,
    /// Rotation as a unit quaternion, stored `[x, y, z, w]`.
    #[serde(rename = "quaternion_xyzw", with = "quat_array")]
    pub rotation: Quat,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose {
        position: Vec3::ZERO,
        rotation: Quat::IDENTITY,
    };

    /// A pose from a translation (m) and a rotation.
    pub fn new(position: Vec3, rotation: Quat) -> Self {
        Self { position, rotation }
    }

    /// A pure translation (m).
    pub fn from_position(position: Vec3) -> Self {
        Self::new(position, Quat::IDENTITY)
    }

    /// Applies the pose to a point: `R * p + t` (thesis eq. 4.5).
    pub fn transform_point(&self, point: Vec3) -> Vec3 {
        self.rotation * point + self.position
    }

    /// Applies only the rotation, for directions such as normals.
    pub fn transform_vector(&self, vector: Vec3) -> Vec3 {
        self.rotation * vector
    }

    /// The inverse transform (`object_from_world` for a `world_from_object`).
    pub fn inverse(&self) -> Self {
        let rotation = self.rotation.inverse();
        Self::new(-(rotation * self.position), rotation)
    }
}

impl std::ops::Mul for Pose {
    type Output = Pose;
    /// Composition: `(a_from_b * b_from_c)` is `a_from_c`.
    fn mul(self, rhs: Pose) -> Pose {
        Pose::new(
            self.transform_point(rhs.position),
            self.rotation * rhs.rotation,
        )
    }
}

impl std::ops::Mul<Vec3> for Pose {
    type Output = Vec3;
    fn mul(self, point: Vec3) -> Vec3 {
        self.transform_point(point)
    }
}

mod vec3_array {
    use glam::Vec3;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &Vec3, s: S) -> Result<S::Ok, S::Error> {
        v.to_array().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
        <[f32; 3]>::deserialize(d).map(Vec3::from_array)
    }
}

mod quat_array {
    use glam::Quat;
    use serde::{Deserialize, Deserializer, Serialize, Serializer, de::Error};

    pub fn serialize<S: Serializer>(q: &Quat, s: S) -> Result<S::Ok, S::Error> {
        q.to_array().serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Quat, D::Error> {
        let [x, y, z, w] = <[f32; 4]>::deserialize(d)?;
        let q = Quat::from_xyzw(x, y, z, w);
        let length = q.length();
        if !length.is_finite() || length < 1e-6 {
            return Err(D::Error::custom(
                "quaternion_xyzw must be a non-zero finite quaternion",
            ));
        }
        Ok(q / length)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn inverse_undoes_pose() {
        let world_from_object = Pose::new(
            Vec3::new(0.1, -0.2, 0.3),
            Quat::from_rotation_z(0.7) * Quat::from_rotation_x(-0.3),
        );
        let point_in_object = Vec3::new(0.05, 0.01, -0.02);
        let point_in_world = world_from_object * point_in_object;
        let back = world_from_object.inverse() * point_in_world;
        assert!((back - point_in_object).length() < 1e-6);
        let identity = world_from_object * world_from_object.inverse();
        assert!(identity.position.length() < 1e-6);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn pose_json_uses_shared_format() {
        let pose = Pose::new(
            Vec3::new(1.0, 2.0, 3.0),
            Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        );
        let json = serde_json::to_value(pose).expect("serialise");
        assert_eq!(json["position"], serde_json::json!([1.0, 2.0, 3.0]));
        assert_eq!(json["quaternion_xyzw"].as_array().map(Vec::len), Some(4));
        let back: Pose = serde_json::from_value(json).expect("deserialise");
        assert!((back.rotation.dot(pose.rotation).abs() - 1.0).abs() < 1e-6);
        let zero: Result<Pose, _> =
            serde_json::from_str(r#"{"position":[0,0,0],"quaternion_xyzw":[0,0,0,0]}"#);
        assert!(zero.is_err());
    }
}
