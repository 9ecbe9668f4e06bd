//! flexgrasp-web: the wasm entry point of the flexgrasp page.
//!
//! The page (`web/index.html`, built by Trunk) loads this crate's wasm module; its
//! `#[wasm_bindgen(start)]` function (`web::start`) wires the page's controls, starts the 3D view
//! and publishes the one `WebHandle` as `window.flexgrasp`. JavaScript is only Trunk's loader.
//!
//! The crate is split by platform in this one place: [`app`], [`controls`] and [`objects`] hold
//! everything that does not need a browser (serialisable state, painting, camera control,
//! loading) and are unit-tested natively and in Chromium; `viewer` (the wgpu canvas) and `web`
//! (the DOM glue) are built for wasm32 only and tested in headless Chromium
//! (`wasm-pack test --headless --chrome`) and by the Playwright tests in `tests/e2e/`.
//!
//! # The page
//!
//! - **View**: WebGPU where the browser has it, WebGL2 otherwise; `?renderer=webgpu` or
//!   `?renderer=webgl` forces one. The canvas is its CSS size × `devicePixelRatio` and is redrawn
//!   only after a change (one `requestAnimationFrame` per change, nothing while idle).
//! - **Objects**: the "Object" list has the built-in Cube, Cylinder, Sphere, Bottle, Light bulb and
//!   Flashlight (embedded from `assets/objects/`); "Upload mesh" (or dropping files on the view)
//!   loads OBJ (select its MTL with it), OFF and STL files, several at once, up to
//!   [`objects::PAGE_MAX_FACES`] faces; each joins the list under its file name. The unit is
//!   guessed from the bounding box ([`objects::Units::guess`]) and can be changed in "Units".
//!   A file that fails is explained in the `role="alert"` element and the previous object stays.
//! - **Camera** (after three.js's `OrbitControls`): left drag orbits, right or middle or
//!   Shift + drag pans, the wheel or a pinch zooms, a double click frames the object; loading an
//!   object frames it.
//! - **Fragile areas**: tools Orbit (O), Paint (P), Erase (E) and Fill region (F). Paint and
//!   Erase drag a round brush ("Brush size", radius in CSS px) that takes every visible face
//!   under it (`flexgrasp_core::paint::FacePicker::brush_faces`); Ctrl or Alt + drag orbits with
//!   them. Fill region is a tool: a click on a face marks the smooth region around it, crossing
//!   only edges where neighbouring normals differ by less than "Fill angle"; a drag orbits.
//!   Painting makes faces forbidden (red), erasing restores their own colour. Undo / Redo
//!   (Ctrl+Z, Ctrl+Shift+Z or Ctrl+Y) work per stroke, fill or "Clear paint".
//! - **Preprocess**: decimate (ratio), subdivide (levels) and convex hull of the current object,
//!   keeping its paint, with the face count before → after.
//! - **Export**: "Download painted OBJ" saves `<name>.obj` and `<name>.mtl` (forbidden faces in
//!   the red `forbidden` material).
//!
//! - **Task** (issue 7): Scene, Gripper, Algorithm and Goal ([`scenes`]); "Plan" and "Generate
//!   dataset CSV" run in a Web Worker (`worker`, messages in [`planner`]); the scene, the arm
//!   and the playback are [`scene_view`]; the panel's state is [`task_panel`]. "Show candidates"
//!   draws the object's best grasp candidates for the gripper ([`candidates`]).
//!
//! # Test API (`window.flexgrasp`)
//!
//! `state()` → `{ ready, renderer: "webgpu"|"webgl"|null, faces, forbidden_faces, object_name,
//! tool: "orbit"|"paint"|"erase"|"fill" }` ([`AppState`]); `info()` → more ([`AppInfo`]: the
//! object list, units, size, undo steps, camera, first-frame time, adapter); `statusText()`;
//! `error()`; `projectFace(i)` → `{ x, y }` (canvas CSS px) of face `i`'s centroid;
//! `faceAt(x, y)`; `faceVisible(i)`; `pickTimeMs()`, `pickStats()`, `pickTimes()` and
//! `resetPickStats()` (brush picks timed with `performance.now()`); `framesDrawn()`;
//! `timings()` and `resetTimings()` (named main-thread spans, [`timings`]).

pub mod app;
pub mod candidates;
pub mod controls;
pub mod objects;
pub mod planner;
pub mod scene_view;
pub mod scenes;
pub mod task_panel;
pub mod timings;
#[cfg(target_arch = "wasm32")]
pub mod viewer;
pub mod warm_up;
#[cfg(target_arch = "wasm32")]
pub mod web;
#[cfg(target_arch = "wasm32")]
pub mod worker;

pub use app::{App, AppInfo, AppState, RendererKind};
#[cfg(target_arch = "wasm32")]
pub use web::WebHandle;

#[cfg(all(test, target_arch = "wasm32"))]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);
