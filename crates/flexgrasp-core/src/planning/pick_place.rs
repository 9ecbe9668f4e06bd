//! The pick-and-place stage planner (thesis 3.3.1): from a grasp (where the TCP holds the object
//! and how far the fingers close) and a placement, the stages transit (home → pre-grasp),
//! approach (along the gripper axis), close, lift, transfer (to above the placement), descend,
//! release, retreat and retract (to home), each a checked path, concatenated for playback.
//!
//! **Touches.** During approach, close, release and retreat the gripper may touch the object it
//! grasps (never its forbidden faces: those count at every stage); during lift the held object
//! may leave the bodies it rested on, during descend it may arrive on the bodies it will rest
//! on. Transit, transfer and retract allow nothing. The caller's world is left as the task
//! leaves it: the object placed, the gripper open, no extra touches.
//!
//! **Handover** ([`plan_handover`], thesis 5.5): one robot picks the object and carries it to a
//! handover pose, the other robot (standing still meanwhile, an obstacle to the first) grasps
//! it there, the first releases and retracts, the second carries it to the placement.

use glam::{DAffine3, DVec3};
use thiserror::Error;

use super::cartesian::{CartesianError, CartesianOptions, straight_line, tcp_link};
use super::{Budget, PlanError, PlannerKind, PlannerOptions, plan_path};
use crate::collision::{Body, CollisionError, CollisionWorld, Group, PairKind};
use crate::ik::{self, Constraint, IkMode, IkOptions};

/// The stages of a pick and place, in order.
pub const STAGES: [&str; 9] = [
    "transit", "approach", "close", "lift", "transfer", "descend", "release", "retreat", "retract",
];

/// What to pick and where to put it.
#[derive(Debug, Clone, PartialEq)]
pub struct PickPlace {
    /// The object's index in the world.
    pub object: usize,
    /// The TCP at the grasp.
    pub world_from_tcp_grasp: DAffine3,
    /// The gripper mode.
    pub gripper_mode: usize,
    /// The finger travels (m from open) when the fingers touch the object.
    pub closed_travels: Vec<f64>,
    /// Where the object must end.
    pub world_from_object_place: DAffine3,
    /// Where the robot starts and ends.
    pub home: Vec<f64>,
}

/// Distances and budgets of the stages.
#[derive(Debug, Clone, PartialEq)]
pub struct PickPlaceOptions {
    /// Approach and retreat distance along the gripper axis (m).
    pub approach_m: f64,
    /// Lift height above the grasp, and descent height above the placement (m, world z).
    pub lift_m: f64,
    /// The joint-space planner of transit, transfer and retract.
    pub planner: PlannerKind,
    /// Its settings.
    pub planner_options: PlannerOptions,
    /// Iterations per joint-space stage (with the caller's time limit on top).
    pub max_iterations: u64,
    /// IK restarts when looking for a free grasp or placement configuration.
    pub ik_restarts: usize,
    /// Straight-line settings.
    pub cartesian: CartesianOptions,
    /// Placement turns about the vertical tried when the arm cannot place the object exactly as
    /// the goal says (steps of a full turn; 1: the goal's orientation only). The thesis's goals
    /// are points on the table.
    pub place_yaw_steps: usize,
    /// Seed of the planners and IK restarts.
    pub seed: u64,
}

impl Default for PickPlaceOptions {
    fn default() -> Self {
        Self {
            approach_m: 0.08,
            lift_m: 0.1,
            planner: PlannerKind::RrtConnect,
            planner_options: PlannerOptions {
                shortcut_attempts: 40,
                ..PlannerOptions::default()
            },
            max_iterations: 20_000,
            ik_restarts: 30,
            cartesian: CartesianOptions::default(),
            place_yaw_steps: 8,
            seed: 0,
        }
    }
}

/// One stage: the joint path and the finger travels at its start and end (they change only
/// while closing and releasing).
#[derive(Debug, Clone, PartialEq)]
pub struct Stage {
    /// One of [`STAGES`].
    pub name: &'static str,
    /// The robot's name.
    pub robot: String,
    /// Joint configurations, the first being where the previous stage ended.
    pub path: Vec<Vec<f64>>,
    /// Finger travels at the start (m from open).
    pub gripper_start: Vec<f64>,
    /// Finger travels at the end.
    pub gripper_end: Vec<f64>,
    /// The object held during the stage.
    pub holding: Option<usize>,
    /// Seconds the stage took to plan (by the budget's clock; 0 without one).
    pub planning_secs: f64,
}

/// A planned pick and place.
#[derive(Debug, Clone, PartialEq)]
pub struct PickPlacePlan {
    /// The stages in order.
    pub stages: Vec<Stage>,
    /// The grasp configuration.
    pub q_grasp: Vec<f64>,
    /// The placement configuration.
    pub q_place: Vec<f64>,
    /// Where the object ended.
    pub world_from_object_placed: DAffine3,
    /// Seconds spent on inverse kinematics (grasp, pre-grasp and placement configurations, by
    /// the budget's clock), not counted in the stages' `planning_secs`.
    pub ik_secs: f64,
}

/// What failed in a stage.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StageFailure {
    /// No collision-free IK solution for a stage's end pose.
    #[error("no collision-free arm configuration reaches the {what} pose ({detail})")]
    Unreachable {
        /// "grasp", "pre-grasp", "placement".
        what: &'static str,
        /// The last IK or collision verdict.
        detail: String,
    },
    /// A joint-space stage found no path.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// A straight-line stage failed.
    #[error(transparent)]
    Cartesian(#[from] CartesianError),
    /// The collision world refused a change (no gripper, bad object).
    #[error(transparent)]
    World(#[from] CollisionError),
    /// The gripper collides when closed or opened.
    #[error("the gripper collides when its fingers move: {0}")]
    Gripper(String),
}

/// A pick and place that failed, and in which stage.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{stage}{}: {failure}", robot.as_ref().map_or_else(String::new, |r| format!(" ({r})")))]
pub struct PickPlaceError {
    /// One of [`STAGES`].
    pub stage: &'static str,
    /// The robot, when several take part.
    pub robot: Option<String>,
    /// What failed.
    pub failure: StageFailure,
}

fn fail(stage: &'static str) -> impl Fn(StageFailure) -> PickPlaceError {
    move |failure| PickPlaceError {
        stage,
        robot: None,
        failure,
    }
}

/// Records stages with the time each took by the budget's clock.
struct Recorder<'b, 'a> {
    budget: &'b Budget<'a>,
    robot: String,
    mark: f64,
    stages: Vec<Stage>,
    ik_secs: f64,
}

impl<'b, 'a> Recorder<'b, 'a> {
    fn new(budget: &'b Budget<'a>, robot: &str) -> Self {
        Self {
            budget,
            robot: robot.to_owned(),
            mark: budget.elapsed_secs(),
            stages: Vec::new(),
            ik_secs: 0.0,
        }
    }

    /// Books the time since the last mark as inverse kinematics (end configurations and
    /// straight lines), not as the next stage's.
    fn ik_done(&mut self) {
        let now = self.budget.elapsed_secs();
        self.ik_secs += now - self.mark;
        self.mark = now;
    }

    fn push(
        &mut self,
        name: &'static str,
        path: Vec<Vec<f64>>,
        gripper: (&[f64], &[f64]),
        holding: Option<usize>,
    ) {
        let now = self.budget.elapsed_secs();
        self.stages.push(Stage {
            name,
            robot: self.robot.clone(),
            path,
            gripper_start: gripper.0.to_vec(),
            gripper_end: gripper.1.to_vec(),
            holding,
            planning_secs: now - self.mark,
        });
        self.mark = now;
    }
}

/// The gripper's approach axis in the world for the TCP at `world_from_tcp`.
fn approach_in_world(world: &CollisionWorld, world_from_tcp: &DAffine3) -> DVec3 {
    world_from_tcp
        .transform_vector3(world.gripper().map_or(DVec3::Z, |g| g.approach_axis()))
        .normalize_or(DVec3::Z)
}

/// The first half of a pick: transit from `start` to the pre-grasp, approach, close, attach.
/// Returns the stages and the grasp configuration; the object is held afterwards.
fn pick(
    world: &mut CollisionWorld,
    recorder: &mut Recorder<'_, '_>,
    task: &PickPlace,
    start: &[f64],
    options: &PickPlaceOptions,
) -> Result<Vec<f64>, PickPlaceError> {
    let object = Group::Object(task.object);
    let approach_world = approach_in_world(world, &task.world_from_tcp_grasp);
    let open = vec![0.0; task.closed_travels.len()];
    world
        .set_gripper(task.gripper_mode, &open)
        .map_err(|e| fail("close")(e.into()))?;
    // Grasp configuration: the gripper open, touching the object allowed.
    recorder.budget.report("ik");
    world.allow_touch(Group::Gripper, object);
    let found = free_ik(world, &task.world_from_tcp_grasp, start, options, "grasp");
    // Approach, planned backwards from the grasp along the gripper axis.
    let approach = found.map_err(fail("approach")).and_then(|q_grasp| {
        straight_line(
            world,
            &q_grasp,
            -options.approach_m * approach_world,
            &options.cartesian,
        )
        .map_err(|e| fail("approach")(e.into()))
    });
    world.disallow_touch(Group::Gripper, object);
    recorder.ik_done();
    let mut approach = approach?;
    approach.reverse();
    let q_pre = approach[0].clone();
    let q_grasp = approach.last().cloned().unwrap_or_else(|| q_pre.clone());
    recorder.budget.report("transit");
    let transit =
        joint_stage(world, start, &q_pre, options, recorder.budget, 1).map_err(fail("transit"))?;
    recorder.push("transit", transit, (&open, &open), None);
    recorder.push("approach", approach, (&open, &open), None);

    // Close: the fingers touch the object.
    world.allow_touch(Group::Gripper, object);
    let closed = world
        .set_gripper(task.gripper_mode, &task.closed_travels)
        .map_err(|e| fail("close")(e.into()))
        .and_then(|()| {
            let report = world.check(&q_grasp);
            if report.is_free() {
                Ok(())
            } else {
                Err(fail("close")(StageFailure::Gripper(report.to_string())))
            }
        })
        .and_then(|()| {
            world
                .attach_at(task.object, &q_grasp)
                .map_err(|e| fail("close")(e.into()))
        });
    world.disallow_touch(Group::Gripper, object);
    closed?;
    recorder.push(
        "close",
        vec![q_grasp.clone(), q_grasp.clone()],
        (&open, &task.closed_travels),
        None,
    );
    Ok(q_grasp)
}

/// A straight move of the held object by `offset_in_world` from `q`, away from what it touches
/// there ("lift").
fn lift(
    world: &mut CollisionWorld,
    recorder: &mut Recorder<'_, '_>,
    task: &PickPlace,
    q: &[f64],
    offset_in_world: DVec3,
    options: &PickPlaceOptions,
) -> Result<Vec<f64>, PickPlaceError> {
    let object = Group::Object(task.object);
    let resting = resting_on(world, q, task.object);
    for &g in &resting {
        world.allow_touch(object, g);
    }
    let lifted = straight_line(world, q, offset_in_world, &options.cartesian)
        .map_err(|e| fail("lift")(e.into()));
    for &g in &resting {
        world.disallow_touch(object, g);
    }
    let lifted = lifted?;
    let end = lifted.last().cloned().unwrap_or_else(|| q.to_vec());
    let closed = task.closed_travels.clone();
    recorder.push("lift", lifted, (&closed, &closed), Some(task.object));
    Ok(end)
}

/// Where `carry` puts the held object: the pose, the height it descends from, and how many
/// turns about the vertical it may try.
#[derive(Debug, Clone, Copy)]
struct Placement {
    world_from_object: DAffine3,
    descend_m: f64,
    yaw_steps: usize,
}

/// The placements `carry` tries, in its order: `world_from_object_place` turned about the
/// vertical through the object's origin in `yaw_steps` steps of a full turn, smallest turns first
/// (0, +45°, -45°, +90°, ... for 8 steps; 0 or 1 step: the placement as given).
pub(crate) fn placement_turns(
    world_from_object_place: &DAffine3,
    yaw_steps: usize,
) -> impl Iterator<Item = DAffine3> + '_ {
    let steps = yaw_steps.max(1);
    (0..steps).map(move |k| {
        let turn = k.div_ceil(2) as f64 * std::f64::consts::TAU / steps as f64;
        let yaw = if k % 2 == 1 { turn } else { -turn };
        let mut turned = DAffine3::from_rotation_z(yaw) * *world_from_object_place;
        turned.translation = world_from_object_place.translation;
        turned
    })
}

/// Carries the held object from `from` to `world_from_object_place`: transfer to `descend_m`
/// above it, then descend (no descend stage when `descend_m` is 0). The placement may be turned
/// about the vertical in `yaw_steps` steps of a full turn (1: exactly as given) when the arm
/// cannot reach it as given. Returns the placement configuration.
fn carry(
    world: &mut CollisionWorld,
    recorder: &mut Recorder<'_, '_>,
    task: &PickPlace,
    from: &[f64],
    place: Placement,
    options: &PickPlaceOptions,
) -> Result<Vec<f64>, PickPlaceError> {
    let Placement {
        world_from_object: world_from_object_place,
        descend_m,
        yaw_steps,
    } = place;
    let world_from_object_place = &world_from_object_place;
    let object = Group::Object(task.object);
    let (_, tcp_from_object) = world
        .held()
        .ok_or_else(|| fail("transfer")(StageFailure::World(CollisionError::NotHolding)))?;
    let what = if descend_m > 0.0 {
        "above the placement"
    } else {
        "placement"
    };
    let mut failure = None;
    let mut found = None;
    for turned in placement_turns(world_from_object_place, yaw_steps) {
        let world_from_tcp_place = turned * tcp_from_object.inverse();
        let mut above = world_from_tcp_place;
        above.translation.z += descend_m;
        let q_above = match free_ik(world, &above, from, options, what) {
            Ok(q) => q,
            Err(e) => {
                failure.get_or_insert(fail("transfer")(e));
                continue;
            }
        };
        if descend_m <= 0.0 {
            found = Some((q_above, None));
            break;
        }
        // The object may arrive on what it will rest on.
        let arriving = arriving_on(world, &q_above, task.object, descend_m);
        for &g in &arriving {
            world.allow_touch(object, g);
        }
        let d = straight_line(
            world,
            &q_above,
            DVec3::new(0.0, 0.0, -descend_m),
            &options.cartesian,
        );
        for &g in &arriving {
            world.disallow_touch(object, g);
        }
        match d {
            Ok(d) => {
                found = Some((q_above, Some(d)));
                break;
            }
            Err(e) => {
                failure.get_or_insert(fail("descend")(e.into()));
            }
        }
    }
    recorder.ik_done();
    let (q_above, descend) = match found {
        Some(found) => found,
        None => {
            return Err(failure.unwrap_or_else(|| {
                fail("transfer")(StageFailure::Unreachable {
                    what,
                    detail: "no placement orientation tried".into(),
                })
            }));
        }
    };
    recorder.budget.report("transfer");
    let transfer = joint_stage(world, from, &q_above, options, recorder.budget, 2)
        .map_err(fail("transfer"))?;
    let closed = task.closed_travels.clone();
    recorder.push("transfer", transfer, (&closed, &closed), Some(task.object));
    Ok(match descend {
        Some(d) => {
            let q_place = d.last().cloned().unwrap_or_else(|| q_above.clone());
            recorder.push("descend", d, (&closed, &closed), Some(task.object));
            q_place
        }
        None => q_above,
    })
}

/// Opens the gripper at `q_place` (leaving the held object there, if any), retreats along the
/// gripper axis and retracts to `home`. Returns where the object was left, if it was held.
fn release(
    world: &mut CollisionWorld,
    recorder: &mut Recorder<'_, '_>,
    task: &PickPlace,
    q_place: &[f64],
    home: &[f64],
    options: &PickPlaceOptions,
) -> Result<Option<DAffine3>, PickPlaceError> {
    let object = Group::Object(task.object);
    let placed = if world.held().is_some() {
        let pose = world
            .detach_at(q_place)
            .map_err(|e| fail("release")(e.into()))?;
        Some(crate::robot::affine_from_pose(&pose))
    } else {
        None
    };
    let open = vec![0.0; task.closed_travels.len()];
    let closed = task.closed_travels.clone();
    world.allow_touch(Group::Gripper, object);
    let retreat = world
        .set_gripper(task.gripper_mode, &open)
        .map_err(|e| fail("release")(e.into()))
        .and_then(|()| {
            world
                .world_from_tcp(q_place)
                .map_err(|e| fail("retreat")(StageFailure::Gripper(e.to_string())))
        })
        .and_then(|world_from_tcp| {
            let back = -options.approach_m * approach_in_world(world, &world_from_tcp);
            straight_line(world, q_place, back, &options.cartesian)
                .map_err(|e| fail("retreat")(e.into()))
        });
    world.disallow_touch(Group::Gripper, object);
    let retreat = retreat?;
    recorder.push(
        "release",
        vec![q_place.to_vec(), q_place.to_vec()],
        (&closed, &open),
        None,
    );
    let q_retreat = retreat.last().cloned().unwrap_or_else(|| q_place.to_vec());
    recorder.push("retreat", retreat, (&open, &open), None);
    recorder.budget.report("retract");
    let retract = joint_stage(world, &q_retreat, home, options, recorder.budget, 3)
        .map_err(fail("retract"))?;
    recorder.push("retract", retract, (&open, &open), None);
    Ok(placed)
}

/// Plans `task` in `world` (its active robot; see the module documentation). Stage timings come
/// from `budget`'s clock, which also limits every joint-space stage.
pub fn plan_pick_place(
    world: &mut CollisionWorld,
    robot_name: &str,
    task: &PickPlace,
    options: &PickPlaceOptions,
    budget: &Budget<'_>,
) -> Result<PickPlacePlan, PickPlaceError> {
    let mut recorder = Recorder::new(budget, robot_name);
    let q_grasp = pick(world, &mut recorder, task, &task.home, options)?;
    let q_lifted = lift(
        world,
        &mut recorder,
        task,
        &q_grasp,
        DVec3::new(0.0, 0.0, options.lift_m),
        options,
    )?;
    let q_place = carry(
        world,
        &mut recorder,
        task,
        &q_lifted,
        Placement {
            world_from_object: task.world_from_object_place,
            descend_m: options.lift_m,
            yaw_steps: options.place_yaw_steps,
        },
        options,
    )?;
    let placed = release(world, &mut recorder, task, &q_place, &task.home, options)?;
    Ok(PickPlacePlan {
        stages: recorder.stages,
        q_grasp,
        q_place,
        world_from_object_placed: placed.unwrap_or(task.world_from_object_place),
        ik_secs: recorder.ik_secs,
    })
}

/// A handover between two robots of one scene (thesis 5.5).
#[derive(Debug, Clone, PartialEq)]
pub struct Handover {
    /// The object's index.
    pub object: usize,
    /// The robot that picks the object (index into the robots).
    pub giver: usize,
    /// The robot that takes it over and places it.
    pub taker: usize,
    /// The giver's pick: grasp, gripper, closing; `world_from_object_place` is ignored and
    /// `home` is the giver's.
    pub giver_task: PickPlace,
    /// Where the giver presents the object.
    pub world_from_object_handover: DAffine3,
    /// The taker's grasp in the object's frame (`object_from_tcp`).
    pub object_from_taker_tcp: DAffine3,
    /// The taker's gripper mode and closing travels.
    pub taker_mode: usize,
    /// The taker's finger travels at contact.
    pub taker_travels: Vec<f64>,
    /// Where the taker puts the object.
    pub world_from_object_place: DAffine3,
    /// The taker's home.
    pub taker_home: Vec<f64>,
}

/// Plans a handover: the giver picks, lifts and presents the object; the taker (the giver standing
/// still, an obstacle) approaches and closes; the giver releases, retreats and retracts; the taker
/// pulls back along its gripper axis, carries the object to the placement, releases and retracts.
/// Every stage is planned in a world where the other robot stands where it is at that time.
/// `robots` are the scene's robots (see [`CollisionWorld::new`]).
pub fn plan_handover(
    resolved: &crate::scene::ResolvedScene,
    robots: &[crate::collision::CollisionRobot],
    task: &Handover,
    collision: crate::collision::CollisionOptions,
    options: &PickPlaceOptions,
    budget: &Budget<'_>,
) -> Result<Vec<Stage>, PickPlaceError> {
    let mut acting = task.giver;
    handover_stages(
        resolved,
        robots,
        task,
        collision,
        options,
        budget,
        &mut acting,
    )
    .map_err(|mut e| {
        e.robot = robots.get(acting).map(|r| r.name.clone());
        e
    })
}

fn handover_stages(
    resolved: &crate::scene::ResolvedScene,
    robots: &[crate::collision::CollisionRobot],
    task: &Handover,
    collision: crate::collision::CollisionOptions,
    options: &PickPlaceOptions,
    budget: &Budget<'_>,
    acting: &mut usize,
) -> Result<Vec<Stage>, PickPlaceError> {
    let world_error = |stage: &'static str| move |e: CollisionError| fail(stage)(e.into());
    let (giver, taker) = (task.giver, task.taker);
    let name = |i: usize| robots.get(i).map_or_else(String::new, |r| r.name.clone());
    let with = |active: usize, other: usize, other_q: &[f64]| {
        let mut all = robots.to_vec();
        if let Some(r) = all.get_mut(other) {
            r.configuration = other_q.to_vec();
        }
        CollisionWorld::new(resolved, all, active, collision)
    };
    // 1. The giver picks, lifts and carries the object to the handover pose (taker at home).
    let mut g_world = with(giver, taker, &task.taker_home).map_err(world_error("transit"))?;
    let mut g_rec = Recorder::new(budget, &name(giver));
    let g = &task.giver_task;
    let q_g_grasp = pick(&mut g_world, &mut g_rec, g, &g.home, options)?;
    let q_g_lifted = lift(
        &mut g_world,
        &mut g_rec,
        g,
        &q_g_grasp,
        DVec3::new(0.0, 0.0, options.lift_m),
        options,
    )?;
    let q_g_hand = carry(
        &mut g_world,
        &mut g_rec,
        g,
        &q_g_lifted,
        Placement {
            world_from_object: task.world_from_object_handover,
            descend_m: 0.0,
            yaw_steps: 1,
        },
        options,
    )?;
    let mut stages = g_rec.stages;
    // 2. The taker approaches and closes, the giver standing at the handover with the object.
    let taker_task = PickPlace {
        object: task.object,
        world_from_tcp_grasp: task.world_from_object_handover * task.object_from_taker_tcp,
        gripper_mode: task.taker_mode,
        closed_travels: task.taker_travels.clone(),
        world_from_object_place: task.world_from_object_place,
        home: task.taker_home.clone(),
    };
    let handover_pose = crate::robot::pose_from_affine(&task.world_from_object_handover);
    *acting = taker;
    let mut t_world = with(taker, giver, &q_g_hand).map_err(world_error("transit"))?;
    t_world
        .set_object_pose(task.object, handover_pose)
        .map_err(world_error("transit"))?;
    let mut t_rec = Recorder::new(budget, &name(taker));
    let q_t_grasp = pick(
        &mut t_world,
        &mut t_rec,
        &taker_task,
        &task.taker_home,
        options,
    )?;
    stages.append(&mut t_rec.stages);
    // 3. The giver lets go and goes home, the taker holding the object.
    *acting = giver;
    let mut g_world = with(giver, taker, &q_t_grasp).map_err(world_error("release"))?;
    g_world
        .set_object_pose(task.object, handover_pose)
        .map_err(world_error("release"))?;
    g_world
        .set_gripper(g.gripper_mode, &g.closed_travels)
        .map_err(world_error("release"))?;
    let mut g_rec = Recorder::new(budget, &name(giver));
    release(&mut g_world, &mut g_rec, g, &q_g_hand, &g.home, options)?;
    stages.append(&mut g_rec.stages);
    // 4. The taker pulls back, carries, places and goes home (the giver at home).
    *acting = taker;
    let mut t_world = with(taker, giver, &g.home).map_err(world_error("lift"))?;
    t_world
        .set_object_pose(task.object, handover_pose)
        .map_err(world_error("lift"))?;
    t_world
        .set_gripper(task.taker_mode, &task.taker_travels)
        .map_err(world_error("lift"))?;
    t_world
        .attach_at(task.object, &q_t_grasp)
        .map_err(world_error("lift"))?;
    let mut t_rec = Recorder::new(budget, &name(taker));
    let world_from_tcp = t_world
        .world_from_tcp(&q_t_grasp)
        .map_err(|e| fail("lift")(StageFailure::Gripper(e.to_string())))?;
    let back = -options.approach_m * approach_in_world(&t_world, &world_from_tcp);
    let q_t_back = lift(
        &mut t_world,
        &mut t_rec,
        &taker_task,
        &q_t_grasp,
        back,
        options,
    )?;
    let q_t_place = carry(
        &mut t_world,
        &mut t_rec,
        &taker_task,
        &q_t_back,
        Placement {
            world_from_object: task.world_from_object_place,
            descend_m: options.lift_m,
            yaw_steps: options.place_yaw_steps,
        },
        options,
    )?;
    release(
        &mut t_world,
        &mut t_rec,
        &taker_task,
        &q_t_place,
        &task.taker_home,
        options,
    )?;
    stages.append(&mut t_rec.stages);
    Ok(stages)
}

/// A joint-space stage with the task's planner.
fn joint_stage(
    world: &CollisionWorld,
    from: &[f64],
    to: &[f64],
    options: &PickPlaceOptions,
    budget: &Budget<'_>,
    salt: u64,
) -> Result<Vec<Vec<f64>>, StageFailure> {
    let mut planner = options.planner.create(&options.planner_options);
    let limited = budget.with_iteration_cap(options.max_iterations);
    let planned = plan_path(
        world,
        from,
        to,
        planner.as_mut(),
        &options.planner_options,
        &limited,
        options.seed.wrapping_mul(31).wrapping_add(salt),
    )?;
    Ok(planned.path)
}

/// A collision-free IK solution for the TCP at `world_from_tcp`, trying seeded restarts.
fn free_ik(
    world: &CollisionWorld,
    world_from_tcp: &DAffine3,
    near: &[f64],
    options: &PickPlaceOptions,
    what: &'static str,
) -> Result<Vec<f64>, StageFailure> {
    let (mount, flange_from_tcp) = tcp_link(world);
    let constraint = Constraint::frame_pose(mount, flange_from_tcp, *world_from_tcp);
    let mut detail = String::from("no attempt");
    for attempt in 0..options.ik_restarts.max(1) {
        let ik_options = IkOptions {
            position_tolerance_m: 1e-4,
            rotation_tolerance_rad: 1e-3,
            max_restarts: 20,
            seed: options
                .seed
                .wrapping_mul(1_000)
                .wrapping_add(attempt as u64),
            mode: if attempt == 0 {
                IkMode::Nearby
            } else {
                IkMode::Global
            },
            ..IkOptions::default()
        };
        match ik::solve(
            world.robot(),
            std::slice::from_ref(&constraint),
            near,
            &ik_options,
        ) {
            Ok(solution) => {
                let report = world.check(&solution.q);
                if report.is_free() {
                    return Ok(solution.q);
                }
                detail = format!("the arm collides there: {report}");
            }
            Err(e) => detail = e.to_string(),
        }
    }
    Err(StageFailure::Unreachable { what, detail })
}

/// The bodies the held object touches at `q` (what it rests on when grasped).
fn resting_on(world: &CollisionWorld, q: &[f64], object: usize) -> Vec<Group> {
    let mut groups = Vec::new();
    for c in world.check_all(q).collisions {
        if !matches!(c.kind, PairKind::ObjectObstacle | PairKind::ObjectObject) {
            continue;
        }
        let group = match (c.a, c.b) {
            (Body::Object(o), Body::Obstacle(k)) | (Body::Obstacle(k), Body::Object(o))
                if o == object =>
            {
                Group::Obstacle(k)
            }
            (Body::Object(o), Body::Object(p)) if o == object => Group::Object(p),
            (Body::Object(p), Body::Object(o)) if o == object => Group::Object(p),
            _ => continue,
        };
        if !groups.contains(&group) {
            groups.push(group);
        }
    }
    groups
}

/// The bodies the held object will touch at the bottom of a descent of `drop_m` from `q_above`
/// (found by checking the configuration at the end of the straight line without touches).
fn arriving_on(world: &CollisionWorld, q_above: &[f64], object: usize, drop_m: f64) -> Vec<Group> {
    let Ok(world_from_tcp) = world.world_from_tcp(q_above) else {
        return Vec::new();
    };
    let mut target = world_from_tcp;
    target.translation.z -= drop_m;
    let (mount, flange_from_tcp) = tcp_link(world);
    let constraint = Constraint::frame_pose(mount, flange_from_tcp, target);
    let ik_options = IkOptions {
        mode: IkMode::Nearby,
        max_restarts: 3,
        ..IkOptions::default()
    };
    match ik::solve(world.robot(), &[constraint], q_above, &ik_options) {
        Ok(solution) => resting_on(world, &solution.q, object),
        Err(_) => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use glam::{DQuat, DVec3};

    use super::*;
    use crate::collision::CollisionOptions;
    use crate::robot::affine_from_pose;
    use crate::scene::Scene;

    const SIMPLE: &str = include_str!("../../../../assets/scenes/simple.json");

    /// A top-down two-finger grasp of the cube in the middle of its height, and the closing.
    pub(crate) fn cube_task(world: &CollisionWorld, mesh: &crate::mesh::TriangleMesh) -> PickPlace {
        let world_from_object = affine_from_pose(&world.object_pose(0).expect("cube"));
        let (lo, hi) = mesh.bounds();
        // Centred on the cube, the pads' 35 mm reaching down to 8 mm above the table.
        let mut middle = (lo + hi).as_dvec3() * 0.5;
        middle.z = f64::from(hi.z) - 0.0095;
        let centre = world_from_object.transform_point3(middle);
        let world_from_tcp_grasp = DAffine3::from_rotation_translation(
            DQuat::from_rotation_x(std::f64::consts::PI),
            centre,
        );
        let gripper = world.gripper().expect("gripper");
        let closure = gripper
            .close_on_mesh(
                0,
                mesh,
                &(world_from_object.inverse() * world_from_tcp_grasp),
            )
            .expect("the fingers close on the cube");
        let mut world_from_object_place = world_from_object;
        world_from_object_place.translation = DVec3::new(0.5, 0.3, world_from_object.translation.z);
        PickPlace {
            object: 0,
            world_from_tcp_grasp,
            gripper_mode: 0,
            closed_travels: closure.travels(),
            world_from_object_place,
            home: world.robot().home().to_vec(),
        }
    }

    fn simple() -> (CollisionWorld, crate::mesh::TriangleMesh) {
        let scene = Scene::from_json(SIMPLE).expect("scene");
        let resolved = scene.resolve_builtin().expect("resolved");
        let mesh = resolved.object_meshes[0].clone();
        let world =
            CollisionWorld::from_scene(&resolved, CollisionOptions::default()).expect("world");
        (world, mesh)
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn cube_is_picked_and_placed() {
        let (mut world, mesh) = simple();
        let task = cube_task(&world, &mesh);
        let plan = plan_pick_place(
            &mut world,
            "iiwa",
            &task,
            &PickPlaceOptions::default(),
            &Budget::iterations(u64::MAX),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let names: Vec<&str> = plan.stages.iter().map(|s| s.name).collect();
        assert_eq!(names, STAGES);
        // Stages join up, start and end at home.
        assert_eq!(plan.stages[0].path[0], task.home);
        assert_eq!(
            plan.stages.last().and_then(|s| s.path.last()),
            Some(&task.home)
        );
        for w in plan.stages.windows(2) {
            assert_eq!(
                w[0].path.last(),
                w[1].path.first(),
                "{} → {}",
                w[0].name,
                w[1].name
            );
        }
        // The object ended where asked.
        let placed = world.object_pose(0).expect("cube");
        let error =
            (placed.position.as_dvec3() - task.world_from_object_place.translation).length();
        assert!(error < 1e-3, "placed {error} m off");
        assert!(world.held().is_none());
        // The TCP is at the grasp at the end of the approach.
        let tcp = world.world_from_tcp(&plan.q_grasp).expect("fk");
        assert!((tcp.translation - task.world_from_tcp_grasp.translation).length() < 1e-3);
        // Transit and retract are free in the final world without touches; the gripper closes
        // only in "close" and opens only in "release".
        for s in &plan.stages {
            let moves = s.gripper_start != s.gripper_end;
            assert_eq!(
                moves,
                s.name == "close" || s.name == "release",
                "{}",
                s.name
            );
        }
        assert!(world.check_path(&plan.stages[8].path).is_ok());
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn unreachable_placement_names_the_stage() {
        let (mut world, mesh) = simple();
        let mut task = cube_task(&world, &mesh);
        task.world_from_object_place.translation = DVec3::new(3.0, 0.0, 0.2);
        let e = plan_pick_place(
            &mut world,
            "iiwa",
            &task,
            &PickPlaceOptions {
                ik_restarts: 2,
                ..PickPlaceOptions::default()
            },
            &Budget::iterations(u64::MAX),
        )
        .expect_err("3 m away is out of reach");
        assert_eq!(e.stage, "transfer");
        assert!(matches!(e.failure, StageFailure::Unreachable { .. }), "{e}");
        assert!(e.to_string().contains("placement"), "{e}");
    }

    const INDUSTRY: &str = include_str!("../../../../assets/scenes/industry_line.json");

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn two_arms_hand_the_bar_over() {
        use crate::collision::CollisionRobot;
        let scene = Scene::from_json(INDUSTRY).expect("scene");
        let resolved = scene.resolve_builtin().expect("resolved");
        let robots: Vec<CollisionRobot> = (0..2)
            .map(|i| CollisionRobot::from_scene(&scene, i).expect("robot"))
            .collect();
        let mesh = resolved.object_meshes[0].clone();
        let world_from_object = affine_from_pose(&scene.objects[0].pose);
        let gripper = robots[0].gripper.clone().expect("gripper");
        // The left arm holds the bar's top from above; the right arm its lower half from the side.
        let object_from_giver_tcp = DAffine3::from_rotation_translation(
            DQuat::from_rotation_x(std::f64::consts::PI),
            DVec3::new(0.0, 0.0, 0.08 - 0.0095),
        );
        let giver_travels = gripper
            .close_on_mesh(0, &mesh, &object_from_giver_tcp)
            .expect("giver closes")
            .travels();
        // TCP x (closing) along the bar's y, TCP z (approach) along the bar's -x.
        let rotation = DQuat::from_mat3(&glam::DMat3::from_cols(
            DVec3::Y,
            DVec3::NEG_Z,
            DVec3::NEG_X,
        ));
        let object_from_taker_tcp =
            DAffine3::from_rotation_translation(rotation, DVec3::new(0.0, 0.0, -0.035));
        let taker_travels = gripper
            .close_on_mesh(0, &mesh, &object_from_taker_tcp)
            .expect("taker closes")
            .travels();
        let goal = |name: &str| affine_from_pose(&scene.goals[name]);
        let task = Handover {
            object: 0,
            giver: 0,
            taker: 1,
            giver_task: PickPlace {
                object: 0,
                world_from_tcp_grasp: world_from_object * object_from_giver_tcp,
                gripper_mode: 0,
                closed_travels: giver_travels,
                world_from_object_place: goal("handover"),
                home: robots[0].model.home().to_vec(),
            },
            world_from_object_handover: goal("handover"),
            object_from_taker_tcp,
            taker_mode: 0,
            taker_travels,
            world_from_object_place: goal("a"),
            taker_home: robots[1].model.home().to_vec(),
        };
        let stages = plan_handover(
            &resolved,
            &robots,
            &task,
            CollisionOptions::default(),
            &PickPlaceOptions::default(),
            &Budget::iterations(u64::MAX),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let order: Vec<(String, &str)> = stages.iter().map(|s| (s.robot.clone(), s.name)).collect();
        let expected: Vec<(String, &str)> = [
            ("left", "transit"),
            ("left", "approach"),
            ("left", "close"),
            ("left", "lift"),
            ("left", "transfer"),
            ("right", "transit"),
            ("right", "approach"),
            ("right", "close"),
            ("left", "release"),
            ("left", "retreat"),
            ("left", "retract"),
            ("right", "lift"),
            ("right", "transfer"),
            ("right", "descend"),
            ("right", "release"),
            ("right", "retreat"),
            ("right", "retract"),
        ]
        .iter()
        .map(|(r, n)| ((*r).to_owned(), *n))
        .collect();
        assert_eq!(order, expected);
        // Each robot's stages join up and each robot ends at home.
        for robot in ["left", "right"] {
            let mine: Vec<&Stage> = stages.iter().filter(|s| s.robot == robot).collect();
            for w in mine.windows(2) {
                assert_eq!(
                    w[0].path.last(),
                    w[1].path.first(),
                    "{robot} {} → {}",
                    w[0].name,
                    w[1].name
                );
            }
            let home = &robots[if robot == "left" { 0 } else { 1 }]
                .model
                .home()
                .to_vec();
            assert_eq!(
                mine.last().and_then(|s| s.path.last()),
                Some(home),
                "{robot}"
            );
        }
        // The right arm's TCP at its grasp holds the bar at the handover pose.
        let taker_close = stages
            .iter()
            .find(|s| s.robot == "right" && s.name == "close")
            .expect("close");
        let world_from_tcp = robots[1].gripper.as_ref().expect("gripper").world_from_tcp(
            &robots[1]
                .model
                .world_from_link(&taker_close.path[0], robots[1].mount_link)
                .expect("fk"),
        );
        let expected_tcp = goal("handover") * object_from_taker_tcp;
        assert!((world_from_tcp.translation - expected_tcp.translation).length() < 1e-3);
    }
}
