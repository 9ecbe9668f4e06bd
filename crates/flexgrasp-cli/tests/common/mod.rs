#![allow(dead_code)] // each test binary uses its own subset of these
//! Helpers shared by the CLI test binaries: run the built `flexgrasp` binary, find assets, read
//! its one-object JSON output.

use std::path::Path;
use std::process::{Command, Output};

/// Runs the `flexgrasp` binary Cargo built for these tests with `args`.
pub fn flexgrasp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_flexgrasp"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// The path of `relative` under the repository's `assets/`.
pub fn asset(relative: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets")
        .join(relative)
        .display()
        .to_string()
}

/// The one JSON object a successful run printed on one line of stdout (the run's stderr in the
/// failure message otherwise).
pub fn json(output: &Output) -> serde_json::Value {
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8(output.stdout.clone()).expect("utf-8");
    assert_eq!(
        stdout.trim().lines().count(),
        1,
        "one JSON object: {stdout}"
    );
    serde_json::from_str(&stdout).expect("JSON")
}

/// The one JSON object a run printed on stdout, whatever its exit status (a failed plan prints
/// its report and exits with 1).
pub fn json_any(output: &Output) -> serde_json::Value {
    let stdout = String::from_utf8(output.stdout.clone()).expect("utf-8");
    assert_eq!(
        stdout.trim().lines().count(),
        1,
        "one JSON object: {stdout}; stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_str(&stdout).expect("JSON")
}
