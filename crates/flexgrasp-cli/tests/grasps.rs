//! `flexgrasp grasps` and `flexgrasp bench grasps` as a user runs them.

mod common;
use common::{asset, flexgrasp, json};

#[test]
fn grasps_json_has_the_documented_fields() {
    let report = json(&flexgrasp(&[
        "grasps",
        &asset("objects/light_bulb.obj"),
        "--gripper",
        "two-finger",
        "--max",
        "5",
        "--json",
    ]));
    let candidates = report["candidates"].as_array().expect("candidates");
    assert_eq!(report["count"], candidates.len());
    assert!(!candidates.is_empty() && candidates.len() <= 5);
    assert!(report["time_ms"].is_number());
    for c in candidates {
        assert_eq!(c["contacts"].as_array().expect("contacts").len(), 2);
        assert_eq!(c["normals"].as_array().expect("normals").len(), 2);
        assert_eq!(c["faces"].as_array().expect("faces").len(), 2);
        assert!(c["width_m"].as_f64().expect("width") < 0.09);
        assert!(c["quality"].as_f64().expect("quality") > 0.0);
        assert_eq!(c["force_closure"], true);
        // The bulb is held by its cap, below the glass at 2.65 cm.
        for p in c["contacts"].as_array().expect("contacts") {
            assert!(p[2].as_f64().expect("z") < 0.0265, "{p}");
        }
    }
    let three = json(&flexgrasp(&[
        "grasps",
        &asset("objects/cylinder.obj"),
        "--gripper",
        "three-finger",
        "--json",
    ]));
    assert_eq!(
        three["candidates"][0]["contacts"]
            .as_array()
            .expect("c")
            .len(),
        3
    );
    let pinch = json(&flexgrasp(&[
        "grasps",
        &asset("objects/cube.obj"),
        "--gripper",
        "robotiq",
        "--mode",
        "pinch",
        "--json",
    ]));
    assert!(pinch["count"].as_u64().expect("count") > 0);
}

#[test]
fn a_mesh_too_big_for_the_gripper_says_so_with_numbers() {
    // A 20 cm cube.
    let mut obj = String::new();
    for i in 0..8 {
        let c = |bit: i32| if i >> bit & 1 == 1 { 0.1 } else { -0.1 };
        obj += &format!("v {} {} {}\n", c(0), c(1), c(2));
    }
    for f in [
        [1, 3, 4],
        [1, 4, 2],
        [5, 6, 8],
        [5, 8, 7],
        [1, 2, 6],
        [1, 6, 5],
        [3, 7, 8],
        [3, 8, 4],
        [1, 5, 7],
        [1, 7, 3],
        [2, 4, 8],
        [2, 8, 6],
    ] {
        obj += &format!("f {} {} {}\n", f[0], f[1], f[2]);
    }
    let path =
        std::env::temp_dir().join(format!("flexgrasp-grasps-big-{}.obj", std::process::id()));
    std::fs::write(&path, obj).expect("write");
    let output = flexgrasp(&["grasps", &path.display().to_string(), "--json"]);
    std::fs::remove_file(&path).ok();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("no candidates"), "{stderr}");
    assert!(
        stderr.contains("wider than the gripper's opening"),
        "{stderr}"
    );
    assert!(stderr.contains(" m across"), "{stderr}");
}

/// An OBJ whose MTL is missing loads without its red faces: the user is told, on stderr and in
/// the JSON of `grasps` and `dataset`; so is an open surface.
#[test]
fn a_missing_mtl_is_a_warning_that_names_the_lost_forbidden_faces() {
    let dir = std::env::temp_dir().join(format!("flexgrasp-grasps-mtl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let obj = dir.join("bottle.obj");
    std::fs::copy(asset("objects/bottle.obj"), &obj).expect("copy");
    let output = flexgrasp(&["grasps", &obj.display().to_string(), "--max", "1", "--json"]);
    let report = json(&output);
    let warnings = report["warnings"].as_array().expect("warnings");
    assert_eq!(warnings.len(), 1, "{report}");
    let warning = warnings[0].as_str().expect("text");
    assert!(warning.contains("bottle.mtl"), "{warning}");
    assert!(warning.contains("No such file"), "{warning}");
    assert!(warning.contains("forbidden"), "{warning}");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("warning: ") && stderr.contains("bottle.obj"),
        "{stderr}"
    );
    let csv = dir.join("bottle.csv").display().to_string();
    let output = flexgrasp(&[
        "dataset",
        &obj.display().to_string(),
        "--gripper",
        "two-finger",
        "--points",
        "3",
        "--out",
        &csv,
        "--json",
    ]);
    let report = json(&output);
    assert!(
        report["warnings"][0]
            .as_str()
            .is_some_and(|w| w.contains("bottle.mtl")),
        "{report}"
    );
    // With its MTL there is nothing to warn about.
    let output = flexgrasp(&[
        "grasps",
        &asset("objects/bottle.obj"),
        "--max",
        "1",
        "--json",
    ]);
    assert!(json(&output).get("warnings").is_none());
    // An open surface (the cube without its last face) is a warning too.
    let cube = std::fs::read_to_string(asset("objects/cube.obj")).expect("cube");
    let last_face = cube.rfind("\nf ").expect("faces");
    let open = dir.join("open.obj");
    std::fs::write(&open, &cube[..last_face + 1]).expect("write");
    std::fs::copy(asset("objects/cube.mtl"), dir.join("cube.mtl")).expect("mtl");
    let report = json(&flexgrasp(&[
        "grasps",
        &open.display().to_string(),
        "--json",
    ]));
    let warnings = report["warnings"].as_array().expect("warnings");
    assert!(
        warnings.iter().any(|w| w
            .as_str()
            .is_some_and(|w| w.starts_with("not watertight (3 boundary"))),
        "{report}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `--max 0` and negative numbers are refused by our own checks, saying what is wanted (clap
/// read "-1" as an unknown flag).
#[test]
fn max_zero_is_refused_with_what_to_use_instead() {
    for (flag, value, expected) in [
        ("--max", "0", "at least 1 (--all returns every candidate)"),
        ("--max", "-1", "at least 1 (--all returns every candidate)"),
        (
            "--friction",
            "-1",
            "--friction must be a finite number ≥ 0, got -1",
        ),
        (
            "--tolerance-deg",
            "-5",
            "--tolerance-deg must be in [0, 90), got -5",
        ),
    ] {
        let out = flexgrasp(&["grasps", &asset("objects/cube.obj"), flag, value]);
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(expected), "{flag} {value}: {stderr}");
    }
}

/// The hierarchy's build and the search's rays run on `--threads` threads: the candidates are
/// the same for one and for two (on a 16k-face mesh with red faces, large enough to be split).
#[test]
fn threads_do_not_change_the_candidates() {
    let mesh = asset("meshes/fragile/ycb_006_mustard_bottle_fragile.obj");
    for gripper in ["two-finger", "three-finger"] {
        let run = |threads: &str| {
            json(&flexgrasp(&[
                "grasps",
                &mesh,
                "--gripper",
                gripper,
                "--threads",
                threads,
                "--json",
            ]))
        };
        let (one, two) = (run("1"), run("2"));
        assert_eq!(one["threads"], 1);
        assert_eq!(two["threads"], 2);
        assert!(one["count"].as_u64().expect("count") > 0, "{gripper}");
        assert_eq!(one["candidates"], two["candidates"], "{gripper}");
    }
    let out = flexgrasp(&["grasps", &mesh, "--threads", "0"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--threads 0: must be 1 to 256"), "{stderr}");
}

/// `bench grasps` says how many threads it timed on, and with more than one also times each
/// case's default call on one thread (the page's).
#[test]
fn bench_grasps_reports_its_threads() {
    let run = |threads: &str| {
        json(&flexgrasp(&[
            "bench",
            "grasps",
            "--only",
            "sphere",
            "--repeats",
            "1",
            "--threads",
            threads,
            "--json",
        ]))
    };
    let two = run("2");
    assert_eq!(two["benchmark"], "grasps");
    assert_eq!(two["threads"], 2);
    let cases = two["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 1);
    assert!(cases[0]["heap_ms"].as_f64().expect("heap") > 0.0);
    assert!(cases[0]["heap_one_thread_ms"].as_f64().expect("one thread") > 0.0);
    let one = run("1");
    assert_eq!(one["threads"], 1);
    assert!(one["cases"][0].get("heap_one_thread_ms").is_none());
    assert_eq!(one["cases"][0]["candidates"], cases[0]["candidates"]);
}
