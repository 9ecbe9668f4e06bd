//! `flexgrasp plan`, `flexgrasp dataset` and `flexgrasp experiment`: whole pick-and-place tasks,
//! grasp datasets, and the thesis's timing experiments (tables 5.1–5.7 and 6.1) on our objects
//! and scenes.

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use flexgrasp_core::dataset::{Dataset, DatasetOptions, Generator};
use flexgrasp_core::gripper::Gripper;
use flexgrasp_core::mesh::load::LoadOptions;
use flexgrasp_core::planning::Budget;
use flexgrasp_core::report::{PlanReport, TimingsReport};
use flexgrasp_core::scene::ResolvedScene;
use flexgrasp_core::task::{
    Algorithm, Goal, TaskError, TaskOptions, TaskPlan, TaskRequest, plan_task,
};
use rayon::prelude::*;
use serde::Serialize;

use crate::elapsed_ms;
use crate::mesh_command::{load_file, warn_about};
use crate::plan_command::load_scene;

/// The built-in gripper for a command-line name (`two-finger`, `three-finger`, `robotiq`, or the
/// built-in file names).
pub(crate) fn gripper_by_name(name: &str) -> anyhow::Result<&'static str> {
    Ok(match name {
        "two-finger" | "two_finger_adaptive" => "two_finger_adaptive",
        "three-finger" | "three_finger_parallel" => "three_finger_parallel",
        "robotiq" | "robotiq_three_finger" => "robotiq_three_finger",
        other => bail!("unknown gripper '{other}': expected two-finger, three-finger or robotiq"),
    })
}

/// Arguments of `flexgrasp plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The scene (JSON or Klamp't XML).
    #[arg(long, value_name = "S.json")]
    pub scene: PathBuf,
    /// The object to move (its name in the scene); several, comma-separated, for a sequence
    /// (e.g. cube1,cube2,cube3 to build a tower).
    #[arg(long)]
    pub object: String,
    /// The goal (its name in the scene, e.g. a); one per object.
    #[arg(long)]
    pub goal: String,
    /// Stacking: the held object may touch the other objects (object-object collisions off,
    /// as the thesis did while building a structure).
    #[arg(long)]
    pub stack: bool,
    /// The gripper (two-finger, three-finger, robotiq; default: the scene robot's).
    #[arg(long)]
    pub gripper: Option<String>,
    /// analytical or dataset.
    #[arg(long, default_value = "analytical")]
    pub algorithm: String,
    /// The dataset (CSV or JSON from `flexgrasp dataset`) for --algorithm dataset; made on the
    /// fly when not given.
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// The robot (its name in the scene; default: the first).
    #[arg(long)]
    pub robot: Option<String>,
    /// Seed of the planners.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true, value_parser = crate::parse_seed)]
    pub seed: u64,
    /// Time limit (s).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub timeout_secs: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `flexgrasp dataset`.
#[derive(Debug, Args)]
pub struct DatasetArgs {
    /// The mesh (OBJ, OFF, STL) in its own frame.
    pub mesh: PathBuf,
    /// The gripper (two-finger, three-finger, robotiq).
    #[arg(long)]
    pub gripper: String,
    /// Where to write the grasps: .csv (thesis-compatible columns first) or .json.
    #[arg(long, value_name = "F.csv")]
    pub out: PathBuf,
    /// The gripper mode (index).
    #[arg(long, default_value_t = 0)]
    pub mode: usize,
    /// Grid points per axis of the bounding box.
    #[arg(long, default_value_t = 7)]
    pub points: usize,
    /// Orientation step (degrees).
    #[arg(long, default_value_t = 45.0)]
    pub angle_step_deg: f64,
    /// Threads (default: all cores; at most 256).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Most poses (grid points kept × orientations) to generate; more is refused up front.
    #[arg(long, default_value_t = DatasetOptions::default().max_poses)]
    pub max_poses: usize,
    /// Print one JSON summary.
    #[arg(long)]
    pub json: bool,
}

/// Whether `path` ends in `.json` (any case).
fn is_json(path: &std::path::Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

/// Arguments of `flexgrasp experiment`.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Runs per measurement (the thesis: ten).
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Folder of the scenes (default: the repository's assets/scenes).
    #[arg(long)]
    pub scenes: Option<PathBuf>,
    /// Dataset grid points per axis (default 7, as `flexgrasp dataset`).
    #[arg(long, default_value_t = 7)]
    pub dataset_points: usize,
    /// Print the tables as Markdown (the default; with --json, as the JSON's "markdown").
    #[arg(long)]
    pub markdown: bool,
    /// Print one JSON object: the rows, table 6.1's heap lengths ("table_6_1").
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct SequenceJson {
    success: bool,
    error: String,
    error_kind: &'static str,
    tasks: Vec<PlanReport>,
    timings_ms: TimingsReport,
}

/// A dataset read from `path` (CSV or JSON by extension).
fn read_dataset(path: &std::path::Path, gripper: &str, object: &str) -> anyhow::Result<Dataset> {
    let name = path.display().to_string();
    let text = crate::read_text(path).with_context(|| format!("{name}: cannot read"))?;
    if is_json(path) {
        serde_json::from_str(&text).with_context(|| format!("{name}: not a dataset"))
    } else {
        Dataset::from_csv(&text, gripper, object).with_context(|| name.clone())
    }
}

/// Generates a dataset over all threads (rayon), reporting progress with `progress(done, total)`.
fn generate_parallel(
    generator: &Generator<'_>,
    gripper: &str,
    object: &str,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Dataset {
    generate_until(generator, gripper, object, progress, None)
        .unwrap_or_else(|| Dataset::from_grasps(gripper, object, Vec::new()))
}

/// [`generate_parallel`] stopped at `deadline`: `None` when it passed first.
fn generate_until(
    generator: &Generator<'_>,
    gripper: &str,
    object: &str,
    progress: &(dyn Fn(usize, usize) + Sync),
    deadline: Option<Instant>,
) -> Option<Dataset> {
    let total = generator.pose_count();
    let chunk = 2048;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let in_time = || deadline.is_none_or(|d| Instant::now() < d);
    let grasps: Vec<_> = (0..total.div_ceil(chunk))
        .into_par_iter()
        .flat_map_iter(|c| {
            let range = c * chunk..((c + 1) * chunk).min(total);
            let n = range.len();
            let out = if in_time() {
                generator.run(range, &mut |_| in_time())
            } else {
                Vec::new()
            };
            let so_far = done.fetch_add(n, std::sync::atomic::Ordering::Relaxed) + n;
            progress(so_far, total);
            out
        })
        .collect();
    in_time().then(|| Dataset::from_grasps(gripper, object, grasps))
}

/// The object's dataset made on the fly for `plan --algorithm dataset` without `--dataset`: every
/// mode of the gripper, as the task planner searches them all (the Robotiq's basic mode has no
/// grasp from straight above on the cylinder; its pinch mode has).
fn dataset_for(
    resolved: &ResolvedScene,
    object: usize,
    gripper: &Gripper,
    deadline: Option<Instant>,
) -> anyhow::Result<Option<Dataset>> {
    let name = &resolved.scene.objects[object].name;
    let mut grasps = Vec::new();
    for mode in 0..gripper.mode_count() {
        let generator = Generator::new(
            &resolved.object_meshes[object],
            gripper,
            DatasetOptions {
                mode,
                ..DatasetOptions::default()
            },
        )?;
        let Some(made) = generate_until(&generator, gripper.name(), name, &|_, _| {}, deadline)
        else {
            return Ok(None);
        };
        grasps.extend(made.grasps);
    }
    Ok(Some(Dataset::from_grasps(gripper.name(), name, grasps)))
}

/// Plans one task with a wall-clock budget.
fn run_task(
    resolved: &ResolvedScene,
    request: &TaskRequest,
    algorithm: Algorithm<'_>,
    seed: u64,
    timeout_secs: f64,
) -> Result<TaskPlan, TaskError> {
    let mut options = TaskOptions::default();
    options.pick_place.seed = seed;
    let began = Instant::now();
    let clock = move || began.elapsed().as_secs_f64();
    let budget = Budget::timed(timeout_secs, &clock);
    plan_task(resolved, request, algorithm, &options, &budget)
}

/// Marks an error of reading `plan --dataset F`: the plan's report names it `bad_dataset`.
#[derive(Debug)]
struct UnreadableDataset;

impl std::fmt::Display for UnreadableDataset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the dataset file cannot be used")
    }
}

/// The dataset `plan --algorithm dataset` uses for `object`; `None` when making it on the fly
/// passed `deadline`.
fn plan_dataset(
    args: &PlanArgs,
    resolved: &ResolvedScene,
    object: &str,
    gripper: Option<&str>,
    deadline: Instant,
) -> anyhow::Result<Option<Dataset>> {
    let index = resolved
        .scene
        .object_index(object)
        .with_context(|| format!("no object '{object}' in the scene"))?;
    // The gripper of the robot that will plan (--robot, or the first).
    let robots = &resolved.scene.robots;
    let robot = match &args.robot {
        Some(name) => robots
            .iter()
            .find(|r| &r.name == name)
            .with_context(|| format!("no robot '{name}' in the scene"))?,
        None => robots.first().context("the scene has no robot")?,
    };
    let gripper_name = match gripper {
        Some(g) => g.to_owned(),
        None => robot
            .gripper
            .clone()
            .with_context(|| format!("robot '{}' has no gripper: give --gripper", robot.name))?,
    };
    let built = Gripper::builtin(&gripper_name).context("unknown gripper")?;
    match &args.dataset {
        Some(path) => read_dataset(path, &gripper_name, object)
            .map(Some)
            .map_err(|e| e.context(UnreadableDataset)),
        None => dataset_for(resolved, index, &built, Some(deadline)),
    }
}

/// Prints a planned task (a failure is the error `finish` returns).
fn print_plan(report: &PlanReport, out: &mut dyn Write) -> anyhow::Result<()> {
    if !report.success {
        return Ok(());
    }
    let t = &report.timings_ms;
    writeln!(
        out,
        "planned in {:.1} ms (setup {:.1}, candidates {:.1}, IK {:.1}, transit {:.1}, transfer {:.1}, retract {:.1}); {} of {} candidates tried",
        t.total,
        t.setup,
        t.candidates,
        t.ik,
        t.transit,
        t.transfer,
        t.retract,
        report.candidates_tried,
        report.candidates
    )?;
    if let Some(g) = &report.grasp {
        writeln!(
            out,
            "grasp: faces {:?}, width {:.4} m, quality {:.4}",
            g.faces, g.width_m, g.quality
        )?;
    }
    for s in &report.stages {
        writeln!(
            out,
            "  {:>9} ({}): {} waypoints, {:.2} s",
            s.name,
            s.robot,
            s.path.len(),
            s.duration_secs
        )?;
    }
    Ok(())
}

pub(crate) fn run_plan(args: &PlanArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    if !(args.timeout_secs.is_finite() && args.timeout_secs > 0.0) {
        bail!(
            "--timeout-secs {}: must be a positive number of seconds",
            args.timeout_secs
        );
    }
    if !matches!(args.algorithm.as_str(), "analytical" | "dataset") {
        bail!(
            "unknown algorithm '{}': expected analytical or dataset",
            args.algorithm
        );
    }
    if let Some(path) = &args.dataset
        && args.algorithm != "dataset"
    {
        bail!(
            "--dataset {} is read only with --algorithm dataset (the default is analytical)",
            path.display()
        );
    }
    let gripper = args.gripper.as_deref().map(gripper_by_name).transpose()?;
    let resolved = load_scene(&args.scene)?;
    let objects: Vec<&str> = args.object.split(',').map(str::trim).collect();
    let goals: Vec<&str> = args.goal.split(',').map(str::trim).collect();
    if objects.len() != goals.len() {
        bail!(
            "{} objects but {} goals: give one goal per object",
            objects.len(),
            goals.len()
        );
    }
    let mut options = TaskOptions::default();
    options.pick_place.seed = args.seed;
    if args.stack {
        options.collision.filter.object_object = false;
    }
    let began = Instant::now();
    let clock = move || began.elapsed().as_secs_f64();
    let budget = Budget::timed(args.timeout_secs, &clock);
    let scene = &resolved.scene;
    let handover = objects.len() == 1
        && args.robot.is_none()
        && scene.robots.len() >= 2
        && scene.goals.contains_key("handover");
    // One dataset per task: `--dataset` for all of them, or one made on the fly per distinct
    // object mesh (the tower's alike cubes share one).
    let mut datasets: Vec<Dataset> = Vec::new();
    let mut dataset_of: Vec<usize> = Vec::new();
    if args.algorithm == "dataset" {
        let mesh_of = |name: &str| {
            resolved
                .scene
                .object_index(name)
                .and_then(|i| resolved.object_meshes.get(i))
        };
        for (k, object) in objects.iter().enumerate() {
            let shared = if args.dataset.is_some() && k > 0 {
                Some(0)
            } else {
                objects[..k]
                    .iter()
                    .position(|earlier| mesh_of(earlier) == mesh_of(object))
            };
            match shared {
                Some(earlier) => dataset_of.push(dataset_of[earlier]),
                None => {
                    dataset_of.push(datasets.len());
                    let deadline = began + Duration::from_secs_f64(args.timeout_secs);
                    let made = match plan_dataset(args, &resolved, object, gripper, deadline) {
                        Ok(made) => made,
                        // An unusable file is a failed plan's report too, as a bad grasp in it.
                        Err(e) if e.downcast_ref::<UnreadableDataset>().is_some() => {
                            // The file's own errors, without the marker.
                            let message = e
                                .chain()
                                .skip(1)
                                .map(ToString::to_string)
                                .collect::<Vec<_>>()
                                .join(": ");
                            let report = PlanReport::failed(
                                "bad_dataset",
                                &message,
                                &args.algorithm,
                                args.seed,
                            );
                            return finish(args.json, &report, out, |r, o| print_plan(r, o));
                        }
                        Err(e) => return Err(e),
                    };
                    let Some(dataset) = made else {
                        // The time limit covers making the dataset too.
                        let error = TaskError::TimedOut {
                            candidates: 0,
                            tried: 0,
                            stage: "dataset generation",
                            timeout_secs: args.timeout_secs,
                        };
                        let mut report = PlanReport::from_error(&error, &args.algorithm, args.seed);
                        report.timings_ms.dataset = began.elapsed().as_secs_f64() * 1e3;
                        return finish(args.json, &report, out, |r, o| print_plan(r, o));
                    };
                    datasets.push(dataset);
                }
            }
        }
    }
    // A failed plan's total time is from here (a plan's own is from its start in the core).
    let planning = Instant::now();
    // Making datasets on the fly, reported apart.
    let dataset_ms = if args.algorithm == "dataset" && args.dataset.is_none() {
        (planning - began).as_secs_f64() * 1e3
    } else {
        0.0
    };
    let algorithm_of = |k: usize| match dataset_of.get(k) {
        Some(&i) => Algorithm::Dataset(&datasets[i]),
        None => Algorithm::Analytical,
    };
    if handover {
        if !datasets.is_empty() {
            bail!("the handover plans with the analytical algorithm only");
        }
        let result = flexgrasp_core::task::plan_handover_task(
            &resolved,
            objects[0],
            &Goal::Named(goals[0].to_owned()),
            0,
            1,
            &options,
            &budget,
        );
        let mut report = match result {
            Ok(plan) => PlanReport::from_handover(&plan, &resolved, args.seed),
            Err(e) => PlanReport {
                candidates: e.candidates(),
                candidates_tried: e.grasps_tried(),
                ..PlanReport::failed(e.kind(), &e.to_string(), &args.algorithm, args.seed)
            },
        };
        failed_total(&mut report, planning);
        return finish(args.json, &report, out, |r, o| print_plan(r, o));
    }
    let requests: Vec<TaskRequest> = objects
        .iter()
        .zip(&goals)
        .map(|(o, g)| TaskRequest {
            object: (*o).to_owned(),
            goal: Goal::Named((*g).to_owned()),
            robot: args.robot.clone(),
            gripper: gripper.map(str::to_owned),
            mode: None,
        })
        .collect();
    if requests.len() == 1 {
        let result = plan_task(&resolved, &requests[0], algorithm_of(0), &options, &budget);
        let mut report = PlanReport::from_result(result, &resolved, &args.algorithm, args.seed);
        failed_total(&mut report, planning);
        report.timings_ms.dataset = dataset_ms;
        return finish(args.json, &report, out, |r, o| print_plan(r, o));
    }
    let result = flexgrasp_core::task::plan_sequence_each(
        &resolved,
        &requests,
        &algorithm_of,
        &options,
        &budget,
    );
    let total = began.elapsed().as_secs_f64() * 1e3;
    // Task k plans with the seed offset by 1000 k (`plan_sequence_each`).
    let seed_of = |k: usize| args.seed.wrapping_add(1000 * k as u64);
    let report = match result {
        Ok(plans) => SequenceJson {
            success: true,
            error: String::new(),
            error_kind: "",
            tasks: plans
                .iter()
                .enumerate()
                .map(|(k, p)| PlanReport::from_plan(p, &resolved, &args.algorithm, seed_of(k)))
                .collect(),
            timings_ms: TimingsReport {
                total,
                dataset: dataset_ms,
                ..TimingsReport::default()
            },
        },
        Err(e) => SequenceJson {
            success: false,
            error: e.to_string(),
            error_kind: e.error.kind(),
            // The tasks planned, then the one that failed, with its counts and the time it
            // took (what the sequence took beyond the planned tasks).
            tasks: {
                let mut failed =
                    PlanReport::from_error(&e.error, &args.algorithm, seed_of(e.index));
                let planned: f64 = e.planned.iter().map(|p| p.timings.total_secs * 1e3).sum();
                let since_planning = planning.elapsed().as_secs_f64() * 1e3;
                failed.timings_ms.total = (since_planning - planned).max(0.0);
                e.planned
                    .iter()
                    .enumerate()
                    .map(|(k, p)| PlanReport::from_plan(p, &resolved, &args.algorithm, seed_of(k)))
                    .chain([failed])
                    .collect()
            },
            timings_ms: TimingsReport {
                total,
                dataset: dataset_ms,
                ..TimingsReport::default()
            },
        },
    };
    if args.json {
        serde_json::to_writer(&mut *out, &report)?;
        writeln!(out)?;
    } else {
        // The failed task's report is the error printed below.
        for (k, task) in report.tasks.iter().enumerate().filter(|(_, t)| t.success) {
            writeln!(out, "task {k}:")?;
            print_plan(task, out)?;
        }
    }
    if !report.success {
        bail!("{}", report.error);
    }
    Ok(())
}

/// A failed plan's total time, from `began` (when planning began, after any dataset was made or
/// read): the stages' own times are known only for a plan that succeeds.
fn failed_total(report: &mut PlanReport, began: Instant) {
    if !report.success {
        report.timings_ms.total = began.elapsed().as_secs_f64() * 1e3;
    }
}

/// Prints `report` (JSON, or text through `text`); a failure is then an error (exit status 1,
/// the message on stderr), in JSON mode too, after the report.
fn finish(
    json: bool,
    report: &PlanReport,
    out: &mut dyn Write,
    text: impl Fn(&PlanReport, &mut dyn Write) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    if json {
        serde_json::to_writer(&mut *out, report)?;
        writeln!(out)?;
    } else {
        text(report, out)?;
    }
    if !report.success {
        bail!("{}", report.error);
    }
    Ok(())
}

#[derive(Debug, Serialize)]
struct DatasetJson {
    grasps: usize,
    poses: usize,
    points_inside: usize,
    orientations: usize,
    time_ms: f64,
    threads: usize,
    out: String,
    /// What loading the mesh fixed or skipped (omitted when nothing).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    warnings: Vec<String>,
}

pub(crate) fn run_dataset(args: &DatasetArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let gripper_name = gripper_by_name(&args.gripper)?;
    let gripper = Gripper::builtin(gripper_name).context("built-in gripper")?;
    let (loaded, _) = load_file(&args.mesh, None, &LoadOptions::default())?;
    let warnings = warn_about(&args.mesh, &loaded, true);
    let options = DatasetOptions {
        points_per_axis: args.points,
        angle_step_rad: args.angle_step_deg.to_radians(),
        mode: args.mode,
        max_poses: args.max_poses,
        ..DatasetOptions::default()
    };
    let pool = crate::thread_pool(args.threads)?;
    let generator = Generator::new(&loaded.mesh, &gripper, options)
        .with_context(|| args.mesh.display().to_string())?;
    let began = Instant::now();
    let object = args.mesh.display().to_string();
    let quiet = args.json;
    let last_percent = std::sync::atomic::AtomicUsize::new(0);
    let progress = |done: usize, total: usize| {
        let percent = 100 * done / total.max(1);
        if !quiet && percent >= last_percent.load(std::sync::atomic::Ordering::Relaxed) + 10 {
            last_percent.store(percent, std::sync::atomic::Ordering::Relaxed);
            let _ = writeln!(std::io::stderr(), "dataset: {percent} % of {total} poses");
        }
    };
    let dataset = pool.install(|| generate_parallel(&generator, gripper_name, &object, &progress));
    let time_ms = elapsed_ms(began);
    if dataset.grasps.is_empty() {
        let size = loaded.mesh.bbox_size();
        let narrowest = f64::from(size.min_element());
        let opening = gripper.max_opening(args.mode).unwrap_or(0.0);
        let why = if narrowest > opening {
            format!(
                "the object is wider than the gripper's opening: {narrowest:.4} m across its narrowest side, the opening is {opening:.4} m"
            )
        } else {
            let modes = gripper.mode_count();
            let other_mode = if modes > 1 {
                format!(", or another --mode (the gripper has {modes})")
            } else {
                String::new()
            };
            format!(
                "none of the {} poses ({} points × {} orientations) closed on the object away from red faces with force closure; try more --points or a smaller --angle-step-deg{other_mode}",
                generator.pose_count(),
                generator.points().len(),
                generator.orientation_count()
            )
        };
        bail!("{}: no grasps, nothing written: {why}", args.mesh.display());
    }
    let text = if is_json(&args.out) {
        serde_json::to_string_pretty(&dataset)?
    } else {
        dataset.to_csv()
    };
    std::fs::write(&args.out, text)
        .with_context(|| format!("{}: cannot write", args.out.display()))?;
    let report = DatasetJson {
        grasps: dataset.grasps.len(),
        poses: generator.pose_count(),
        points_inside: generator.points().len(),
        orientations: generator.orientation_count(),
        time_ms,
        threads: pool.current_num_threads(),
        out: args.out.display().to_string(),
        warnings,
    };
    if args.json {
        serde_json::to_writer(&mut *out, &report)?;
        writeln!(out)?;
    } else {
        writeln!(
            out,
            "{} grasps of {} poses ({} points × {} orientations) in {:.0} ms on {} threads → {}",
            report.grasps,
            report.poses,
            report.points_inside,
            report.orientations,
            report.time_ms,
            report.threads,
            report.out
        )?;
    }
    Ok(())
}

/// min / average / max of a series (s), as the thesis's tables give them.
#[derive(Debug, Serialize, Clone, Copy)]
struct Spread {
    min: f64,
    average: f64,
    max: f64,
}

fn spread(values: &[f64]) -> Option<Spread> {
    if values.is_empty() {
        return None;
    }
    Some(Spread {
        min: values.iter().copied().fold(f64::INFINITY, f64::min),
        average: values.iter().sum::<f64>() / values.len() as f64,
        max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    })
}

#[derive(Debug, Serialize)]
struct ExperimentRow {
    table: &'static str,
    scenario: &'static str,
    algorithm: &'static str,
    gripper: &'static str,
    object: &'static str,
    faces: usize,
    /// Heap creation (candidate search) or dataset generation (s).
    heap_secs: Option<Spread>,
    /// Candidates in the heap (analytical) or grasps in the dataset.
    heap_length: usize,
    /// The task after the heap: IK and paths (s), successful runs only.
    grasp_search_secs: Option<Spread>,
    /// Setting up the collision world before the heap (s), successful runs only; the thesis
    /// loaded its world before timing.
    setup_secs: Option<Spread>,
    runs: usize,
    successes: usize,
    /// The first failure, if any run failed.
    failure: Option<String>,
}

/// The thesis's objects and their grippers (tables 5.1–5.7).
const OBJECTS: [(&str, &str); 6] = [
    ("cube", "two_finger_adaptive"),
    ("flashlight", "two_finger_adaptive"),
    ("bottle", "two_finger_adaptive"),
    ("light_bulb", "two_finger_adaptive"),
    ("cylinder", "three_finger_parallel"),
    ("sphere", "three_finger_parallel"),
];

/// The scenario scenes (tables 5.2/5.3, 5.4/5.5, 5.6/5.7).
const SCENARIOS: [(&str, &str, &str, &str); 3] = [
    ("simple", "simple.json", "5.2", "5.3"),
    ("average (near wall)", "near_wall.json", "5.4", "5.5"),
    ("hard (in box)", "in_box.json", "5.6", "5.7"),
];

/// The scene with its one object replaced by built-in `object` at the same place. The light
/// bulb stands on its glass, cap up (as in an egg-crate pack), and is placed so: upright, its
/// 2.65 cm cap is lower than the pads reach above the table's padding.
fn with_object(base: &str, object: &str) -> anyhow::Result<ResolvedScene> {
    let mut scene = flexgrasp_core::scene::Scene::from_json(base)?;
    let first = scene
        .objects
        .first_mut()
        .context("the scene has no object")?;
    first.name = object.to_owned();
    first.shape = serde_json::from_value(serde_json::json!({ "builtin": object }))?;
    if object == "light_bulb" {
        let height = flexgrasp_core::shapes::BuiltinObject::LightBulb
            .mesh()
            .bounds()
            .1
            .z;
        let flipped = glam::Quat::from_rotation_x(std::f32::consts::PI);
        first.pose.position.z += height;
        first.pose.rotation = flipped;
        // It is placed the way it stands.
        for goal in scene.goals.values_mut() {
            goal.position.z += height;
            goal.rotation = flipped;
        }
    }
    Ok(scene.resolve_builtin()?)
}

pub(crate) fn run_experiment(args: &ExperimentArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    if args.runs == 0 {
        bail!("--runs 0: must be at least 1 (the thesis ran ten)");
    }
    let runs = args.runs;
    let folder = args.scenes.clone().unwrap_or_else(|| {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes")
    });
    let mut rows = Vec::new();
    // Table 5.1: dataset generation per object.
    let mut datasets = Vec::new();
    for (object, gripper_name) in OBJECTS {
        let gripper = Gripper::builtin(gripper_name).context("gripper")?;
        let builtin = flexgrasp_core::shapes::BuiltinObject::from_file_stem(object)
            .with_context(|| format!("built-in {object}"))?;
        let mesh = builtin.mesh();
        let mut times = Vec::new();
        let mut dataset = Dataset::default();
        for _ in 0..runs {
            let began = Instant::now();
            let options = DatasetOptions {
                points_per_axis: args.dataset_points,
                ..DatasetOptions::default()
            };
            let generator = Generator::new(&mesh, &gripper, options)?;
            dataset = generate_parallel(&generator, gripper_name, object, &|_, _| {});
            times.push(began.elapsed().as_secs_f64());
        }
        rows.push(ExperimentRow {
            table: "5.1",
            scenario: "dataset generation",
            algorithm: "dataset",
            gripper: gripper_name,
            object,
            faces: mesh.face_count(),
            heap_secs: spread(&times),
            heap_length: dataset.grasps.len(),
            grasp_search_secs: None,
            setup_secs: None,
            runs,
            successes: runs,
            failure: None,
        });
        datasets.push(dataset);
    }
    for (scenario, file, analytical_table, dataset_table) in SCENARIOS {
        let base = crate::read_text(&folder.join(file))
            .with_context(|| format!("{}: cannot read", folder.join(file).display()))?;
        for (k, (object, gripper_name)) in OBJECTS.iter().enumerate() {
            let resolved = with_object(&base, object)?;
            let request = TaskRequest {
                object: (*object).to_owned(),
                goal: Goal::Named("a".into()),
                robot: None,
                gripper: Some((*gripper_name).to_owned()),
                mode: None,
            };
            for (table, algorithm) in [(analytical_table, "analytical"), (dataset_table, "dataset")]
            {
                let mut heap = Vec::new();
                let mut search = Vec::new();
                let mut setup = Vec::new();
                let mut heap_length = 0;
                let mut failure = None;
                for run in 0..runs {
                    let result = if algorithm == "analytical" {
                        run_task(&resolved, &request, Algorithm::Analytical, run as u64, 30.0)
                    } else {
                        run_task(
                            &resolved,
                            &request,
                            Algorithm::Dataset(&datasets[k]),
                            run as u64,
                            30.0,
                        )
                    };
                    match result {
                        Ok(plan) => {
                            heap.push(plan.timings.candidates_secs);
                            let t = &plan.timings;
                            search.push(t.total_secs - t.candidates_secs - t.setup_secs);
                            setup.push(t.setup_secs);
                            heap_length = plan.candidates;
                        }
                        Err(e) => {
                            failure.get_or_insert_with(|| e.to_string());
                        }
                    }
                }
                rows.push(ExperimentRow {
                    table,
                    scenario,
                    algorithm,
                    gripper: gripper_name,
                    object,
                    faces: resolved.object_meshes[0].face_count(),
                    heap_secs: if algorithm == "analytical" {
                        spread(&heap)
                    } else {
                        None
                    },
                    heap_length,
                    grasp_search_secs: spread(&search),
                    setup_secs: spread(&setup),
                    runs,
                    successes: search.len(),
                    failure,
                });
            }
        }
    }
    if !args.json {
        return write_markdown(&rows, out);
    }
    // Table 6.1: the simple scenario's heap lengths.
    let heap_lengths: Vec<serde_json::Value> = rows
        .iter()
        .filter(|r| r.table == "5.2")
        .map(|r| serde_json::json!({ "object": r.object, "heap_length": r.heap_length }))
        .collect();
    let mut report = serde_json::json!({
        "experiment": "thesis",
        "runs": runs,
        "rows": rows,
        "table_6_1": heap_lengths,
    });
    // With --markdown too, the tables go inside the one JSON object.
    if args.markdown {
        let mut tables = Vec::new();
        write_markdown(&rows, &mut tables)?;
        report["markdown"] = String::from_utf8(tables)?.into();
    }
    serde_json::to_writer(&mut *out, &report)?;
    writeln!(out)?;
    Ok(())
}

fn write_markdown(rows: &[ExperimentRow], out: &mut dyn Write) -> anyhow::Result<()> {
    let cell = |s: Option<Spread>| {
        s.map_or_else(
            || "— | — | —".to_owned(),
            |s| format!("{:.4} | {:.4} | {:.4}", s.min, s.average, s.max),
        )
    };
    let mut tables: Vec<&str> = Vec::new();
    for r in rows {
        if !tables.contains(&r.table) {
            tables.push(r.table);
        }
    }
    for table in tables {
        let mine: Vec<&ExperimentRow> = rows.iter().filter(|r| r.table == table).collect();
        let Some(first) = mine.first() else { continue };
        writeln!(
            out,
            "\n### Table {table}: {} — {} ({} run{})\n",
            first.algorithm,
            first.scenario,
            first.runs,
            if first.runs == 1 { "" } else { "s" }
        )?;
        if table == "5.1" {
            writeln!(
                out,
                "| object | gripper | faces | min [s] | average [s] | max [s] | valid grasps |"
            )?;
            writeln!(out, "|---|---|---|---|---|---|---|")?;
            for r in &mine {
                writeln!(
                    out,
                    "| {} | {} | {} | {} | {} |",
                    r.object,
                    r.gripper,
                    r.faces,
                    cell(r.heap_secs),
                    r.heap_length
                )?;
            }
        } else {
            writeln!(
                out,
                "| object | gripper | faces | heap min [s] | heap average [s] | heap max [s] | heap length | search min [s] | search average [s] | search max [s] | solved | setup average [s] |"
            )?;
            writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|")?;
            for r in &mine {
                writeln!(
                    out,
                    "| {} | {} | {} | {} | {} | {} | {}/{} | {} |",
                    r.object,
                    r.gripper,
                    r.faces,
                    cell(r.heap_secs),
                    r.heap_length,
                    cell(r.grasp_search_secs),
                    r.successes,
                    r.runs,
                    r.setup_secs
                        .map_or_else(|| "—".to_owned(), |s| format!("{:.4}", s.average))
                )?;
            }
            for r in mine.iter().filter(|r| r.failure.is_some()) {
                writeln!(
                    out,
                    "\n{} failed: {}",
                    r.object,
                    r.failure.as_deref().unwrap_or("")
                )?;
            }
        }
    }
    // Table 6.1: heap lengths of the simple scenario.
    writeln!(
        out,
        "\n### Table 6.1: heap length\n\n| object | heap length |\n|---|---|"
    )?;
    for r in rows.iter().filter(|r| r.table == "5.2") {
        writeln!(out, "| {} | {} |", r.object, r.heap_length)?;
    }
    Ok(())
}
