//! `flexgrasp plan-joints` and `flexgrasp bench plan`: joint-space motion planning of a scene's
//! robot for a file of start/goal queries, by one of the five planners, each result a path that
//! passed the full collision check, or the reason there is none.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use flexgrasp_core::collision::{
    CollisionOptions, CollisionWorld, DEFAULT_EDGE_RESOLUTION_RAD, MIN_EDGE_STEP,
};
use flexgrasp_core::mesh::load::LoadOptions;
use flexgrasp_core::planning::queries::QuerySet;
use flexgrasp_core::planning::{
    Budget, PlanError, PlannedPath, PlannerKind, PlannerOptions, plan_path,
};
use flexgrasp_core::scene::{ResolvedScene, Scene};
use serde::Serialize;

use crate::bench::median;
use crate::elapsed_ms;
use crate::mesh_command::{load_file, warn_about};

/// Arguments of `flexgrasp plan-joints`.
#[derive(Debug, Args)]
pub struct PlanJointsArgs {
    /// The scene: JSON (see the README) or Klamp't world XML.
    #[arg(long, value_name = "S.json")]
    pub scene: PathBuf,
    /// The queries: {"queries": [{"start": [...], "goal": [...]}, ...]} (rad).
    #[arg(long, value_name = "Q.json")]
    pub queries: PathBuf,
    /// rrt-connect, sbl, prm-star, lazy-prm-star or rrt-star.
    #[arg(long, default_value = "rrt-connect")]
    pub planner: String,
    /// Time limit per query (s).
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    pub timeout_secs: f64,
    /// Seed of the planner's random numbers (query k uses seed + k).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = crate::parse_seed)]
    pub seed: u64,
    /// The planning robot: its name in the scene or its index (default: the first).
    #[arg(long)]
    pub robot: Option<String>,
    /// Joint-space edge resolution (rad).
    #[arg(long, default_value_t = DEFAULT_EDGE_RESOLUTION_RAD, allow_negative_numbers = true)]
    pub resolution_rad: f64,
    /// Conservative edges: no point of the robot moves more than this (m) between two checked
    /// samples (see the README).
    #[arg(long, allow_negative_numbers = true)]
    pub max_step_m: Option<f64>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `flexgrasp bench plan`.
#[derive(Debug, Args)]
pub struct BenchPlanArgs {
    /// Folder of scenes: every `<name>.json` with a `<name>_queries.json` beside it is measured
    /// (default: the repository's assets/scenes).
    #[arg(long)]
    pub scenes: Option<PathBuf>,
    /// Only this planner (default: all five).
    #[arg(long)]
    pub planner: Option<String>,
    /// Time limit per query (s).
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    pub timeout_secs: f64,
    /// Seed (query k uses seed + k).
    #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = crate::parse_seed)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// One query's result in `plan-joints --json`.
#[derive(Debug, Serialize)]
struct QueryResult {
    success: bool,
    path: Vec<Vec<f64>>,
    time_ms: f64,
    path_length_rad: f64,
    collision_checks: u64,
    error: String,
    /// A short machine-readable error kind ("" on success).
    error_kind: &'static str,
    iterations: u64,
}

#[derive(Debug, Serialize)]
struct PlanJointsReport {
    planner: &'static str,
    scene: String,
    robot: String,
    results: Vec<QueryResult>,
    success_rate: f64,
    time_ms_median: f64,
}

/// Reads a scene file (JSON, or Klamp't XML by its extension) and loads the meshes it names,
/// relative to the scene's folder.
pub(crate) fn load_scene(path: &Path) -> anyhow::Result<ResolvedScene> {
    let name = path.display().to_string();
    let text = crate::read_text(path).with_context(|| format!("{name}: cannot read the scene"))?;
    let scene = if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("xml"))
    {
        Scene::from_klampt_xml(&text)
    } else {
        Scene::from_json(&text)
    }
    .with_context(|| name.clone())?;
    let folder = path.parent().unwrap_or(Path::new("."));
    let mut resolved = scene
        .resolve_meshes(|file| {
            let path = folder.join(file);
            load_file(&path, None, &LoadOptions::default())
                .map(|(loaded, _)| {
                    // Scene meshes may be obstacles, for which an open surface does not matter.
                    warn_about(&path, &loaded, false);
                    loaded.mesh
                })
                .map_err(|e| format!("{e:#}"))
        })
        .with_context(|| name.clone())?;
    resolved
        .load_urdf_robots(
            |file| {
                let path = folder.join(file);
                crate::read_text(&path).map_err(|e| format!("{}: {e}", path.display()))
            },
            |urdf, mesh| {
                let urdf_folder = folder.join(urdf);
                let urdf_folder = urdf_folder.parent().unwrap_or(folder);
                urdf_mesh_candidates(urdf_folder, mesh)
                    .into_iter()
                    .find_map(|path| load_file(&path, None, &LoadOptions::default()).ok())
                    .map(|(loaded, _)| {
                        loaded
                            .mesh
                            .positions()
                            .iter()
                            .map(|p| p.as_dvec3())
                            .collect()
                    })
            },
        )
        .with_context(|| name.clone())?;
    Ok(resolved)
}

/// Where a URDF's mesh `filename` may be, next to the URDF in `urdf_folder`: `file://` paths as
/// they are; `package://name/rest` as `rest` in the URDF's folder or its parent (the usual
/// `urdf/` and `meshes/` siblings of a ROS package); anything else relative to the URDF.
fn urdf_mesh_candidates(urdf_folder: &Path, filename: &str) -> Vec<PathBuf> {
    if let Some(path) = filename.strip_prefix("file://") {
        return vec![PathBuf::from(path)];
    }
    if let Some(rest) = filename.strip_prefix("package://") {
        let rest = rest.split_once('/').map_or(rest, |(_, rest)| rest);
        let mut candidates = vec![urdf_folder.join(rest)];
        if let Some(parent) = urdf_folder.parent() {
            candidates.push(parent.join(rest));
        }
        return candidates;
    }
    vec![urdf_folder.join(filename)]
}

/// The collision world of `resolved` with robot `robot` (name or index) active.
pub(crate) fn scene_world(
    resolved: &ResolvedScene,
    robot: Option<&str>,
    options: CollisionOptions,
) -> anyhow::Result<(CollisionWorld, String)> {
    let robots = &resolved.scene.robots;
    if robots.is_empty() {
        bail!("the scene has no robot");
    }
    let index = match robot {
        None => 0,
        Some(r) => match robots.iter().position(|x| x.name == r) {
            Some(i) => i,
            None => r
                .parse::<usize>()
                .ok()
                .filter(|i| *i < robots.len())
                .with_context(|| {
                    let names: Vec<&str> = robots.iter().map(|x| x.name.as_str()).collect();
                    format!("no robot '{r}' in the scene (it has {})", names.join(", "))
                })?,
        },
    };
    let all = (0..robots.len())
        .map(|i| flexgrasp_core::collision::CollisionRobot::from_resolved(resolved, i))
        .collect::<Result<Vec<_>, _>>()?;
    let world = CollisionWorld::new(resolved, all, index, options)?;
    Ok((world, robots[index].name.clone()))
}

fn planner_kind(name: &str) -> anyhow::Result<PlannerKind> {
    Ok(name.parse::<PlannerKind>()?)
}

fn check_timeout(timeout_secs: f64) -> anyhow::Result<()> {
    if !(timeout_secs.is_finite() && timeout_secs > 0.0) {
        bail!("--timeout-secs {timeout_secs}: must be a positive number of seconds");
    }
    Ok(())
}

/// Plans one query with a fresh planner and a wall-clock budget; returns the result and the
/// time it took (ms).
fn plan_one(
    world: &CollisionWorld,
    kind: PlannerKind,
    start: &[f64],
    goal: &[f64],
    timeout_secs: f64,
    seed: u64,
) -> (Result<PlannedPath, PlanError>, f64) {
    let options = PlannerOptions::default();
    let mut planner = kind.create(&options);
    let began = Instant::now();
    let clock = move || began.elapsed().as_secs_f64();
    let budget = Budget::timed(timeout_secs, &clock);
    let result = plan_path(
        world,
        start,
        goal,
        planner.as_mut(),
        &options,
        &budget,
        seed,
    );
    (result, elapsed_ms(began))
}

fn query_result(result: Result<PlannedPath, PlanError>, time_ms: f64) -> QueryResult {
    match result {
        Ok(p) => QueryResult {
            success: true,
            time_ms,
            path_length_rad: p.path_length_rad,
            collision_checks: p.collision_checks,
            iterations: p.iterations,
            path: p.path,
            error: String::new(),
            error_kind: "",
        },
        Err(e) => QueryResult {
            success: false,
            path: Vec::new(),
            time_ms,
            path_length_rad: 0.0,
            collision_checks: 0,
            iterations: 0,
            error: e.to_string(),
            error_kind: e.kind(),
        },
    }
}

pub(crate) fn run(args: &PlanJointsArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let kind = planner_kind(&args.planner)?;
    check_timeout(args.timeout_secs)?;
    if !(args.resolution_rad.is_finite() && args.resolution_rad > 0.0) {
        bail!("--resolution-rad {}: must be positive", args.resolution_rad);
    }
    if args.resolution_rad < MIN_EDGE_STEP {
        bail!(
            "--resolution-rad {}: must be at least {MIN_EDGE_STEP} rad (finer, one edge check would outlast the time limit)",
            args.resolution_rad
        );
    }
    if let Some(step) = args.max_step_m
        && !(step.is_finite() && step >= MIN_EDGE_STEP)
    {
        bail!("--max-step-m {step}: must be a finite number of at least {MIN_EDGE_STEP} m");
    }
    let resolved = load_scene(&args.scene)?;
    let name = args.queries.display().to_string();
    let text = crate::read_text(&args.queries)
        .with_context(|| format!("{name}: cannot read the queries"))?;
    let set: QuerySet = serde_json::from_str(&text).with_context(|| {
        format!("{name}: expected {{\"queries\": [{{\"start\": [...], \"goal\": [...]}}, ...]}}")
    })?;
    if set.queries.is_empty() {
        bail!("{name}: no queries (\"queries\" is empty)");
    }
    let options = CollisionOptions {
        edge_resolution: args.resolution_rad,
        max_step_m: args.max_step_m,
        ..CollisionOptions::default()
    };
    let (world, robot) = scene_world(&resolved, args.robot.as_deref(), options)?;
    let mut results = Vec::with_capacity(set.queries.len());
    for (k, query) in set.queries.iter().enumerate() {
        world.reset_collision_checks();
        let (result, time_ms) = plan_one(
            &world,
            kind,
            &query.start,
            &query.goal,
            args.timeout_secs,
            args.seed.wrapping_add(k as u64),
        );
        results.push(query_result(result, time_ms));
    }
    let solved = results.iter().filter(|r| r.success).count();
    let report = PlanJointsReport {
        planner: kind.name(),
        scene: resolved.scene.name.clone(),
        robot,
        success_rate: if results.is_empty() {
            0.0
        } else {
            solved as f64 / results.len() as f64
        },
        time_ms_median: median(results.iter().map(|r| r.time_ms).collect()),
        results,
    };
    if args.json {
        serde_json::to_writer(&mut *out, &report)?;
        writeln!(out)?;
    } else {
        for (k, r) in report.results.iter().enumerate() {
            if r.success {
                writeln!(
                    out,
                    "query {k}: {} waypoints, {:.3} rad, {:.2} ms, {} checks",
                    r.path.len(),
                    r.path_length_rad,
                    r.time_ms,
                    r.collision_checks
                )?;
            } else {
                writeln!(
                    out,
                    "query {k}: failed after {:.2} ms: {}",
                    r.time_ms, r.error
                )?;
            }
        }
        writeln!(
            out,
            "{} on {}: {solved}/{} solved, median {:.2} ms",
            report.planner,
            report.scene,
            report.results.len(),
            report.time_ms_median
        )?;
    }
    Ok(())
}

#[derive(Debug, Serialize)]
struct BenchPlanCase {
    scene: String,
    planner: &'static str,
    queries: usize,
    success_rate: f64,
    time_ms_median: f64,
    time_ms_mean: f64,
    time_ms_p95: f64,
    time_ms_max: f64,
    path_length_rad_median: f64,
    collision_checks_median: f64,
    /// Every returned path re-checked by an independently built world at the same resolution.
    paths_valid: bool,
    /// How many returned paths also pass a check at a 4× finer resolution (a near miss
    /// between the planner's samples fails it).
    paths_valid_at_quarter_resolution: usize,
}

#[derive(Debug, Serialize)]
struct BenchPlanReport {
    benchmark: &'static str,
    seed: u64,
    timeout_secs: f64,
    edge_resolution_rad: f64,
    cases: Vec<BenchPlanCase>,
}

fn default_scenes_folder() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes")
}

pub(crate) fn run_bench(args: &BenchPlanArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    check_timeout(args.timeout_secs)?;
    let kinds = match &args.planner {
        Some(name) => vec![planner_kind(name)?],
        None => PlannerKind::ALL.to_vec(),
    };
    let folder = args.scenes.clone().unwrap_or_else(default_scenes_folder);
    let mut scenes: Vec<(PathBuf, PathBuf)> = std::fs::read_dir(&folder)
        .with_context(|| format!("{}: cannot read the scenes folder", folder.display()))?
        .filter_map(|entry| {
            let path = entry.ok()?.path();
            let stem = path.file_stem()?.to_str()?.to_owned();
            if path.extension()? != "json" || stem.ends_with("_queries") {
                return None;
            }
            let queries = path.with_file_name(format!("{stem}_queries.json"));
            queries.exists().then_some((path, queries))
        })
        .collect();
    scenes.sort();
    if scenes.is_empty() {
        bail!(
            "{}: no scene with a <name>_queries.json beside it",
            folder.display()
        );
    }
    let mut cases = Vec::new();
    for (scene_path, queries_path) in &scenes {
        let resolved = load_scene(scene_path)?;
        let text = crate::read_text(queries_path)
            .with_context(|| format!("{}: cannot read", queries_path.display()))?;
        let set: QuerySet = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a query set", queries_path.display()))?;
        let (world, _) = scene_world(&resolved, None, CollisionOptions::default())?;
        let (checker, _) = scene_world(&resolved, None, CollisionOptions::default())?;
        let (fine, _) = scene_world(
            &resolved,
            None,
            CollisionOptions {
                edge_resolution: DEFAULT_EDGE_RESOLUTION_RAD / 4.0,
                ..CollisionOptions::default()
            },
        )?;
        for &kind in &kinds {
            let mut times = Vec::new();
            let mut lengths = Vec::new();
            let mut checks = Vec::new();
            let mut solved = 0usize;
            let mut valid = true;
            let mut valid_fine = 0;
            for (k, query) in set.queries.iter().enumerate() {
                world.reset_collision_checks();
                let (result, time_ms) = plan_one(
                    &world,
                    kind,
                    &query.start,
                    &query.goal,
                    args.timeout_secs,
                    args.seed.wrapping_add(k as u64),
                );
                times.push(time_ms);
                if let Ok(p) = result {
                    solved += 1;
                    lengths.push(p.path_length_rad);
                    checks.push(p.collision_checks as f64);
                    valid &= checker.check_path(&p.path).is_ok();
                    valid_fine += usize::from(fine.check_path(&p.path).is_ok());
                }
            }
            let n = set.queries.len().max(1);
            cases.push(BenchPlanCase {
                scene: resolved.scene.name.clone(),
                planner: kind.name(),
                queries: set.queries.len(),
                success_rate: solved as f64 / n as f64,
                time_ms_mean: times.iter().sum::<f64>() / n as f64,
                time_ms_p95: crate::bench::percentile(times.clone(), 0.95),
                time_ms_max: times.iter().copied().fold(0.0, f64::max),
                time_ms_median: median(times),
                path_length_rad_median: median(lengths),
                collision_checks_median: median(checks),
                paths_valid: valid,
                paths_valid_at_quarter_resolution: valid_fine,
            });
        }
    }
    let report = BenchPlanReport {
        benchmark: "plan",
        seed: args.seed,
        timeout_secs: args.timeout_secs,
        edge_resolution_rad: DEFAULT_EDGE_RESOLUTION_RAD,
        cases,
    };
    if args.json {
        serde_json::to_writer(&mut *out, &report)?;
        writeln!(out)?;
    } else {
        for c in &report.cases {
            writeln!(
                out,
                "{:>12} {:>13}: {:5.1} % of {} solved | median {:7.2} ms, mean {:7.2} ms, p95 {:7.2} ms | length {:.2} rad | {:.0} checks | paths valid: {}",
                c.scene,
                c.planner,
                100.0 * c.success_rate,
                c.queries,
                c.time_ms_median,
                c.time_ms_mean,
                c.time_ms_p95,
                c.path_length_rad_median,
                c.collision_checks_median,
                c.paths_valid
            )?;
        }
    }
    Ok(())
}
