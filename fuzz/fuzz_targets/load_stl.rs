//! STL loading, binary (triangle count in the header) and ASCII.
#![no_main]

use flexgrasp_core::mesh::load::load_stl;
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    if let Ok(loaded) = load_stl(data, &common::OPTIONS) {
        common::check_loaded(&loaded);
    }
});
