//! flexgrasp-core: the pure planning library behind the flexgrasp page and CLI.
//!
//! Everything here runs the same natively and in WebAssembly: no file system, no threads, no clocks.
//! Callers hand in bytes and get typed results back; the web and CLI crates adapt it to their platform.

pub(crate) mod bvh;
pub mod collision;
pub mod dataset;
pub mod grasp;
pub mod gripper;
pub mod hash;
pub mod ik;
pub mod math;
pub mod mesh;
pub mod paint;
pub mod planning;
pub mod report;
pub mod robot;
pub mod scene;
pub mod shapes;
pub mod task;
pub mod workers;

#[cfg(all(test, target_arch = "wasm32"))]
wasm_bindgen_test::wasm_bindgen_test_configure!(run_in_browser);
