//! The planning job: the messages between the page and its planning worker, and running one job
//! with the core (the same code natively, in the page's tests and in the worker).
//!
//! A [`PlanRequest`] carries everything the worker needs (scene key, the user's painted mesh,
//! gripper, algorithm, goal, seed, time limit); the worker answers with [`WorkerReply`]s:
//! progress while it works, then the outcome. [`PlanOutcome`] is the core's `report::PlanReport`,
//! the type `flexgrasp plan --json` writes, so the page's export
//! is a file the CLI's readers understand. Not here: the worker's JavaScript glue
//! (`crate::worker`) and drawing.

use flexgrasp_core::dataset::{Dataset, DatasetOptions, Generator};
use flexgrasp_core::gripper::Gripper;
use flexgrasp_core::math::Pose;
use flexgrasp_core::planning::Budget;
use flexgrasp_core::scene::ResolvedScene;
use flexgrasp_core::task::{Algorithm, Goal, TaskOptions, TaskRequest};
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use crate::scenes::{AlgorithmKey, GoalChoice, GripperKey, MeshData, SceneKey, with_object};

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
        /// The plan, in the CLI's format.
        outcome: Box<PlanOutcome>,
    },
    /// A dataset finished.
    Dataset {
        /// The request's id.
        id: u32,
        /// The result.
        outcome: DatasetOutcome,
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

/// The scene of `request` with its object.
pub fn request_scene(request: &PlanRequest) -> Result<ResolvedScene, String> {
    let mesh = request.mesh.to_mesh()?;
    Ok(with_object(request.scene.resolve()?, mesh))
}

/// The core's task for `request` in `resolved`.
pub fn task_request(request: &PlanRequest, resolved: &ResolvedScene) -> TaskRequest {
    let goal = match &request.goal {
        GoalChoice::Named(name) => Goal::Named(name.clone()),
        GoalChoice::Custom(point) => Goal::Pose(Pose::new(
            Vec3::new(point[0] as f32, point[1] as f32, point[2] as f32),
            Quat::IDENTITY,
        )),
    };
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

/// Generates the dataset of `mesh` for `gripper` in slices, reporting `progress(done, total)`
/// after each (which returns false to stop). `None` when stopped.
pub fn generate_dataset(
    mesh: &flexgrasp_core::mesh::TriangleMesh,
    gripper: &Gripper,
    object_name: &str,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<Option<(Dataset, usize)>, String> {
    let generator = Generator::new(mesh, gripper, DatasetOptions::default())
        .map_err(|error| error.to_string())?;
    let total = generator.pose_count();
    let mut grasps = Vec::new();
    let mut start = 0;
    while start < total {
        let end = (start + DATASET_SLICE).min(total);
        grasps.extend(generator.run(start..end, &mut |_| true));
        start = end;
        if !progress(start, total) {
            return Ok(None);
        }
    }
    Ok(Some((
        Dataset::from_grasps(gripper.name(), object_name, grasps),
        total,
    )))
}

/// Runs a plan request with the core: `clock` in seconds, `stop` polled by the planners,
/// `progress` told where the job is.
pub fn run_plan(
    request: &PlanRequest,
    clock: &dyn Fn() -> f64,
    stop: &dyn Fn() -> bool,
    progress: &mut dyn FnMut(Progress),
) -> PlanOutcome {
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
        Err(error) => return PlanOutcome::failed("scene", &error, algorithm.name(), seed),
    };
    let task = task_request(request, &resolved);
    let options = task_options(request);
    let timeout = if request.timeout_secs.is_finite() && request.timeout_secs > 0.0 {
        request.timeout_secs
    } else {
        DEFAULT_TIMEOUT_SECS
    };
    let dataset = match algorithm {
        AlgorithmKey::Analytical => None,
        AlgorithmKey::Dataset => {
            let Some(gripper) = Gripper::builtin(request.gripper.name()) else {
                return PlanOutcome::failed("gripper", "unknown gripper", algorithm.name(), seed);
            };
            let Some(mesh) = resolved.object_meshes.first() else {
                return PlanOutcome::failed(
                    "scene",
                    "the scene has no object",
                    algorithm.name(),
                    seed,
                );
            };
            report("dataset", Some(0.0));
            let made = generate_dataset(mesh, &gripper, &request.object_name, &mut |done, all| {
                report("dataset", Some(done as f64 / all.max(1) as f64));
                !stop()
            });
            match made {
                Ok(Some((dataset, _))) => Some(dataset),
                Ok(None) => {
                    return PlanOutcome::failed(
                        "stopped",
                        "planning was cancelled",
                        algorithm.name(),
                        seed,
                    );
                }
                Err(error) => {
                    return PlanOutcome::failed("dataset", &error, algorithm.name(), seed);
                }
            }
        }
    };
    // The core says which stage it reaches: candidates, ik, transit, transfer, retract.
    let progress_cell = std::cell::RefCell::new(&mut report);
    let stage_reached = |stage: &str| (progress_cell.borrow_mut())(stage, None);
    let budget = Budget::timed(timeout, &clock)
        .with_stop(&stop)
        .with_progress(&stage_reached);
    let result = flexgrasp_core::task::plan_task(
        &resolved,
        &task,
        match &dataset {
            Some(dataset) => Algorithm::Dataset(dataset),
            None => Algorithm::Analytical,
        },
        &options,
        &budget,
    );
    PlanOutcome::from_result(result, &resolved, algorithm.name(), seed)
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
}
