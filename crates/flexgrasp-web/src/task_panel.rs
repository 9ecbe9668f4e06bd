//! The page's task panel state: the chosen scene, gripper, algorithm and goal, the planning
//! status, the plan and its playback (time, speed, play / pause), dataset generation, and what
//! the page reports about them. Platform-free; the [`crate::app::App`] owns one and the DOM glue
//! sends its commands to the worker.

use serde::Serialize;

use crate::planner::{DatasetOutcome, PlanOutcome, Progress, TimingsJson};
use crate::scene_view::{Frame, Playback, SceneView};
use crate::scenes::{AlgorithmKey, GoalChoice, GripperKey, SceneKey};

/// Where the task is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Nothing planned (or cancelled).
    #[default]
    Idle,
    /// The worker is planning.
    Planning,
    /// A plan is being played back (or paused).
    Executing,
    /// The playback reached its end.
    Done,
    /// Planning failed (the alert says why).
    Error,
}

/// What the view shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ViewMode {
    /// The object alone, for painting.
    #[default]
    Object,
    /// The task scene with the robots.
    Scene,
}

/// The grasp as `state().plan.grasp` reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GraspSummary {
    /// The faces the fingers touch.
    pub faces: Vec<usize>,
    /// Contact points in the object frame (m).
    pub contacts: Vec<[f64; 3]>,
    /// Ferrari–Canny epsilon.
    pub quality: f64,
}

/// The plan as `state().plan` reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanSummary {
    /// Whether a plan was found.
    pub success: bool,
    /// Why not, in words a user acts on (empty on success).
    pub error: String,
    /// Planning times (ms).
    pub timings_ms: TimingsJson,
    /// The grasp, on success (the giver's in a handover, the first task's in a sequence).
    pub grasp: Option<GraspSummary>,
    /// Stages planned (every robot's and task's).
    pub stages: usize,
    /// Tasks planned: several for a sequence, else 1 (0 on failure).
    pub tasks: usize,
}

/// More about the task for tests: `info().task`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskInfo {
    /// What the view shows.
    pub view: ViewMode,
    /// The last progress message of the running job.
    pub progress: Option<Progress>,
    /// Playback position (s).
    pub time_secs: f64,
    /// Playback length (s).
    pub duration_secs: f64,
    /// Playback speed (1 = the robot's velocity limits).
    pub speed: f64,
    /// Whether the playback runs.
    pub playing: bool,
    /// The stage playing.
    pub stage: Option<String>,
    /// Where the object is now (m, world).
    pub object_position_m: [f64; 3],
    /// Where the chosen goal is (m, world).
    pub goal_position_m: Option<[f32; 3]>,
    /// Where every scene object is now (m, world; the first is the page's object).
    pub objects_m: Vec<[f64; 3]>,
    /// Per scene object: where "Plan" takes it (m, world), `null` for one it leaves.
    pub object_goals_m: Vec<Option<[f32; 3]>>,
    /// Per scene object: the robot (index in the scene) holding it now, if any.
    pub held_by: Vec<Option<usize>>,
    /// Each robot's joint values now (rad).
    pub robot_joints: Vec<Vec<f64>>,
    /// The "Objects" count (the page's object and its copies; 1 where copies do not apply).
    pub object_count: usize,
    /// Whether a dataset is being generated.
    pub dataset_running: bool,
    /// The last dataset: grasps found and poses tested.
    pub dataset: Option<(usize, usize)>,
    /// Candidates found and tried by the last plan.
    pub candidates: (usize, usize),
    /// The scenes the page can plan in.
    pub available_scenes: Vec<SceneKey>,
}

/// The task panel. See the module documentation.
#[derive(Debug, Default)]
pub struct TaskPanel {
    pub(crate) scene: SceneKey,
    pub(crate) gripper: GripperKey,
    pub(crate) algorithm: AlgorithmKey,
    pub(crate) goal: GoalChoice,
    pub(crate) status: Status,
    pub(crate) view_mode: ViewMode,
    pub(crate) view: Option<SceneView>,
    pub(crate) outcome: Option<PlanOutcome>,
    /// A sequence's tasks, each as the CLI reports it (empty otherwise).
    pub(crate) tasks: Vec<PlanOutcome>,
    pub(crate) advice: String,
    pub(crate) playback: Option<Playback>,
    pub(crate) time_secs: f64,
    pub(crate) playing: bool,
    pub(crate) speed: f64,
    pub(crate) progress: Option<Progress>,
    pub(crate) next_id: u32,
    /// The job the worker runs (its request id), if any.
    pub(crate) running: Option<(u32, Job)>,
    pub(crate) last_tick_ms: Option<f64>,
    pub(crate) dataset: Option<DatasetOutcome>,
    /// A CSV ready to be saved by the page (taken once).
    pub(crate) dataset_download: Option<String>,
    pub(crate) seed: u64,
    /// Copies of the object placed besides it ("Objects" − 1).
    pub(crate) copies: usize,
}

/// What the worker is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Job {
    /// Planning.
    Plan,
    /// Generating a dataset.
    Dataset,
}

impl TaskPanel {
    /// The current frame of the scene (rest, or the playback's).
    pub fn frame(&self) -> Option<Frame> {
        let view = self.view.as_ref()?;
        Some(match &self.playback {
            Some(playback) => playback.frame(view, self.time_secs),
            None => view.rest_frame(),
        })
    }

    /// Advances the playback to `now_ms` (the page's clock); returns whether anything moved.
    pub fn tick(&mut self, now_ms: f64) -> bool {
        let last = self.last_tick_ms.replace(now_ms);
        if !self.playing {
            return false;
        }
        let Some(playback) = &self.playback else {
            self.playing = false;
            return false;
        };
        // A long gap (a hidden tab) does not jump the playback.
        let dt = last.map_or(0.0, |last| ((now_ms - last) / 1000.0).clamp(0.0, 0.1));
        self.time_secs = (self.time_secs + dt * self.speed).min(playback.duration_secs());
        if self.time_secs >= playback.duration_secs() {
            self.playing = false;
            self.status = Status::Done;
        }
        true
    }

    /// The plan's summary for `state()`.
    pub fn summary(&self) -> Option<PlanSummary> {
        let outcome = self.outcome.as_ref()?;
        Some(PlanSummary {
            success: outcome.success,
            error: if outcome.success {
                String::new()
            } else {
                self.advice.clone()
            },
            timings_ms: outcome.timings_ms,
            grasp: outcome.grasp.as_ref().map(|g| GraspSummary {
                faces: g.faces.clone(),
                contacts: g.contacts.clone(),
                quality: g.quality,
            }),
            stages: outcome.stages.len(),
            tasks: if self.tasks.is_empty() {
                usize::from(outcome.success)
            } else {
                self.tasks.len()
            },
        })
    }

    /// The playback's progress text, e.g. `transfer — 3.2 / 8.1 s`.
    pub fn playback_text(&self) -> String {
        let Some(playback) = &self.playback else {
            return String::new();
        };
        let stage = self
            .frame()
            .and_then(|f| f.stage)
            .and_then(|i| self.outcome.as_ref()?.stages.get(i))
            .map_or("", |s| s.name.as_str());
        format!(
            "{stage} — {:.1} / {:.1} s",
            self.time_secs,
            playback.duration_secs()
        )
    }

    /// The progress line of the running job.
    pub fn progress_text(&self) -> String {
        let Some((_, job)) = self.running else {
            return String::new();
        };
        let Some(progress) = &self.progress else {
            return match job {
                Job::Plan => "Starting the planner…".to_owned(),
                Job::Dataset => "Starting the dataset generator…".to_owned(),
            };
        };
        let seconds = progress.elapsed_ms / 1000.0;
        match progress.stage.as_str() {
            "scene" => "Preparing the scene…".to_owned(),
            "dataset" => format!(
                "Generating the dataset… {:.0} % ({seconds:.1} s)",
                100.0 * progress.fraction.unwrap_or(0.0)
            ),
            "candidates" => format!("Finding grasp candidates… ({seconds:.1} s)"),
            "ik" => format!("Solving inverse kinematics for the grasp… ({seconds:.1} s)"),
            "transit" => format!("Planning the transit to the object… ({seconds:.1} s)"),
            "transfer" => format!("Planning the transfer to the goal… ({seconds:.1} s)"),
            "retract" => format!("Planning the retract to home… ({seconds:.1} s)"),
            other => format!("{other}… ({seconds:.1} s)"),
        }
    }
}
