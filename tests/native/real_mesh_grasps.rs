//! Scenario: a user runs `flexgrasp grasps MESH --json` on the real third-party meshes in
//! `assets/meshes/` (see its INDEX.json) with the two-finger gripper (9 cm opening): every mesh
//! whose narrowest width fits the opening gets force-closure candidates that fit it; on the
//! fragile copies no contact, nor any face under a pad, is red; a mesh too big for the gripper
//! says "no candidates" with the widths.

use std::path::{Path, PathBuf};

use flexgrasp_core::mesh::load::{LoadOptions, MtlFile, load_mesh_named};
use serde_json::Value;

fn meshes_folder() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/meshes")
}

/// The CLI's outcome: the JSON report or the error's full text.
type Outcome = Result<Value, String>;

fn grasps(args: &[&str]) -> Outcome {
    let mut out = Vec::new();
    let mut full = vec!["flexgrasp".to_string(), "grasps".to_string()];
    full.extend(args.iter().map(|s| s.to_string()));
    match flexgrasp_cli::run(full, &mut out) {
        Ok(()) => {
            let text = String::from_utf8(out).expect("utf-8 output");
            assert_eq!(text.trim().lines().count(), 1, "exactly one JSON line");
            Ok(serde_json::from_str(&text).expect("one JSON object"))
        }
        Err(error) => Err(format!("{error:#}")),
    }
}

fn index() -> Value {
    let text = std::fs::read_to_string(meshes_folder().join("INDEX.json")).expect("INDEX.json");
    serde_json::from_str(&text).expect("valid INDEX.json")
}

/// The two-finger gripper's usable opening (m): 9 cm less the 1 mm clearance.
const OPENING_M: f64 = 0.089;

fn check_candidates(id: &str, report: &Value) {
    let candidates = report["candidates"].as_array().expect("candidates");
    assert!(!candidates.is_empty(), "{id}: no candidates");
    assert_eq!(report["count"], candidates.len(), "{id}");
    assert!(
        candidates.len() <= 32,
        "{id}: the default keeps the best 32"
    );
    let mut last = f64::INFINITY;
    for c in candidates {
        let width = c["width_m"].as_f64().expect("width");
        assert!(width > 0.0 && width <= OPENING_M, "{id}: width {width}");
        assert_eq!(c["force_closure"], true, "{id}");
        let quality = c["quality"].as_f64().expect("quality");
        assert!(quality > 0.0 && quality <= last + 1e-12, "{id}: best first");
        last = quality;
        let contacts = c["contacts"].as_array().expect("contacts");
        assert_eq!(contacts.len(), 2, "{id}");
        let point = |k: usize| -> [f64; 3] {
            std::array::from_fn(|a| contacts[k][a].as_f64().expect("coordinate"))
        };
        let (a, b) = (point(0), point(1));
        let distance = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
        assert!(
            (distance - width).abs() < 1e-6,
            "{id}: contacts {distance} apart"
        );
    }
}

#[test]
fn every_real_mesh_that_fits_the_opening_gets_two_finger_candidates() {
    let index = index();
    let objects = index["objects"].as_array().expect("objects");
    let mut tried = 0;
    for object in objects {
        let id = object["id"].as_str().expect("id");
        let fits = object["fits_8p5cm"].as_bool().expect("fits_8p5cm");
        // The 100k and 60k scans take seconds in a debug build; the benchmark covers them.
        let triangles = object["triangles"].as_u64().expect("triangles");
        if !fits || triangles > 20_000 {
            continue;
        }
        let path = meshes_folder().join(object["file"].as_str().expect("file"));
        let report = grasps(&[&path.display().to_string(), "--json"])
            .unwrap_or_else(|e| panic!("{id}: {e}"));
        check_candidates(id, &report);
        tried += 1;
    }
    assert!(tried >= 12, "{tried} meshes");
}

#[test]
fn no_candidate_touches_a_red_face_of_the_fragile_copies() {
    let index = index();
    let objects = index["objects"].as_array().expect("objects");
    let mut tried = 0;
    for object in objects {
        let Some(fragile) = object["fragile"].as_object() else {
            continue;
        };
        let id = object["id"].as_str().expect("id");
        let obj = meshes_folder().join(fragile["file"].as_str().expect("file"));
        let mtl = meshes_folder().join(fragile["mtl"].as_str().expect("mtl"));
        let report =
            grasps(&[&obj.display().to_string(), "--json"]).unwrap_or_else(|e| panic!("{id}: {e}"));
        check_candidates(id, &report);
        // The same mesh as the CLI loads it, for its red faces.
        let obj_bytes = std::fs::read(&obj).expect("obj");
        let mtl_bytes = std::fs::read(&mtl).expect("mtl");
        let mtl_name = mtl.file_name().expect("name").to_string_lossy().to_string();
        let loaded = load_mesh_named(
            &obj.display().to_string(),
            &obj_bytes,
            &[MtlFile {
                name: &mtl_name,
                bytes: &mtl_bytes,
            }],
            &LoadOptions::default(),
        )
        .expect("fragile copy loads");
        let forbidden = loaded.mesh.forbidden();
        let red = forbidden.iter().filter(|&&f| f).count();
        let indexed = fragile["fragile_triangles"].as_u64().expect("count") as usize;
        assert!(red + 10 >= indexed && red > 0, "{id}: {red} red faces");
        for c in report["candidates"].as_array().expect("candidates") {
            for face in c["faces"].as_array().expect("faces") {
                let face = face.as_u64().expect("face") as usize;
                assert!(!forbidden[face], "{id}: contact on red face {face}");
            }
        }
        // The mustard bottle's red cap/neck starts at z = 0.1499 m: contacts stay below it by
        // more than the pad's radius would reach over.
        if id == "ycb_006_mustard_bottle" {
            for c in report["candidates"].as_array().expect("candidates") {
                for p in c["contacts"].as_array().expect("contacts") {
                    assert!(p[2].as_f64().expect("z") < 0.1499, "{id}: {p}");
                }
            }
        }
        tried += 1;
    }
    assert_eq!(
        tried, 2,
        "the mustard bottle and the mug have fragile copies"
    );
}

#[test]
fn a_real_mesh_too_big_for_the_gripper_reports_no_candidates_with_the_widths() {
    // The bell pepper (7.6 cm at its narrowest) scaled by 2: 15 cm, wider than the 9 cm opening.
    let source = meshes_folder().join("objects/drake_yellow_bell_pepper.obj");
    let text = std::fs::read_to_string(&source).expect("pepper");
    let scaled: String = text
        .lines()
        .map(|line| match line.strip_prefix("v ") {
            Some(rest) => {
                let v: Vec<String> = rest
                    .split_whitespace()
                    .map(|x| format!("{}", 2.0 * x.parse::<f64>().expect("coordinate")))
                    .collect();
                format!("v {}\n", v.join(" "))
            }
            None => format!("{line}\n"),
        })
        .collect();
    let path = std::env::temp_dir().join(format!(
        "flexgrasp-real-grasps-big-pepper-{}.obj",
        std::process::id()
    ));
    std::fs::write(&path, scaled).expect("write");
    let outcome = grasps(&[&path.display().to_string(), "--json"]);
    std::fs::remove_file(&path).ok();
    let message = outcome.expect_err("too big");
    assert!(message.contains("no candidates"), "{message}");
    assert!(
        message.contains("wider than the gripper's opening"),
        "{message}"
    );
    assert!(
        message.contains(" m across") && message.contains("0.0890 m"),
        "{message}"
    );
}
