//! `flexgrasp bench …`: timing runs with JSON output (never timed unit tests).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Subcommand;
use flexgrasp_core::ik::{self, Constraint, IkOptions};
use flexgrasp_core::mesh::load::LoadOptions;
use flexgrasp_core::mesh::{decimate, hull};
use flexgrasp_core::robot::{SplitMix64, iiwa14};
use serde::Serialize;

use crate::elapsed_ms;
use crate::mesh_command::load_file;

/// Which benchmark to run.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Load + face geometry, decimation to 10% and convex hull on meshes of about 1k, 16k and 100k faces.
    Mesh {
        /// Folder holding the benchmark meshes (default: the repository's assets/meshes).
        #[arg(long)]
        meshes: Option<PathBuf>,
        /// Runs per measurement; the median is reported.
        #[arg(long, default_value_t = 7)]
        repeats: usize,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// IK on random iiwa14 configurations' link7 poses (full pose), solved from the fixed start
    /// [0, 0.4, 0, -1.3, 0, 0.9, 0]; success = position error < 1 mm, rotation error < 0.01 rad,
    /// within the joint limits (checked by forward kinematics of the returned configuration).
    Ik {
        /// Number of targets.
        #[arg(long, default_value_t = 10_000)]
        n: usize,
        /// Seed of the random targets (and of the solver's restarts).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Grasp candidates (analytical planner) on the built-in objects and the benchmark meshes.
    Grasps(crate::grasps_command::BenchGraspsArgs),
    /// Joint-space planners on the example scenes' query sets.
    Plan(crate::plan_command::BenchPlanArgs),
}

/// The meshes measured: (label, path under assets/meshes, MTL if any).
const MESH_CASES: &[(&str, &str)] = &[
    ("1k", "objects/drake_yellow_bell_pepper.obj"),
    ("16k", "fragile/ycb_006_mustard_bottle_fragile.obj"),
    ("100k", "objects/oded_koala_figurine.obj"),
];

#[derive(Debug, Serialize)]
struct MeshBenchReport {
    benchmark: &'static str,
    repeats: usize,
    cases: Vec<MeshCase>,
}

/// The `bench ik` JSON (field names are an interface: keep them).
#[derive(Debug, Serialize)]
struct IkBenchReport {
    benchmark: &'static str,
    robot: &'static str,
    n: usize,
    seed: u64,
    success_rate: f64,
    failures: usize,
    time_us_median: f64,
    time_us_p95: f64,
    time_us_mean: f64,
    time_us_max: f64,
    iterations_median: f64,
    iterations_mean: f64,
    restarts_total: usize,
}

#[derive(Debug, Serialize)]
struct MeshCase {
    name: &'static str,
    file: String,
    faces: usize,
    forbidden_faces: usize,
    load_geometry_ms: f64,
    decimate_10pct_ms: f64,
    decimated_faces: usize,
    decimated_forbidden_faces: usize,
    hull_ms: f64,
    hull_faces: usize,
}

pub(crate) fn run(which: &BenchCommand, out: &mut dyn Write) -> anyhow::Result<()> {
    match which {
        BenchCommand::Grasps(args) => crate::grasps_command::run_bench(args, out),
        BenchCommand::Plan(args) => crate::plan_command::run_bench(args, out),
        BenchCommand::Mesh {
            meshes,
            repeats,
            json,
        } => {
            let folder = meshes.clone().unwrap_or_else(default_meshes_folder);
            let report = bench_mesh(&folder, (*repeats).max(1))?;
            if *json {
                serde_json::to_writer(&mut *out, &report)?;
                writeln!(out)?;
            } else {
                for c in &report.cases {
                    writeln!(
                        out,
                        "{:>5} faces {:>7}: load+geometry {:7.2} ms | decimate 10% {:7.2} ms -> {} faces | hull {:6.2} ms -> {} faces",
                        c.name,
                        c.faces,
                        c.load_geometry_ms,
                        c.decimate_10pct_ms,
                        c.decimated_faces,
                        c.hull_ms,
                        c.hull_faces
                    )?;
                }
            }
            Ok(())
        }
        BenchCommand::Ik { n, seed, json } => {
            let report = bench_ik((*n).max(1), *seed)?;
            if *json {
                serde_json::to_writer(&mut *out, &report)?;
                writeln!(out)?;
            } else {
                writeln!(
                    out,
                    "ik {}: {} targets, success {:.2} % ({} failures) | per solve: median {:.1} µs, p95 {:.1} µs, mean {:.1} µs, max {:.0} µs | median {} iterations, {} restarts in total",
                    report.robot,
                    report.n,
                    100.0 * report.success_rate,
                    report.failures,
                    report.time_us_median,
                    report.time_us_p95,
                    report.time_us_mean,
                    report.time_us_max,
                    report.iterations_median,
                    report.restarts_total
                )?;
            }
            Ok(())
        }
    }
}

fn default_meshes_folder() -> PathBuf {
    let relative = PathBuf::from("assets/meshes");
    if relative.is_dir() {
        relative
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/meshes")
    }
}

pub(crate) fn median(samples: Vec<f64>) -> f64 {
    percentile(samples, 0.5)
}

/// The sample at fraction `p` of the sorted samples (0.5: the median); NaN when empty.
pub(crate) fn percentile(mut samples: Vec<f64>, p: f64) -> f64 {
    if samples.is_empty() {
        return f64::NAN;
    }
    samples.sort_by(f64::total_cmp);
    let index = ((samples.len() as f64 * p) as usize).min(samples.len() - 1);
    samples[index]
}

/// The IK benchmark (the TRAC-IK protocol on the iiwa14): targets are made and the solver is
/// timed per solve, one after the other on this thread.
fn bench_ik(n: usize, seed: u64) -> anyhow::Result<IkBenchReport> {
    let robot = iiwa14::model();
    let link7 = robot.link_index("link7").context("iiwa14 has no link7")?;
    let mut rng = SplitMix64::new(seed);
    let targets = (0..n)
        .map(|_| robot.world_from_link(&robot.random_configuration(&mut rng), link7))
        .collect::<Result<Vec<_>, _>>()?;
    let options = IkOptions {
        seed,
        ..IkOptions::default()
    };
    let start = iiwa14::HOME;
    let mut times = Vec::with_capacity(n);
    let mut iterations = Vec::with_capacity(n);
    let mut restarts_total = 0;
    let mut successes = 0;
    for target in &targets {
        let constraints = [Constraint::pose(link7, *target)];
        let clock = Instant::now();
        let result = ik::solve(&robot, &constraints, &start, &options);
        times.push(clock.elapsed().as_secs_f64() * 1e6);
        let solution = match &result {
            Ok(solution) => Some(solution),
            Err(error) => error.best(),
        };
        if let Some(s) = solution {
            iterations.push(s.iterations as f64);
            restarts_total += s.restarts;
        }
        if let Ok(s) = &result {
            let (position, rotation) = ik::pose_error(&robot.world_from_link(&s.q, link7)?, target);
            if position < 1e-3 && rotation < 0.01 && robot.within_limits(&s.q, 0.0) {
                successes += 1;
            }
        }
    }
    let time_us_mean = times.iter().sum::<f64>() / n as f64;
    let time_us_max = times.iter().copied().fold(0.0, f64::max);
    Ok(IkBenchReport {
        benchmark: "ik",
        robot: iiwa14::NAME,
        n,
        seed,
        success_rate: successes as f64 / n as f64,
        failures: n - successes,
        time_us_median: median(times.clone()),
        time_us_p95: percentile(times, 0.95),
        time_us_mean,
        time_us_max,
        iterations_mean: iterations.iter().sum::<f64>() / iterations.len().max(1) as f64,
        iterations_median: median(iterations),
        restarts_total,
    })
}

fn bench_mesh(folder: &Path, repeats: usize) -> anyhow::Result<MeshBenchReport> {
    let mut cases = Vec::new();
    for (name, relative) in MESH_CASES {
        let path = folder.join(relative);
        let mut load_times = Vec::with_capacity(repeats);
        let mut loaded = None;
        for _ in 0..repeats {
            let (mesh, ms) = load_file(&path, None, &LoadOptions::default())
                .with_context(|| format!("benchmark mesh {}", path.display()))?;
            load_times.push(ms);
            loaded = Some(mesh.mesh);
        }
        let mesh = loaded.context("no run")?;
        let mut decimate_times = Vec::with_capacity(repeats);
        let mut hull_times = Vec::with_capacity(repeats);
        let mut decimated = None;
        let mut hulled = None;
        for _ in 0..repeats {
            let start = Instant::now();
            decimated = Some(decimate::decimate(&mesh, 0.1)?);
            decimate_times.push(elapsed_ms(start));
            let start = Instant::now();
            hulled = Some(hull::convex_hull(&mesh)?);
            hull_times.push(elapsed_ms(start));
        }
        let decimated = decimated.context("no run")?;
        let hulled = hulled.context("no run")?;
        cases.push(MeshCase {
            name,
            file: relative.to_string(),
            faces: mesh.face_count(),
            forbidden_faces: mesh.forbidden_count(),
            load_geometry_ms: median(load_times),
            decimate_10pct_ms: median(decimate_times),
            decimated_faces: decimated.face_count(),
            decimated_forbidden_faces: decimated.forbidden_count(),
            hull_ms: median(hull_times),
            hull_faces: hulled.face_count(),
        });
    }
    Ok(MeshBenchReport {
        benchmark: "mesh",
        repeats,
        cases,
    })
}
