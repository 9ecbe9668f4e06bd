//! `flexgrasp fk` and `flexgrasp ik`: forward and inverse kinematics of a built-in robot.
//!
//! `fk` prints the pose of one link frame for a configuration; `ik` solves a file of target poses
//! for one frame and reports each solution with its errors and timing.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use flexgrasp_core::ik::{self, Constraint, IkMode, IkOptions};
use flexgrasp_core::math::Pose;
use flexgrasp_core::robot::{self, RobotModel, affine_from_pose};
use serde::{Deserialize, Serialize};

use crate::bench::median;

/// Arguments of `flexgrasp fk`.
#[derive(Debug, Args)]
pub struct FkArgs {
    /// Built-in robot.
    #[arg(long, default_value = "iiwa14")]
    robot: String,
    /// Joint values in rad, comma-separated (q1,...,q7).
    #[arg(
        long,
        required = true,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "Q1,...,Q7"
    )]
    q: Vec<f64>,
    /// The frame: a link name (link0 … link7) or flange.
    #[arg(long, default_value = "link7")]
    frame: String,
    /// Print the pose as one JSON object.
    #[arg(long)]
    json: bool,
}

/// Arguments of `flexgrasp ik`.
#[derive(Debug, Args)]
pub struct IkArgs {
    /// Built-in robot.
    #[arg(long, default_value = "iiwa14")]
    robot: String,
    /// JSON file: {"frame": "link7" | "flange" | <link>, "targets": [{"position": [x, y, z],
    /// "quaternion_xyzw": [x, y, z, w]}, ...]}.
    #[arg(long, value_name = "FILE.json")]
    targets: PathBuf,
    /// Start configuration in rad, comma-separated (default: the robot's home).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "Q1,...,Q7"
    )]
    start: Option<Vec<f64>>,
    /// Seed of the random restarts.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = crate::parse_seed)]
    seed: u64,
    /// Prefer solutions close to the start (restarts near it, null-space pull towards it).
    #[arg(long)]
    nearby: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// A targets file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TargetsFile {
    #[serde(default = "default_frame")]
    frame: String,
    targets: Vec<Pose>,
}

fn default_frame() -> String {
    "link7".into()
}

/// One solve in the `ik` JSON (field names are an interface: keep them).
#[derive(Debug, Serialize)]
struct IkResult {
    success: bool,
    q: Vec<f64>,
    position_error_m: f64,
    rotation_error_rad: f64,
    iterations: usize,
    restarts: usize,
    time_us: f64,
    /// Why a failed solve failed (`invalid`, `unreachable`, `joint_limits` or `not_converged`, and the message); absent on
    /// success.
    #[serde(skip_serializing_if = "Option::is_none")]
    error_kind: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// The `ik` JSON report.
#[derive(Debug, Serialize)]
struct IkReport {
    results: Vec<IkResult>,
    success_rate: f64,
    time_us_median: f64,
}

/// The built-in robot `name`, or an error listing the known ones.
pub(crate) fn load_robot(name: &str) -> anyhow::Result<RobotModel> {
    robot::builtin(name).with_context(|| {
        format!(
            "unknown robot '{name}' (built-in: {})",
            robot::BUILTIN_ROBOTS.join(", ")
        )
    })
}

/// The index of link `name`, or an error listing the robot's links.
fn frame_link(robot: &RobotModel, name: &str) -> anyhow::Result<usize> {
    robot.link_index(name).with_context(|| {
        let names: Vec<&str> = robot.links().iter().map(|l| l.name.as_str()).collect();
        format!(
            "unknown frame '{name}' for robot {} (expected one of: {})",
            robot.name(),
            names.join(", ")
        )
    })
}

fn format_q(q: &[f64]) -> String {
    let values: Vec<String> = q.iter().map(|v| format!("{v:.6}")).collect();
    format!("[{}]", values.join(", "))
}

/// `flexgrasp fk`.
pub(crate) fn run_fk(args: &FkArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let robot = load_robot(&args.robot)?;
    let link = frame_link(&robot, &args.frame)?;
    robot
        .check_configuration(&args.q)
        .with_context(|| format!("--q for robot {}", robot.name()))?;
    let pose = robot.link_pose(&args.q, link)?;
    if args.json {
        serde_json::to_writer(&mut *out, &pose)?;
        writeln!(out)?;
    } else {
        let p = pose.position;
        let r = pose.rotation;
        let note = if robot.within_limits(&args.q, 0.0) {
            ""
        } else {
            " (q is outside the joint limits)"
        };
        writeln!(
            out,
            "{} {}: position [{:.6}, {:.6}, {:.6}] m, quaternion_xyzw [{:.6}, {:.6}, {:.6}, {:.6}]{note}",
            robot.name(),
            args.frame,
            p.x,
            p.y,
            p.z,
            r.x,
            r.y,
            r.z,
            r.w
        )?;
    }
    Ok(())
}

/// Reads and checks a targets file; errors name the file.
fn read_targets(path: &Path, robot: &RobotModel) -> anyhow::Result<(usize, Vec<Pose>)> {
    let name = path.display();
    let bytes =
        crate::read_file(path).with_context(|| format!("{name}: cannot read the targets file"))?;
    let file: TargetsFile = serde_json::from_slice(&bytes).with_context(|| {
        format!(
            "{name}: invalid targets file (expected {{\"frame\": \"link7\", \"targets\": [{{\"position\": [x, y, z], \"quaternion_xyzw\": [x, y, z, w]}}, ...]}})"
        )
    })?;
    let link = frame_link(robot, &file.frame).with_context(|| format!("{name}: bad \"frame\""))?;
    if file.targets.is_empty() {
        bail!("{name}: \"targets\" is empty");
    }
    if let Some(i) = file
        .targets
        .iter()
        .position(|t| !t.position.is_finite() || !t.rotation.is_finite())
    {
        bail!("{name}: target {i} has a non-finite value");
    }
    Ok((link, file.targets))
}

/// `flexgrasp ik`.
pub(crate) fn run_ik(args: &IkArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let robot = load_robot(&args.robot)?;
    let (link, targets) = read_targets(&args.targets, &robot)?;
    let start = match &args.start {
        Some(start) => {
            robot
                .check_configuration(start)
                .with_context(|| format!("--start for robot {}", robot.name()))?;
            start.clone()
        }
        None => robot.home().to_vec(),
    };
    let options = IkOptions {
        seed: args.seed,
        mode: if args.nearby {
            IkMode::Nearby
        } else {
            IkMode::Global
        },
        ..IkOptions::default()
    };
    // One untimed solve first, so that `time_us` is the steady-state time (caches and lazily
    // bound symbols warm), as in the benchmark.
    let _ = ik::solve(
        &robot,
        &[Constraint::from_pose(link, &targets[0])],
        &start,
        &options,
    );
    let mut results = Vec::with_capacity(targets.len());
    let mut failures = Vec::new();
    for target in &targets {
        let constraint = Constraint::from_pose(link, target);
        let clock = Instant::now();
        let outcome = ik::solve(&robot, &[constraint], &start, &options);
        let time_us = clock.elapsed().as_secs_f64() * 1e6;
        let result = match outcome {
            Ok(s) => IkResult {
                success: true,
                q: s.q,
                position_error_m: s.position_error_m,
                rotation_error_rad: s.rotation_error_rad,
                iterations: s.iterations,
                restarts: s.restarts,
                time_us,
                error_kind: None,
                error: None,
            },
            Err(error) => {
                let (q, iterations, restarts) = match error.best() {
                    Some(best) => (best.q.clone(), best.iterations, best.restarts),
                    None => {
                        let mut q = start.clone();
                        robot.clamp_to_limits(&mut q);
                        (q, 0, 0)
                    }
                };
                let (position_error_m, rotation_error_rad) = pose_errors(&robot, &q, link, target)?;
                let result = IkResult {
                    success: false,
                    q,
                    position_error_m,
                    rotation_error_rad,
                    iterations,
                    restarts,
                    time_us,
                    error_kind: Some(error.kind_name()),
                    error: Some(error.to_string()),
                };
                failures.push((results.len(), error));
                result
            }
        };
        results.push(result);
    }
    let solved = results.iter().filter(|r| r.success).count();
    let success_rate = solved as f64 / results.len() as f64;
    let time_us_median = median(results.iter().map(|r| r.time_us).collect());
    if args.json {
        let report = IkReport {
            results,
            success_rate,
            time_us_median,
        };
        serde_json::to_writer(&mut *out, &report)?;
        writeln!(out)?;
        return Ok(());
    }
    let mut failures = failures.into_iter().peekable();
    for (i, r) in results.iter().enumerate() {
        let status = match failures.next_if(|(index, _)| *index == i) {
            Some((_, error)) => format!("FAILED ({})", error.kind_name()),
            None => "ok".to_string(),
        };
        writeln!(
            out,
            "target {i}: {status} q = {} | position error {:.2e} m, rotation error {:.2e} rad | {} iterations, {} restarts, {:.1} µs",
            format_q(&r.q),
            r.position_error_m,
            r.rotation_error_rad,
            r.iterations,
            r.restarts,
            r.time_us
        )?;
    }
    writeln!(
        out,
        "{solved}/{} solved ({:.1} %), median {time_us_median:.1} µs per target",
        results.len(),
        100.0 * success_rate
    )?;
    Ok(())
}

/// Position (m) and rotation (rad) error of `link` at `q` against `target`.
pub(crate) fn pose_errors(
    robot: &RobotModel,
    q: &[f64],
    link: usize,
    target: &Pose,
) -> anyhow::Result<(f64, f64)> {
    let reached = robot.world_from_link(q, link)?;
    Ok(ik::pose_error(&reached, &affine_from_pose(target)))
}
