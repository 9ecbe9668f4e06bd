//! The orbit camera: a point of interest, a distance and two angles, in the project's z-up world.
//!
//! It is for viewing objects and scenes (the page drives it with the mouse; the CLI sets it from
//! `--camera`); it is not a robot's camera model. Angles are in radians and lengths in metres. The
//! projection maps depth to `0..=1` as wgpu expects.

use glam::camera::rh::{proj::directx, view::look_at_mat4};
use glam::{Mat4, Vec3};

/// A camera orbiting `target` at `distance_m`, looking at it.
///
/// The eye sits at `target + distance_m * (cos(pitch) cos(yaw), cos(pitch) sin(yaw), sin(pitch))`:
/// `yaw_rad` turns about +z starting from +x, `pitch_rad` lifts the eye above the xy plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    /// The point looked at (m, world).
    pub target: Vec3,
    /// Eye-to-target distance (m), positive.
    pub distance_m: f32,
    /// Azimuth of the eye about +z, from +x towards +y (rad).
    pub yaw_rad: f32,
    /// Elevation of the eye above the xy plane (rad), kept within ±[`OrbitCamera::MAX_PITCH_RAD`].
    pub pitch_rad: f32,
    /// Vertical field of view (rad).
    pub fov_y_rad: f32,
}

impl Default for OrbitCamera {
    /// The default 3/4 view of the origin from one metre.
    fn default() -> Self {
        Self::new(
            Vec3::ZERO,
            1.0,
            Self::DEFAULT_YAW_RAD,
            Self::DEFAULT_PITCH_RAD,
        )
    }
}

impl OrbitCamera {
    /// The default azimuth: 3/4 view from the +x, +y quadrant (x points to the lower left,
    /// y to the lower right).
    pub const DEFAULT_YAW_RAD: f32 = std::f32::consts::FRAC_PI_4;
    /// The default elevation: 25°.
    pub const DEFAULT_PITCH_RAD: f32 = 25.0 * std::f32::consts::PI / 180.0;
    /// The default vertical field of view: 40°.
    pub const DEFAULT_FOV_Y_RAD: f32 = 40.0 * std::f32::consts::PI / 180.0;
    /// Largest |pitch|: just short of straight down or up, where "up on screen" is undefined.
    pub const MAX_PITCH_RAD: f32 = 89.0 * std::f32::consts::PI / 180.0;
    /// Fraction of the half-width and half-height of the view that [`OrbitCamera::frame_bounds`]
    /// lets a box fill.
    pub const FRAME_FILL: f32 = 0.85;
    /// Near plane distance as a fraction of [`OrbitCamera::distance_m`].
    const NEAR_FRACTION: f32 = 0.01;
    /// Far plane distance as a multiple of [`OrbitCamera::distance_m`].
    const FAR_MULTIPLE: f32 = 100.0;
    /// The closest the eye may come to the target (m).
    pub const MIN_DISTANCE_M: f32 = 1e-3;

    /// A camera with the default field of view; pitch is clamped, distance kept positive.
    pub fn new(target: Vec3, distance_m: f32, yaw_rad: f32, pitch_rad: f32) -> Self {
        Self {
            target,
            distance_m: sanitize_distance(distance_m),
            yaw_rad,
            pitch_rad: pitch_rad.clamp(-Self::MAX_PITCH_RAD, Self::MAX_PITCH_RAD),
            fov_y_rad: Self::DEFAULT_FOV_Y_RAD,
        }
    }

    /// Unit vector from the target towards the eye.
    pub fn eye_direction(&self) -> Vec3 {
        let (sin_yaw, cos_yaw) = self.yaw_rad.sin_cos();
        let (sin_pitch, cos_pitch) = self.pitch_rad.sin_cos();
        Vec3::new(cos_pitch * cos_yaw, cos_pitch * sin_yaw, sin_pitch)
    }

    /// The eye position (m, world).
    pub fn eye(&self) -> Vec3 {
        self.target + self.distance_m * self.eye_direction()
    }

    /// The camera's unit axes in the world: `(right, up, back)`, `back` pointing from the target
    /// to the eye (a right-handed frame; the view looks along `-back`).
    pub fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let back = self.eye_direction();
        // |pitch| < 90° keeps back off the z axis, so the cross product is never zero.
        let right = Vec3::Z.cross(back).normalize();
        let up = back.cross(right);
        (right, up, back)
    }

    /// Near and far clip distances (m), proportional to the distance.
    pub fn near_far_m(&self) -> (f32, f32) {
        (
            self.distance_m * Self::NEAR_FRACTION,
            self.distance_m * Self::FAR_MULTIPLE,
        )
    }

    /// The view transform: `view_from_world * point_in_world`, camera looking along its -z.
    pub fn view_from_world(&self) -> Mat4 {
        look_at_mat4(self.eye(), self.target, Vec3::Z)
    }

    /// The perspective projection for a viewport of `aspect` = width / height (depth `0..=1`,
    /// y up, as wgpu expects).
    pub fn clip_from_view(&self, aspect: f32) -> Mat4 {
        let (near, far) = self.near_far_m();
        directx::perspective(self.fov_y_rad, sanitize_aspect(aspect), near, far)
    }

    /// The view-projection matrix: `clip_from_world * point_in_world`.
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        self.clip_from_view(aspect) * self.view_from_world()
    }

    /// Points the camera at the centre of the box `min..max` and sets the distance so that the
    /// whole box is in view, filling [`OrbitCamera::FRAME_FILL`] of the half-width or half-height,
    /// for the current angles, field of view and `aspect`. Does nothing for an empty or non-finite
    /// box.
    pub fn frame_bounds(&mut self, min: Vec3, max: Vec3, aspect: f32) {
        if !(min.is_finite() && max.is_finite()) || min.cmpgt(max).any() {
            return;
        }
        let center = 0.5 * (min + max);
        let (right, up, back) = self.basis();
        let tan_y = (0.5 * self.fov_y_rad).tan() * Self::FRAME_FILL;
        let tan_x = tan_y * sanitize_aspect(aspect);
        let mut distance = Self::MIN_DISTANCE_M;
        for corner in 0..8u8 {
            let point = Vec3::new(
                if corner & 1 == 0 { min.x } else { max.x },
                if corner & 2 == 0 { min.y } else { max.y },
                if corner & 4 == 0 { min.z } else { max.z },
            ) - center;
            // In view space the eye is at distance d along `back`; a point at `toward_eye` along
            // it lies d - toward_eye in front. It is inside when |x| <= tan_x (d - toward_eye).
            let toward_eye = point.dot(back);
            let needed =
                toward_eye + (point.dot(right).abs() / tan_x).max(point.dot(up).abs() / tan_y);
            // Keep every corner well beyond the near plane too.
            let past_near = toward_eye / (1.0 - 2.0 * Self::NEAR_FRACTION);
            distance = distance.max(needed).max(past_near);
        }
        self.target = center;
        self.distance_m = distance;
    }

    /// Turns the camera about the target by the given angle changes (rad), clamping the pitch.
    pub fn orbit(&mut self, delta_yaw_rad: f32, delta_pitch_rad: f32) {
        self.yaw_rad = (self.yaw_rad + delta_yaw_rad).rem_euclid(std::f32::consts::TAU);
        self.pitch_rad =
            (self.pitch_rad + delta_pitch_rad).clamp(-Self::MAX_PITCH_RAD, Self::MAX_PITCH_RAD);
    }

    /// Multiplies the distance by `factor` (below 1 moves closer), keeping it positive.
    pub fn zoom(&mut self, factor: f32) {
        self.distance_m = sanitize_distance(self.distance_m * factor);
    }

    /// Moves the target (and the eye with it) in the view plane by fractions of the view height
    /// at the target's depth: `(1, 0)` moves the view content one view height to the left.
    pub fn pan(&mut self, right_fraction: f32, up_fraction: f32) {
        let (right, up, _) = self.basis();
        let view_height_m = 2.0 * self.distance_m * (0.5 * self.fov_y_rad).tan();
        self.target += view_height_m * (right_fraction * right + up_fraction * up);
    }
}

fn sanitize_distance(distance_m: f32) -> f32 {
    if distance_m.is_finite() {
        distance_m.max(OrbitCamera::MIN_DISTANCE_M)
    } else {
        1.0
    }
}

fn sanitize_aspect(aspect: f32) -> f32 {
    if aspect.is_finite() && aspect > 0.0 {
        aspect
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec4Swizzles;

    fn corners(min: Vec3, max: Vec3) -> impl Iterator<Item = Vec3> {
        (0..8u8).map(move |c| {
            Vec3::new(
                if c & 1 == 0 { min.x } else { max.x },
                if c & 2 == 0 { min.y } else { max.y },
                if c & 4 == 0 { min.z } else { max.z },
            )
        })
    }

    /// NDC of a world point, and whether it is in front of the eye.
    fn ndc(camera: &OrbitCamera, aspect: f32, p: Vec3) -> (Vec3, bool) {
        let clip = camera.view_proj(aspect) * p.extend(1.0);
        (clip.xyz() / clip.w, clip.w > 0.0)
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn framing_puts_the_box_inside_the_frustum_and_fills_it() {
        let boxes = [
            (Vec3::new(-0.03, -0.03, 0.0), Vec3::new(0.03, 0.03, 0.11)),
            (Vec3::new(-0.025, -0.025, 0.0), Vec3::splat(0.025)),
            (Vec3::new(1.0, 2.0, 3.0), Vec3::new(1.5, 2.1, 5.0)),
            (Vec3::new(-2.0, -0.1, 0.0), Vec3::new(2.0, 0.1, 0.2)),
        ];
        for (min, max) in boxes {
            for aspect in [0.5, 1.0, 4.0 / 3.0, 2.5] {
                for (yaw, pitch) in [(0.0, 0.0), (0.8, 0.4), (2.5, -0.6), (-1.0, 1.5)] {
                    let mut camera = OrbitCamera::new(Vec3::ZERO, 7.0, yaw, pitch);
                    camera.frame_bounds(min, max, aspect);
                    assert!((camera.target - 0.5 * (min + max)).length() < 1e-5);
                    let mut largest = 0.0f32;
                    for corner in corners(min, max) {
                        let (p, in_front) = ndc(&camera, aspect, corner);
                        assert!(in_front, "corner {corner} behind the eye");
                        let fill = OrbitCamera::FRAME_FILL + 1e-3;
                        assert!(p.x.abs() <= fill && p.y.abs() <= fill, "{p} outside");
                        assert!(p.z > 0.0 && p.z < 1.0, "depth {} clipped", p.z);
                        largest = largest.max(p.x.abs()).max(p.y.abs());
                    }
                    assert!(
                        largest > 0.6 * OrbitCamera::FRAME_FILL,
                        "box fills only {largest} of the view (aspect {aspect}, yaw {yaw})"
                    );
                }
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn framing_ignores_empty_and_non_finite_boxes() {
        let before = OrbitCamera::default();
        let mut camera = before;
        camera.frame_bounds(Vec3::ONE, Vec3::ZERO, 1.0);
        camera.frame_bounds(
            Vec3::splat(f32::INFINITY),
            Vec3::splat(f32::NEG_INFINITY),
            1.0,
        );
        camera.frame_bounds(Vec3::ZERO, Vec3::new(f32::NAN, 1.0, 1.0), 1.0);
        assert_eq!(camera, before);
        camera.frame_bounds(Vec3::ONE, Vec3::ONE, 1.0);
        assert_eq!(camera.target, Vec3::ONE);
        assert!(camera.distance_m >= OrbitCamera::MIN_DISTANCE_M);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn eye_angles_follow_z_up_convention() {
        let camera = OrbitCamera::new(Vec3::new(1.0, 0.0, 0.0), 2.0, 0.0, 0.0);
        assert!((camera.eye() - Vec3::new(3.0, 0.0, 0.0)).length() < 1e-6);
        let above = OrbitCamera::new(Vec3::ZERO, 1.0, 0.0, 1.0);
        assert!(above.eye().z > 0.8);
        // The target projects to the centre, world up to screen up.
        let camera = OrbitCamera::default();
        let (centre, _) = ndc(&camera, 1.5, camera.target);
        assert!(centre.x.abs() < 1e-5 && centre.y.abs() < 1e-5);
        let (above_target, _) = ndc(&camera, 1.5, camera.target + 0.1 * Vec3::Z);
        assert!(above_target.y > 0.0 && above_target.x.abs() < 1e-5);
        // Default 3/4 view: +x goes to the screen's left, +y to its right.
        let (x_axis, _) = ndc(&camera, 1.5, 0.1 * Vec3::X);
        let (y_axis, _) = ndc(&camera, 1.5, 0.1 * Vec3::Y);
        assert!(x_axis.x < 0.0 && y_axis.x > 0.0);
        let (right, up, back) = camera.basis();
        assert!((right.cross(up) - back).length() < 1e-6);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn orbit_zoom_and_pan_stay_in_range() {
        let mut camera = OrbitCamera::default();
        camera.orbit(10.0, 10.0);
        assert!(camera.pitch_rad <= OrbitCamera::MAX_PITCH_RAD);
        assert!((0.0..std::f32::consts::TAU).contains(&camera.yaw_rad));
        camera.zoom(0.0);
        assert!(camera.distance_m >= OrbitCamera::MIN_DISTANCE_M);
        camera.zoom(f32::NAN);
        assert!(camera.distance_m.is_finite());
        let before = camera.target;
        camera.pan(0.5, 0.0);
        let (right, _, _) = camera.basis();
        assert!((camera.target - before).dot(right) > 0.0);
        assert!(camera.view_proj(1.0).is_finite());
    }
}
