//! `flexgrasp plan-joints` and `flexgrasp bench plan` as a user runs them.

mod common;
use common::{asset, flexgrasp};

use std::path::PathBuf;
use std::process::Output;

use serde_json::Value;

fn scratch(name: &str, contents: &str) -> PathBuf {
    let path = std::env::temp_dir().join(format!("flexgrasp-plan-{}-{name}", std::process::id()));
    std::fs::write(&path, contents).expect("write");
    path
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The first `n` benchmark queries as a file.
fn first_queries(n: usize) -> PathBuf {
    let text = std::fs::read_to_string(asset("scenes/table_wall_queries.json")).expect("queries");
    let mut set: Value = serde_json::from_str(&text).expect("json");
    let queries = set["queries"].as_array_mut().expect("array");
    queries.truncate(n);
    scratch(&format!("q{n}.json"), &set.to_string())
}

#[test]
fn plans_the_wall_queries_as_json() {
    let queries = first_queries(3);
    let scene = asset("scenes/table_wall.json");
    for planner in [
        "rrt-connect",
        "sbl",
        "prm-star",
        "lazy-prm-star",
        "rrt-star",
    ] {
        let out = flexgrasp(&[
            "plan-joints",
            "--scene",
            &scene,
            "--queries",
            &queries.display().to_string(),
            "--planner",
            planner,
            // A budget, not a measurement: a debug build's PRM* takes 7-8 s per query here
            // (0.2 s in release), and a 10 s limit timed out once when the machine was busy.
            "--timeout-secs",
            "120",
            "--seed",
            "4",
            "--json",
        ]);
        assert!(out.status.success(), "{planner}: {}", stderr(&out));
        let report: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
        let results = report["results"].as_array().expect("results");
        assert_eq!(results.len(), 3);
        for r in results {
            assert_eq!(r["success"], true, "{planner}: {r}");
            assert_eq!(r["error"], "");
            let path = r["path"].as_array().expect("path");
            assert!(path.len() >= 3, "{planner}: a blocked query needs a detour");
            assert!(
                path.iter()
                    .all(|q| q.as_array().is_some_and(|q| q.len() == 7))
            );
            assert!(r["time_ms"].as_f64().is_some_and(|t| t > 0.0));
            assert!(r["path_length_rad"].as_f64().is_some_and(|l| l > 0.0));
            assert!(r["collision_checks"].as_u64().is_some_and(|n| n > 0));
        }
    }
}

#[test]
fn same_seed_same_paths() {
    let queries = first_queries(2).display().to_string();
    let scene = asset("scenes/table_wall.json");
    let run = || {
        let out = flexgrasp(&[
            "plan-joints",
            "--scene",
            &scene,
            "--queries",
            &queries,
            "--seed",
            "9",
            "--json",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let report: Value = serde_json::from_slice(&out.stdout).expect("json");
        report["results"]
            .as_array()
            .expect("results")
            .iter()
            .map(|r| r["path"].clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

#[test]
fn failures_are_per_query_and_explained() {
    // A start inside the table, and a goal beyond joint 4's limit.
    let queries = scratch(
        "bad.json",
        r#"{"queries": [
            {"start": [0, 1.6, 0, 0, 0, 0, 0], "goal": [-0.5, 0.4, 0, -1.3, 0, 0.9, 0]},
            {"start": [-0.5, 0.4, 0, -1.3, 0, 0.9, 0], "goal": [-0.5, 0.4, 0, -2.5, 0, 0.9, 0]}
        ]}"#,
    );
    let out = flexgrasp(&[
        "plan-joints",
        "--scene",
        &asset("scenes/table_wall.json"),
        "--queries",
        &queries.display().to_string(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).expect("json");
    let r = &report["results"];
    assert_eq!(r[0]["success"], false);
    assert_eq!(r[0]["error_kind"], "start_in_collision");
    assert!(
        r[0]["error"]
            .as_str()
            .is_some_and(|e| e.contains("start configuration is in collision"))
    );
    assert_eq!(r[1]["error_kind"], "out_of_limits");
    assert!(
        r[1]["error"]
            .as_str()
            .is_some_and(|e| e.contains("joint 3"))
    );
    assert_eq!(report["success_rate"], 0.0);
}

#[test]
fn bad_arguments_fail_with_a_message() {
    let scene = asset("scenes/table_wall.json");
    let queries = first_queries(1).display().to_string();
    let cases: [(&[&str], &str); 8] = [
        (&["--planner", "astar"], "unknown planner 'astar'"),
        (&["--timeout-secs", "-1"], "--timeout-secs"),
        (&["--robot", "panda"], "no robot 'panda'"),
        (&["--resolution-rad", "0"], "--resolution-rad"),
        // So fine that one edge check would outlast any time limit.
        (
            &["--resolution-rad", "1e-12"],
            "--resolution-rad 0.000000000001: must be at least",
        ),
        (
            &["--max-step-m", "1e-12"],
            "--max-step-m 0.000000000001: must be",
        ),
        (&["--max-step-m", "-1"], "--max-step-m -1: must be"),
        (&["--max-step-m", "NaN"], "--max-step-m NaN: must be"),
    ];
    for (extra, message) in cases {
        let mut args = vec!["plan-joints", "--scene", &scene, "--queries", &queries];
        args.extend_from_slice(extra);
        let out = flexgrasp(&args);
        assert!(!out.status.success(), "{extra:?}");
        assert!(
            stderr(&out).contains(message),
            "{extra:?}: {}",
            stderr(&out)
        );
    }
    let broken = scratch("broken.json", r#"{"queries": [{"start": [0]}]}"#);
    let out = flexgrasp(&[
        "plan-joints",
        "--scene",
        &scene,
        "--queries",
        &broken.display().to_string(),
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("broken.json"), "{}", stderr(&out));
    let empty = scratch("empty.json", r#"{"queries": []}"#);
    let out = flexgrasp(&[
        "plan-joints",
        "--scene",
        &scene,
        "--queries",
        &empty.display().to_string(),
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("empty.json: no queries"),
        "{}",
        stderr(&out)
    );
    let out = flexgrasp(&[
        "plan-joints",
        "--scene",
        "missing.json",
        "--queries",
        &queries,
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("missing.json"), "{}", stderr(&out));
}

#[test]
fn bench_plan_reports_every_planner() {
    let out = flexgrasp(&["bench", "plan", "--planner", "rrt-connect", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(report["benchmark"], "plan");
    let cases = report["cases"].as_array().expect("cases");
    let wall = cases
        .iter()
        .find(|c| c["scene"] == "table_wall")
        .expect("the wall benchmark");
    assert_eq!(wall["queries"], 50);
    assert_eq!(wall["planner"], "rrt-connect");
    assert!(wall["success_rate"].as_f64().is_some_and(|r| r > 0.9));
    assert_eq!(wall["paths_valid"], true);
}

/// A scene robot given as `{"urdf": file}` (relative to the scene file) plans like the built-in
/// model it describes; a missing file is named.
#[test]
fn urdf_robots_in_scenes_are_read_next_to_the_scene() {
    let text = std::fs::read_to_string(asset("scenes/table_wall.json")).expect("scene");
    let mut scene: Value = serde_json::from_str(&text).expect("json");
    // The scratch files sit in the temp dir: the URDF path is relative to there.
    let urdf = PathBuf::from(asset("robots/iiwa14/iiwa14.urdf"));
    let copy = scratch(
        "iiwa14.urdf",
        &std::fs::read_to_string(&urdf).expect("urdf"),
    );
    let name = copy
        .file_name()
        .expect("name")
        .to_string_lossy()
        .into_owned();
    scene["robots"][0]["model"] = serde_json::json!({ "urdf": name });
    let file = scratch("urdf_scene.json", &scene.to_string());
    let queries = first_queries(3);
    let out = flexgrasp(&[
        "plan-joints",
        "--scene",
        &file.display().to_string(),
        "--queries",
        &queries.display().to_string(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(report["success_rate"], 1.0, "{report}");
    scene["robots"][0]["model"] = serde_json::json!({ "urdf": "no_such_robot.urdf" });
    let missing = scratch("missing_urdf_scene.json", &scene.to_string());
    let out = flexgrasp(&[
        "plan-joints",
        "--scene",
        &missing.display().to_string(),
        "--queries",
        &queries.display().to_string(),
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("robot 'iiwa': URDF 'no_such_robot.urdf' could not be used"),
        "{}",
        stderr(&out)
    );
}

/// A URDF's collision meshes (`package://…` paths) are read next to it and collide; one that
/// cannot be read is named instead of leaving its link without shapes.
#[test]
fn urdf_collision_meshes_are_read_and_collide() {
    let dir = std::env::temp_dir().join(format!("flexgrasp-urdf-mesh-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("meshes")).expect("dir");
    std::fs::copy(asset("objects/cube.obj"), dir.join("meshes/cube.obj")).expect("copy");
    let urdf = |mesh: &str| {
        format!(
            r#"<robot name="tiny">
  <link name="base"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="arm"><collision><origin xyz="0.3 0 0"/>
    <geometry><mesh filename="package://tiny/meshes/{mesh}"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>
</robot>"#
        )
    };
    std::fs::write(dir.join("arm.urdf"), urdf("cube.obj")).expect("urdf");
    std::fs::write(dir.join("broken.urdf"), urdf("nope.obj")).expect("urdf");
    // A ball where the arm's cube ends up after turning 1.5 rad.
    let scene = |file: &str| {
        format!(
            r#"{{"name": "tiny", "padding": 0.01,
  "robots": [{{"name": "tiny", "model": {{"urdf": "{file}"}}}}],
  "obstacles": [{{"name": "ball", "shape": {{"sphere": {{"radius": 0.05}}}},
    "pose": {{"position": [0.02, 0.3, 0.5], "quaternion_xyzw": [0, 0, 0, 1]}}}}],
  "objects": []}}"#
        )
    };
    std::fs::write(dir.join("scene.json"), scene("arm.urdf")).expect("scene");
    std::fs::write(dir.join("broken.json"), scene("broken.urdf")).expect("scene");
    let queries = dir.join("q.json");
    std::fs::write(&queries, r#"{"queries": [{"start": [0], "goal": [1.5]}]}"#).expect("q");
    let run = |scene: &str| {
        flexgrasp(&[
            "plan-joints",
            "--scene",
            &dir.join(scene).display().to_string(),
            "--queries",
            &queries.display().to_string(),
            "--json",
        ])
    };
    let out = run("scene.json");
    assert!(out.status.success(), "{}", stderr(&out));
    let report: Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(
        report["results"][0]["error_kind"], "goal_in_collision",
        "{report}"
    );
    assert!(
        report["results"][0]["error"]
            .as_str()
            .is_some_and(|e| e.contains("arm vs ball")),
        "{report}"
    );
    let out = run("broken.json");
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains(
            "could not be read or have no volume (first: 'package://tiny/meshes/nope.obj')"
        ),
        "{}",
        stderr(&out)
    );
    std::fs::remove_dir_all(&dir).ok();
}
