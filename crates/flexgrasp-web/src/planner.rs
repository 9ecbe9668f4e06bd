//! The planning job: the messages between the page and its planning worker, and running one job
//! with the core (the same code natively, in the page's tests and in the worker).
//!
//! A [`PlanRequest`] carries everything the worker needs (scene key, the user's painted mesh,
//! gripper, algorithm, goal, seed, time limit); the worker answers with [`WorkerReply`]s:
//! progress while it works, then the outcome. [`PlanOutcome`] is the core's `report::PlanReport`,
//! the type `flexgrasp plan --json` writes, so the page's export
//! is a file the CLI's readers understand. The scene decides what is planned ([`JobKind`]): one
//! pick and place, the industry line's handover between its two arms
//! (`task::plan_handover_task`), or the build-structure tower (`task::plan_sequence`, each task
//! also reported on its own). Not here: the worker's JavaScript glue (`crate::worker`) and
//! drawing.

use flexgrasp_core::dataset::{Dataset, DatasetOptions, Generator};
use flexgrasp_core::gripper::Gripper;
use flexgrasp_core::math::Pose;
use flexgrasp_core::planning::Budget;
use flexgrasp_core::report::TimingsReport;
use flexgrasp_core::scene::ResolvedScene;
use flexgrasp_core::task::{Algorithm, Goal, TaskOptions, TaskRequest};
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use crate::candidates::ShownCandidate;
use crate::scenes::{
    AlgorithmKey, GOAL_NAMES, GoalChoice, GripperKey, MAX_OBJECTS, MeshData, SceneKey, with_copies,
    with_object,
};

/// The default time limit of a plan (s), as the CLI's.
pub const DEFAULT_TIMEOUT_SECS: f64 = 10.0;
/// Dataset poses tested between two progress messages.
pub const DATASET_SLICE: usize = 2048;

/// What the page asks the worker to plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanRequest {
    /// Matches the replies to the request.
    pub id: u32,
    /// The scene.
    pub scene: SceneKey,
    /// The object's name (for the dataset's header).
    pub object_name: String,
    /// The object to move, with its paint, in its own frame.
    pub mesh: MeshData,
    /// The gripper.
    pub gripper: GripperKey,
    /// The grasp planner.
    pub algorithm: AlgorithmKey,
    /// Where the object goes.
    pub goal: GoalChoice,
    /// Seed of the planners.
    pub seed: u64,
    /// Time limit (s).
    pub timeout_secs: f64,
    /// Copies of the object placed on the table besides it ("Objects" − 1; scenes that take
    /// copies only, see `SceneKey::takes_copies`).
    #[serde(default)]
    pub copies: usize,
}

/// What the page asks of the worker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum WorkerCommand {
    /// Plan a pick and place.
    Plan(PlanRequest),
    /// Generate the object's grasp dataset for the gripper (the request's scene and goal are
    /// not used).
    Dataset(PlanRequest),
    /// Find the candidates "Show candidates" draws, for an object too big to search on the
    /// page's main thread ([`crate::candidates::MAX_CANDIDATE_FACES`]).
    Candidates(CandidatesRequest),
}

/// What "Show candidates" asks the worker for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidatesRequest {
    /// Matches the reply to the request.
    pub id: u32,
    /// The object, with its paint, in its own frame.
    pub mesh: MeshData,
    /// The gripper (every mode of it is searched).
    pub gripper: GripperKey,
}

/// What the worker tells the page.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum WorkerReply {
    /// The worker's wasm module is running and reads commands.
    Ready,
    /// Work in progress.
    Progress(Progress),
    /// A plan finished (successfully or not).
    Planned {
        /// The request's id.
        id: u32,
        /// The plan, in the CLI's format (a sequence's tasks merged: their stages one after the
        /// other, see [`merge_sequence`]).
        outcome: Box<PlanOutcome>,
        /// A sequence's tasks, each as the CLI reports it (empty for a single task or a
        /// handover).
        #[serde(default)]
        tasks: Vec<PlanOutcome>,
    },
    /// A dataset finished.
    Dataset {
        /// The request's id.
        id: u32,
        /// The result.
        outcome: DatasetOutcome,
    },
    /// Candidates found ([`WorkerCommand::Candidates`]).
    Candidates {
        /// The request's id.
        id: u32,
        /// The best candidates, or a note for the user why there are none.
        result: Result<Vec<ShownCandidate>, String>,
        /// How long the search took in the worker (ms).
        compute_ms: f64,
    },
}

/// Where a job is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// The request's id.
    pub id: u32,
    /// `scene`, `dataset`, then the core's stages `candidates`, `ik`, `transit`, `transfer`,
    /// `retract` (`planning::Budget::with_progress`).
    pub stage: String,
    /// Done so far, 0 to 1, when known.
    pub fraction: Option<f64>,
    /// Milliseconds since the job started.
    pub elapsed_ms: f64,
}

/// A generated dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetOutcome {
    /// Whether it finished.
    pub success: bool,
    /// Why not.
    pub error: String,
    /// Grasps found.
    pub grasps: usize,
    /// Poses tested.
    pub poses: usize,
    /// The CSV text (thesis-compatible columns first).
    pub csv: String,
    /// Generation time (ms).
    pub time_ms: f64,
}

// The plan JSON is the core's (`flexgrasp_core::report`), the same types the CLI writes.
pub use flexgrasp_core::report::{
    GraspReport as GraspJson, PlanReport as PlanOutcome, PoseReport as PoseJson,
    StageReport as StageJson, TimingsReport as TimingsJson,
};

/// What a user can do about a failure of `kind` (the words in the page's alert).
pub fn advice(outcome: &PlanOutcome, gripper: GripperKey) -> String {
    let what = match outcome.error_kind.as_str() {
        "all_forbidden" => {
            "Every grasp candidate touches a red face — erase some paint or choose another gripper."
                .to_owned()
        }
        "too_wide" => format!(
            "The object is wider than the {} can open — choose another gripper or a smaller \
             object (or scale it with Units).",
            gripper.label().to_lowercase()
        ),
        "no_candidates" => "The gripper finds no pair of faces it can hold — choose another \
                            gripper or another object."
            .to_owned(),
        "all_failed" => "Grasps were found but the arm cannot execute any of them here — try \
                         another goal, another gripper or the other algorithm."
            .to_owned(),
        "timed_out" => "Planning took longer than the time limit — try again, or choose an \
                        easier goal."
            .to_owned(),
        "stopped" => "Planning was cancelled.".to_owned(),
        "home_in_collision" => "The arm collides with the scene at its home pose — move the \
                                robot's base or change its home configuration."
            .to_owned(),
        "goal_in_collision" => "At this goal the object would be inside an obstacle — choose \
                                another goal, or check where the mesh's origin is (the goal \
                                places it)."
            .to_owned(),
        "handover_dataset" => "The handover between the two arms plans with analytical grasps \
                               only — choose the Analytical algorithm."
            .to_owned(),
        "empty_dataset" => "The dataset has no grasps for this gripper — choose the Analytical \
                            algorithm or another gripper."
            .to_owned(),
        _ => "Planning failed.".to_owned(),
    };
    if outcome.error.is_empty() {
        what
    } else {
        format!("{what} (Details: {}.)", outcome.error.trim_end_matches('.'))
    }
}

/// What a scene's "Plan" asks of the core.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobKind {
    /// One pick and place of the page's object.
    Task,
    /// The industry line: the first arm picks and presents the object at the scene's
    /// `handover` goal, the second takes it and places it (analytical grasps only).
    Handover,
    /// Several objects, one pick after the other (`task::plan_sequence`): the build-structure
    /// tower (object `i` to goal `GOAL_NAMES[i]`, object-object collisions off while stacking,
    /// as `flexgrasp plan --stack`), or the page's object and its copies ("Objects").
    Sequence,
}

/// The job `Plan` runs in scene `key` (with `resolved` its scene).
pub fn job_kind(key: SceneKey, resolved: &ResolvedScene) -> JobKind {
    let scene = &resolved.scene;
    if scene.robots.len() >= 2 && scene.goals.contains_key("handover") {
        JobKind::Handover
    } else if scene.objects.len() > 1 && (key == SceneKey::BuildStructure || key.takes_copies()) {
        JobKind::Sequence
    } else {
        JobKind::Task
    }
}

/// Which scene objects (by index) the job moves, and where: the tower's cubes to the goals a,
/// b, c in turn; otherwise the page's object (index 0) to `goal` and its copies to the other
/// named goals in order (at most one object per goal).
pub fn job_targets(
    key: SceneKey,
    resolved: &ResolvedScene,
    goal: &GoalChoice,
) -> Vec<(usize, GoalChoice)> {
    match job_kind(key, resolved) {
        JobKind::Sequence if key == SceneKey::BuildStructure => (0..resolved.scene.objects.len())
            .zip(GOAL_NAMES)
            .map(|(object, name)| (object, GoalChoice::Named(name.to_owned())))
            .collect(),
        JobKind::Sequence => {
            let others = GOAL_NAMES
                .into_iter()
                .filter(|name| !matches!(goal, GoalChoice::Named(n) if n == name))
                .map(|name| GoalChoice::Named(name.to_owned()));
            std::iter::once(goal.clone())
                .chain(others)
                .take(resolved.scene.objects.len())
                .enumerate()
                .collect()
        }
        JobKind::Task | JobKind::Handover => vec![(0, goal.clone())],
    }
}

/// The core's goal for a page goal.
fn core_goal(goal: &GoalChoice) -> Goal {
    match goal {
        GoalChoice::Named(name) => Goal::Named(name.clone()),
        GoalChoice::Custom(point) => Goal::Pose(Pose::new(
            Vec3::new(point[0] as f32, point[1] as f32, point[2] as f32),
            Quat::IDENTITY,
        )),
    }
}

/// One report for a planned sequence, as the page plays and summarises it: every task's stages
/// one after the other (each stage names the object it holds), the first task's grasp and
/// placement (the page's object), timings and candidate counts summed.
pub fn merge_sequence(tasks: &[PlanOutcome]) -> Option<PlanOutcome> {
    let first = tasks.first()?;
    let mut merged = first.clone();
    merged.stages = tasks.iter().flat_map(|t| t.stages.clone()).collect();
    let mut timings = TimingsReport::default();
    for t in tasks.iter().map(|t| &t.timings_ms) {
        timings.setup += t.setup;
        timings.candidates += t.candidates;
        timings.ik += t.ik;
        timings.transit += t.transit;
        timings.transfer += t.transfer;
        timings.retract += t.retract;
        timings.total += t.total;
    }
    merged.timings_ms = timings;
    merged.candidates = tasks.iter().map(|t| t.candidates).sum();
    merged.candidates_tried = tasks.iter().map(|t| t.candidates_tried).sum();
    merged.success = tasks.iter().all(|t| t.success);
    Some(merged)
}

/// The scene of `request` with its object, the chosen gripper on every arm.
pub fn request_scene(request: &PlanRequest) -> Result<ResolvedScene, String> {
    let mesh = request.mesh.to_mesh()?;
    let mut resolved = with_object(request.scene.resolve()?, mesh);
    if request.scene.takes_copies() && request.copies > 0 {
        resolved = with_copies(resolved, request.copies.min(MAX_OBJECTS - 1));
    }
    for robot in &mut resolved.scene.robots {
        robot.gripper = Some(request.gripper.name().to_owned());
    }
    Ok(resolved)
}

/// The core's task for `request` in `resolved`.
pub fn task_request(request: &PlanRequest, resolved: &ResolvedScene) -> TaskRequest {
    let goal = core_goal(&request.goal);
    TaskRequest {
        object: resolved
            .scene
            .objects
            .first()
            .map_or_else(String::new, |o| o.name.clone()),
        goal,
        robot: None,
        gripper: Some(request.gripper.name().to_owned()),
        mode: None,
    }
}

/// The task options of `request` (the CLI's defaults with its seed).
pub fn task_options(request: &PlanRequest) -> TaskOptions {
    let mut options = TaskOptions::default();
    options.pick_place.seed = request.seed;
    options
}

/// Generates the dataset of `mesh` for `gripper`, every mode of it (the planner searches them
/// all), in slices, reporting `progress(done, total)` after each (which returns false to stop).
/// `None` when stopped.
pub fn generate_dataset(
    mesh: &flexgrasp_core::mesh::TriangleMesh,
    gripper: &Gripper,
    object_name: &str,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<Option<(Dataset, usize)>, String> {
    let generators = (0..gripper.mode_count())
        .map(|mode| {
            let options = DatasetOptions {
                mode,
                ..DatasetOptions::default()
            };
            Generator::new(mesh, gripper, options).map_err(|error| error.to_string())
        })
        .collect::<Result<Vec<_>, _>>()?;
    let total: usize = generators.iter().map(Generator::pose_count).sum();
    let mut grasps = Vec::new();
    let mut done = 0;
    for generator in &generators {
        let count = generator.pose_count();
        let mut start = 0;
        while start < count {
            let end = (start + DATASET_SLICE).min(count);
            grasps.extend(generator.run(start..end, &mut |_| true));
            done += end - start;
            start = end;
            if !progress(done, total) {
                return Ok(None);
            }
        }
    }
    Ok(Some((
        Dataset::from_grasps(gripper.name(), object_name, grasps),
        total,
    )))
}

/// A sequence as `flexgrasp plan --object a,b --goal x,y --json` writes it (the page's export).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SequenceReport {
    /// Whether every task planned.
    pub success: bool,
    /// Why not.
    pub error: String,
    /// The failure's kind.
    pub error_kind: String,
    /// Each task planned.
    pub tasks: Vec<PlanOutcome>,
    /// Planning times summed over the tasks (ms).
    pub timings_ms: TimingsReport,
}

impl SequenceReport {
    /// The export of a sequence: `outcome` from [`merge_sequence`] (or the failure) and its
    /// `tasks`.
    pub fn new(outcome: &PlanOutcome, tasks: &[PlanOutcome]) -> Self {
        Self {
            success: outcome.success,
            error: outcome.error.clone(),
            error_kind: outcome.error_kind.clone(),
            tasks: tasks.to_vec(),
            timings_ms: outcome.timings_ms,
        }
    }
}

/// A finished plan job: the plan the page plays and, for a sequence, each task's report.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanJob {
    /// The plan (a sequence merged by [`merge_sequence`]).
    pub outcome: PlanOutcome,
    /// A sequence's tasks (empty otherwise).
    pub tasks: Vec<PlanOutcome>,
}

/// Runs a plan request with the core and returns the plan only (see [`run_job`]).
pub fn run_plan(
    request: &PlanRequest,
    clock: &dyn Fn() -> f64,
    stop: &dyn Fn() -> bool,
    progress: &mut dyn FnMut(Progress),
) -> PlanOutcome {
    run_job(request, clock, stop, progress).outcome
}

/// Runs a plan request with the core: `clock` in seconds, `stop` polled by the planners,
/// `progress` told where the job is. What is planned depends on the scene ([`job_kind`]).
pub fn run_job(
    request: &PlanRequest,
    clock: &dyn Fn() -> f64,
    stop: &dyn Fn() -> bool,
    progress: &mut dyn FnMut(Progress),
) -> PlanJob {
    let single = |outcome: PlanOutcome| PlanJob {
        outcome,
        tasks: Vec::new(),
    };
    let started = clock();
    let mut report = |stage: &str, fraction: Option<f64>| {
        progress(Progress {
            id: request.id,
            stage: stage.to_owned(),
            fraction,
            elapsed_ms: (clock() - started) * 1e3,
        });
    };
    report("scene", None);
    let algorithm = request.algorithm;
    let seed = request.seed;
    let resolved = match request_scene(request) {
        Ok(resolved) => resolved,
        Err(error) => return single(PlanOutcome::failed("scene", &error, algorithm.name(), seed)),
    };
    let kind = job_kind(request.scene, &resolved);
    if kind == JobKind::Handover && algorithm == AlgorithmKey::Dataset {
        return single(PlanOutcome::failed(
            "handover_dataset",
            "the handover plans with analytical grasps only",
            algorithm.name(),
            seed,
        ));
    }
    let task = task_request(request, &resolved);
    let mut options = task_options(request);
    let timeout = if request.timeout_secs.is_finite() && request.timeout_secs > 0.0 {
        request.timeout_secs
    } else {
        DEFAULT_TIMEOUT_SECS
    };
    // One dataset per distinct mesh moved (copies share their object's; the tower's cubes are
    // alike but cube 1 may be painted): `dataset_of[k]` is task k's.
    let targets = job_targets(request.scene, &resolved, &request.goal);
    let mut datasets: Vec<Dataset> = Vec::new();
    let mut dataset_of: Vec<usize> = Vec::new();
    if algorithm == AlgorithmKey::Dataset {
        let Some(gripper) = Gripper::builtin(request.gripper.name()) else {
            let failed = PlanOutcome::failed("gripper", "unknown gripper", algorithm.name(), seed);
            return single(failed);
        };
        let first_of_its_mesh = |k: usize| {
            let mesh = resolved.object_meshes.get(targets[k].0);
            !targets[..k]
                .iter()
                .any(|(earlier, _)| resolved.object_meshes.get(*earlier) == mesh)
        };
        let distinct = (0..targets.len()).filter(|&k| first_of_its_mesh(k)).count();
        let share = 1.0 / distinct.max(1) as f64;
        for (k, (object, _)) in targets.iter().enumerate() {
            let Some(mesh) = resolved.object_meshes.get(*object) else {
                let error = "the scene has no object";
                return single(PlanOutcome::failed("scene", error, algorithm.name(), seed));
            };
            let same = targets[..k]
                .iter()
                .position(|(earlier, _)| resolved.object_meshes.get(*earlier) == Some(mesh));
            if let Some(earlier) = same {
                dataset_of.push(dataset_of[earlier]);
                continue;
            }
            let done_before = datasets.len() as f64;
            report("dataset", Some(done_before * share));
            let made = generate_dataset(mesh, &gripper, &request.object_name, &mut |done, all| {
                let fraction = (done_before + done as f64 / all.max(1) as f64) * share;
                report("dataset", Some(fraction));
                !stop()
            });
            match made {
                Ok(Some((dataset, _))) => {
                    dataset_of.push(datasets.len());
                    datasets.push(dataset);
                }
                Ok(None) => {
                    let error = "planning was cancelled";
                    return single(PlanOutcome::failed(
                        "stopped",
                        error,
                        algorithm.name(),
                        seed,
                    ));
                }
                Err(error) => {
                    return single(PlanOutcome::failed(
                        "dataset",
                        &error,
                        algorithm.name(),
                        seed,
                    ));
                }
            }
        }
    }
    let task_datasets: Vec<&Dataset> = dataset_of.iter().map(|&i| &datasets[i]).collect();
    let algorithm_for = |k: usize| match task_datasets.get(k) {
        Some(dataset) => Algorithm::Dataset(dataset),
        None => Algorithm::Analytical,
    };
    // The core says which stage it reaches: candidates, ik, transit, transfer, retract.
    let progress_cell = std::cell::RefCell::new(&mut report);
    let stage_reached = |stage: &str| (progress_cell.borrow_mut())(stage, None);
    let budget = Budget::timed(timeout, &clock)
        .with_stop(&stop)
        .with_progress(&stage_reached);
    match kind {
        JobKind::Task => {
            let result = flexgrasp_core::task::plan_task(
                &resolved,
                &task,
                algorithm_for(0),
                &options,
                &budget,
            );
            single(PlanOutcome::from_result(
                result,
                &resolved,
                algorithm.name(),
                seed,
            ))
        }
        JobKind::Handover => {
            let result = flexgrasp_core::task::plan_handover_task(
                &resolved,
                &task.object,
                &task.goal,
                0,
                1,
                &options,
                &budget,
            );
            single(match result {
                Ok(plan) => PlanOutcome::from_handover(&plan, &resolved, seed),
                Err(e) => PlanOutcome::from_error(&e, algorithm.name(), seed),
            })
        }
        JobKind::Sequence => {
            if request.scene == SceneKey::BuildStructure {
                options.collision.filter.object_object = false;
            }
            let requests: Vec<TaskRequest> = targets
                .iter()
                .map(|(object, goal)| TaskRequest {
                    object: resolved.scene.objects[*object].name.clone(),
                    goal: core_goal(goal),
                    ..task.clone()
                })
                .collect();
            // Each task with its own object's dataset, or all analytical.
            let result = flexgrasp_core::task::plan_sequence_each(
                &resolved,
                &requests,
                &algorithm_for,
                &options,
                &budget,
            );
            let to_report = |p: &flexgrasp_core::task::TaskPlan| {
                PlanOutcome::from_plan(p, &resolved, algorithm.name(), seed)
            };
            match result {
                Ok(plans) => {
                    let tasks: Vec<PlanOutcome> = plans.iter().map(to_report).collect();
                    let outcome = merge_sequence(&tasks).unwrap_or_else(|| {
                        PlanOutcome::failed("scene", "nothing to plan", algorithm.name(), seed)
                    });
                    PlanJob { outcome, tasks }
                }
                Err(e) => PlanJob {
                    // The failed task's kind and counts, the sequence's message (which task).
                    outcome: PlanOutcome {
                        error: e.to_string(),
                        ..PlanOutcome::from_error(&e.error, algorithm.name(), seed)
                    },
                    tasks: e.planned.iter().map(to_report).collect(),
                },
            }
        }
    }
}

/// Runs a dataset request: the object's grasps for the gripper, as CSV.
pub fn run_dataset(
    request: &PlanRequest,
    clock: &dyn Fn() -> f64,
    stop: &dyn Fn() -> bool,
    progress: &mut dyn FnMut(Progress),
) -> DatasetOutcome {
    let started = clock();
    let failed = |error: String| DatasetOutcome {
        success: false,
        error,
        grasps: 0,
        poses: 0,
        csv: String::new(),
        time_ms: 0.0,
    };
    let mesh = match request.mesh.to_mesh() {
        Ok(mesh) => crate::scenes::standing(mesh),
        Err(error) => return failed(error),
    };
    let Some(gripper) = Gripper::builtin(request.gripper.name()) else {
        return failed("unknown gripper".to_owned());
    };
    let made = generate_dataset(&mesh, &gripper, &request.object_name, &mut |done, all| {
        progress(Progress {
            id: request.id,
            stage: "dataset".to_owned(),
            fraction: Some(done as f64 / all.max(1) as f64),
            elapsed_ms: (clock() - started) * 1e3,
        });
        !stop()
    });
    match made {
        // As the CLI: a dataset of no grasps is a failure that says so, not a CSV of a header.
        Ok(Some((dataset, poses))) if dataset.grasps.is_empty() => DatasetOutcome {
            poses,
            ..failed(format!(
                "no grasps: none of the {poses} poses closed on the object away from red faces with force closure (is it wider than the gripper's opening?)"
            ))
        },
        Ok(Some((dataset, poses))) => DatasetOutcome {
            success: true,
            error: String::new(),
            grasps: dataset.grasps.len(),
            poses,
            csv: dataset.to_csv(),
            time_ms: (clock() - started) * 1e3,
        },
        Ok(None) => failed("cancelled".to_owned()),
        Err(error) => failed(error),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::BUILTIN_FILES;

    /// The request the page makes for a built-in object of the list.
    pub(crate) fn request_for(scene: SceneKey, object: usize, seed: u64) -> PlanRequest {
        let loaded = BUILTIN_FILES[object].load().expect("loads");
        PlanRequest {
            id: 7,
            scene,
            object_name: BUILTIN_FILES[object].object.display_name().to_owned(),
            mesh: MeshData::from_mesh(&loaded.mesh),
            gripper: GripperKey::TwoFingerAdaptive,
            algorithm: AlgorithmKey::Analytical,
            goal: GoalChoice::Named("a".into()),
            seed,
            timeout_secs: 60.0,
            copies: 0,
        }
    }

    fn wall_clock() -> f64 {
        0.0
    }

    #[test]
    fn the_page_plans_the_simple_scene_like_the_core() {
        let request = request_for(SceneKey::Simple, 0, 0);
        let mut stages = Vec::new();
        let outcome = run_plan(&request, &wall_clock, &|| false, &mut |p| {
            stages.push(p.stage)
        });
        assert!(outcome.success, "{}", outcome.error);
        assert_eq!(outcome.stages.len(), 9);
        for stage in ["candidates", "ik", "transit", "transfer", "retract"] {
            assert!(stages.contains(&stage.to_owned()), "{stage}: {stages:?}");
        }
        // The same plan as calling the core directly.
        let resolved = SceneKey::Simple.resolve().expect("scene");
        let task = task_request(&request, &resolved);
        let budget = Budget::timed(60.0, &wall_clock);
        let direct = flexgrasp_core::task::plan_task(
            &resolved,
            &task,
            Algorithm::Analytical,
            &task_options(&request),
            &budget,
        );
        let direct =
            PlanOutcome::from_result(direct, &resolved, AlgorithmKey::Analytical.name(), 0);
        assert_eq!(outcome.stages, direct.stages);
        assert_eq!(outcome.grasp, direct.grasp);
    }

    #[test]
    fn failures_have_advice_a_user_can_act_on() {
        let outcome = PlanOutcome::failed(
            "all_forbidden",
            "no candidates",
            AlgorithmKey::Analytical.name(),
            0,
        );
        assert!(advice(&outcome, GripperKey::TwoFingerAdaptive).contains("erase some paint"));
        let outcome = PlanOutcome::failed("too_wide", "", AlgorithmKey::Analytical.name(), 0);
        assert!(advice(&outcome, GripperKey::TwoFingerAdaptive).contains("wider than"));
        let outcome =
            PlanOutcome::failed("goal_in_collision", "", AlgorithmKey::Analytical.name(), 0);
        assert!(advice(&outcome, GripperKey::TwoFingerAdaptive).contains("inside an obstacle"));
    }

    #[test]
    fn a_stop_signal_cancels_and_bad_meshes_fail_in_words() {
        let request = request_for(SceneKey::Simple, 0, 0);
        let outcome = run_plan(&request, &wall_clock, &|| true, &mut |_| {});
        assert!(!outcome.success);
        assert_eq!(outcome.error_kind, "stopped");
        let mut bad = request;
        bad.mesh.triangles.clear();
        let outcome = run_plan(&bad, &wall_clock, &|| false, &mut |_| {});
        assert_eq!(outcome.error_kind, "scene");
    }

    #[test]
    fn the_industry_line_plans_the_handover_like_the_core_and_refuses_datasets() {
        let resolved = SceneKey::IndustryLine.resolve().expect("scene");
        assert_eq!(
            job_kind(SceneKey::IndustryLine, &resolved),
            JobKind::Handover
        );
        let mut request = request_for(SceneKey::IndustryLine, 0, 1);
        request.mesh = MeshData::from_mesh(&resolved.object_meshes[0]);
        let job = run_job(&request, &wall_clock, &|| false, &mut |_| {});
        assert!(job.outcome.success, "{}", job.outcome.error);
        let direct = flexgrasp_core::task::plan_handover_task(
            &resolved,
            "bar",
            &Goal::Named("a".into()),
            0,
            1,
            &task_options(&request),
            &Budget::timed(60.0, &wall_clock),
        )
        .expect("the core plans it");
        let direct = PlanOutcome::from_handover(&direct, &resolved, 1);
        assert_eq!(job.outcome.stages, direct.stages);
        assert_eq!(job.outcome.taker_grasp, direct.taker_grasp);
        request.algorithm = AlgorithmKey::Dataset;
        let refused = run_plan(&request, &wall_clock, &|| false, &mut |_| {});
        assert_eq!(refused.error_kind, "handover_dataset");
        assert!(advice(&refused, request.gripper).contains("Analytical"));
    }

    #[test]
    fn build_structure_plans_the_tower_as_the_cli_does() {
        let resolved = SceneKey::BuildStructure.resolve().expect("scene");
        assert_eq!(
            job_kind(SceneKey::BuildStructure, &resolved),
            JobKind::Sequence
        );
        let request = request_for(SceneKey::BuildStructure, 0, 0);
        let targets = job_targets(SceneKey::BuildStructure, &resolved, &request.goal);
        let goals: Vec<String> = targets.iter().map(|(_, g)| g.label()).collect();
        assert_eq!(goals, ["a", "b", "c"]);
        let job = run_job(&request, &wall_clock, &|| false, &mut |_| {});
        assert!(job.outcome.success, "{}", job.outcome.error);
        assert_eq!(job.tasks.len(), 3);
        assert_eq!(job.outcome.stages.len(), 27);
        let held: Vec<Option<usize>> = job.outcome.stages.iter().map(|s| s.holding).collect();
        for (k, task) in held.chunks(9).enumerate() {
            assert!(
                task.iter().all(|h| h.is_none_or(|o| o == k)),
                "task {k}: {task:?}"
            );
        }
        // The same tasks as `flexgrasp plan --object cube1,cube2,cube3 --goal a,b,c --stack`.
        let mut options = task_options(&request);
        options.collision.filter.object_object = false;
        let requests: Vec<TaskRequest> = ["cube1", "cube2", "cube3"]
            .iter()
            .zip(["a", "b", "c"])
            .map(|(object, goal)| TaskRequest {
                object: (*object).to_owned(),
                goal: Goal::Named(goal.to_owned()),
                robot: None,
                gripper: Some(request.gripper.name().to_owned()),
                mode: None,
            })
            .collect();
        let page_scene = request_scene(&request).expect("scene");
        let direct = flexgrasp_core::task::plan_sequence(
            &page_scene,
            &requests,
            Algorithm::Analytical,
            &options,
            &Budget::timed(60.0, &wall_clock),
        )
        .expect("the core plans the tower");
        for (page, core) in job.tasks.iter().zip(&direct) {
            let core = PlanOutcome::from_plan(core, &page_scene, "analytical", 0);
            assert_eq!(page.stages, core.stages);
            assert_eq!(page.placed, core.placed);
        }
        let total: f64 = job.tasks.iter().map(|t| t.timings_ms.total).sum();
        assert!((job.outcome.timings_ms.total - total).abs() < 1e-9);
    }

    #[test]
    fn three_objects_on_a_table_go_to_the_goal_and_the_next_ones_in_turn() {
        // The cube on the simple table, and the bottle next to the wall.
        three_objects(request_for(SceneKey::Simple, 0, 0));
        three_objects(request_for(SceneKey::NearWall, 3, 0));
        // Copies are for the scenes with one object on a table only.
        let mut line = request_for(SceneKey::IndustryLine, 0, 0);
        line.copies = 2;
        assert_eq!(request_scene(&line).expect("scene").scene.objects.len(), 1);
    }

    fn three_objects(mut request: PlanRequest) {
        request.goal = GoalChoice::Named("b".into());
        request.copies = 2;
        let resolved = request_scene(&request).expect("scene");
        assert_eq!(resolved.scene.objects.len(), 3);
        assert_eq!(job_kind(request.scene, &resolved), JobKind::Sequence);
        let goals: Vec<String> = job_targets(request.scene, &resolved, &request.goal)
            .iter()
            .map(|(_, g)| g.label())
            .collect();
        assert_eq!(goals, ["b", "a", "c"]);
        let job = run_job(&request, &wall_clock, &|| false, &mut |_| {});
        assert!(job.outcome.success, "{}", job.outcome.error);
        assert_eq!(job.tasks.len(), 3);
        for (task, goal) in job.tasks.iter().zip(["b", "a", "c"]) {
            let placed = task.placed.expect("placed").position;
            let target = resolved.scene.goals[goal].position.as_dvec3();
            let error = (glam::DVec3::from_array(placed) - target).length();
            assert!(error < 0.01, "{error} m from {goal}");
        }
    }

    /// A dataset of no grasps (the first object, 20 times too large to grasp) is a failure that
    /// says so, as in the CLI, not a CSV of a header.
    #[test]
    fn a_dataset_of_no_grasps_fails_with_the_reason() {
        let mut request = request_for(SceneKey::Simple, 0, 0);
        let mesh = request.mesh.to_mesh().expect("mesh").scaled(20.0);
        request.mesh = MeshData::from_mesh(&mesh);
        let outcome = run_dataset(&request, &wall_clock, &|| false, &mut |_| {});
        assert!(!outcome.success);
        assert!(
            outcome.error.starts_with("no grasps: none of the "),
            "{}",
            outcome.error
        );
        assert!(outcome.poses > 0 && outcome.csv.is_empty());
    }

    /// The Robotiq's basic mode has no grasp of the cylinder from straight above, which the box
    /// needs; its pinch mode has. The dataset holds every mode, so the planner finds it.
    #[test]
    fn datasets_hold_every_mode_of_the_gripper() {
        let mut request = request_for(SceneKey::InBox, 1, 0);
        request.gripper = GripperKey::RobotiqThreeFinger;
        request.algorithm = AlgorithmKey::Dataset;
        let mut fractions = Vec::new();
        let job = run_job(&request, &wall_clock, &|| false, &mut |p| {
            if p.stage == "dataset" {
                fractions.push(p.fraction.unwrap_or(-1.0));
            }
        });
        assert!(job.outcome.success, "{}", job.outcome.error);
        assert_eq!(job.outcome.grasp.as_ref().map(|g| g.mode), Some(1));
        // A message before the generation, then one per slice of each mode's poses.
        let mesh = request.mesh.to_mesh().expect("mesh");
        let gripper = Gripper::builtin(request.gripper.name()).expect("gripper");
        assert_eq!(gripper.mode_count(), 2);
        let slices: usize = (0..2)
            .map(|mode| {
                let options = DatasetOptions {
                    mode,
                    ..DatasetOptions::default()
                };
                let generator = Generator::new(&mesh, &gripper, options).expect("generator");
                generator.pose_count().div_ceil(DATASET_SLICE)
            })
            .sum();
        assert_eq!(fractions.len(), 1 + slices);
        assert!(fractions.windows(2).all(|w| w[0] <= w[1]), "{fractions:?}");
        assert!((fractions.last().copied().unwrap_or(0.0) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn copies_share_one_dataset_and_plan_with_it() {
        let mut request = request_for(SceneKey::Simple, 0, 0);
        request.algorithm = AlgorithmKey::Dataset;
        request.copies = 1;
        let mut fractions = Vec::new();
        let job = run_job(&request, &wall_clock, &|| false, &mut |p| {
            if p.stage == "dataset" {
                fractions.push(p.fraction.unwrap_or(-1.0));
            }
        });
        assert!(job.outcome.success, "{}", job.outcome.error);
        assert_eq!(job.tasks.len(), 2);
        assert!(job.tasks.iter().all(|t| t.algorithm == "dataset"));
        // One generation (a message before it and one per slice), from 0 to the whole.
        let mesh = request.mesh.to_mesh().expect("mesh");
        let gripper = Gripper::builtin(request.gripper.name()).expect("gripper");
        let poses = Generator::new(&mesh, &gripper, DatasetOptions::default())
            .expect("generator")
            .pose_count();
        assert_eq!(fractions.len(), 1 + poses.div_ceil(DATASET_SLICE));
        assert!(fractions.windows(2).all(|w| w[0] <= w[1]), "{fractions:?}");
        assert!((fractions.last().copied().unwrap_or(0.0) - 1.0).abs() < 1e-9);
    }
}
