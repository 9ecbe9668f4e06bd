//! `flexgrasp bench …`: timing runs with JSON output (never timed unit tests).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Subcommand;
use flexgrasp_core::ik::{self, Constraint, IkOptions};
use flexgrasp_core::mesh::load::LoadOptions;
use flexgrasp_core::mesh::{decimate, hull};
use flexgrasp_core::paint::{FacePicker, ScreenView};
use flexgrasp_core::robot::{SplitMix64, iiwa14};
use glam::camera::rh::{proj::directx, view::look_at_mat4};
use glam::{Vec2, Vec3};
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
        #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = crate::parse_seed)]
        seed: u64,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Paint brush picks (the page's brush) on meshes of about 1k, 16k and 100k faces: the
    /// picker's build, then a stroke of brush picks across the object, seen from an 800 × 600 px
    /// camera, at brush radii of 16 px (the page's default) and 60 px.
    Paint {
        /// Folder holding the benchmark meshes (default: the repository's assets/meshes).
        #[arg(long)]
        meshes: Option<PathBuf>,
        /// Brush picks per stroke.
        #[arg(long, default_value_t = 200)]
        samples: usize,
        /// Strokes per radius (and picker builds); every pick of every stroke is a sample.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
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

/// The `bench paint` JSON.
#[derive(Debug, Serialize)]
struct PaintBenchReport {
    benchmark: &'static str,
    samples: usize,
    repeats: usize,
    viewport_px: [f32; 2],
    cases: Vec<PaintCase>,
}

#[derive(Debug, Serialize)]
struct PaintCase {
    name: &'static str,
    file: String,
    faces: usize,
    picker_build_ms: f64,
    strokes: Vec<PaintStroke>,
}

#[derive(Debug, Serialize)]
struct PaintStroke {
    brush_radius_px: f32,
    picks: usize,
    faces_per_pick_mean: f64,
    pick_ms_median: f64,
    pick_ms_p95: f64,
    pick_ms_mean: f64,
    pick_ms_max: f64,
}

pub(crate) fn run(which: &BenchCommand, out: &mut dyn Write) -> anyhow::Result<()> {
    match which {
        BenchCommand::Paint {
            meshes,
            samples,
            repeats,
            json,
        } => {
            let folder = meshes.clone().unwrap_or_else(default_meshes_folder);
            let report = bench_paint(&folder, (*samples).max(1), (*repeats).max(1))?;
            if *json {
                serde_json::to_writer(&mut *out, &report)?;
                writeln!(out)?;
            } else {
                for c in &report.cases {
                    for s in &c.strokes {
                        writeln!(
                            out,
                            "{:>5} faces {:>7}: brush {:>3} px, {:6.0} faces per pick | per pick: median {:.3} ms, p95 {:.3} ms, mean {:.3} ms, max {:.3} ms | picker built in {:.1} ms",
                            c.name,
                            c.faces,
                            s.brush_radius_px,
                            s.faces_per_pick_mean,
                            s.pick_ms_median,
                            s.pick_ms_p95,
                            s.pick_ms_mean,
                            s.pick_ms_max,
                            c.picker_build_ms
                        )?;
                    }
                }
            }
            Ok(())
        }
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

/// The paint benchmark's viewport (px).
const PAINT_VIEWPORT_PX: Vec2 = Vec2::new(800.0, 600.0);

/// Brush picks as the page makes them: a camera 1.6 bounding-box diagonals from the mesh's
/// centre, from the direction (1, 0.4, 0.3), and a straight stroke of `samples` picks through
/// the centre's pixel, one pixel right and 0.3 down per pick.
fn bench_paint(folder: &Path, samples: usize, repeats: usize) -> anyhow::Result<PaintBenchReport> {
    let mut cases = Vec::new();
    for (name, relative) in MESH_CASES {
        let path = folder.join(relative);
        let (loaded, _) = load_file(&path, None, &LoadOptions::default())
            .with_context(|| format!("benchmark mesh {}", path.display()))?;
        let mesh = loaded.mesh;
        let mut build_times = Vec::with_capacity(repeats);
        let mut picker = None;
        for _ in 0..repeats {
            let start = Instant::now();
            picker = Some(FacePicker::new(&mesh));
            build_times.push(elapsed_ms(start));
        }
        let mut picker = picker.context("no run")?;
        let (min, max) = mesh.bounds();
        let center = 0.5 * (min + max);
        let eye = center + 1.6 * (max - min).length() * Vec3::new(1.0, 0.4, 0.3).normalize();
        let aspect = PAINT_VIEWPORT_PX.x / PAINT_VIEWPORT_PX.y;
        let clip_from_world =
            directx::perspective(0.7, aspect, 0.01, 100.0) * look_at_mat4(eye, center, Vec3::Z);
        let view = ScreenView::new(clip_from_world, eye, PAINT_VIEWPORT_PX)
            .context("the benchmark camera")?;
        let center_px = view.project(center).context("the mesh is in view")?;
        let mut strokes = Vec::new();
        for brush_radius_px in [16.0, 60.0] {
            let mut times = Vec::with_capacity(samples * repeats);
            let mut faces = 0usize;
            for _ in 0..repeats {
                for i in 0..samples {
                    let offset = Vec2::new(i as f32 - samples as f32 / 2.0, 0.3 * i as f32 - 30.0);
                    let start = Instant::now();
                    faces += picker
                        .brush_faces(&view, center_px + offset, brush_radius_px)
                        .len();
                    times.push(elapsed_ms(start));
                }
            }
            let picks = times.len();
            strokes.push(PaintStroke {
                brush_radius_px,
                picks,
                faces_per_pick_mean: faces as f64 / picks as f64,
                pick_ms_median: median(times.clone()),
                pick_ms_p95: percentile(times.clone(), 0.95),
                pick_ms_mean: times.iter().sum::<f64>() / picks as f64,
                pick_ms_max: times.iter().copied().fold(0.0, f64::max),
            });
        }
        cases.push(PaintCase {
            name,
            file: relative.to_string(),
            faces: mesh.face_count(),
            picker_build_ms: median(build_times),
            strokes,
        });
    }
    Ok(PaintBenchReport {
        benchmark: "paint",
        samples,
        repeats,
        viewport_px: PAINT_VIEWPORT_PX.to_array(),
        cases,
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
