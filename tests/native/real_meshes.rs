//! Scenario: a user runs `flexgrasp mesh --json` on every real third-party mesh in
//! `assets/meshes/` and gets the face, forbidden and size figures that the mesh index records.
//!
//! The index counts triangles as stored in the file; flexgrasp drops degenerate and duplicate
//! faces (with warnings), so the expected face count is `triangles − degenerate − duplicate`.

use std::path::{Path, PathBuf};

use serde_json::Value;

fn meshes_folder() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/meshes")
}

fn mesh_json(path: &Path) -> Value {
    let mut out = Vec::new();
    let args = ["flexgrasp", "mesh", &path.display().to_string(), "--json"].map(String::from);
    flexgrasp_cli::run(args, &mut out).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
    let text = String::from_utf8(out).expect("utf-8 output");
    assert_eq!(text.trim().lines().count(), 1, "exactly one JSON line");
    serde_json::from_str(&text).expect("one JSON object")
}

fn index() -> Value {
    let text = std::fs::read_to_string(meshes_folder().join("INDEX.json")).expect("INDEX.json");
    serde_json::from_str(&text).expect("valid INDEX.json")
}

fn as_usize(v: &Value) -> usize {
    v.as_u64()
        .map(|n| n as usize)
        .unwrap_or_else(|| panic!("not a count: {v}"))
}

#[test]
fn every_real_mesh_reports_the_indexed_counts_and_size() {
    let index = index();
    let objects = index["objects"].as_array().expect("objects");
    assert!(objects.len() >= 16);
    for object in objects {
        let id = object["id"].as_str().expect("id");
        let report = mesh_json(&meshes_folder().join(object["file"].as_str().expect("file")));
        let dropped = as_usize(&object["degenerate_faces"]) + as_usize(&object["duplicate_faces"]);
        assert_eq!(
            as_usize(&report["faces"]),
            as_usize(&object["triangles"]) - dropped,
            "{id}: faces"
        );
        assert_eq!(
            as_usize(&report["forbidden_faces"]),
            0,
            "{id}: plain copies have no red faces"
        );
        let warnings = report["warnings"].as_array().expect("warnings");
        assert_eq!(
            dropped > 0,
            warnings
                .iter()
                .any(|w| w.as_str().is_some_and(|w| w.contains("dropped"))),
            "{id}: {warnings:?}"
        );
        // Watertight as indexed, except meshes whose only defect is the dropped slivers.
        if dropped == 0 {
            assert_eq!(
                report["watertight"], object["watertight"],
                "{id}: watertight"
            );
        }
        for axis in 0..3 {
            let got = report["bbox_m"][axis].as_f64().expect("bbox");
            let want = object["bbox_m"][axis].as_f64().expect("bbox");
            assert!(
                (got - want).abs() < 2e-4,
                "{id}: bbox axis {axis}: {got} vs {want}"
            );
        }
        assert!(report["area_m2"].as_f64().expect("area") > 0.0);
    }
}

#[test]
fn fragile_copies_report_their_red_faces() {
    let index = index();
    let mut checked = 0;
    for object in index["objects"].as_array().expect("objects") {
        let Some(fragile) = object.get("fragile") else {
            continue;
        };
        let id = object["id"].as_str().expect("id");
        let report = mesh_json(&meshes_folder().join(fragile["file"].as_str().expect("file")));
        let dropped = as_usize(&object["degenerate_faces"]) + as_usize(&object["duplicate_faces"]);
        let red = as_usize(&fragile["fragile_triangles"]);
        let forbidden = as_usize(&report["forbidden_faces"]);
        // Dropped slivers may lie in the red region; no other face may change its flag.
        assert!(
            forbidden <= red && forbidden + dropped >= red,
            "{id}: {forbidden} forbidden, {red} red in the file"
        );
        assert_eq!(
            as_usize(&report["faces"]),
            as_usize(&object["triangles"]) - dropped,
            "{id}"
        );
        checked += 1;
    }
    assert_eq!(
        checked, 2,
        "the mustard bottle and the mug have fragile copies"
    );
}

#[test]
fn painted_mesh_round_trips_through_export() {
    let source = meshes_folder().join("fragile/ycb_025_mug_fragile.obj");
    let before = mesh_json(&source);
    let dir = std::env::temp_dir().join(format!("flexgrasp-roundtrip-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let out = dir.join("mug painted.obj");
    let mut sink = Vec::new();
    let args = [
        "flexgrasp",
        "mesh",
        &source.display().to_string(),
        "--out",
        &out.display().to_string(),
    ]
    .map(String::from);
    flexgrasp_cli::run(args, &mut sink).expect("export");
    assert!(
        dir.join("mug painted.mtl").is_file(),
        "the MTL is written next to the OBJ"
    );
    let after = mesh_json(&out);
    for field in ["faces", "vertices", "forbidden_faces", "watertight"] {
        assert_eq!(before[field], after[field], "{field}");
    }
    let loaded_before = flexgrasp_core::mesh::load::load_mesh_named(
        "a.obj",
        &std::fs::read(&out).expect("read export"),
        &[flexgrasp_core::mesh::load::MtlFile {
            name: "mug painted.mtl",
            bytes: &std::fs::read(dir.join("mug painted.mtl")).expect("read mtl"),
        }],
        &Default::default(),
    )
    .expect("reload");
    assert_eq!(
        loaded_before.mesh.forbidden_count(),
        as_usize(&before["forbidden_faces"])
    );
    std::fs::remove_dir_all(&dir).ok();
}
