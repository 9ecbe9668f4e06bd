//! The pick-and-place task (thesis chapters 4–5): [`plan_task`] takes a scene, an object, a goal,
//! a gripper and an algorithm and returns everything a viewer needs to play the task back: the
//! chosen grasp (contacts, faces, width, quality, TCP pose), the stages' joint paths with the
//! finger values, and per-stage timings.
//!
//! **Analytical** (thesis 4.3): the grasp candidates of [`crate::grasp`], best first; each
//! candidate's TCP poses (rotations about the contact line for pairs), approaches from below the
//! horizontal dropped (they would come through the support), the closing model run on the object
//! (no pad over a red face), then the stage planner. **Dataset** (thesis 4.2): the stored grasps,
//! ordered by their clearance from the scene's obstacles, tried in order. The first grasp whose
//! whole task plans wins; a grasp failing at IK or at a stage makes way for the next, within the
//! budget. Grasps are tried by approach class first — from straight above (within 20° of
//! vertical), from above (within 45°), then tilted down, then sideways — and in the algorithm's
//! order within a class. Errors say what
//! failed and how often, so a user knows what to change.

use std::collections::BTreeMap;

use glam::{DAffine3, DVec3};
use thiserror::Error;

use crate::collision::{CollisionError, CollisionOptions, CollisionRobot, CollisionWorld};
use crate::dataset::Dataset;
use crate::grasp::pose::{TcpPose, contact_of_finger, off_contact, pad_reach_m, tcp_poses, verify};
use crate::grasp::{
    Contact, GraspError, GraspMesh, GraspOptions, LazyRanking, RankedHeap, find_candidates,
    geometric_candidates, telling_error,
};
use crate::gripper::{GraspObject, Gripper};
use crate::math::Pose;
use crate::planning::pick_place::{
    PickPlace, PickPlaceError, PickPlaceOptions, Stage, StageFailure, placement_turns,
    plan_pick_place,
};
use crate::planning::{Budget, Exhausted, PlanError};
use crate::robot::{affine_from_pose, pose_from_affine};
use crate::scene::ResolvedScene;

/// Which grasp planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Algorithm<'a> {
    /// Face pairs / triples of the mesh.
    Analytical,
    /// Precomputed grasps.
    Dataset(&'a Dataset),
}

/// Where the object goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Goal {
    /// One of the scene's named goals.
    Named(String),
    /// A pose (`world_from_object`), e.g. a point clicked on the table.
    Pose(Pose),
}

/// What to do.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskRequest {
    /// The object's name in the scene.
    pub object: String,
    /// Where it goes.
    pub goal: Goal,
    /// The robot's name (default: the first).
    pub robot: Option<String>,
    /// A built-in gripper replacing the robot's (default: the robot's own).
    pub gripper: Option<String>,
    /// The gripper mode (default: every mode in turn).
    pub mode: Option<usize>,
}

/// Settings of a task.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskOptions {
    /// Collision settings.
    pub collision: CollisionOptions,
    /// Candidate search settings (default: by the mode's finger count, every candidate kept).
    pub grasp: Option<GraspOptions>,
    /// Rotations tried about a pair's contact line.
    pub rotation_steps: usize,
    /// Most grasps tried (TCP poses that pass the closing check) before giving up.
    pub max_tries: usize,
    /// Stage planner settings (its seed is the task's seed).
    pub pick_place: PickPlaceOptions,
    /// The largest upward component of the approach direction (an approach with a larger one
    /// comes from below the object and is dropped).
    pub max_approach_rise: f64,
    /// Analytical grasps are also tried with the TCP pulled back along the approach by these
    /// distances (m; 0 first): the pads still press on the contacts' faces (within
    /// `grasp::pose::CONTACT_PLANE_TOLERANCE_M` of their planes, or the grasp is measured), the
    /// finger tips stay clear of what lies beyond them (a bulb's glass under its cap).
    pub depth_offsets_m: Vec<f64>,
}

impl Default for TaskOptions {
    fn default() -> Self {
        Self {
            collision: CollisionOptions::default(),
            grasp: None,
            rotation_steps: 8,
            max_tries: 60,
            pick_place: PickPlaceOptions {
                ik_restarts: 6,
                ..PickPlaceOptions::default()
            },
            max_approach_rise: 0.2,
            depth_offsets_m: vec![0.0, 0.008, 0.016],
        }
    }
}

/// The grasp a plan uses.
#[derive(Debug, Clone, PartialEq)]
pub struct ChosenGrasp {
    /// Contact points in the object's frame (m), one per finger in the mode's finger order. A
    /// candidate's quality is of its contacts in its own order, to which a triple's polyhedral
    /// friction cones are oriented: in the fingers' order their epsilon can differ by about 1 %.
    pub contacts: Vec<DVec3>,
    /// Outward normals there.
    pub normals: Vec<DVec3>,
    /// The faces the fingers touch.
    pub faces: Vec<usize>,
    /// Opening between the contacts (m).
    pub width_m: f64,
    /// Ferrari–Canny epsilon.
    pub quality: f64,
    /// Whether the contacts are force closure.
    pub force_closure: bool,
    /// The gripper mode.
    pub mode: usize,
    /// Finger travels at contact (m from open).
    pub travels: Vec<f64>,
    /// The TCP in the object frame.
    pub object_from_tcp: DAffine3,
    /// The TCP in the world at the grasp.
    pub world_from_tcp: DAffine3,
}

/// Time spent per part of the task (s, by the budget's clock).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TaskTimings {
    /// Setting up: the arms' and the scene's collision shapes (the object's convex hull and
    /// triangle hierarchy among them).
    pub setup_secs: f64,
    /// Candidate search (analytical: the object's grasp hierarchy, the candidates, their TCP
    /// poses as they are tried) or dataset ordering.
    pub candidates_secs: f64,
    /// Inverse kinematics: failed grasps' attempts and the chosen one's grasp, pre-grasp and
    /// placement configurations.
    pub ik_secs: f64,
    /// Transit, approach and close.
    pub transit_secs: f64,
    /// Lift, transfer and descend.
    pub transfer_secs: f64,
    /// Release, retreat and retract.
    pub retract_secs: f64,
    /// Everything.
    pub total_secs: f64,
}

/// A planned task.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskPlan {
    /// The robot's name.
    pub robot: String,
    /// The object's index in the scene.
    pub object: usize,
    /// The grasp used.
    pub grasp: ChosenGrasp,
    /// The stages, in order.
    pub stages: Vec<Stage>,
    /// Where the object ends (`world_from_object`).
    pub world_from_object_placed: DAffine3,
    /// Timings.
    pub timings: TaskTimings,
    /// Candidates found (analytical) or grasps in the dataset.
    pub candidates: usize,
    /// Grasps tried (TCP poses that reached the stage planner), the chosen one included.
    pub candidates_tried: usize,
}

/// Why a task could not be planned.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TaskError {
    /// No object of that name.
    #[error("no object '{name}' in the scene (it has: {known})")]
    UnknownObject {
        /// The name asked for.
        name: String,
        /// The scene's objects.
        known: String,
    },
    /// No goal of that name.
    #[error("no goal '{name}' in the scene (it has: {known})")]
    UnknownGoal {
        /// The name asked for.
        name: String,
        /// The scene's goals.
        known: String,
    },
    /// The scene has no robot at all.
    #[error(
        "the scene has no robot: add one to its \"robots\" (e.g. {{\"name\": \"iiwa\", \"model\": \"iiwa14\", \"gripper\": \"two_finger_adaptive\"}})"
    )]
    NoRobots,
    /// No robot of that name.
    #[error("no robot '{name}' in the scene")]
    UnknownRobot {
        /// The name asked for.
        name: String,
    },
    /// No such built-in gripper, or the robot has none.
    #[error("gripper: {0}")]
    Gripper(String),
    /// The collision world could not be built.
    #[error(transparent)]
    World(#[from] CollisionError),
    /// The arm collides with the scene (or itself) at its home configuration, where every
    /// task starts and ends: a base inside the table, say.
    #[error(
        "robot '{robot}' collides at its home configuration ({collision}); move its base or change its home"
    )]
    HomeInCollision {
        /// The robot.
        robot: String,
        /// What collides, in words.
        collision: String,
    },
    /// At the goal the object would be inside an obstacle (deeper than
    /// [`GOAL_SINK_TOLERANCE_M`]).
    #[error(
        "at {goal} the object would be {:.1} mm inside '{obstacle}': the goal places the object's own frame, so raise the goal (or move the mesh's origin to its base)",
        depth_m * 1e3
    )]
    GoalInCollision {
        /// The goal, in words.
        goal: String,
        /// The obstacle.
        obstacle: String,
        /// How deep (m).
        depth_m: f64,
    },
    /// The candidate search found nothing.
    #[error(transparent)]
    NoCandidates(GraspError),
    /// The dataset is empty or for another gripper.
    #[error("the dataset has no grasps for this gripper and mode ({0})")]
    EmptyDataset(String),
    /// A grasp of the dataset does not fit the gripper or the object.
    #[error(transparent)]
    BadDataset(crate::dataset::DatasetError),
    /// Every grasp was tried and failed.
    #[error(
        "no grasp could be executed: {tried} tried ({beyond_reach} beyond the arm's reach, {beyond_reach_at_placement} of them only at the placement; {closing} did not close on the object, came near a red face or lacked force closure, {below} approached from below, {ik} had no collision-free arm configuration{stages}); last: {last}"
    )]
    AllFailed {
        /// Candidates found (analytical) or grasps in the dataset, as a plan's
        /// [`TaskPlan::candidates`] (grasp pairs in a handover).
        candidates: usize,
        /// Grasps (TCP poses) considered.
        tried: usize,
        /// Dropped because the arm's wrist could not get there, at the grasp or the placement.
        beyond_reach: usize,
        /// Of those, the ones the arm could grasp but not place (in any turn about the vertical).
        beyond_reach_at_placement: usize,
        /// Failing the closing model, touching red faces, or, measured when closed (a dataset's
        /// grasp, or a candidate's whose pads stopped off its contacts), without force closure.
        closing: usize,
        /// Approaching from below.
        below: usize,
        /// Failing IK (no free configuration at the grasp or pre-grasp).
        ik: usize,
        /// ", N failed at `<stage>`" per stage.
        stages: String,
        /// The last failure, in words.
        last: String,
    },
    /// The budget ended first.
    #[error("planning timed out after {tried} grasps during {stage} (time limit {timeout_secs} s)")]
    TimedOut {
        /// Candidates found by then, as [`TaskError::AllFailed`]'s (0 before the search ended).
        candidates: usize,
        /// Grasps tried.
        tried: usize,
        /// Where it was.
        stage: &'static str,
        /// The limit.
        timeout_secs: f64,
    },
    /// The stop signal was raised.
    #[error("planning was cancelled after {tried} grasps")]
    Stopped {
        /// Candidates found by then, as [`TaskError::AllFailed`]'s (0 before the search ended).
        candidates: usize,
        /// Grasps tried.
        tried: usize,
    },
}

impl TaskError {
    /// How many candidates there were (see [`TaskPlan::candidates`]) when every grasp failed
    /// ([`TaskError::AllFailed`]) or the budget ended while grasps were tried
    /// ([`TaskError::TimedOut`], [`TaskError::Stopped`]); 0 for the other failures.
    pub fn candidates(&self) -> usize {
        match self {
            TaskError::AllFailed { candidates, .. }
            | TaskError::TimedOut { candidates, .. }
            | TaskError::Stopped { candidates, .. } => *candidates,
            _ => 0,
        }
    }

    /// How many grasps reached the stage planner before the failure (the `candidates_tried` of
    /// a plan): for [`TaskError::AllFailed`] those considered less the ones dropped before it
    /// (beyond reach, not closing, from below); 0 for failures before any grasp was tried.
    pub fn grasps_tried(&self) -> usize {
        match self {
            TaskError::AllFailed {
                tried,
                beyond_reach,
                closing,
                below,
                ..
            } => tried.saturating_sub(beyond_reach + closing + below),
            TaskError::TimedOut { tried, .. } | TaskError::Stopped { tried, .. } => *tried,
            _ => 0,
        }
    }

    /// A short machine-readable kind.
    pub fn kind(&self) -> &'static str {
        match self {
            TaskError::UnknownObject { .. } => "unknown_object",
            TaskError::UnknownGoal { .. } => "unknown_goal",
            TaskError::UnknownRobot { .. } | TaskError::NoRobots => "unknown_robot",
            TaskError::Gripper(_) => "gripper",
            TaskError::World(_) => "world",
            TaskError::HomeInCollision { .. } => "home_in_collision",
            TaskError::GoalInCollision { .. } => "goal_in_collision",
            TaskError::NoCandidates(GraspError::AllForbidden { .. }) => "all_forbidden",
            TaskError::NoCandidates(GraspError::AllFacesForbidden { .. }) => "all_forbidden",
            TaskError::NoCandidates(GraspError::WiderThanOpening { .. }) => "too_wide",
            TaskError::NoCandidates(_) => "no_candidates",
            TaskError::EmptyDataset(_) => "empty_dataset",
            TaskError::BadDataset(_) => "bad_dataset",
            TaskError::AllFailed { .. } => "all_failed",
            TaskError::TimedOut { .. } => "timed_out",
            TaskError::Stopped { .. } => "stopped",
        }
    }
}

/// A grasp to try: its TCP pose in the object frame and, once closed, the closure's data.
#[derive(Clone)]
struct Attempt {
    object_from_tcp: DAffine3,
    /// For a candidate's pose, which of its contacts each finger is put on
    /// (`TcpPose::finger_contacts`); empty for a dataset's grasp.
    finger_contacts: Vec<usize>,
    mode: usize,
    travels: Vec<f64>,
    contacts: Vec<DVec3>,
    normals: Vec<DVec3>,
    faces: Vec<usize>,
    width_m: f64,
    quality: f64,
    force_closure: bool,
    /// Whether the contacts, width and quality are measured at the closure rather than taken
    /// as given: a dataset's grasp (a CSV stores no contacts, and a file may be edited or made
    /// for another object), or a candidate's whose pads stopped off its contacts
    /// ([`take_closure`]).
    measure: bool,
}

impl Attempt {
    /// `candidate` at `object_from_tcp` in `mode`, not closed yet: its contacts and scores.
    fn of_candidate(
        candidate: &crate::grasp::GraspCandidate,
        object_from_tcp: DAffine3,
        mode: usize,
    ) -> Self {
        Self {
            contacts: candidate.contacts.clone(),
            normals: candidate.normals.clone(),
            faces: candidate.faces.clone(),
            width_m: candidate.width_m,
            quality: candidate.quality,
            force_closure: candidate.force_closure,
            ..Attempt::unclosed(object_from_tcp, mode)
        }
    }

    /// A grasp at `object_from_tcp` in `mode` not closed yet: no travels, contacts or scores.
    fn unclosed(object_from_tcp: DAffine3, mode: usize) -> Self {
        Self {
            object_from_tcp,
            finger_contacts: Vec::new(),
            mode,
            travels: Vec::new(),
            contacts: Vec::new(),
            normals: Vec::new(),
            faces: Vec::new(),
            width_m: 0.0,
            quality: 0.0,
            force_closure: false,
            measure: false,
        }
    }
}

/// Plans `request` in `resolved` (see the module documentation).
pub fn plan_task(
    resolved: &ResolvedScene,
    request: &TaskRequest,
    algorithm: Algorithm<'_>,
    options: &TaskOptions,
    budget: &Budget<'_>,
) -> Result<TaskPlan, TaskError> {
    let started = budget.elapsed_secs();
    budget.report("candidates");
    let scene = &resolved.scene;
    let object = scene
        .object_index(&request.object)
        .ok_or_else(|| TaskError::UnknownObject {
            name: request.object.clone(),
            known: names(scene.objects.iter().map(|o| o.name.as_str())),
        })?;
    let world_from_object_place = match &request.goal {
        Goal::Named(name) => {
            affine_from_pose(
                scene
                    .goals
                    .get(name)
                    .ok_or_else(|| TaskError::UnknownGoal {
                        name: name.clone(),
                        known: names(scene.goals.keys().map(String::as_str)),
                    })?,
            )
        }
        Goal::Pose(pose) => affine_from_pose(pose),
    };
    let active = match &request.robot {
        None => 0,
        Some(name) => scene
            .robots
            .iter()
            .position(|r| &r.name == name)
            .ok_or_else(|| TaskError::UnknownRobot { name: name.clone() })?,
    };
    if scene.robots.is_empty() {
        return Err(TaskError::NoRobots);
    }
    let mut robots = (0..scene.robots.len())
        .map(|i| CollisionRobot::from_resolved(resolved, i))
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(name) = &request.gripper {
        let gripper = Gripper::builtin(name)
            .ok_or_else(|| TaskError::Gripper(format!("no built-in gripper '{name}'")))?;
        robots[active].gripper = Some(gripper);
    }
    let gripper = robots[active].gripper.clone().ok_or_else(|| {
        TaskError::Gripper(format!("robot '{}' has no gripper", robots[active].name))
    })?;
    let robot_name = robots[active].name.clone();
    let home = robots[active].model.home().to_vec();
    let world = CollisionWorld::new(resolved, robots, active, options.collision)?;
    // Every grasp would fail at IK or at the transit's start otherwise, blamed on the grasp.
    let at_home = world.check(&home);
    if !at_home.is_free() {
        return Err(TaskError::HomeInCollision {
            robot: robot_name,
            collision: at_home.to_string(),
        });
    }
    // A goal that sinks the object into the table (a mesh whose origin is at its centre, put
    // at a goal on the table top) would be planned as a placement through it.
    if let Some((obstacle, depth_m)) =
        world.sunk_into(object, &world_from_object_place, GOAL_SINK_TOLERANCE_M)
    {
        return Err(TaskError::GoalInCollision {
            goal: match &request.goal {
                Goal::Named(name) => format!("goal '{name}'"),
                Goal::Pose(_) => "the goal pose".to_owned(),
            },
            obstacle,
            depth_m,
        });
    }
    let setup_secs = budget.elapsed_secs() - started;
    let world_from_object = affine_from_pose(&scene.objects[object].pose);
    let mesh = &resolved.object_meshes[object];
    let grasp_mesh = GraspMesh::new(mesh).map_err(TaskError::NoCandidates)?;
    let shared = world
        .object_trimesh(object)
        .and_then(|trimesh| GraspObject::with_trimesh(mesh, trimesh));
    let grasp_object = shared
        .map_or_else(|| GraspObject::new(mesh), Ok)
        .map_err(|e| TaskError::NoCandidates(GraspError::BadMesh(e.to_string())))?;
    let approach_axis = gripper.approach_axis();
    let forbidden = forbidden_mesh(mesh);
    let modes: Vec<usize> = match request.mode {
        Some(m) => vec![m],
        None => (0..gripper.mode_count()).collect(),
    };

    // Candidates: the analytical ones of every mode (geometric, scored as the search needs
    // them, see below), or the dataset's grasps in their order.
    let mode_options = |mode: usize| {
        let fingers = gripper
            .spec()
            .modes
            .get(mode)
            .map_or(2, |m| m.fingers.len());
        options.grasp.unwrap_or_else(|| GraspOptions {
            // Every candidate: the best by quality are not always the ones the arm can reach
            // (a sphere's best triples lie in tilted planes).
            max_candidates: None,
            ..GraspOptions::for_fingers(fingers)
        })
    };
    let mut found: Vec<(usize, crate::grasp::GraspCandidate)> = Vec::new();
    let mut stored: Vec<Option<Attempt>> = Vec::new();
    let mut candidates;
    let mut closing = 0usize;
    match algorithm {
        Algorithm::Analytical => {
            let mut first_error = None;
            for &mode in &modes {
                let grasp_options = mode_options(mode);
                // A limit asks for the best few of each mode: those are scored here.
                let result = if grasp_options.max_candidates.is_some() {
                    find_candidates(&grasp_mesh, &gripper, mode, &grasp_options)
                        .map(|c| c.candidates)
                } else {
                    geometric_candidates(&grasp_mesh, &gripper, mode, &grasp_options)
                };
                match result {
                    Ok(c) => found.extend(c.into_iter().map(|c| (mode, c))),
                    Err(e) => first_error = Some(telling_error(first_error.take(), e)),
                }
            }
            if found.is_empty() {
                return Err(TaskError::NoCandidates(
                    first_error.unwrap_or(GraspError::BadMesh("the gripper has no modes".into())),
                ));
            }
            candidates = found.len();
        }
        Algorithm::Dataset(dataset) => {
            dataset
                .check_for(mesh, &gripper)
                .map_err(TaskError::BadDataset)?;
            let mut grasps: Vec<(f64, Attempt)> = dataset
                .grasps
                .iter()
                .filter(|g| modes.contains(&g.mode))
                .map(|g| {
                    let object_from_tcp = g.object_from_tcp();
                    let world_from_tcp = world_from_object * object_from_tcp;
                    let approach = world_from_tcp.transform_vector3(approach_axis);
                    // Clearance of the TCP and of the pre-grasp point behind it.
                    let pre = world_from_tcp.translation
                        - options.pick_place.approach_m * approach.normalize_or_zero();
                    let clearance = world
                        .clearance_m(world_from_tcp.translation, Some(object))
                        .min(world.clearance_m(pre, Some(object)));
                    (
                        clearance,
                        // Closed again when tried: the file's travels, contacts and scores
                        // are measured then, not trusted (its quality only orders the ties of
                        // clearance until then).
                        Attempt {
                            measure: true,
                            quality: g.quality,
                            ..Attempt::unclosed(object_from_tcp, g.mode)
                        },
                    )
                })
                .collect();
            if grasps.is_empty() {
                return Err(TaskError::EmptyDataset(format!(
                    "{} grasps for gripper '{}'",
                    dataset.grasps.len(),
                    dataset.gripper
                )));
            }
            // Most clearance first (thesis 4.2.2), then quality.
            grasps.sort_by(|a, b| {
                b.0.total_cmp(&a.0)
                    .then(b.1.quality.total_cmp(&a.1.quality))
            });
            candidates = grasps.len();
            stored = grasps.into_iter().map(|(_, a)| Some(a)).collect();
        }
    }
    // Approach classes first (from above within 20°, within 45°, then tilted down, then the
    // rest), the algorithm's order (quality, or clearance) within each: top-down grasps reach
    // the table from the most arm configurations and fit between walls (in a box the last link
    // must be vertical), and an unreachable grasp costs a full IK search.
    let class_of = |world_from_tcp: &DAffine3| -> u8 {
        let z = world_from_tcp
            .transform_vector3(approach_axis)
            .normalize_or_zero()
            .z;
        if z < -0.94 {
            0
        } else if z < -0.7 {
            1
        } else if z < -0.2 {
            2
        } else {
            3
        }
    };
    // Reach: the arm's wrist point (the origin of the second-last moving joint's link) must be
    // within the shoulder-to-wrist length of the shoulder (the second moving joint's origin);
    // grasps beyond it are dropped without IK, those near the limit tried last.
    // The same for the placement: the held object must be set down (and carried to above its
    // place) with this grasp, in one of the turns about the vertical the planner may try.
    let reach = Reach::of(&world, &gripper);
    let placements = Placements::of(&world_from_object_place, &options.pick_place);
    // A grasp near the reach limit is tried after the others of every class; one beyond it, or
    // with which the object cannot be set down in any turn the planner may try, is dropped (the
    // placement is checked when the grasp's turn comes). The order goes by the grasp's reach
    // alone: putting grasps near the limit at the placement last as well lost 4 of 48 scene ×
    // goal × gripper cases of a sweep (they place fine; the grasps left first failed at the
    // grasp's IK).
    let placeable = |object_from_tcp: &DAffine3| {
        reach.placement_ratio(&placements, object_from_tcp, 1.0) <= 1.0
    };
    // One source's attempts (a candidate's TCP poses, or one stored grasp) within reach at the
    // grasp, with their order keys.
    let add = |object_from_tcp: DAffine3, finger_contacts: &[usize], made: &mut Made| {
        let world_from_tcp = world_from_object * object_from_tcp;
        let pick = reach.ratio(&world_from_tcp);
        if pick > 1.0 {
            made.beyond_reach += 1;
        } else {
            let key = u8::from(pick > 0.9) * CLASSES + class_of(&world_from_tcp);
            made.poses.push((key, object_from_tcp, true));
            made.finger_contacts.push(finger_contacts.to_vec());
        }
    };
    let make_candidate = |mode: usize, candidate: &crate::grasp::GraspCandidate| -> Made {
        let mut made = Made::default();
        for pose in tcp_poses(candidate, &gripper, mode, options.rotation_steps) {
            for &depth in &options.depth_offsets_m {
                // Pulled back along the approach: the pads still press on the contacts' faces,
                // the finger tips stay clear of what lies beyond them.
                add(
                    pose.object_from_tcp * DAffine3::from_translation(-depth * approach_axis),
                    &pose.finger_contacts,
                    &mut made,
                );
            }
        }
        made.template = Some(Attempt::of_candidate(candidate, DAffine3::IDENTITY, mode));
        made
    };
    // Analytical: every candidate's poses are made first (which approach classes a candidate
    // serves decides whether a pass needs its score), then the candidates are ranked lazily:
    // each pass scores only as many of the candidates with poses in its class as it takes to
    // know the best of them (`LazyRanking`). The dataset's grasps are made one by one, in order.
    let mut ranking = None;
    let mut queue = if let Algorithm::Dataset(_) = algorithm {
        AttemptQueue::new(stored.len())
    } else {
        let first = found.first().map_or(0, |(mode, _)| *mode);
        let grasp_options = mode_options(first);
        let modes_of: Vec<usize> = found.iter().map(|(mode, _)| *mode).collect();
        // Eager when the candidates were scored already (the best few per mode, asked for by
        // a limit): there is nothing left to bound.
        let ranked = LazyRanking::new(
            &grasp_mesh,
            std::mem::take(&mut found),
            grasp_options.friction,
            grasp_options.require_force_closure,
            grasp_options.max_candidates.is_some(),
        );
        // Poses for the candidates still in (pairs failing the closed-form force-closure test
        // are out already).
        let made = modes_of
            .iter()
            .enumerate()
            .map(|(i, &mode)| {
                if ranked.kept(i) {
                    make_candidate(mode, ranked.candidate(i))
                } else {
                    Made::default()
                }
            })
            .collect();
        // The heap's length: pairs failing the closed-form force-closure test are not in it.
        candidates -= ranked.not_force_closure();
        ranking = Some(ranked);
        AttemptQueue::with(made)
    };
    let mut make = |source: usize| -> Made {
        let mut made = Made::default();
        if let Some(grasp) = stored.get_mut(source).and_then(Option::take) {
            add(grasp.object_from_tcp, &[], &mut made);
            made.template = Some(grasp);
        }
        made
    };
    // Making attempts counts as candidate time, also when done lazily during the search.
    let mut candidates_secs = budget.elapsed_secs() - started - setup_secs;
    let mut next_attempt = |queue: &mut AttemptQueue,
                            ranking: &mut Option<LazyRanking<'_, '_>>,
                            candidates_secs: &mut f64| {
        let making_started = budget.elapsed_secs();
        let next = queue.next(&mut make, &placeable, ranking.as_mut());
        *candidates_secs += budget.elapsed_secs() - making_started;
        next
    };

    // Try them in order.
    let mut tried = 0usize;
    let mut below = 0usize;
    let mut ik = 0usize;
    let mut per_stage: BTreeMap<&'static str, usize> = BTreeMap::new();
    let mut last = String::from("no grasp reached the stage planner");
    let mut failed_secs = 0.0;
    while let Some((source, mut attempt)) =
        next_attempt(&mut queue, &mut ranking, &mut candidates_secs)
    {
        let world_from_tcp = world_from_object * attempt.object_from_tcp;
        // Scored after its poses were made.
        if let Some(candidate) = ranking.as_ref().map(|r| r.candidate(source)) {
            attempt.quality = candidate.quality;
            attempt.force_closure = candidate.force_closure;
        }
        if tried >= options.max_tries {
            break;
        }

        if let Some(reason) = budget.exhausted(0) {
            return Err(exhausted(
                reason,
                candidates,
                tried,
                "grasp selection",
                budget,
            ));
        }
        let approach = world_from_tcp
            .transform_vector3(approach_axis)
            .normalize_or_zero();
        if approach.z > options.max_approach_rise {
            below += 1;
            continue;
        }
        if attempt.travels.is_empty() {
            if body_inside_object(&gripper, &attempt.object_from_tcp, &grasp_mesh) {
                closing += 1;
                last = "closing: the gripper body would be inside the object".to_owned();
                continue;
            }
            let pose = TcpPose {
                object_from_tcp: attempt.object_from_tcp,
                finger_contacts: attempt.finger_contacts.clone(),
            };
            match verify(&gripper, attempt.mode, &grasp_mesh, &grasp_object, &pose) {
                Ok(closure) => {
                    let grasp_options = mode_options(attempt.mode);
                    if let Err(why) = take_closure(
                        &mut attempt,
                        &closure,
                        &pose,
                        &gripper,
                        &grasp_mesh,
                        &grasp_options,
                    ) {
                        closing += 1;
                        last = format!("closing: {why}");
                        continue;
                    }
                }
                Err(e) => {
                    closing += 1;
                    last = format!("closing: {e}");
                    continue;
                }
            }
        }
        // The gripper alone against the object, before any IK: nothing but the pads inside it,
        // nothing within the padding of a red face.
        if let Err(what) = clear_of_object(
            &gripper,
            attempt.mode,
            &attempt.travels,
            &attempt.object_from_tcp,
            &grasp_mesh,
            forbidden.as_ref(),
            resolved.scene.padding,
        ) {
            closing += 1;
            last = format!("closing: {what}");
            continue;
        }
        tried += 1;
        let task = PickPlace {
            object,
            world_from_tcp_grasp: world_from_tcp,
            gripper_mode: attempt.mode,
            closed_travels: attempt.travels.clone(),
            world_from_object_place,
            home: home.clone(),
        };
        let mut attempt_world = world.clone();
        let pick_place = PickPlaceOptions {
            seed: options.pick_place.seed.wrapping_add(tried as u64),
            ..options.pick_place.clone()
        };
        let attempt_started = budget.elapsed_secs();
        match plan_pick_place(&mut attempt_world, &robot_name, &task, &pick_place, budget) {
            Ok(plan) => {
                let secs = |names: &[&str]| -> f64 {
                    plan.stages
                        .iter()
                        .filter(|s| names.contains(&s.name))
                        .map(|s| s.planning_secs)
                        .sum()
                };
                let timings = TaskTimings {
                    setup_secs,
                    candidates_secs,
                    ik_secs: failed_secs + plan.ik_secs,
                    transit_secs: secs(&["transit", "approach", "close"]),
                    transfer_secs: secs(&["lift", "transfer", "descend"]),
                    retract_secs: secs(&["release", "retreat", "retract"]),
                    total_secs: budget.elapsed_secs() - started,
                };
                return Ok(TaskPlan {
                    robot: robot_name,
                    object,
                    grasp: ChosenGrasp {
                        contacts: attempt.contacts,
                        normals: attempt.normals,
                        faces: attempt.faces,
                        width_m: attempt.width_m,
                        quality: attempt.quality,
                        force_closure: attempt.force_closure,
                        mode: attempt.mode,
                        travels: attempt.travels,
                        object_from_tcp: attempt.object_from_tcp,
                        world_from_tcp,
                    },
                    stages: plan.stages,
                    world_from_object_placed: plan.world_from_object_placed,
                    timings,
                    candidates,
                    candidates_tried: tried,
                });
            }
            Err(e) => {
                failed_secs += budget.elapsed_secs() - attempt_started;
                if let StageFailure::Plan(PlanError::TimedOut { .. }) = e.failure {
                    return Err(exhausted(
                        Exhausted::Timeout,
                        candidates,
                        tried,
                        e.stage,
                        budget,
                    ));
                }
                if let StageFailure::Plan(PlanError::Stopped { .. }) = e.failure {
                    return Err(TaskError::Stopped { candidates, tried });
                }
                count_failure(&e, &mut ik, &mut per_stage);
                last = e.to_string();
            }
        }
    }
    // Every candidate lacks force closure: as the search for them says (scored only now, as
    // some served no approach class).
    if let Some(ranking) = ranking.as_mut() {
        ranking.score_all();
        if ranking.scored() == 0
            && let Some(error) = modes.iter().find_map(|&mode| {
                find_candidates(&grasp_mesh, &gripper, mode, &mode_options(mode)).err()
            })
        {
            return Err(TaskError::NoCandidates(error));
        }
    }
    // The counts of the error cover every attempt, also those never reached.
    let (beyond_reach, beyond_reach_at_placement) =
        queue.finish(&mut make, &placeable, ranking.as_ref());
    let stages: String = per_stage
        .iter()
        .map(|(stage, n)| format!(", {n} failed at {stage}"))
        .collect();
    Err(TaskError::AllFailed {
        candidates,
        tried: tried + closing + below + beyond_reach,
        beyond_reach,
        beyond_reach_at_placement,
        closing,
        below,
        ik,
        stages,
        last,
    })
}

/// How deep (m) an object at its goal may reach into an obstacle: meshes touch their support
/// to within rounding, scans a little more.
pub const GOAL_SINK_TOLERANCE_M: f64 = 0.003;

/// Approach classes of the planner's order (see [`plan_task`]).
const CLASSES: u8 = 4;

/// Takes `closure` (closed at `pose`) into `attempt`: its finger travels and, when every pad
/// stopped on the candidate's contacts ([`off_contact`]), the candidate's contacts, normals and
/// faces in the fingers' order, with its width and quality. Otherwise, and always for a
/// dataset's grasp, the grasp closed is measured: the closing model's contacts, normals and
/// faces, its quality there (refused without force closure when `options` require it) and its
/// width ([`closed_width`]).
fn take_closure(
    attempt: &mut Attempt,
    closure: &crate::gripper::Closure,
    pose: &TcpPose,
    gripper: &Gripper,
    mesh: &GraspMesh<'_>,
    options: &GraspOptions,
) -> Result<(), String> {
    attempt.travels = closure.travels();
    let mut off = None;
    if !attempt.measure {
        let candidate = Contact::zip(&attempt.contacts, &attempt.normals);
        let reach = pad_reach_m(gripper, attempt.mode);
        off = off_contact(closure, pose, &candidate, &attempt.faces, reach);
        // Landed: the candidate's grasp, which the pads cover: its contacts, normals and faces
        // (those its width and quality are of), in the fingers' order. The closing model's own
        // points are each pad's touching point nearest its patch's centre, which on a face
        // larger than the pad can lie anywhere under it.
        let order: Vec<usize> = closure
            .fingers
            .iter()
            .enumerate()
            .filter_map(|(finger, pad)| {
                contact_of_finger(pose, &candidate, finger, pad.point.as_dvec3())
            })
            .collect();
        if off.is_none() && order.len() == closure.fingers.len() {
            attempt.contacts = order.iter().map(|&k| attempt.contacts[k]).collect();
            attempt.normals = order.iter().map(|&k| attempt.normals[k]).collect();
            attempt.faces = order.iter().map(|&k| attempt.faces[k]).collect();
            return Ok(());
        }
        attempt.measure = true;
    }
    attempt.contacts = closure.fingers.iter().map(|f| f.point.as_dvec3()).collect();
    attempt.normals = closure
        .fingers
        .iter()
        .map(|f| f.normal.as_dvec3())
        .collect();
    attempt.faces = closure.fingers.iter().map(|f| f.face).collect();
    if attempt.measure {
        let quality = mesh.quality(
            &Contact::zip(&attempt.contacts, &attempt.normals),
            &options.friction,
        );
        if !quality.force_closure && options.require_force_closure {
            return Err(match off {
                Some((finger, off_m)) => format!(
                    "finger {finger} stopped {:.1} mm from its contact, off its face, and the grasp the pads make there is not force closure",
                    off_m * 1e3
                ),
                None => "the contacts are not force closure".to_owned(),
            });
        }
        attempt.quality = quality.epsilon;
        attempt.force_closure = quality.force_closure;
        attempt.width_m = closed_width(
            gripper,
            attempt.mode,
            &attempt.object_from_tcp,
            &attempt.contacts,
        );
    }
    Ok(())
}

/// The width (m) of a grasp closed at `object_from_tcp` with `contacts` (object frame), as the
/// analytical search measures its candidates': two fingers, the contacts' distance; fingers
/// closing towards one axis, the diameter of the contacts' circle about the TCP's approach axis;
/// one finger against the others, the widest gap along the lone finger's closing direction.
fn closed_width(
    gripper: &Gripper,
    mode: usize,
    object_from_tcp: &DAffine3,
    contacts: &[DVec3],
) -> f64 {
    use crate::grasp::three_finger::FingerLayout;
    match FingerLayout::for_mode(gripper, mode, 0.0) {
        Some(FingerLayout::Radial { .. }) => {
            let axis = object_from_tcp
                .transform_vector3(gripper.approach_axis())
                .normalize_or_zero();
            let origin = object_from_tcp.translation;
            2.0 * contacts
                .iter()
                .map(|&c| {
                    let r = c - origin;
                    (r - axis * r.dot(axis)).length()
                })
                .fold(0.0, f64::max)
        }
        Some(FingerLayout::Opposed { .. }) => {
            let closing = gripper.spec().modes[mode].fingers[0].closing_direction;
            let closing = object_from_tcp
                .transform_vector3(DVec3::from_array(closing))
                .normalize_or_zero();
            contacts
                .iter()
                .skip(1)
                .map(|&c| (c - contacts[0]).dot(closing).abs())
                .fold(0.0, f64::max)
        }
        None => match contacts {
            [a, b, ..] => a.distance(*b),
            _ => 0.0,
        },
    }
}

/// One source's attempts (a candidate's TCP poses, or a stored grasp): the poses within reach at
/// the grasp, each with its order key (near the reach limit, then approach class) and whether it
/// is still to be tried, what the attempts share, and how many poses were beyond reach.
#[derive(Default)]
struct Made {
    poses: Vec<(u8, DAffine3, bool)>,
    /// Per pose, which candidate contact each finger is put on (`TcpPose::finger_contacts`;
    /// empty for a dataset's grasp).
    finger_contacts: Vec<Vec<usize>>,
    template: Option<Attempt>,
    beyond_reach: usize,
}

/// The task planner's attempts in their order: by key (reach-limit flag, approach class), then
/// by source in the algorithm's order, then as the source made them — as a stable sort of all of
/// them by key would give. The dataset's grasps are made lazily, when a pass first reaches them;
/// the analytical candidates' poses are all made up front and each pass takes the candidates with
/// poses of its key best first from a [`LazyRanking`], which scores only what that takes. A
/// pose's placement is checked when its turn comes.
struct AttemptQueue {
    /// Per source, its attempts once made.
    made: Vec<Option<Made>>,
    /// The key of the current pass.
    key: u8,
    /// Ranked sources: the current pass's heap.
    heap: Option<RankedHeap>,
    /// The source being taken, the next one in the given order, the pose within the source.
    source: Option<usize>,
    next_source: usize,
    within: usize,
    /// Poses dropped so far because the object could not be set down with them.
    beyond_reach_at_placement: usize,
}

impl AttemptQueue {
    /// A queue of `sources` sources, made when first reached.
    fn new(sources: usize) -> Self {
        Self::from_slots((0..sources).map(|_| None).collect())
    }

    /// A queue of sources made already.
    fn with(made: Vec<Made>) -> Self {
        Self::from_slots(made.into_iter().map(Some).collect())
    }

    fn from_slots(made: Vec<Option<Made>>) -> Self {
        Self {
            made,
            key: 0,
            heap: None,
            source: None,
            next_source: 0,
            within: 0,
            beyond_reach_at_placement: 0,
        }
    }

    /// The next attempt and its source, making sources' poses with `make` as needed, dropping
    /// those that are not `placeable`; sources in `ranking`'s order (best first within each
    /// pass) when given, else in index order.
    fn next(
        &mut self,
        make: &mut impl FnMut(usize) -> Made,
        placeable: &impl Fn(&DAffine3) -> bool,
        mut ranking: Option<&mut LazyRanking<'_, '_>>,
    ) -> Option<(usize, Attempt)> {
        while self.key < 2 * CLASSES {
            let Some(source) = self.source else {
                let next = match ranking.as_deref_mut() {
                    None => (self.next_source < self.made.len()).then(|| {
                        self.next_source += 1;
                        self.next_source - 1
                    }),
                    Some(ranking) => {
                        let key = self.key;
                        let made = &self.made;
                        let heap = self.heap.get_or_insert_with(|| {
                            ranking.heap_of((0..made.len()).filter(|&source| {
                                made[source].as_ref().is_some_and(|m| {
                                    m.poses.iter().any(|&(k, _, pending)| k == key && pending)
                                })
                            }))
                        });
                        ranking.next(heap)
                    }
                };
                match next {
                    Some(source) => {
                        self.source = Some(source);
                        self.within = 0;
                    }
                    None => {
                        self.key += 1;
                        self.heap = None;
                        self.next_source = 0;
                    }
                }
                continue;
            };
            let Some(slot) = self.made.get_mut(source) else {
                self.source = None;
                continue;
            };
            let made = slot.get_or_insert_with(|| make(source));
            while let Some((key, object_from_tcp, pending)) = made.poses.get_mut(self.within) {
                self.within += 1;
                if *key != self.key || !*pending {
                    continue;
                }
                *pending = false;
                if !placeable(object_from_tcp) {
                    self.beyond_reach_at_placement += 1;
                    continue;
                }
                if let Some(template) = &made.template {
                    let finger_contacts = made
                        .finger_contacts
                        .get(self.within - 1)
                        .cloned()
                        .unwrap_or_default();
                    return Some((
                        source,
                        Attempt {
                            object_from_tcp: *object_from_tcp,
                            finger_contacts,
                            ..template.clone()
                        },
                    ));
                }
            }
            self.source = None;
        }
        None
    }

    /// Makes every source's poses and returns how many were beyond reach (all of them, and
    /// those only at the placement), tried or not; of the sources `ranking` keeps, when given
    /// (scored: see [`LazyRanking::score_all`]).
    fn finish(
        &mut self,
        make: &mut impl FnMut(usize) -> Made,
        placeable: &impl Fn(&DAffine3) -> bool,
        ranking: Option<&LazyRanking<'_, '_>>,
    ) -> (usize, usize) {
        let mut at_grasp = 0;
        let mut at_placement = self.beyond_reach_at_placement;
        for (source, slot) in self.made.iter_mut().enumerate() {
            if ranking.is_some_and(|r| !r.kept(source)) {
                continue;
            }
            let made = slot.get_or_insert_with(|| make(source));
            at_grasp += made.beyond_reach;
            at_placement += made
                .poses
                .iter()
                .filter(|(_, object_from_tcp, pending)| *pending && !placeable(object_from_tcp))
                .count();
        }
        (at_grasp + at_placement, at_placement)
    }
}

/// The object's forbidden faces as one parry3d mesh, if it has any.
pub(crate) fn forbidden_mesh(mesh: &crate::mesh::TriangleMesh) -> Option<parry3d::shape::TriMesh> {
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for (face, &red) in mesh.forbidden().iter().enumerate() {
        if red {
            let base = vertices.len() as u32;
            vertices.extend(mesh.face_vertices(face));
            triangles.push([base, base + 1, base + 2]);
        }
    }
    if triangles.is_empty() {
        return None;
    }
    parry3d::shape::TriMesh::new(vertices, triangles).ok()
}

/// Whether the gripper's body (fixed to the flange, whatever the fingers do) at `object_from_tcp`
/// meets the object: the part of [`clear_of_object`] that needs no closing, so that poses failing
/// it skip the closing model (the flashlight's top-down poses put the palm into its body).
pub(crate) fn body_inside_object(
    gripper: &Gripper,
    object_from_tcp: &DAffine3,
    mesh: &GraspMesh<'_>,
) -> bool {
    gripper.body_shapes().any(|shape| {
        shape
            .geometry
            .parry_shape()
            .is_some_and(|(shape_from_parry, parry)| {
                let pose =
                    crate::robot::geometry::parry_pose(&(*object_from_tcp * shape.tcp_from_shape))
                        * shape_from_parry;
                meets_mesh(&pose, parry.as_ref(), mesh.trimesh())
            })
    })
}

/// Checks the gripper at `object_from_tcp` (fingers at `travels`) against the object alone: no
/// part but the pads inside the object, no part within `padding_m` of a red face. The error names
/// the part. The dataset generator and the task planner share it.
pub(crate) fn clear_of_object(
    gripper: &Gripper,
    mode: usize,
    travels: &[f64],
    object_from_tcp: &DAffine3,
    mesh: &GraspMesh<'_>,
    forbidden: Option<&parry3d::shape::TriMesh>,
    padding_m: f64,
) -> Result<(), String> {
    use crate::gripper::GripperPart;
    use parry3d::bounding_volume::BoundingVolume;
    let identity = parry3d::math::Pose::IDENTITY;
    for shape in gripper.shapes(mode, travels) {
        let Some((shape_from_parry, parry)) = shape.geometry.parry_shape() else {
            continue;
        };
        let pose = crate::robot::geometry::parry_pose(&(*object_from_tcp * shape.tcp_from_shape))
            * shape_from_parry;
        let name = || match shape.part {
            GripperPart::Body => "the gripper body".to_owned(),
            GripperPart::Pad { finger } => format!("pad {finger}"),
            GripperPart::Finger { finger } => format!("finger {finger}"),
        };
        if !matches!(shape.part, GripperPart::Pad { .. })
            && meets_mesh(&pose, parry.as_ref(), mesh.trimesh())
        {
            return Err(format!("{} would be inside the object", name()));
        }
        // Only red triangles whose boxes come within the padding are measured, and the first
        // one nearer than it settles the question: an exact distance to the red mesh searches
        // it all. (parry3d's `closest_points` with a margin is no substitute: it reports points
        // twice the margin apart as within it.)
        if let Some(red) = forbidden {
            let reach = parry
                .compute_aabb(&pose)
                .loosened(padding_m.max(0.0) as f32);
            let near = red.bvh().intersect_aabb(&reach).any(|face| {
                parry3d::query::distance(&pose, parry.as_ref(), &identity, &red.triangle(face))
                    .map_or(true, |d| f64::from(d.distance) < padding_m)
            });
            if near {
                return Err(format!("{} would touch a red face", name()));
            }
        }
    }
    Ok(())
}

/// Whether `shape` at `mesh_from_shape` meets a triangle of `mesh`, as parry3d's shape–mesh
/// intersection test answers, but cheaper: triangles wholly beyond a face of the shape's own
/// bounding box (and a micrometre) are dropped before parry3d tests the rest one by one. A query
/// parry3d cannot answer counts as a collision.
fn meets_mesh(
    mesh_from_shape: &parry3d::math::Pose,
    shape: &dyn parry3d::shape::Shape,
    mesh: &parry3d::shape::TriMesh,
) -> bool {
    let local = shape.compute_local_aabb();
    let (lo, hi) = (local.mins - 1e-6, local.maxs + 1e-6);
    let shape_from_mesh = mesh_from_shape.inverse();
    let identity = parry3d::math::Pose::IDENTITY;
    let bounds = shape.compute_aabb(mesh_from_shape);
    mesh.bvh().intersect_aabb(&bounds).any(|face| {
        let triangle = mesh.triangle(face);
        let corners = [triangle.a, triangle.b, triangle.c].map(|p| shape_from_mesh * p);
        let beyond = (0..3).any(|axis| {
            corners.iter().all(|p| p[axis] > hi[axis]) || corners.iter().all(|p| p[axis] < lo[axis])
        });
        !beyond
            && parry3d::query::intersection_test(mesh_from_shape, shape, &identity, &triangle)
                .map_or(true, |hit| hit.intersecting)
    })
}

/// Where `carry` may set an object down: the goal turned about the vertical in its steps, from
/// the lift height above.
struct Placements {
    turns: Vec<DAffine3>,
    lift: DVec3,
}

impl Placements {
    fn of(world_from_object_place: &DAffine3, options: &PickPlaceOptions) -> Self {
        Self {
            turns: placement_turns(world_from_object_place, options.place_yaw_steps).collect(),
            lift: DVec3::new(0.0, 0.0, options.lift_m.max(0.0)),
        }
    }
}

/// The arm's reach, for ordering grasps: shoulder and wrist points at the zero configuration.
struct Reach {
    shoulder: DVec3,
    length_m: f64,
    /// The wrist point in the TCP frame (fixed: only joints before it move).
    wrist_in_tcp: DVec3,
}

impl Reach {
    fn of(world: &CollisionWorld, gripper: &Gripper) -> Self {
        let robot = world.robot();
        let zero = vec![0.0; robot.dof()];
        let frames = robot.forward_kinematics(&zero).unwrap_or_default();
        let origin_of = |variable: usize| {
            robot
                .variable_joint(variable)
                .and_then(|j| frames.get(robot.joints()[j].child))
                .map_or(DVec3::ZERO, |f| f.translation)
        };
        let shoulder = origin_of(1.min(robot.dof().saturating_sub(1)));
        let wrist = origin_of(robot.dof().saturating_sub(2));
        let flange = frames
            .get(world.mount_link())
            .copied()
            .unwrap_or(DAffine3::IDENTITY);
        let tcp_from_flange = gripper.flange_from_tcp().inverse();
        Self {
            shoulder,
            length_m: shoulder.distance(wrist).max(1e-6),
            wrist_in_tcp: tcp_from_flange
                .transform_point3(flange.inverse().transform_point3(wrist)),
        }
    }

    /// Shoulder-to-wrist distance over the arm's length for the TCP at `world_from_tcp`.
    fn ratio(&self, world_from_tcp: &DAffine3) -> f64 {
        self.ratio_of_wrist(world_from_tcp.transform_point3(self.wrist_in_tcp))
    }

    /// The same for the wrist point at `wrist_in_world`.
    fn ratio_of_wrist(&self, wrist_in_world: DVec3) -> f64 {
        wrist_in_world.distance(self.shoulder) / self.length_m
    }

    /// The ratio for setting an object held at `object_from_tcp` down at the best of
    /// `placements`: the worse of the placement and the lift height above it. Stops at the
    /// first placement within `enough`.
    fn placement_ratio(
        &self,
        placements: &Placements,
        object_from_tcp: &DAffine3,
        enough: f64,
    ) -> f64 {
        let wrist_in_object = object_from_tcp.transform_point3(self.wrist_in_tcp);
        let mut best = f64::INFINITY;
        for turned in &placements.turns {
            let wrist = turned.transform_point3(wrist_in_object);
            let ratio = self
                .ratio_of_wrist(wrist)
                .max(self.ratio_of_wrist(wrist + placements.lift));
            best = best.min(ratio);
            if best <= enough {
                break;
            }
        }
        best
    }
}

fn count_failure(
    e: &PickPlaceError,
    ik: &mut usize,
    per_stage: &mut BTreeMap<&'static str, usize>,
) {
    if matches!(e.failure, StageFailure::Unreachable { .. }) && e.stage == "approach" {
        *ik += 1;
    } else {
        *per_stage.entry(e.stage).or_insert(0) += 1;
    }
}

fn exhausted(
    reason: Exhausted,
    candidates: usize,
    tried: usize,
    stage: &'static str,
    budget: &Budget<'_>,
) -> TaskError {
    match reason {
        Exhausted::Stopped => TaskError::Stopped { candidates, tried },
        _ => TaskError::TimedOut {
            candidates,
            tried,
            stage,
            timeout_secs: budget.timeout_secs(),
        },
    }
}

fn names<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let all: Vec<&str> = names.collect();
    if all.is_empty() {
        "none".into()
    } else {
        all.join(", ")
    }
}

/// The pose (`world_from_object`) where the object ended, as a [`Pose`].
pub fn placed_pose(plan: &TaskPlan) -> Pose {
    pose_from_affine(&plan.world_from_object_placed)
}

/// A task of a sequence that failed, and which.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("task {index} ({object} to {goal}): {error}")]
pub struct SequenceError {
    /// The failing task's position in the sequence (0-based).
    pub index: usize,
    /// Its object.
    pub object: String,
    /// Its goal, in words.
    pub goal: String,
    /// Why it failed.
    pub error: TaskError,
    /// The tasks planned before it.
    pub planned: Vec<TaskPlan>,
}

/// Plans `requests` one after the other (thesis 5.4, building a structure): each task starts
/// where the last one left the world — every object placed so far stands where it was put — and
/// the robot starts each at home. `options.collision.filter.object_object` decides whether the
/// held object may touch the others (off while stacking).
pub fn plan_sequence(
    resolved: &ResolvedScene,
    requests: &[TaskRequest],
    algorithm: Algorithm<'_>,
    options: &TaskOptions,
    budget: &Budget<'_>,
) -> Result<Vec<TaskPlan>, Box<SequenceError>> {
    plan_sequence_each(resolved, requests, &|_| algorithm, options, budget)
}

/// [`plan_sequence`] with each task's own algorithm, `algorithm_of(index)` (e.g. every object
/// with its own dataset); task `index` plans with the seed offset by `1000 * index`.
pub fn plan_sequence_each<'a>(
    resolved: &ResolvedScene,
    requests: &[TaskRequest],
    algorithm_of: &dyn Fn(usize) -> Algorithm<'a>,
    options: &TaskOptions,
    budget: &Budget<'_>,
) -> Result<Vec<TaskPlan>, Box<SequenceError>> {
    let mut current = resolved.clone();
    let mut plans: Vec<TaskPlan> = Vec::with_capacity(requests.len());
    for (index, request) in requests.iter().enumerate() {
        let mut options = options.clone();
        options.pick_place.seed = options.pick_place.seed.wrapping_add(1000 * index as u64);
        match plan_task(&current, request, algorithm_of(index), &options, budget) {
            Ok(plan) => {
                current.scene.objects[plan.object].pose = placed_pose(&plan);
                plans.push(plan);
            }
            Err(error) => {
                return Err(Box::new(SequenceError {
                    index,
                    object: request.object.clone(),
                    goal: match &request.goal {
                        Goal::Named(name) => name.clone(),
                        Goal::Pose(p) => format!("{:?}", p.position),
                    },
                    error,
                    planned: plans,
                }));
            }
        }
    }
    Ok(plans)
}

/// A handover task planned: the grasps of both robots and the stages in execution order.
#[derive(Debug, Clone, PartialEq)]
pub struct HandoverPlan {
    /// The giver's grasp (TCP in the object frame, and the closing).
    pub giver_grasp: ChosenGrasp,
    /// The taker's grasp.
    pub taker_grasp: ChosenGrasp,
    /// Every stage of both robots, in the order they run (each names its robot).
    pub stages: Vec<Stage>,
    /// Total planning time (s, by the budget's clock).
    pub total_secs: f64,
    /// Grasp pairs tried.
    pub pairs_tried: usize,
    /// Grasp pairs found (the candidates of a handover).
    pub pairs: usize,
}

/// Plans the thesis's industry line (5.5): `giver` picks `object` (analytical grasps), presents
/// it at the scene goal `handover`, `taker` takes it with a grasp whose gripper stays clear of
/// the giver's (both in the object's frame), and places it at `goal`. Grasp pairs are tried best
/// first (sum of qualities) until one plans.
pub fn plan_handover_task(
    resolved: &ResolvedScene,
    object_name: &str,
    goal: &Goal,
    giver: usize,
    taker: usize,
    options: &TaskOptions,
    budget: &Budget<'_>,
) -> Result<HandoverPlan, TaskError> {
    use crate::planning::pick_place::{Handover, plan_handover};
    let started = budget.elapsed_secs();
    let scene = &resolved.scene;
    let object = scene
        .object_index(object_name)
        .ok_or_else(|| TaskError::UnknownObject {
            name: object_name.to_owned(),
            known: names(scene.objects.iter().map(|o| o.name.as_str())),
        })?;
    let named = |name: &str| {
        scene
            .goals
            .get(name)
            .map(affine_from_pose)
            .ok_or_else(|| TaskError::UnknownGoal {
                name: name.to_owned(),
                known: names(scene.goals.keys().map(String::as_str)),
            })
    };
    let world_from_object_handover = named("handover")?;
    let world_from_object_place = match goal {
        Goal::Named(name) => named(name)?,
        Goal::Pose(pose) => affine_from_pose(pose),
    };
    let robots = (0..scene.robots.len())
        .map(|i| CollisionRobot::from_resolved(resolved, i))
        .collect::<Result<Vec<_>, _>>()?;
    for index in [giver, taker] {
        if index >= robots.len() {
            return Err(TaskError::UnknownRobot {
                name: format!("#{index}"),
            });
        }
    }
    let gripper_of = |i: usize| {
        robots[i]
            .gripper
            .clone()
            .ok_or_else(|| TaskError::Gripper(format!("robot '{}' has no gripper", robots[i].name)))
    };
    let (giver_gripper, taker_gripper) = (gripper_of(giver)?, gripper_of(taker)?);
    let mesh = &resolved.object_meshes[object];
    let grasp_mesh = GraspMesh::new(mesh).map_err(TaskError::NoCandidates)?;
    let grasp_object = GraspObject::new(mesh)
        .map_err(|e| TaskError::NoCandidates(GraspError::BadMesh(e.to_string())))?;
    let forbidden = forbidden_mesh(mesh);
    let world_from_object = affine_from_pose(&scene.objects[object].pose);
    // Closed, collision-free (against the object) TCP poses of one gripper, best first.
    let poses = |gripper: &Gripper| -> Result<Vec<(Attempt, f64)>, TaskError> {
        let fingers = gripper.spec().modes.first().map_or(2, |m| m.fingers.len());
        let grasp_options = options.grasp.unwrap_or_else(|| GraspOptions {
            // Every candidate: the best by quality are not always the ones the arm
            // can reach (a sphere's best triples lie in tilted planes).
            max_candidates: None,
            ..GraspOptions::for_fingers(fingers)
        });
        let found = find_candidates(&grasp_mesh, gripper, 0, &grasp_options)
            .map_err(TaskError::NoCandidates)?;
        let mut out = Vec::new();
        for candidate in &found.candidates {
            for pose in tcp_poses(candidate, gripper, 0, options.rotation_steps) {
                let Ok(closure) = verify(gripper, 0, &grasp_mesh, &grasp_object, &pose) else {
                    continue;
                };
                let mut attempt = Attempt {
                    finger_contacts: pose.finger_contacts.clone(),
                    ..Attempt::of_candidate(candidate, pose.object_from_tcp, 0)
                };
                if take_closure(
                    &mut attempt,
                    &closure,
                    &pose,
                    gripper,
                    &grasp_mesh,
                    &grasp_options,
                )
                .is_err()
                {
                    continue;
                }
                if clear_of_object(
                    gripper,
                    0,
                    &attempt.travels,
                    &pose.object_from_tcp,
                    &grasp_mesh,
                    forbidden.as_ref(),
                    scene.padding,
                )
                .is_err()
                {
                    continue;
                }
                let quality = attempt.quality;
                out.push((attempt, quality));
            }
        }
        Ok(out)
    };
    let approach_z = |gripper: &Gripper, world_from_object: &DAffine3, a: &Attempt| {
        (*world_from_object * a.object_from_tcp)
            .transform_vector3(gripper.approach_axis())
            .normalize_or_zero()
            .z
    };
    // The giver picks from above; the taker must not come from above (the giver is there).
    let mut giver_poses = poses(&giver_gripper)?;
    giver_poses.retain(|(a, _)| approach_z(&giver_gripper, &world_from_object, a) < -0.7);
    let mut taker_poses = poses(&taker_gripper)?;
    taker_poses.retain(|(a, _)| approach_z(&taker_gripper, &world_from_object_handover, a) > -0.3);
    let giver_reach = Reach::of(
        &CollisionWorld::new(resolved, robots.clone(), giver, options.collision)?,
        &giver_gripper,
    );
    let taker_reach = Reach::of(
        &CollisionWorld::new(resolved, robots.clone(), taker, options.collision)?,
        &taker_gripper,
    );
    giver_poses.retain(|(a, _)| {
        giver_reach.ratio(&(world_from_object * a.object_from_tcp)) <= 0.95
            && giver_reach.ratio(&(world_from_object_handover * a.object_from_tcp)) <= 0.95
    });
    // The taker sets the object down as `carry` does: in any turn about the vertical, from
    // the lift height above.
    let placements = Placements::of(&world_from_object_place, &options.pick_place);
    taker_poses.retain(|(a, _)| {
        taker_reach.ratio(&(world_from_object_handover * a.object_from_tcp)) <= 0.95
            && taker_reach.placement_ratio(&placements, &a.object_from_tcp, 0.95) <= 0.95
    });
    let mut pairs: Vec<(usize, usize, f64)> = Vec::new();
    for (i, (g, gq)) in giver_poses.iter().enumerate() {
        for (j, (t, tq)) in taker_poses.iter().enumerate() {
            if grippers_apart(&giver_gripper, g, &taker_gripper, t, scene.padding) {
                pairs.push((i, j, gq + tq));
            }
        }
    }
    pairs.sort_by(|a, b| b.2.total_cmp(&a.2));
    let pair_count = pairs.len();
    let mut last = String::from("no pair of grasps keeps the two grippers apart");
    let mut tried = 0;
    for (i, j, _) in pairs.into_iter().take(options.max_tries) {
        if let Some(reason) = budget.exhausted(0) {
            return Err(exhausted(reason, pair_count, tried, "handover", budget));
        }
        tried += 1;
        let (g, _) = &giver_poses[i];
        let (t, _) = &taker_poses[j];
        let task = Handover {
            object,
            giver,
            taker,
            giver_task: PickPlace {
                object,
                world_from_tcp_grasp: world_from_object * g.object_from_tcp,
                gripper_mode: g.mode,
                closed_travels: g.travels.clone(),
                world_from_object_place: world_from_object_handover,
                home: robots[giver].model.home().to_vec(),
            },
            world_from_object_handover,
            object_from_taker_tcp: t.object_from_tcp,
            taker_mode: t.mode,
            taker_travels: t.travels.clone(),
            world_from_object_place,
            taker_home: robots[taker].model.home().to_vec(),
        };
        let pick_place = PickPlaceOptions {
            seed: options.pick_place.seed.wrapping_add(tried as u64),
            ..options.pick_place.clone()
        };
        match plan_handover(
            resolved,
            &robots,
            &task,
            options.collision,
            &pick_place,
            budget,
        ) {
            Ok(stages) => {
                let chosen = |a: &Attempt, world_from_object: DAffine3| ChosenGrasp {
                    contacts: a.contacts.clone(),
                    normals: a.normals.clone(),
                    faces: a.faces.clone(),
                    width_m: a.width_m,
                    quality: a.quality,
                    force_closure: a.force_closure,
                    mode: a.mode,
                    travels: a.travels.clone(),
                    object_from_tcp: a.object_from_tcp,
                    world_from_tcp: world_from_object * a.object_from_tcp,
                };
                return Ok(HandoverPlan {
                    giver_grasp: chosen(g, world_from_object),
                    taker_grasp: chosen(t, world_from_object_handover),
                    stages,
                    total_secs: budget.elapsed_secs() - started,
                    pairs_tried: tried,
                    pairs: pair_count,
                });
            }
            Err(e) => {
                if let StageFailure::Plan(PlanError::TimedOut { .. }) = e.failure {
                    return Err(exhausted(
                        Exhausted::Timeout,
                        pair_count,
                        tried,
                        e.stage,
                        budget,
                    ));
                }
                if let StageFailure::Plan(PlanError::Stopped { .. }) = e.failure {
                    return Err(TaskError::Stopped {
                        candidates: pair_count,
                        tried,
                    });
                }
                last = e.to_string();
            }
        }
    }
    Err(TaskError::AllFailed {
        candidates: pair_count,
        tried,
        beyond_reach: 0,
        beyond_reach_at_placement: 0,
        closing: 0,
        below: 0,
        ik: 0,
        stages: String::new(),
        last,
    })
}

/// Whether two grippers holding one object (TCPs in its frame, fingers closed) stay more than
/// `padding_m` apart.
fn grippers_apart(
    a: &Gripper,
    grasp_a: &Attempt,
    b: &Gripper,
    grasp_b: &Attempt,
    padding_m: f64,
) -> bool {
    let placed = |gripper: &Gripper, grasp: &Attempt| {
        gripper
            .shapes(grasp.mode, &grasp.travels)
            .into_iter()
            .filter_map(|shape| {
                let (shape_from_parry, parry) = shape.geometry.parry_shape()?;
                Some((
                    crate::robot::geometry::parry_pose(
                        &(grasp.object_from_tcp * shape.tcp_from_shape),
                    ) * shape_from_parry,
                    parry,
                ))
            })
            .collect::<Vec<_>>()
    };
    let (shapes_a, shapes_b) = (placed(a, grasp_a), placed(b, grasp_b));
    shapes_a.iter().all(|(pa, sa)| {
        shapes_b.iter().all(|(pb, sb)| {
            parry3d::query::distance(pa, sa.as_ref(), pb, sb.as_ref())
                .is_ok_and(|d| f64::from(d.distance) > padding_m)
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    fn resolved(text: &str) -> ResolvedScene {
        Scene::from_json(text)
            .expect("scene")
            .resolve_builtin()
            .expect("resolved")
    }

    fn request(object: &str, goal: &str) -> TaskRequest {
        TaskRequest {
            object: object.into(),
            goal: Goal::Named(goal.into()),
            robot: None,
            gripper: None,
            mode: None,
        }
    }

    /// The plan ends with the object at the goal, its contacts off red faces, every stage joined.
    /// `request` planned analytically with the default options and no time limit.
    fn plan_analytical(
        resolved: &ResolvedScene,
        request: &TaskRequest,
    ) -> Result<TaskPlan, TaskError> {
        plan_task(
            resolved,
            request,
            Algorithm::Analytical,
            &TaskOptions::default(),
            &Budget::iterations(u64::MAX),
        )
    }

    fn check_plan(resolved: &ResolvedScene, plan: &TaskPlan, goal: &str) {
        let goal = affine_from_pose(&resolved.scene.goals[goal]);
        let error = (plan.world_from_object_placed.translation - goal.translation).length();
        assert!(error < 0.01, "object {error} m from the goal");
        let mesh = &resolved.object_meshes[plan.object];
        for &f in &plan.grasp.faces {
            assert!(!mesh.forbidden()[f], "contact on red face {f}");
        }
        for w in plan.stages.windows(2) {
            assert_eq!(w[0].path.last(), w[1].path.first());
        }
        assert_eq!(plan.stages.len(), 9);
        assert!(plan.candidates_tried >= 1);
        assert!(plan.grasp.force_closure);
        // The grasp's numbers are its own: a pair's width is its contacts' distance, and the
        // quality is the epsilon of its contacts (to the shared scores' tolerance).
        if let [a, b] = plan.grasp.contacts[..] {
            assert!(
                (a.distance(b) - plan.grasp.width_m).abs() < 1e-6,
                "width {} m, contacts {} m apart",
                plan.grasp.width_m,
                a.distance(b)
            );
        }
        let grasp_mesh = GraspMesh::new(mesh).expect("mesh");
        let own = grasp_mesh.quality(
            &Contact::zip(&plan.grasp.contacts, &plan.grasp.normals),
            &GraspOptions::for_fingers(plan.grasp.contacts.len()).friction,
        );
        assert!(own.force_closure);
        // A triple's polyhedral cones are oriented by its contacts' order, which the plan
        // reports in the fingers' order: the epsilon may differ by about 1 % there.
        let tolerance = if plan.grasp.contacts.len() == 2 {
            1e-5
        } else {
            0.02 * own.epsilon
        };
        assert!(
            (own.epsilon - plan.grasp.quality).abs() < tolerance,
            "quality {} against its contacts' {}",
            plan.grasp.quality,
            own.epsilon
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_base_inside_the_table_is_named_not_blamed_on_the_grasps() {
        let mut scene =
            Scene::from_json(include_str!("../../../assets/scenes/simple.json")).expect("scene");
        scene.robots[0].base.position = glam::Vec3::new(0.65, 0.0, 0.05);
        let resolved = scene.resolve_builtin().expect("resolved");
        let error = plan_analytical(&resolved, &request("cube", "a"))
            .expect_err("the arm starts inside the table");
        assert_eq!(error.kind(), "home_in_collision", "{error}");
        let text = error.to_string();
        assert!(text.contains("'iiwa'") && text.contains("table"), "{text}");
    }

    /// Candidates are scored as the passes need them; when none is force closure the planner
    /// still says so (as before any grasp was tried), not that every grasp failed. Two-finger
    /// (pairs, dropped by the closed-form test) and three-finger (triples, dropped as scored).
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn no_force_closure_anywhere_is_no_candidates() {
        use crate::grasp::FrictionModel;
        let resolved = resolved(include_str!("../../../assets/scenes/in_box.json"));
        for (gripper, fingers) in [("two_finger_adaptive", 2), ("three_finger_parallel", 3)] {
            let options = TaskOptions {
                grasp: Some(GraspOptions {
                    friction: FrictionModel {
                        coefficient: 0.0,
                        patch_radius_m: 0.0,
                        ..FrictionModel::default()
                    },
                    max_candidates: None,
                    ..GraspOptions::for_fingers(fingers)
                }),
                ..TaskOptions::default()
            };
            let request = TaskRequest {
                gripper: Some(gripper.into()),
                ..request("cylinder", "a")
            };
            let error = plan_task(
                &resolved,
                &request,
                Algorithm::Analytical,
                &options,
                &Budget::iterations(u64::MAX),
            )
            .expect_err("frictionless contacts hold nothing");
            assert_eq!(error.kind(), "no_candidates", "{gripper}: {error}");
            assert!(error.to_string().contains("force closure"), "{error}");
        }
    }

    /// An attempt whose pose tells its source and place: x = source, y = index within it.
    fn marked(source: usize, index: usize) -> DAffine3 {
        DAffine3::from_translation(DVec3::new(source as f64, index as f64, 0.0))
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn attempt_queue_is_a_stable_sort_by_key_made_lazily() {
        // Pseudo-random keys; every fifth pose cannot be placed, every seventh source has one
        // pose beyond reach.
        let sources = 23;
        let key_of = |source: usize, index: usize| ((source * 7 + index * 5) % 11 % 8) as u8;
        let poses = |source: usize| source % 4 + 1;
        let placeable = |pose: &DAffine3| {
            let (source, index) = (pose.translation.x as usize, pose.translation.y as usize);
            (source + index) % 5 != 0
        };
        let template = Attempt {
            force_closure: true,
            ..Attempt::unclosed(DAffine3::IDENTITY, 0)
        };
        let made_count = std::cell::Cell::new(0);
        let mut make = |source: usize| {
            made_count.set(made_count.get() + 1);
            Made {
                poses: (0..poses(source))
                    .map(|i| (key_of(source, i), marked(source, i), true))
                    .collect(),
                finger_contacts: Vec::new(),
                template: Some(template.clone()),
                beyond_reach: usize::from(source.is_multiple_of(7)),
            }
        };
        // What the planner did before: every attempt made, filtered, stably sorted by key.
        let mut expected: Vec<(u8, DAffine3)> = (0..sources)
            .flat_map(|s| (0..poses(s)).map(move |i| (key_of(s, i), marked(s, i))))
            .filter(|(_, pose)| placeable(pose))
            .collect();
        expected.sort_by_key(|(key, _)| *key);
        let beyond_at_placement = (0..sources)
            .flat_map(|s| (0..poses(s)).map(move |i| marked(s, i)))
            .filter(|pose| !placeable(pose))
            .count();
        let beyond = beyond_at_placement + (0..sources).filter(|s| s.is_multiple_of(7)).count();

        let mut queue = AttemptQueue::new(sources);
        let (_, first) = queue.next(&mut make, &placeable, None).expect("an attempt");
        assert_eq!(first.object_from_tcp, expected[0].1);
        assert!(
            made_count.get() < sources,
            "the first attempt made {} of {sources} sources",
            made_count.get()
        );
        let mut order = vec![first.object_from_tcp];
        while let Some((source, attempt)) = queue.next(&mut make, &placeable, None) {
            assert_eq!(attempt.object_from_tcp.translation.x as usize, source);
            order.push(attempt.object_from_tcp);
        }
        let expected_order: Vec<DAffine3> = expected.iter().map(|(_, pose)| *pose).collect();
        assert_eq!(order, expected_order);
        assert_eq!(made_count.get(), sources, "each source made once");
        assert_eq!(
            queue.finish(&mut make, &placeable, None),
            (beyond, beyond_at_placement)
        );

        // Stopped early, `finish` still counts every source's poses.
        made_count.set(0);
        let mut queue = AttemptQueue::new(sources);
        queue.next(&mut make, &placeable, None).expect("an attempt");
        assert_eq!(
            queue.finish(&mut make, &placeable, None),
            (beyond, beyond_at_placement)
        );
        assert_eq!(made_count.get(), sources);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn simple_cube_to_every_goal() {
        let resolved = resolved(include_str!("../../../assets/scenes/simple.json"));
        for goal in ["a", "d"] {
            let plan = plan_task(
                &resolved,
                &request("cube", goal),
                Algorithm::Analytical,
                &TaskOptions::default(),
                &Budget::iterations(u64::MAX),
            )
            .unwrap_or_else(|e| panic!("goal {goal}: {e}"));
            check_plan(&resolved, &plan, goal);
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn same_seed_same_plan() {
        let resolved = resolved(include_str!("../../../assets/scenes/simple.json"));
        let run = || {
            plan_task(
                &resolved,
                &request("cube", "b"),
                Algorithm::Analytical,
                &TaskOptions::default(),
                &Budget::iterations(u64::MAX),
            )
            .expect("plans")
        };
        let (a, b) = (run(), run());
        // Without a clock every planning time is 0, so whole stages compare.
        assert_eq!(a.stages, b.stages);
        assert_eq!(a.grasp, b.grasp);
    }

    /// A dataset of the scene's first object for `gripper` on a coarse grid (3 points per axis,
    /// 45° steps), quick in debug builds and in the browser.
    fn coarse_dataset(resolved: &ResolvedScene, gripper: &str) -> Dataset {
        let gripper = Gripper::builtin(gripper).expect("gripper");
        let options = crate::dataset::DatasetOptions {
            points_per_axis: 3,
            angle_step_rad: 45f64.to_radians(),
            ..crate::dataset::DatasetOptions::default()
        };
        let name = &resolved.scene.objects[0].name;
        crate::dataset::generate(
            &resolved.object_meshes[0],
            &gripper,
            options,
            name,
            &mut |_, _| true,
        )
        .expect("dataset")
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn dataset_plans_too() {
        let resolved = resolved(include_str!("../../../assets/scenes/simple.json"));
        let dataset = coarse_dataset(&resolved, "two_finger_adaptive");
        // Goal b is at the far corner (0.81 m from the base axis): the grasps from straight
        // above that the dataset ranks first can pick the cube but not set it down there, and
        // are dropped before any IK instead of using up every try at the transfer.
        for goal in ["c", "b"] {
            let plan = plan_task(
                &resolved,
                &request("cube", goal),
                Algorithm::Dataset(&dataset),
                &TaskOptions::default(),
                &Budget::iterations(u64::MAX),
            )
            .unwrap_or_else(|e| panic!("{goal}: {e}"));
            check_plan(&resolved, &plan, goal);
            // (b: 7 tries with the placement checked, 31 without)
            assert!(
                plan.candidates_tried <= 10,
                "{goal}: {}",
                plan.candidates_tried
            );
        }
    }

    /// In the box (thesis 5.2.3) only a vertical last link fits between the walls: the dataset's
    /// grasps from straight above are tried before its 45° ones, which reach over a wall.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn in_the_box_grasps_from_straight_above_come_first() {
        let mut scene: serde_json::Value =
            serde_json::from_str(include_str!("../../../assets/scenes/in_box.json")).expect("json");
        scene["objects"][0]["name"] = "sphere".into();
        scene["objects"][0]["shape"] = serde_json::json!({ "builtin": "sphere" });
        let resolved = resolved(&scene.to_string());
        let gripper = Gripper::builtin("three_finger_parallel").expect("gripper");
        let dataset = coarse_dataset(&resolved, gripper.name());
        let tilted = dataset
            .grasps
            .iter()
            .filter(|g| {
                let z = g
                    .object_from_tcp()
                    .transform_vector3(gripper.approach_axis())
                    .z;
                (-0.94..-0.7).contains(&z)
            })
            .count();
        assert!(tilted > 0, "the dataset has grasps tilted 45°");
        let plan = plan_task(
            &resolved,
            &TaskRequest {
                gripper: Some("three_finger_parallel".into()),
                ..request("sphere", "a")
            },
            Algorithm::Dataset(&dataset),
            &TaskOptions::default(),
            &Budget::iterations(u64::MAX),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        check_plan(&resolved, &plan, "a");
        let approach = plan
            .grasp
            .world_from_tcp
            .transform_vector3(gripper.approach_axis());
        assert!(approach.z < -0.94, "approach {approach}");
        assert!(
            plan.candidates_tried <= 3,
            "{} grasps tried",
            plan.candidates_tried
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn bad_requests_say_what_is_wrong() {
        let resolved = resolved(include_str!("../../../assets/scenes/simple.json"));
        let run = |r: TaskRequest| {
            plan_task(
                &resolved,
                &r,
                Algorithm::Analytical,
                &TaskOptions::default(),
                &Budget::iterations(u64::MAX),
            )
        };
        let e = run(request("mug", "a")).expect_err("no mug");
        assert_eq!(e.kind(), "unknown_object");
        assert!(e.to_string().contains("cube"), "{e}");
        let e = run(request("cube", "z")).expect_err("no goal z");
        assert!(e.to_string().contains("a, b, c, d"), "{e}");
        let e = run(TaskRequest {
            gripper: Some("hand".into()),
            ..request("cube", "a")
        })
        .expect_err("no such gripper");
        assert_eq!(e.kind(), "gripper");
        let mut robotless = resolved.clone();
        robotless.scene.robots.clear();
        let e = plan_task(
            &robotless,
            &request("cube", "a"),
            Algorithm::Analytical,
            &TaskOptions::default(),
            &Budget::iterations(u64::MAX),
        )
        .expect_err("no robot");
        assert!(matches!(e, TaskError::NoRobots), "{e}");
        assert!(e.to_string().starts_with("the scene has no robot"), "{e}");
        // A goal out of reach: every grasp is dropped before any IK, and the error says that
        // the placement is what the arm cannot reach.
        let e = run(TaskRequest {
            goal: Goal::Pose(Pose::from_position(glam::Vec3::new(3.0, 0.0, 0.2))),
            ..request("cube", "a")
        });
        let e = e.expect_err("3 m away");
        assert_eq!(e.kind(), "all_failed", "{e}");
        assert!(e.to_string().contains("only at the placement"), "{e}");
        // Every grasp was beyond reach: none reached the stage planner, but the candidates were
        // found and are counted.
        assert_eq!(e.grasps_tried(), 0);
        assert!(e.candidates() > 0);
        let TaskError::AllFailed {
            tried,
            beyond_reach,
            beyond_reach_at_placement,
            ..
        } = e
        else {
            unreachable!("checked above")
        };
        assert!(tried > 0);
        assert_eq!(beyond_reach, tried);
        assert!(beyond_reach_at_placement > 0);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn three_cubes_make_a_tower() {
        let resolved = resolved(include_str!("../../../assets/scenes/build_structure.json"));
        let requests: Vec<TaskRequest> = [("cube1", "a"), ("cube2", "b"), ("cube3", "c")]
            .iter()
            .map(|(o, g)| request(o, g))
            .collect();
        let mut options = TaskOptions::default();
        options.collision.filter.object_object = false;
        let plans = plan_sequence(
            &resolved,
            &requests,
            Algorithm::Analytical,
            &options,
            &Budget::iterations(u64::MAX),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(plans.len(), 3);
        for (plan, goal) in plans.iter().zip(["a", "b", "c"]) {
            check_plan(&resolved, plan, goal);
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn industry_line_hands_the_bar_over() {
        let resolved = resolved(include_str!("../../../assets/scenes/industry_line.json"));
        let plan = plan_handover_task(
            &resolved,
            "bar",
            &Goal::Named("b".into()),
            0,
            1,
            &TaskOptions::default(),
            &Budget::iterations(u64::MAX),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(plan.stages.len(), 17);
        assert!(plan.stages.iter().any(|s| s.robot == "left"));
        assert!(plan.stages.iter().any(|s| s.robot == "right"));
        for grasp in [&plan.giver_grasp, &plan.taker_grasp] {
            assert!(grasp.force_closure);
        }
    }

    /// A goal that would sink the object 2 cm into the table is refused before any search,
    /// naming the table and the depth; resting on it is fine.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_goal_inside_the_table_is_refused() {
        let mut scene =
            Scene::from_json(include_str!("../../../assets/scenes/simple.json")).expect("scene");
        scene.goals.get_mut("a").expect("goal a").position.z -= 0.02;
        let resolved = scene.resolve_builtin().expect("resolved");
        let error = plan_analytical(&resolved, &request("cube", "a")).expect_err("sunk");
        assert_eq!(error.kind(), "goal_in_collision", "{error}");
        let text = error.to_string();
        assert!(
            text.contains("'table'") && text.contains("20.0 mm"),
            "{text}"
        );
        assert_eq!(error.candidates(), 0);
        let mut on_it = resolved.clone();
        on_it.scene.goals.get_mut("a").expect("goal a").position.z += 0.02;
        assert!(plan_analytical(&on_it, &request("cube", "a")).is_ok());
    }

    /// A stop raised during the candidate search (seen when the first grasp is to be tried)
    /// still reports the candidates found.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_stop_after_the_search_keeps_the_counts() {
        let resolved = resolved(include_str!("../../../assets/scenes/simple.json"));
        let stopping = std::cell::Cell::new(false);
        let progress = |stage: &str| stopping.set(stopping.get() || stage == "candidates");
        let stop = || stopping.get();
        let budget = Budget::iterations(u64::MAX)
            .with_progress(&progress)
            .with_stop(&stop);
        let error = plan_task(
            &resolved,
            &request("cube", "a"),
            Algorithm::Analytical,
            &TaskOptions::default(),
            &budget,
        )
        .expect_err("stopped");
        assert_eq!(error.kind(), "stopped", "{error}");
        assert!(error.candidates() > 0, "{error:?}");
        assert_eq!(error.grasps_tried(), 0, "{error:?}");
    }

    /// The light bulb (standing on its glass, cap up, as the experiment places it) in the simple
    /// scene: its candidates pinch the contact eyelet, but the pads stop on the cap's thread
    /// first. The plan reports the grasp the pads make there, measured: contacts on the metal
    /// cap, their width and their own epsilon (before, the eyelet's width and quality).
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_light_bulb_grasp_is_the_one_the_pads_make() {
        use crate::shapes::BuiltinObject;
        let mut scene =
            Scene::from_json(include_str!("../../../assets/scenes/simple.json")).expect("scene");
        let height = BuiltinObject::LightBulb.mesh().bounds().1.z;
        let flipped = glam::Quat::from_rotation_x(std::f32::consts::PI);
        let bulb = &mut scene.objects[0];
        bulb.name = "light_bulb".into();
        bulb.shape =
            serde_json::from_value(serde_json::json!({ "builtin": "light_bulb" })).expect("shape");
        bulb.pose.position.z += height;
        bulb.pose.rotation = flipped;
        let goal = scene.goals.get_mut("a").expect("goal a");
        goal.position.z += height;
        goal.rotation = flipped;
        let resolved = scene.resolve_builtin().expect("resolved");
        let plan = plan_analytical(&resolved, &request("light_bulb", "a"))
            .unwrap_or_else(|e| panic!("{e}"));
        check_plan(&resolved, &plan, "a");
        let grasp = &plan.grasp;
        for p in &grasp.contacts {
            // On the cap (the glass starts at 2.65 cm), beside the 1.5 mm eyelet.
            assert!(p.z < 0.0265 && p.z > 0.0015, "{p}");
        }
        let [a, b] = grasp.contacts[..] else {
            panic!("two contacts")
        };
        assert!((grasp.width_m - a.distance(b)).abs() < 1e-9);
        assert!(
            grasp.width_m > 0.02,
            "the cap is 2.7 cm across: {}",
            grasp.width_m
        );
        let mesh = GraspMesh::new(&resolved.object_meshes[plan.object]).expect("mesh");
        let own = mesh.quality(
            &Contact::zip(&grasp.contacts, &grasp.normals),
            &GraspOptions::two_finger().friction,
        );
        assert!(own.force_closure);
        assert!((own.epsilon - grasp.quality).abs() < 1e-12);
    }

    /// A closed grasp's width is the analytical search's for each layout: the Festo's contacts
    /// 2 cm from the approach axis are a 4 cm circle whatever the TCP's pose, the Robotiq's
    /// widest gap is along its lone finger's closing line, a pair's is the contacts' distance.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn closed_widths_are_the_searchs() {
        let object_from_tcp = DAffine3::from_rotation_translation(
            glam::DQuat::from_rotation_y(0.7),
            DVec3::new(0.1, -0.2, 0.3),
        );
        let festo = Gripper::builtin("three_finger_parallel").expect("gripper");
        let axis = festo.approach_axis();
        let (u, v) = axis.any_orthonormal_pair();
        let in_tcp =
            [0.0f64, 2.1, 4.2].map(|a| 0.02 * (a.cos() * u + a.sin() * v) + axis * (0.001 * a));
        let contacts = in_tcp.map(|p| object_from_tcp.transform_point3(p));
        let width = closed_width(&festo, 0, &object_from_tcp, &contacts);
        assert!((width - 0.04).abs() < 1e-12, "{width}");

        let robotiq = Gripper::builtin("robotiq_three_finger").expect("gripper");
        let basic = robotiq.mode_index("basic").expect("basic");
        let closing =
            DVec3::from_array(robotiq.spec().modes[basic].fingers[0].closing_direction).normalize();
        let side = closing.any_orthonormal_vector();
        let in_tcp = [
            DVec3::ZERO,
            closing * 0.05 + side * 0.02,
            closing * 0.03 - side * 0.02,
        ];
        let contacts = in_tcp.map(|p| object_from_tcp.transform_point3(p));
        let width = closed_width(&robotiq, basic, &object_from_tcp, &contacts);
        assert!((width - 0.05).abs() < 1e-12, "{width}");

        let pair = Gripper::builtin("two_finger_adaptive").expect("gripper");
        let contacts = [DVec3::ZERO, DVec3::new(0.03, 0.04, 0.0)];
        let width = closed_width(&pair, 0, &object_from_tcp, &contacts);
        assert!((width - 0.05).abs() < 1e-12, "{width}");

        // At every pose of the search's own candidates, their contacts have the search's width.
        use crate::shapes::BuiltinObject;
        for (object, gripper, mode) in [
            (BuiltinObject::Cylinder, &festo, 0),
            (BuiltinObject::Sphere, &festo, 0),
            (BuiltinObject::Bottle, &robotiq, basic),
            (BuiltinObject::Bottle, &pair, 0),
        ] {
            let mesh = object.mesh();
            let grasp_mesh = GraspMesh::new(&mesh).expect("mesh");
            let fingers = gripper.spec().modes[mode].fingers.len();
            let found = find_candidates(
                &grasp_mesh,
                gripper,
                mode,
                &GraspOptions::for_fingers(fingers),
            )
            .expect("candidates");
            for candidate in &found.candidates {
                for pose in tcp_poses(candidate, gripper, mode, 4) {
                    let width =
                        closed_width(gripper, mode, &pose.object_from_tcp, &candidate.contacts);
                    assert!(
                        (width - candidate.width_m).abs() < 1e-6,
                        "{object:?}: {width} against {}",
                        candidate.width_m
                    );
                }
            }
        }
    }

    /// The near-wall scene with the three-finger gripper's objects in the bottle's place (the
    /// thesis's Table 5.4): a standing cylinder and a sphere are grasped from above there, so
    /// the object must be within the arm's reach from above.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn near_wall_plans_with_the_three_finger_gripper() {
        for object in ["cylinder", "sphere"] {
            let mut scene = Scene::from_json(include_str!("../../../assets/scenes/near_wall.json"))
                .expect("scene");
            scene.objects[0].name = object.into();
            scene.objects[0].shape =
                serde_json::from_value(serde_json::json!({ "builtin": object })).expect("shape");
            let resolved = scene.resolve_builtin().expect("resolved");
            let plan = plan_task(
                &resolved,
                &TaskRequest {
                    gripper: Some("three_finger_parallel".into()),
                    ..request(object, "a")
                },
                Algorithm::Analytical,
                &TaskOptions::default(),
                &Budget::iterations(u64::MAX),
            )
            .unwrap_or_else(|e| panic!("{object}: {e}"));
            check_plan(&resolved, &plan, "a");
            assert_eq!(plan.grasp.contacts.len(), 3, "{object}");
        }
    }

    /// Each example scene's own task plans, and its free-space stages pass a fresh collision
    /// check: transit in the scene as it was, retract in the scene as the task left it.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn every_scene_task_plans_and_its_paths_check() {
        use crate::collision::CollisionWorld;
        for (text, object, goal) in [
            (
                include_str!("../../../assets/scenes/simple.json"),
                "cube",
                "a",
            ),
            (
                include_str!("../../../assets/scenes/near_wall.json"),
                "bottle",
                "b",
            ),
            (
                include_str!("../../../assets/scenes/in_box.json"),
                "cylinder",
                "c",
            ),
            (
                include_str!("../../../assets/scenes/table_wall.json"),
                "cube",
                "b",
            ),
        ] {
            let resolved = resolved(text);
            let plan = plan_task(
                &resolved,
                &request(object, goal),
                Algorithm::Analytical,
                &TaskOptions::default(),
                &Budget::iterations(u64::MAX),
            )
            .unwrap_or_else(|e| panic!("{}: {e}", resolved.scene.name));
            check_plan(&resolved, &plan, goal);
            let before =
                CollisionWorld::from_scene(&resolved, CollisionOptions::default()).expect("world");
            if let Err(c) = before.check_path(&plan.stages[0].path) {
                panic!("{}: transit collides: {c}", resolved.scene.name);
            }
            let mut after = resolved.clone();
            after.scene.objects[plan.object].pose = placed_pose(&plan);
            let after =
                CollisionWorld::from_scene(&after, CollisionOptions::default()).expect("world");
            let retract = plan.stages.last().expect("retract");
            if let Err(c) = after.check_path(&retract.path) {
                panic!("{}: retract collides: {c}", resolved.scene.name);
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn clear_of_object_keeps_the_padding_from_red_faces() {
        use crate::shapes::BuiltinObject;
        let gripper = Gripper::builtin("two_finger_adaptive").expect("gripper");
        let mut cube = BuiltinObject::Cube.mesh();
        for face in 0..cube.face_count() {
            if cube.normals()[face].x > 0.99 {
                cube.set_forbidden(face, true, crate::mesh::DEFAULT_MESH_COLOR);
            }
        }
        let mesh = GraspMesh::new(&cube).expect("mesh");
        let object = GraspObject::new(&cube).expect("object");
        let red = forbidden_mesh(&cube).expect("red faces");
        // From above, fingers across y: the red +x side is beside the pads, not under them.
        let object_from_tcp = DAffine3::from_mat3(
            glam::DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2)
                * glam::DMat3::from_rotation_x(std::f64::consts::PI),
        );
        let travels = gripper
            .close(0, &object, &object_from_tcp)
            .expect("closes")
            .travels();
        // The gripper's distance to the red faces, the slow way: every part against the whole
        // red mesh.
        let nearest = gripper
            .shapes(0, &travels)
            .iter()
            .filter_map(|shape| {
                let (shape_from_parry, parry) = shape.geometry.parry_shape()?;
                let pose =
                    crate::robot::geometry::parry_pose(&(object_from_tcp * shape.tcp_from_shape))
                        * shape_from_parry;
                let identity = parry3d::math::Pose::IDENTITY;
                parry3d::query::distance(&pose, parry.as_ref(), &identity, &red)
                    .ok()
                    .map(|d| f64::from(d.distance))
            })
            .fold(f64::INFINITY, f64::min);
        assert!((0.005..0.05).contains(&nearest), "{nearest} m");
        let check = |padding_m: f64| {
            clear_of_object(
                &gripper,
                0,
                &travels,
                &object_from_tcp,
                &mesh,
                Some(&red),
                padding_m,
            )
        };
        assert_eq!(check(nearest - 1e-4), Ok(()));
        let error = check(nearest + 1e-4).expect_err("within the padding");
        assert!(error.ends_with("would touch a red face"), "{error}");
        assert_eq!(check(0.0), Ok(()));
    }

    /// The early body check agrees with `clear_of_object`'s: lowering the top-down TCP into the
    /// cube, the first depth where one says the body is inside is the other's too.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_early_body_check_agrees_with_the_full_one() {
        use crate::shapes::BuiltinObject;
        let gripper = Gripper::builtin("two_finger_adaptive").expect("gripper");
        let cube = BuiltinObject::Cube.mesh();
        let mesh = GraspMesh::new(&cube).expect("mesh");
        let down = glam::DMat3::from_rotation_x(std::f64::consts::PI);
        let (mut inside, mut outside) = (0, 0);
        for step in 0..40 {
            let object_from_tcp = DAffine3::from_mat3_translation(
                down,
                DVec3::new(0.0, 0.0, 0.1 - 0.004 * f64::from(step)),
            );
            let early = body_inside_object(&gripper, &object_from_tcp, &mesh);
            let full = clear_of_object(&gripper, 0, &[], &object_from_tcp, &mesh, None, 0.0);
            let full_says_body = full
                .as_ref()
                .is_err_and(|e| e == "the gripper body would be inside the object");
            assert_eq!(early, full_says_body, "step {step}: {full:?}");
            if early {
                inside += 1;
            } else {
                outside += 1;
            }
        }
        assert!(
            inside > 0 && outside > 0,
            "{inside} inside, {outside} outside"
        );
    }
}
