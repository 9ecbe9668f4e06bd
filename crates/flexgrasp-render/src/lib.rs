//! The flexgrasp renderer, on wgpu: flat-shaded meshes with per-face colours (forbidden faces
//! red), a floor grid, an axis gizmo, lines and points, seen through an orbit camera.
//!
//! One code base serves the page (WebGPU, or WebGL2 where the browser lacks it) and native
//! headless rendering (Vulkan; lavapipe on machines without a GPU) for the CLI and snapshot
//! tests. It draws; it does not plan, load files or handle input: the page and the CLI do.
//!
//! ```no_run
//! # #[cfg(not(target_arch = "wasm32"))]
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use flexgrasp_render::{BackendPreference, HeadlessRenderer, MeshInstance, OrbitCamera, Scene};
//! let mesh = flexgrasp_core::shapes::BuiltinObject::Cube.mesh();
//! let mut headless = HeadlessRenderer::new(BackendPreference::Auto)?;
//! let id = headless.renderer().upload_mesh(&mesh)?;
//! let mut scene = Scene::default();
//! scene.meshes.push(MeshInstance::new(id, glam::Mat4::IDENTITY));
//! let mut camera = OrbitCamera::default();
//! let (min, max) = mesh.bounds();
//! camera.frame_bounds(min, max, 800.0 / 600.0);
//! headless.render(&scene, &camera, 800, 600)?.write_png("shot.png".as_ref())?;
//! # Ok(())
//! # }
//! # #[cfg(target_arch = "wasm32")]
//! # fn main() {}
//! ```

mod camera;
mod context;
mod error;
#[cfg(not(target_arch = "wasm32"))]
mod headless;
mod renderer;
mod scene;

pub use camera::OrbitCamera;
pub use context::{BackendPreference, GpuContext};
pub use error::RenderError;
#[cfg(not(target_arch = "wasm32"))]
pub use headless::{HeadlessRenderer, OffscreenTarget, RgbaImage, block_on};
pub use renderer::Renderer;
pub use scene::{AxisGizmo, FloorGrid, LineSegment, MeshId, MeshInstance, Point, Scene};

/// glam, re-exported so that users name the same version in poses.
pub use glam;
/// wgpu, re-exported so that users name the same version.
pub use wgpu;

#[cfg(all(test, target_arch = "wasm32"))]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);
