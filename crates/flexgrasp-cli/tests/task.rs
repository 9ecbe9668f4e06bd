//! `flexgrasp plan`, `flexgrasp dataset` and `flexgrasp experiment` as a user runs them.

mod common;
use common::{asset, flexgrasp, json, json_any};

use serde_json::Value;

/// Every stage's waypoints have 7 joints; consecutive stages of a robot join up.
fn check_stages(plan: &Value) {
    let stages = plan["stages"].as_array().expect("stages");
    assert!(!stages.is_empty());
    for s in stages {
        for q in s["path"].as_array().expect("path") {
            assert_eq!(q.as_array().map(Vec::len), Some(7));
        }
        assert!(s["duration_secs"].as_f64().is_some_and(|d| d >= 0.0));
    }
}

#[test]
fn plans_the_simple_scene() {
    let out = flexgrasp(&[
        "plan",
        "--scene",
        &asset("scenes/simple.json"),
        "--object",
        "cube",
        "--goal",
        "b",
        "--seed",
        "3",
        "--json",
    ]);
    let plan = json(&out);
    assert_eq!(plan["success"], true, "{plan}");
    let names: Vec<&str> = plan["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .filter_map(|s| s["name"].as_str())
        .collect();
    assert_eq!(
        names,
        [
            "transit", "approach", "close", "lift", "transfer", "descend", "release", "retreat",
            "retract"
        ]
    );
    check_stages(&plan);
    let grasp = &plan["grasp"];
    assert_eq!(grasp["force_closure"], true);
    assert_eq!(grasp["contacts"].as_array().map(Vec::len), Some(2));
    assert!(
        grasp["width_m"]
            .as_f64()
            .is_some_and(|w| (w - 0.05).abs() < 0.002)
    );
    // Every stage's time is there, and the stages are parts of the whole.
    let stages = [
        "setup",
        "candidates",
        "ik",
        "transit",
        "transfer",
        "retract",
    ];
    let t = |key: &str| plan["timings_ms"][key].as_f64().unwrap_or(f64::NAN);
    for key in stages.iter().chain(&["total"]) {
        assert!(t(key) >= 0.0, "{key}: {}", plan["timings_ms"]);
    }
    let parts: f64 = stages.iter().map(|key| t(key)).sum();
    assert!(parts <= t("total") + 1e-9, "{}", plan["timings_ms"]);
    // The cube ends at goal b (0.75, 0.3, 0.2).
    let placed = &plan["placed"]["position"];
    let error = [0.75, 0.3, 0.2]
        .iter()
        .enumerate()
        .map(|(i, g)| (placed[i].as_f64().unwrap_or(f64::NAN) - g).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(error < 0.01, "placed {placed}");
}

#[test]
fn builds_a_tower_and_hands_over() {
    let out = flexgrasp(&[
        "plan",
        "--scene",
        &asset("scenes/build_structure.json"),
        "--object",
        "cube1,cube2,cube3",
        "--goal",
        "a,b,c",
        "--stack",
        "--json",
    ]);
    let report = json(&out);
    assert_eq!(report["success"], true, "{report}");
    let tasks = report["tasks"].as_array().expect("tasks");
    assert_eq!(tasks.len(), 3);
    for (task, z) in tasks.iter().zip([0.2, 0.25, 0.3]) {
        check_stages(task);
        let placed = task["placed"]["position"][2].as_f64().expect("z");
        assert!((placed - z).abs() < 0.01, "placed at z {placed}");
    }
    // A sequence whose second goal is out of the arm's reach: the first task is reported,
    // then the second's failure with its counts.
    let mut scene: Value = serde_json::from_str(
        &std::fs::read_to_string(asset("scenes/build_structure.json")).expect("scene"),
    )
    .expect("scene JSON");
    scene["goals"]["far"] =
        serde_json::json!({"position": [2.5, 0.3, 0.2], "quaternion_xyzw": [0, 0, 0, 1]});
    let file = std::env::temp_dir().join(format!("flexgrasp-far-{}.json", std::process::id()));
    std::fs::write(&file, scene.to_string()).expect("write");
    let scene_file = file.display().to_string();
    let far = |extra: &[&str]| {
        let mut args = vec![
            "plan",
            "--scene",
            &scene_file,
            "--object",
            "cube1,cube2",
            "--goal",
            "a,far",
            "--stack",
        ];
        args.extend_from_slice(extra);
        flexgrasp(&args)
    };
    let out = far(&["--json"]);
    assert!(!out.status.success());
    let report = json_any(&out);
    assert_eq!(report["success"], false, "{report}");
    assert_eq!(report["error_kind"], "all_failed", "{report}");
    let tasks = report["tasks"].as_array().expect("tasks");
    assert_eq!(tasks.len(), 2, "{report}");
    assert_eq!(tasks[0]["success"], true);
    assert_eq!(tasks[1]["success"], false);
    assert_eq!(tasks[1]["error_kind"], "all_failed");
    assert!(
        tasks[1]["candidates"].as_u64().is_some_and(|n| n > 0),
        "{report}"
    );
    assert!(
        tasks[1]["timings_ms"]["total"]
            .as_f64()
            .is_some_and(|t| t > 0.0),
        "{report}"
    );
    // Each task with the seed it planned with.
    assert_eq!(tasks[0]["seed"], 0);
    assert_eq!(tasks[1]["seed"], 1000);
    // In text, the planned task is printed and the failure goes to stderr.
    let out = far(&[]);
    assert!(!out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("task 0:") && !stdout.contains("task 1:"),
        "{stdout}"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("no grasp could be executed"));
    std::fs::remove_file(&file).ok();
    let out = flexgrasp(&[
        "plan",
        "--scene",
        &asset("scenes/industry_line.json"),
        "--object",
        "bar",
        "--goal",
        "a",
        "--json",
    ]);
    let plan = json(&out);
    assert_eq!(plan["success"], true, "{plan}");
    check_stages(&plan);
    let robots: Vec<&str> = plan["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .filter_map(|s| s["robot"].as_str())
        .collect();
    assert!(robots.contains(&"left") && robots.contains(&"right"));
    assert!(plan["taker_grasp"]["faces"].is_array());
}

#[test]
fn failures_are_explained() {
    let scene = asset("scenes/simple.json");
    let out = flexgrasp(&[
        "plan", "--scene", &scene, "--object", "mug", "--goal", "a", "--json",
    ]);
    // A failed plan prints its report and exits with 1, the message on stderr.
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no object 'mug'"));
    let plan = json_any(&out);
    assert_eq!(plan["success"], false);
    assert!(
        plan["timings_ms"]["total"]
            .as_f64()
            .is_some_and(|t| t > 0.0),
        "{plan}"
    );
    assert_eq!(plan["error_kind"], "unknown_object");
    assert!(plan["error"].as_str().is_some_and(|e| e.contains("cube")));
    // Text mode fails with the message, once (on stderr).
    let out = flexgrasp(&["plan", "--scene", &scene, "--object", "cube", "--goal", "z"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no goal 'z'"));
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    // The simple scene's cube to goal a, with more arguments.
    let cube_plan = |extra: &[&str]| {
        let mut args = vec!["plan", "--scene", &scene, "--object", "cube", "--goal", "a"];
        args.extend_from_slice(extra);
        flexgrasp(&args)
    };
    let out = cube_plan(&["--gripper", "hand"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown gripper 'hand'"));
    let out = flexgrasp(&[
        "plan",
        "--scene",
        &scene,
        "--object",
        "cube,cube",
        "--goal",
        "a",
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("one goal per object"));
    // The time limit covers making the dataset on the fly, which is timed apart.
    let out = cube_plan(&["--algorithm", "dataset", "--timeout-secs", "0.01", "--json"]);
    assert!(!out.status.success());
    let plan = json_any(&out);
    assert_eq!(plan["error_kind"], "timed_out", "{plan}");
    assert!(
        plan["error"]
            .as_str()
            .is_some_and(|e| e.contains("during dataset generation")),
        "{plan}"
    );
    assert!(
        plan["timings_ms"]["dataset"]
            .as_f64()
            .is_some_and(|t| t >= 10.0),
        "{plan}"
    );
    // A dataset file is not silently ignored by the default algorithm.
    let out = cube_plan(&["--dataset", "d.csv"]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("read only with --algorithm dataset"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A negative seed is refused with what a seed is, not as an unknown flag.
    let out = cube_plan(&["--seed", "-1"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("a seed is a whole number from 0"),
        "{stderr}"
    );
    // A failure after the search reports what was found: the bottle's three-finger candidates
    // at the wall, none of which the arm can use.
    let out = flexgrasp(&[
        "plan",
        "--scene",
        &asset("scenes/near_wall.json"),
        "--object",
        "bottle",
        "--goal",
        "a",
        "--gripper",
        "three-finger",
        "--seed",
        "1",
        "--json",
    ]);
    assert!(!out.status.success());
    let plan = json_any(&out);
    assert_eq!(plan["error_kind"], "all_failed", "{plan}");
    assert!(plan["candidates"].as_u64().is_some_and(|n| n > 0), "{plan}");
    // None reached the stage planner (beyond reach, not closing or from below).
    assert_eq!(plan["candidates_tried"], 0, "{plan}");
    assert!(
        plan["timings_ms"]["total"]
            .as_f64()
            .is_some_and(|t| t > 0.0),
        "{plan}"
    );
}

#[test]
fn dataset_round_trip_through_plan() {
    let dir = std::env::temp_dir().join(format!("flexgrasp-task-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let csv = dir.join("cube.csv").display().to_string();
    let out = flexgrasp(&[
        "dataset",
        &asset("objects/cube.obj"),
        "--gripper",
        "two-finger",
        "--points",
        "3",
        "--out",
        &csv,
        "--json",
    ]);
    let report = json(&out);
    assert!(
        report["grasps"].as_u64().is_some_and(|n| n > 10),
        "{report}"
    );
    let text = std::fs::read_to_string(&csv).expect("csv");
    assert!(text.starts_with("p1_x,p1_y,p1_z,p2_x"));
    let scene = asset("scenes/simple.json");
    let plan_with = |gripper: &str| {
        json_any(&flexgrasp(&[
            "plan",
            "--scene",
            &scene,
            "--object",
            "cube",
            "--goal",
            "a",
            "--gripper",
            gripper,
            "--algorithm",
            "dataset",
            "--dataset",
            &csv,
            "--json",
        ]))
    };
    let plan = plan_with("two-finger");
    assert_eq!(plan["success"], true, "{plan}");
    assert_eq!(plan["algorithm"], "dataset");
    // A CSV stores no contacts: they, the width and the quality are measured at the closure.
    let grasp = &plan["grasp"];
    assert_eq!(
        grasp["contacts"].as_array().map(Vec::len),
        Some(2),
        "{grasp}"
    );
    assert_eq!(
        grasp["normals"].as_array().map(Vec::len),
        Some(2),
        "{grasp}"
    );
    assert!(
        grasp["quality"].as_f64().is_some_and(|q| q > 0.0),
        "{grasp}"
    );
    // Scores edited by hand are not believed either.
    let edited: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(i, line)| {
            if i == 0 {
                return line.to_owned();
            }
            let mut cells: Vec<&str> = line.split(',').collect();
            let last = cells.len() - 1;
            cells[last] = "9.9";
            cells[last - 1] = "0.5";
            cells.join(",")
        })
        .collect();
    std::fs::write(&csv, edited.join("\n") + "\n").expect("edited csv");
    let plan = plan_with("two-finger");
    assert_eq!(plan["success"], true, "{plan}");
    let grasp = &plan["grasp"];
    // (Epsilon of unit normal forces stays below 1.)
    assert!(
        grasp["quality"].as_f64().is_some_and(|q| q < 1.0),
        "{grasp}"
    );
    assert!(
        grasp["width_m"].as_f64().is_some_and(|w| w < 0.09),
        "{grasp}"
    );
    // The two-finger grasps do not fit the Robotiq: refused, not planned with.
    let plan = plan_with("robotiq");
    assert_eq!(plan["success"], false, "{plan}");
    assert_eq!(plan["error_kind"], "bad_dataset", "{plan}");
    let error = plan["error"].as_str().unwrap_or_default();
    assert!(error.contains("2 finger travels, but mode 0"), "{error}");
    // A file that cannot be read as a dataset is a failed plan's report too, naming the column.
    let header_without_tcp_y = text.replacen("tcp_y,", "", 1);
    std::fs::write(&csv, header_without_tcp_y).expect("bad header");
    let plan = plan_with("two-finger");
    assert_eq!(plan["error_kind"], "bad_dataset", "{plan}");
    let error = plan["error"].as_str().unwrap_or_default();
    assert!(
        error.contains("column 11 is \"tcp_z\", not \"tcp_y\""),
        "{error}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The OBJ text of asset `relative` with its vertices scaled by `factor`.
fn scaled_obj(relative: &str, factor: f64) -> String {
    let text = std::fs::read_to_string(asset(relative)).expect("asset");
    text.lines()
        .map(|line| match line.strip_prefix("v ") {
            Some(rest) => {
                let scaled: Vec<String> = rest
                    .split_whitespace()
                    .map(|x| (x.parse::<f64>().expect("number") * factor).to_string())
                    .collect();
                format!("v {}\n", scaled.join(" "))
            }
            None => format!("{line}\n"),
        })
        .collect()
}

/// A dataset of no grasps is an error that says why, and writes nothing.
#[test]
fn an_empty_dataset_is_refused_with_the_reason() {
    let dir = std::env::temp_dir().join(format!("flexgrasp-empty-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    // The cube, 100 times larger (5 m).
    let big = scaled_obj("objects/cube.obj", 100.0);
    let obj = dir.join("big.obj");
    std::fs::write(&obj, big).expect("write");
    let csv = dir.join("big.csv");
    let out = flexgrasp(&[
        "dataset",
        &obj.display().to_string(),
        "--gripper",
        "two-finger",
        "--out",
        &csv.display().to_string(),
        "--json",
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no grasps"), "{stderr}");
    assert!(
        stderr.contains("wider than the gripper's opening"),
        "{stderr}"
    );
    assert!(!csv.exists());
    // A 5 mm cube is narrow enough, but the Robotiq's basic mode (one finger against two side
    // by side) closes on it nowhere: the error points at the other mode too.
    let small = scaled_obj("objects/cube.obj", 0.1);
    let obj = dir.join("small.obj");
    std::fs::write(&obj, small).expect("write");
    let out = flexgrasp(&[
        "dataset",
        &obj.display().to_string(),
        "--gripper",
        "robotiq",
        "--points",
        "3",
        "--out",
        &csv.display().to_string(),
        "--json",
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("none of the "), "{stderr}");
    assert!(
        stderr.contains("another --mode (the gripper has 2)"),
        "{stderr}"
    );
    assert!(!csv.exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// A sequence of different objects with the dataset planner makes each object its own dataset.
#[test]
fn a_sequence_makes_each_object_its_dataset() {
    let text = std::fs::read_to_string(asset("scenes/simple.json")).expect("scene");
    let mut scene: Value = serde_json::from_str(&text).expect("json");
    let mut cylinder = scene["objects"][0].clone();
    cylinder["name"] = "cyl".into();
    cylinder["shape"] = serde_json::json!({ "builtin": "cylinder" });
    cylinder["pose"]["position"] = serde_json::json!([0.5, -0.3, 0.2]);
    scene["objects"]
        .as_array_mut()
        .expect("objects")
        .push(cylinder);
    let file = std::env::temp_dir().join(format!("flexgrasp-two-{}.json", std::process::id()));
    std::fs::write(&file, scene.to_string()).expect("write");
    let out = flexgrasp(&[
        "plan",
        "--scene",
        &file.display().to_string(),
        "--object",
        "cube,cyl",
        "--goal",
        "a,c",
        "--algorithm",
        "dataset",
        "--json",
    ]);
    std::fs::remove_file(&file).ok();
    let report = json(&out);
    assert_eq!(report["success"], true, "{report}");
    let tasks = report["tasks"].as_array().expect("tasks");
    assert_eq!(tasks.len(), 2);
    // The cube's dataset and the cylinder's are not the same size.
    assert_ne!(tasks[0]["candidates"], tasks[1]["candidates"], "{report}");
}

#[test]
fn dataset_refuses_runs_of_hours_and_thread_storms() {
    let dir = std::env::temp_dir().join(format!("flexgrasp-limits-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let out_file = dir.join("cube.csv").display().to_string();
    let cube = asset("objects/cube.obj");
    let cases: [(&[&str], &str); 4] = [
        // 2° steps: 343 grid points × 2.9 million orientations.
        (&["--angle-step-deg", "2"], "orientations): at most 5000000"),
        (
            &["--points", "3", "--max-poses", "10"],
            "at most 10 are generated",
        ),
        (
            &["--threads", "100000"],
            "--threads 100000: must be 1 to 256",
        ),
        (&["--threads", "0"], "--threads 0: must be 1 to 256"),
    ];
    for (extra, message) in cases {
        let mut args = vec![
            "dataset",
            &cube,
            "--gripper",
            "two-finger",
            "--out",
            &out_file,
        ];
        args.extend_from_slice(extra);
        let out = flexgrasp(&args);
        assert!(!out.status.success(), "{extra:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(message), "{extra:?}: {stderr}");
    }
    // An upper-case extension still means JSON.
    let upper = dir.join("cube.JSON").display().to_string();
    let out = flexgrasp(&[
        "dataset",
        &cube,
        "--gripper",
        "two-finger",
        "--points",
        "2",
        "--out",
        &upper,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&upper).expect("written");
    let value: Value = serde_json::from_str(&text).expect("JSON");
    assert!(value["grasps"].is_array(), "{value}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn experiment_reports_every_table() {
    let out = flexgrasp(&[
        "experiment",
        "--runs",
        "1",
        "--dataset-points",
        "3",
        "--json",
        "--markdown",
    ]);
    // One JSON object, with the Markdown tables inside.
    let report = json(&out);
    let markdown = report["markdown"].as_str().expect("markdown");
    assert!(markdown.contains("Table 6.1"), "{markdown}");
    assert!(
        markdown.contains("(1 run)") && !markdown.contains("(1 runs)"),
        "{markdown}"
    );
    let heaps = report["table_6_1"].as_array().expect("table 6.1");
    assert_eq!(heaps.len(), 6, "{report}");
    assert!(
        heaps
            .iter()
            .all(|h| h["heap_length"].as_u64().is_some_and(|n| n > 0))
    );
    let rows = report["rows"].as_array().expect("rows");
    let mut tables: Vec<&str> = rows.iter().filter_map(|r| r["table"].as_str()).collect();
    tables.dedup();
    tables.sort_unstable();
    tables.dedup();
    assert_eq!(tables, ["5.1", "5.2", "5.3", "5.4", "5.5", "5.6", "5.7"]);
    // The simple scenario's analytical plans all succeed.
    for row in rows.iter().filter(|r| r["table"] == "5.2") {
        assert_eq!(row["successes"], 1, "{row}");
        assert!(row["heap_length"].as_u64().is_some_and(|n| n > 0));
    }
    let out = flexgrasp(&["experiment", "--runs", "0"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--runs 0"));
}
