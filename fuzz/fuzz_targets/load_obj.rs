//! OBJ (+ optional MTL) loading. Input layout: the first byte is a flag; when its low bit is set,
//! the rest is split at the first NUL byte into OBJ text and MTL text (handed over as `x.mtl`),
//! otherwise the rest is the OBJ alone.
#![no_main]

use flexgrasp_core::mesh::load::{MtlFile, load_obj};
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((&flag, rest)) = data.split_first() else {
        return;
    };
    let (obj, mtl) = if flag & 1 == 1 {
        match rest.iter().position(|&b| b == 0) {
            Some(split) => (&rest[..split], Some(&rest[split + 1..])),
            None => (rest, Some(&[][..])),
        }
    } else {
        (rest, None)
    };
    let mtl_files: Vec<MtlFile<'_>> = mtl
        .map(|bytes| MtlFile {
            name: "x.mtl",
            bytes,
        })
        .into_iter()
        .collect();
    if let Ok(loaded) = load_obj(obj, &mtl_files, &common::OPTIONS) {
        common::check_loaded(&loaded);
    }
});
