//! Camera and tool controls of the 3D view, as plain data: the tools, pointer input and how
//! drags, wheel and pinches move the [`OrbitCamera`] (after three.js's `OrbitControls`).
//!
//! Independent of the browser: the page's DOM glue converts events into [`PointerInput`]s and
//! calls the application, which uses the functions here; tests drive them directly.

use flexgrasp_render::OrbitCamera;
use glam::Vec2;
use serde::{Deserialize, Serialize};

/// What a left drag (or a tap) in the view does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Tool {
    /// Left drag turns the camera about the object (key O).
    #[default]
    Orbit,
    /// Left drag paints faces forbidden (key P).
    Paint,
    /// Left drag erases forbidden paint (key E).
    Erase,
    /// A click fills the smooth region around the clicked face; a drag orbits (key F).
    Fill,
}

impl Tool {
    /// Every tool, in the order of the page's buttons.
    pub const ALL: [Tool; 4] = [Tool::Orbit, Tool::Paint, Tool::Erase, Tool::Fill];

    /// The name used by the test API and serialisation: `orbit`, `paint`, `erase`, `fill`.
    pub fn name(self) -> &'static str {
        match self {
            Tool::Orbit => "orbit",
            Tool::Paint => "paint",
            Tool::Erase => "erase",
            Tool::Fill => "fill",
        }
    }

    /// The tool's button label (its accessible name).
    pub fn label(self) -> &'static str {
        match self {
            Tool::Orbit => "Orbit",
            Tool::Paint => "Paint",
            Tool::Erase => "Erase",
            Tool::Fill => "Fill region",
        }
    }

    /// The tool named `name` (as [`Tool::name`]).
    pub fn from_name(name: &str) -> Option<Tool> {
        Self::ALL.into_iter().find(|tool| tool.name() == name)
    }

    /// The tool whose keyboard shortcut is `key` (`o`, `p`, `e`, `f`, any case).
    pub fn from_shortcut(key: &str) -> Option<Tool> {
        match key.to_ascii_lowercase().as_str() {
            "o" => Some(Tool::Orbit),
            "p" => Some(Tool::Paint),
            "e" => Some(Tool::Erase),
            "f" => Some(Tool::Fill),
            _ => None,
        }
    }
}

/// Modifier keys held during a pointer event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Modifiers {
    /// Shift.
    pub shift: bool,
    /// Control, or Command on a Mac.
    pub ctrl: bool,
    /// Alt (Option).
    pub alt: bool,
}

/// A pointer pressed in the view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointerInput {
    /// The pointer's id (one per finger on touch screens).
    pub id: i32,
    /// Position in the view (CSS px from its top-left corner).
    pub position_px: Vec2,
    /// The DOM button: 0 left (or touch), 1 middle, 2 right.
    pub button: i16,
    /// Modifier keys.
    pub modifiers: Modifiers,
    /// Whether it is a finger on a touch screen.
    pub touch: bool,
}

/// Wheel zoom: the distance is multiplied by `exp(delta_px × this)` (about 16 % per notch of
/// 100 px).
pub const ZOOM_PER_WHEEL_PX: f32 = 0.0015;

/// Moves shorter than this (px) between press and release count as a click, not a drag.
pub const CLICK_SLOP_PX: f32 = 4.0;

/// Turns the camera for a drag of `delta_px` in a view `viewport_height_px` high: a drag across
/// the full height turns by a full circle, dragging right turns the object right and dragging
/// down tilts its top towards the viewer.
pub fn orbit_by_drag(camera: &mut OrbitCamera, delta_px: Vec2, viewport_height_px: f32) {
    let scale = std::f32::consts::TAU / viewport_height_px.max(1.0);
    camera.orbit(-delta_px.x * scale, delta_px.y * scale);
}

/// Moves the camera so that the point under the pointer follows it (at the target's depth).
pub fn pan_by_drag(camera: &mut OrbitCamera, delta_px: Vec2, viewport_height_px: f32) {
    let height = viewport_height_px.max(1.0);
    camera.pan(-delta_px.x / height, delta_px.y / height);
}

/// Zooms for a wheel movement of `delta_px` (positive: away), keeping the distance within
/// `distance_range_m`.
pub fn zoom_by_wheel(camera: &mut OrbitCamera, delta_px: f32, distance_range_m: (f32, f32)) {
    let factor = (delta_px * ZOOM_PER_WHEEL_PX).clamp(-1.0, 1.0).exp();
    zoom_by_factor(camera, factor, distance_range_m);
}

/// Multiplies the camera distance by `factor`, keeping it within `distance_range_m`.
pub fn zoom_by_factor(camera: &mut OrbitCamera, factor: f32, distance_range_m: (f32, f32)) {
    camera.zoom(factor);
    let (near, far) = distance_range_m;
    if near.is_finite() && far.is_finite() && near > 0.0 && far >= near {
        camera.distance_m = camera.distance_m.clamp(near, far);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn tools_have_names_labels_and_shortcuts() {
        for tool in Tool::ALL {
            assert_eq!(Tool::from_name(tool.name()), Some(tool));
        }
        assert_eq!(Tool::from_shortcut("P"), Some(Tool::Paint));
        assert_eq!(Tool::from_shortcut("f"), Some(Tool::Fill));
        assert_eq!(Tool::from_shortcut("x"), None);
        assert_eq!(Tool::Fill.label(), "Fill region");
        let json = serde_json::to_string(&Tool::Erase).expect("serialises");
        assert_eq!(json, "\"erase\"");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn drags_turn_pan_and_zoom_like_orbit_controls() {
        let mut camera = OrbitCamera::default();
        let before = camera;
        orbit_by_drag(&mut camera, Vec2::new(600.0, 0.0), 600.0);
        assert!(
            (camera.yaw_rad - before.yaw_rad).abs() < 1e-4,
            "a full turn"
        );
        orbit_by_drag(&mut camera, Vec2::new(60.0, 30.0), 600.0);
        assert!(
            camera.yaw_rad < before.yaw_rad,
            "dragging right moves the eye left"
        );
        assert!(
            camera.pitch_rad > before.pitch_rad,
            "dragging down raises the eye"
        );

        let mut camera = OrbitCamera::default();
        pan_by_drag(&mut camera, Vec2::new(100.0, 0.0), 500.0);
        let (right, _, _) = camera.basis();
        assert!(
            camera.target.dot(right) < 0.0,
            "content follows the pointer"
        );

        let mut camera = OrbitCamera::default();
        zoom_by_wheel(&mut camera, 100.0, (0.1, 10.0));
        assert!(camera.distance_m > 1.1);
        zoom_by_wheel(&mut camera, -1e9, (0.1, 10.0));
        assert!(camera.distance_m >= 0.1 && camera.distance_m < 1.0);
        zoom_by_factor(&mut camera, 1e6, (0.1, 10.0));
        assert!((camera.distance_m - 10.0).abs() < 1e-4);
    }
}
