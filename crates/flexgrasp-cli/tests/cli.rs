//! The `flexgrasp` binary as a user runs it: exit codes, stdout JSON, stderr messages.

mod common;
use common::{asset, flexgrasp, json};

use std::path::{Path, PathBuf};

struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("flexgrasp-cli-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        Scratch(dir)
    }

    fn file(&self, name: &str, contents: &[u8]) -> String {
        let path = self.0.join(name);
        std::fs::write(&path, contents).expect("write");
        path.display().to_string()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.0).ok();
    }
}

#[test]
fn mesh_json_has_the_documented_fields_and_finds_the_mtl() {
    let report = json(&flexgrasp(&[
        "mesh",
        &asset("objects/bottle.obj"),
        "--json",
    ]));
    for field in [
        "faces",
        "vertices",
        "forbidden_faces",
        "bbox_m",
        "area_m2",
        "watertight",
        "warnings",
        "timings_ms",
    ] {
        assert!(report.get(field).is_some(), "missing {field}: {report}");
    }
    assert!(
        report["timings_ms"]["load"].is_number() && report["timings_ms"]["preprocess"].is_number()
    );
    assert_eq!(report["faces"], 800);
    assert!(
        report["forbidden_faces"].as_u64().expect("count") > 0,
        "bottle.mtl found next to the OBJ"
    );
    assert_eq!(report["watertight"], true);
    assert!(report["warnings"].as_array().expect("array").is_empty());
}

#[test]
fn preprocessing_flags_change_the_mesh() {
    let bottle = asset("objects/bottle.obj");
    let base = json(&flexgrasp(&["mesh", &bottle, "--json"]));
    let faces = base["faces"].as_u64().expect("faces");
    let subdivided = json(&flexgrasp(&["mesh", &bottle, "--subdivide", "2", "--json"]));
    assert_eq!(subdivided["faces"].as_u64(), Some(faces * 16));
    let area = |r: &serde_json::Value| r["area_m2"].as_f64().expect("area");
    assert!((area(&subdivided) - area(&base)).abs() < 1e-6);
    let decimated = json(&flexgrasp(&[
        "mesh",
        &bottle,
        "--decimate",
        "0.5",
        "--json",
    ]));
    let decimated_faces = decimated["faces"].as_u64().expect("faces");
    assert!(
        decimated_faces < faces && decimated_faces + 4 >= faces / 2,
        "{decimated_faces}"
    );
    assert!(decimated["forbidden_faces"].as_u64().expect("count") > 0);
    let hull = json(&flexgrasp(&["mesh", &bottle, "--convex-hull", "--json"]));
    assert_eq!(hull["watertight"], true);
    assert!(hull["faces"].as_u64().expect("faces") < faces);
}

#[test]
fn export_writes_obj_and_mtl_that_reload_the_same() {
    let scratch = Scratch::new("export");
    let out = scratch.0.join("bulb.obj").display().to_string();
    let written = flexgrasp(&["mesh", &asset("objects/light_bulb.obj"), "--out", &out]);
    assert!(written.status.success());
    assert!(
        String::from_utf8_lossy(&written.stdout).contains("forbidden"),
        "human summary"
    );
    assert!(scratch.0.join("bulb.mtl").is_file());
    let original = json(&flexgrasp(&[
        "mesh",
        &asset("objects/light_bulb.obj"),
        "--json",
    ]));
    let reloaded = json(&flexgrasp(&["mesh", &out, "--json"]));
    assert_eq!(original["faces"], reloaded["faces"]);
    assert_eq!(original["forbidden_faces"], reloaded["forbidden_faces"]);
    // Only OBJ is written: another extension is refused, not filled with OBJ text.
    let stl = scratch.0.join("bulb.stl");
    let refused = flexgrasp(&[
        "mesh",
        &asset("objects/light_bulb.obj"),
        "--out",
        &stl.display().to_string(),
    ]);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("only OBJ is written"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    assert!(!stl.exists());
}

#[test]
fn bad_input_fails_with_a_message_naming_what_was_wrong() {
    let scratch = Scratch::new("bad");
    let triangle = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    let mut short_stl = vec![0u8; 80];
    short_stl.extend_from_slice(&5u32.to_le_bytes());
    short_stl.extend_from_slice(&[0u8; 60]);
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![scratch.0.join("missing.obj").display().to_string()],
            "cannot read the file",
        ),
        (
            vec![scratch.file("mesh.ply", b"ply\n")],
            "unknown mesh format",
        ),
        // A folder is named as one, whatever its name ends with.
        (
            vec![scratch.0.display().to_string()],
            "cannot read the file: is a directory",
        ),
        (
            vec![scratch.file("text.obj", b"just some text\n")],
            "not a OBJ mesh",
        ),
        (vec![scratch.file("empty.stl", b"")], "not a STL mesh"),
        (
            vec![scratch.file("range.obj", format!("{triangle}f 1 2 9\n").as_bytes())],
            "OBJ line 4: face 0 uses vertex 9, but there are 3 vertices",
        ),
        (
            vec![scratch.file("nan.off", b"OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n")],
            "OFF line 4: vertex 1 has a coordinate that is not a finite number",
        ),
        (
            vec![scratch.file("short.stl", &short_stl)],
            "truncated STL file",
        ),
        (
            vec![
                asset("objects/bottle.obj"),
                "--max-faces".into(),
                "10".into(),
            ],
            // The bottle's own count, not where the scan passed the limit.
            "mesh has 800 faces, more than the limit of 10",
        ),
        (
            vec![asset("objects/bottle.obj"), "--decimate".into(), "0".into()],
            "decimation ratio 0 is outside (0, 1]",
        ),
        (
            vec![
                asset("objects/bottle.obj"),
                "--subdivide".into(),
                "9".into(),
            ],
            "more than the limit",
        ),
    ];
    for (args, expected) in cases {
        let mut full = vec!["mesh".to_owned()];
        full.extend(args.iter().cloned());
        let refs: Vec<&str> = full.iter().map(String::as_str).collect();
        let output = flexgrasp(&refs);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{args:?} should fail");
        assert!(
            stderr.contains(expected),
            "{args:?}: stderr '{stderr}' lacks '{expected}'"
        );
        assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
        assert!(output.stdout.is_empty(), "{args:?}: nothing on stdout");
        if !args[0].contains("bottle") && !args[0].contains("missing") {
            let name = Path::new(&args[0])
                .file_name()
                .expect("name")
                .to_string_lossy()
                .into_owned();
            assert!(
                stderr.contains(&name),
                "{args:?}: the message names the file: {stderr}"
            );
        }
    }
}

#[test]
fn unreadable_mtl_is_a_warning_not_an_error() {
    let scratch = Scratch::new("mtl");
    let obj = scratch.file(
        "quad.obj",
        b"mtllib quad.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl red\nf 1 2 3 4\n",
    );
    let report = json(&flexgrasp(&["mesh", &obj, "--json"]));
    assert_eq!(report["faces"], 2);
    let warnings = report["warnings"].to_string();
    assert!(warnings.contains("quad.mtl"), "{warnings}");
    scratch.file("quad.mtl", b"newmtl red\nKd 1 0 0\n");
    let report = json(&flexgrasp(&["mesh", &obj, "--json"]));
    assert_eq!(
        report["forbidden_faces"], 2,
        "the MTL next to the OBJ is used"
    );
    let other = scratch.file("other.mtl", b"newmtl red\nKd 0 0 1\n");
    let report = json(&flexgrasp(&["mesh", &obj, "--mtl", &other, "--json"]));
    assert_eq!(report["forbidden_faces"], 0, "--mtl overrides");
}

#[test]
fn bench_mesh_prints_one_json_object() {
    let report = json(&flexgrasp(&["bench", "mesh", "--repeats", "1", "--json"]));
    let cases = report["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 3);
    for case in cases {
        assert!(case["load_geometry_ms"].as_f64().expect("ms") > 0.0);
        assert!(case["decimated_faces"].as_u64() < case["faces"].as_u64());
    }
}

#[test]
fn bench_paint_prints_one_json_object() {
    let report = json(&flexgrasp(&[
        "bench",
        "paint",
        "--samples",
        "20",
        "--repeats",
        "1",
        "--json",
    ]));
    assert_eq!(report["benchmark"], "paint");
    let cases = report["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 3);
    for case in cases {
        let strokes = case["strokes"].as_array().expect("strokes");
        assert_eq!(strokes.len(), 2, "two brush radii");
        for stroke in strokes {
            assert_eq!(stroke["picks"], 20);
            assert!(stroke["faces_per_pick_mean"].as_f64().expect("faces") > 0.0);
            assert!(stroke["pick_ms_median"].as_f64() <= stroke["pick_ms_max"].as_f64());
        }
        // The larger brush covers more faces.
        assert!(
            strokes[1]["faces_per_pick_mean"].as_f64() > strokes[0]["faces_per_pick_mean"].as_f64()
        );
    }
}

/// With stdout and stderr both closed (`flexgrasp … 2>&1 | head -1` once `head` has gone), the
/// binary still fails cleanly (exit 1), not with a panic (101) from printing its error.
#[test]
fn closed_output_streams_exit_cleanly() {
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_flexgrasp"))
        .args(["grasps", &asset("objects/cube.obj"), "--max", "3"])
        .stdout(writer.try_clone().expect("clone"))
        .stderr(writer)
        .status()
        .expect("runs");
    assert_eq!(status.code(), Some(1), "{status}");
}
