//! flexgrasp-web: the wasm entry point of the flexgrasp page.
//!
//! The page (`web/index.html`, built by Trunk) loads this crate's wasm module; its
//! `#[wasm_bindgen(start)]` function ([`web::start`]) creates the one [`WebHandle`], which owns the
//! application state, parses the built-in mesh with `flexgrasp-core`, shows the result in the page
//! and publishes the handle as `window.flexgrasp` (so `window.flexgrasp.state()` gives tests and the
//! console a plain JS object, see [`AppState`]).
//!
//! [`app`] holds everything that does not need a browser (unit-tested natively); [`web`] is the
//! thin DOM and JavaScript glue.

pub mod app;
pub mod web;

pub use app::{App, AppState, BUILTIN_CUBE, BuiltinObject};
pub use web::WebHandle;

#[cfg(all(test, target_arch = "wasm32"))]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);
