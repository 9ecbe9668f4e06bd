//! What to draw in one frame: posed meshes, line segments, points, the floor grid and the axis
//! gizmo.
//!
//! A [`Scene`] is plain data owned by the caller, who may keep one and refill its vectors each
//! frame (clearing keeps their capacity, so a steady scene allocates nothing). Meshes are referred
//! to by the [`MeshId`] that [`crate::Renderer::upload_mesh`] returned; the GPU data stays in the
//! renderer. Colours are linear RGBA ([`Rgba`]), lengths in metres, widths in pixels.

use flexgrasp_core::mesh::Rgba;
use glam::{Mat4, Vec3};

/// A handle to a mesh uploaded to a [`crate::Renderer`]. Stale handles (of removed meshes) are
/// detected, not confused with newer meshes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MeshId {
    pub(crate) slot: u32,
    pub(crate) generation: u32,
}

/// One drawing of an uploaded mesh with its own pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshInstance {
    /// The mesh.
    pub mesh: MeshId,
    /// The pose: `world_from_mesh * point_in_mesh` (any affine transform).
    pub world_from_mesh: Mat4,
    /// Multiplies every face colour (white: unchanged), e.g. to dim a mesh that is not selected.
    pub tint: Rgba,
}

impl MeshInstance {
    /// An untinted instance of `mesh` at `world_from_mesh`.
    pub fn new(mesh: MeshId, world_from_mesh: Mat4) -> Self {
        Self {
            mesh,
            world_from_mesh,
            tint: Rgba::rgb(1.0, 1.0, 1.0),
        }
    }
}

/// A straight line segment of constant screen width (a path, a normal, a contact axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineSegment {
    /// Start point (m, world).
    pub start: Vec3,
    /// End point (m, world).
    pub end: Vec3,
    /// Colour.
    pub color: Rgba,
    /// Width on screen (px).
    pub width_px: f32,
}

/// A round dot of constant screen size (a grasp contact, a waypoint), drawn slightly in front of
/// the surface it sits on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Position (m, world).
    pub position: Vec3,
    /// Colour.
    pub color: Rgba,
    /// Diameter on screen (px).
    pub size_px: f32,
}

/// A square grid of lines on the floor (the z = 0 plane), centred on the origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorGrid {
    /// Distance between neighbouring lines (m).
    pub spacing_m: f32,
    /// Half the side of the grid (m).
    pub half_extent_m: f32,
    /// Every this many lines one is drawn brighter (0: none).
    pub major_every: u32,
    /// Colour of the ordinary lines.
    pub color: Rgba,
    /// Colour of every `major_every`-th line.
    pub major_color: Rgba,
}

impl FloorGrid {
    /// The most lines the grid draws in each direction; a finer spacing is coarsened.
    pub const MAX_LINES_PER_AXIS: u32 = 401;

    /// A grid for objects within `min..max`: a round spacing (1, 2 or 5 × 10ⁿ m) of about a
    /// tenth of the object's largest side, reaching about twice as far as the object's footprint.
    pub fn around_bounds(min: Vec3, max: Vec3) -> Self {
        let size = if min.is_finite() && max.is_finite() {
            (max - min).max_element()
        } else {
            0.0
        };
        let spacing_m = round_step(if size > 0.0 { size / 10.0 } else { 0.1 });
        let footprint = if min.is_finite() && max.is_finite() {
            min.truncate().abs().max(max.truncate().abs()).max_element()
        } else {
            0.0
        };
        let cells = (2.0 * footprint / spacing_m).ceil().max(10.0);
        Self {
            spacing_m,
            half_extent_m: cells * spacing_m,
            major_every: 5,
            ..Self::default()
        }
    }

    /// Spacing and number of lines per side of the centre line, after capping the line count.
    pub(crate) fn lines_per_side(&self) -> Option<(f32, u32)> {
        let valid = |length: f32| length.is_finite() && length > 0.0;
        if !(valid(self.spacing_m) && valid(self.half_extent_m)) {
            return None;
        }
        let max_per_side = (Self::MAX_LINES_PER_AXIS - 1) / 2;
        let mut spacing = self.spacing_m;
        let mut per_side = (self.half_extent_m / spacing).floor();
        if per_side > max_per_side as f32 {
            spacing = self.half_extent_m / max_per_side as f32;
            per_side = max_per_side as f32;
        }
        // In range 0..=max_per_side by the cap above.
        Some((spacing, per_side as u32))
    }
}

impl Default for FloorGrid {
    /// A 1 m grid of 10 cm cells.
    fn default() -> Self {
        Self {
            spacing_m: 0.1,
            half_extent_m: 1.0,
            major_every: 5,
            color: Rgba::rgb(0.11, 0.12, 0.14),
            major_color: Rgba::rgb(0.22, 0.23, 0.26),
        }
    }
}

/// The largest of 1, 2 or 5 × 10ⁿ not above `value` (positive, finite).
fn round_step(value: f32) -> f32 {
    let exponent = value.log10().floor();
    let base = 10f32.powf(exponent);
    let mantissa = value / base;
    let step = if mantissa >= 5.0 {
        5.0
    } else if mantissa >= 2.0 {
        2.0
    } else {
        1.0
    };
    step * base
}

/// The axis gizmo: x red, y green, z blue, drawn in the bottom-left corner of the view, turning
/// with the camera (so it never hides behind or inside objects).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisGizmo {
    /// Side of the square corner area it takes (px).
    pub size_px: f32,
    /// Width of its lines (px).
    pub width_px: f32,
}

impl Default for AxisGizmo {
    fn default() -> Self {
        Self {
            size_px: 72.0,
            width_px: 3.0,
        }
    }
}

/// Everything drawn in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Posed meshes.
    pub meshes: Vec<MeshInstance>,
    /// Line segments.
    pub lines: Vec<LineSegment>,
    /// Points.
    pub points: Vec<Point>,
    /// The floor grid, if any.
    pub grid: Option<FloorGrid>,
    /// The corner axis gizmo, if any.
    pub axes: Option<AxisGizmo>,
    /// The background colour.
    pub background: Rgba,
}

impl Default for Scene {
    /// An empty scene with a default grid and gizmo on a dark background.
    fn default() -> Self {
        Self {
            meshes: Vec::new(),
            lines: Vec::new(),
            points: Vec::new(),
            grid: Some(FloorGrid::default()),
            axes: Some(AxisGizmo::default()),
            background: Rgba::rgb(0.045, 0.05, 0.065),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn steps_are_round() {
        assert!((round_step(0.011) - 0.01).abs() < 1e-7);
        assert!((round_step(0.03) - 0.02).abs() < 1e-7);
        assert!((round_step(7.0) - 5.0).abs() < 1e-6);
        assert!((round_step(1.0) - 1.0).abs() < 1e-6);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn grid_around_a_bulb_has_centimetre_cells_and_covers_it() {
        let grid =
            FloorGrid::around_bounds(Vec3::new(-0.03, -0.03, 0.0), Vec3::new(0.03, 0.03, 0.11));
        assert!((grid.spacing_m - 0.01).abs() < 1e-6);
        assert!(grid.half_extent_m >= 0.06 - 1e-6);
        let (spacing, per_side) = grid.lines_per_side().expect("valid grid");
        assert!((spacing - 0.01).abs() < 1e-6 && per_side >= 6);
        // Absurd sizes are capped, invalid ones rejected.
        let huge = FloorGrid {
            spacing_m: 1e-6,
            ..FloorGrid::default()
        };
        let (_, per_side) = huge.lines_per_side().expect("valid grid");
        assert!(2 * per_side < FloorGrid::MAX_LINES_PER_AXIS);
        let broken = FloorGrid {
            spacing_m: f32::NAN,
            ..FloorGrid::default()
        };
        assert!(broken.lines_per_side().is_none());
        let empty = FloorGrid::around_bounds(Vec3::splat(f32::INFINITY), Vec3::ZERO);
        assert!(empty.lines_per_side().is_some());
    }
}
