//! `flexgrasp fk` and `flexgrasp ik` as a user runs them: the documented JSON fields, a round
//! trip through both, and a failed solve that says why.

mod common;
use common::{flexgrasp, json};

fn targets_file(name: &str, contents: &str) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!(
        "flexgrasp-robot-{}-{name}.json",
        std::process::id()
    ));
    std::fs::write(&path, contents).expect("write");
    path
}

#[test]
fn ik_solves_what_fk_gives_and_says_why_a_target_fails() {
    let q = "0.3,0.5,-0.2,-1.2,0.4,0.8,0.1";
    let pose = json(&flexgrasp(&["fk", "--robot", "iiwa14", "--q", q, "--json"]));
    assert_eq!(pose["position"].as_array().map(Vec::len), Some(3));
    assert_eq!(pose["quaternion_xyzw"].as_array().map(Vec::len), Some(4));
    let targets = serde_json::json!({
        "frame": "link7",
        "targets": [
            pose,
            // 3 m away: beyond the arm's reach.
            {"position": [3.0, 0.0, 0.5], "quaternion_xyzw": [0.0, 0.0, 0.0, 1.0]},
        ],
    });
    let file = targets_file("targets", &targets.to_string());
    let report = json(&flexgrasp(&[
        "ik",
        "--robot",
        "iiwa14",
        "--targets",
        file.to_str().expect("utf-8 path"),
        "--seed",
        "1",
        "--json",
    ]));
    std::fs::remove_file(&file).ok();
    let results = report["results"].as_array().expect("results");
    assert_eq!(results.len(), 2);
    let solved = &results[0];
    assert_eq!(solved["success"], true, "{solved}");
    assert!(solved["position_error_m"].as_f64().expect("m") < 1e-4);
    assert!(solved["rotation_error_rad"].as_f64().expect("rad") < 1e-3);
    assert_eq!(solved["q"].as_array().map(Vec::len), Some(7));
    assert!(
        solved.get("error").is_none(),
        "no error on success: {solved}"
    );
    let failed = &results[1];
    assert_eq!(failed["success"], false);
    assert_eq!(failed["error_kind"], "unreachable", "{failed}");
    assert!(
        failed["error"].as_str().expect("error").contains("reach"),
        "{failed}"
    );
    assert_eq!(report["success_rate"], 0.5);
    assert!(report["time_us_median"].as_f64().is_some());
}

#[test]
fn fk_names_a_bad_frame_and_a_short_configuration() {
    let out = flexgrasp(&["fk", "--q", "0,0,0,0,0,0,0", "--frame", "hand"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("hand") && stderr.contains("link7"),
        "{stderr}"
    );
    let out = flexgrasp(&["fk", "--q", "0,0,0"]);
    assert!(!out.status.success());
    assert!(!out.stderr.is_empty());
}
