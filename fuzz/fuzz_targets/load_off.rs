//! OFF loading (header counts, polygons, vertex and face colours).
#![no_main]

use flexgrasp_core::mesh::load::load_off;
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    if let Ok(loaded) = load_off(data, &common::OPTIONS) {
        common::check_loaded(&loaded);
    }
});
