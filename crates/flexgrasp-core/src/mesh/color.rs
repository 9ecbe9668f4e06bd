//! Face colours and the rule that makes a face forbidden: it is red.
//!
//! The thesis marks fragile areas with RGBA `[1, 0, 0, 1]` (seed 4.4). Real files carry colours that
//! went through 8-bit quantisation or colour management, so red is matched within
//! [`FORBIDDEN_RED_TOLERANCE`] per channel.

use serde::{Deserialize, Serialize};

/// A linear RGBA colour, each channel in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rgba(pub [f32; 4]);

impl Rgba {
    /// An opaque colour from RGB.
    pub const fn rgb(r: f32, g: f32, b: f32) -> Self {
        Rgba([r, g, b, 1.0])
    }

    /// The red, green and blue channels.
    pub fn rgb_channels(self) -> [f32; 3] {
        [self.0[0], self.0[1], self.0[2]]
    }

    /// Builds a colour from 8-bit channels (as OFF files and vertex colours often store them).
    pub fn from_u8(r: u8, g: u8, b: u8, a: u8) -> Self {
        Rgba([r, g, b, a].map(|c| f32::from(c) / 255.0))
    }

    /// Clamps every channel into `[0, 1]`; non-finite channels become 0.
    pub fn clamped(self) -> Self {
        Rgba(self.0.map(|c| {
            if c.is_finite() {
                c.clamp(0.0, 1.0)
            } else {
                0.0
            }
        }))
    }
}

/// The colour of forbidden faces: pure red, the thesis's `[1, 0, 0, 1]`.
pub const FORBIDDEN_COLOR: Rgba = Rgba::rgb(1.0, 0.0, 0.0);

/// The colour of faces that carry none: a light grey.
pub const DEFAULT_MESH_COLOR: Rgba = Rgba::rgb(0.7, 0.7, 0.7);

/// Largest per-channel difference from pure red (1, 0, 0) that still counts as red. 0.05 accepts
/// 8-bit quantisation (1/255) and mild colour management, and rejects orange (1, 0.5, 0), pink or
/// dark red (0.8, 0, 0).
pub const FORBIDDEN_RED_TOLERANCE: f32 = 0.05;

/// Whether a face of this colour is forbidden (red within [`FORBIDDEN_RED_TOLERANCE`]; alpha is
/// ignored).
pub fn is_forbidden_color(color: Rgba) -> bool {
    let [r, g, b] = color.rgb_channels();
    (1.0 - r).abs() <= FORBIDDEN_RED_TOLERANCE
        && g.abs() <= FORBIDDEN_RED_TOLERANCE
        && b.abs() <= FORBIDDEN_RED_TOLERANCE
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn red_within_tolerance_only() {
        assert!(is_forbidden_color(FORBIDDEN_COLOR));
        assert!(is_forbidden_color(Rgba::from_u8(254, 2, 0, 255)));
        assert!(is_forbidden_color(Rgba([1.0, 0.0, 0.0, 0.5])));
        assert!(!is_forbidden_color(Rgba::rgb(1.0, 0.5, 0.0)));
        assert!(!is_forbidden_color(Rgba::rgb(0.8, 0.0, 0.0)));
        assert!(!is_forbidden_color(Rgba::rgb(1.0, 0.0, 0.1)));
        assert!(!is_forbidden_color(DEFAULT_MESH_COLOR));
    }
}
