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
#[error("{stage}: {failure}")]
pub struct PickPlaceError {
    /// One of [`STAGES`] (or "grasp"/"place" for the end configurations).
    pub stage: &'static str,
    /// What failed.
    pub failure: StageFailure,
}

fn fail(stage: &'static str) -> impl Fn(StageFailure) -> PickPlaceError {
    move |failure| PickPlaceError { stage, failure }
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
    let object = Group::Object(task.object);
    let approach_world = task
        .world_from_tcp_grasp
        .transform_vector3(world.gripper().map_or(DVec3::Z, |g| g.approach_axis()))
        .normalize_or(DVec3::Z);
    let open = vec![0.0; task.closed_travels.len()];
    world
        .set_gripper(task.gripper_mode, &open)
        .map_err(|e| fail("close")(e.into()))?;
    let mut stages: Vec<Stage> = Vec::new();
    let mut clock_mark = budget.elapsed_secs();
    let mut push = |stages: &mut Vec<Stage>,
                    name: &'static str,
                    path: Vec<Vec<f64>>,
                    gripper: (&[f64], &[f64]),
                    holding: Option<usize>| {
        let now = budget.elapsed_secs();
        stages.push(Stage {
            name,
            robot: robot_name.to_owned(),
            path,
            gripper_start: gripper.0.to_vec(),
            gripper_end: gripper.1.to_vec(),
            holding,
            planning_secs: now - clock_mark,
        });
        clock_mark = now;
    };

    // Grasp configuration: the gripper open, touching the object allowed.
    world.allow_touch(Group::Gripper, object);
    let q_grasp = free_ik(
        world,
        &task.world_from_tcp_grasp,
        &task.home,
        options,
        "grasp",
    )
    .map_err(fail("approach"))?;
    // Approach, planned backwards from the grasp along the gripper axis.
    let mut approach = straight_line(
        world,
        &q_grasp,
        -options.approach_m * approach_world,
        &options.cartesian,
    )
    .map_err(|e| fail("approach")(e.into()))?;
    approach.reverse();
    let q_pre = approach[0].clone();
    world.disallow_touch(Group::Gripper, object);
    let transit =
        joint_stage(world, &task.home, &q_pre, options, budget, 1).map_err(fail("transit"))?;
    push(&mut stages, "transit", transit, (&open, &open), None);
    push(&mut stages, "approach", approach, (&open, &open), None);

    // Close: the fingers touch the object.
    world.allow_touch(Group::Gripper, object);
    world
        .set_gripper(task.gripper_mode, &task.closed_travels)
        .map_err(|e| fail("close")(e.into()))?;
    let report = world.check(&q_grasp);
    if !report.is_free() {
        return Err(fail("close")(StageFailure::Gripper(report.to_string())));
    }
    push(
        &mut stages,
        "close",
        vec![q_grasp.clone(), q_grasp.clone()],
        (&open, &task.closed_travels),
        None,
    );
    world
        .attach_at(task.object, &q_grasp)
        .map_err(|e| fail("close")(e.into()))?;
    world.disallow_touch(Group::Gripper, object);

    // Lift: the object leaves what it rests on.
    let resting = resting_on(world, &q_grasp, task.object);
    for &g in &resting {
        world.allow_touch(object, g);
    }
    let lift = straight_line(
        world,
        &q_grasp,
        DVec3::new(0.0, 0.0, options.lift_m),
        &options.cartesian,
    )
    .map_err(|e| fail("lift")(e.into()));
    for &g in &resting {
        world.disallow_touch(object, g);
    }
    let lift = lift?;
    let q_lifted = lift.last().cloned().unwrap_or_else(|| q_grasp.clone());
    let closed = task.closed_travels.clone();
    push(
        &mut stages,
        "lift",
        lift,
        (&closed, &closed),
        Some(task.object),
    );

    // Placement configuration: the TCP where it holds the object at the placement.
    let (_, tcp_from_object) = world
        .held()
        .ok_or_else(|| fail("transfer")(StageFailure::World(CollisionError::NotHolding)))?;
    let world_from_tcp_place = task.world_from_object_place * tcp_from_object.inverse();
    // The object may touch what it will rest on at the placement.
    let mut above = world_from_tcp_place;
    above.translation.z += options.lift_m;
    let q_above = free_ik(world, &above, &q_lifted, options, "above the placement")
        .map_err(fail("transfer"))?;
    let mut descend = {
        let arriving = arriving_on(world, &q_above, task.object, options.lift_m);
        for &g in &arriving {
            world.allow_touch(object, g);
        }
        let d = straight_line(
            world,
            &q_above,
            DVec3::new(0.0, 0.0, -options.lift_m),
            &options.cartesian,
        )
        .map_err(|e| fail("descend")(e.into()));
        for &g in &arriving {
            world.disallow_touch(object, g);
        }
        d?
    };
    let transfer =
        joint_stage(world, &q_lifted, &q_above, options, budget, 2).map_err(fail("transfer"))?;
    push(
        &mut stages,
        "transfer",
        transfer,
        (&closed, &closed),
        Some(task.object),
    );
    let q_place = descend.last().cloned().unwrap_or_else(|| q_above.clone());
    push(
        &mut stages,
        "descend",
        std::mem::take(&mut descend),
        (&closed, &closed),
        Some(task.object),
    );

    // Release and retreat.
    let placed = world
        .detach_at(&q_place)
        .map_err(|e| fail("release")(e.into()))?;
    world.allow_touch(Group::Gripper, object);
    world
        .set_gripper(task.gripper_mode, &open)
        .map_err(|e| fail("release")(e.into()))?;
    push(
        &mut stages,
        "release",
        vec![q_place.clone(), q_place.clone()],
        (&closed, &open),
        None,
    );
    let retreat = straight_line(
        world,
        &q_place,
        -options.approach_m
            * world_from_tcp_place
                .transform_vector3(world.gripper().map_or(DVec3::Z, |g| g.approach_axis())),
        &options.cartesian,
    )
    .map_err(|e| fail("retreat")(e.into()));
    world.disallow_touch(Group::Gripper, object);
    let retreat = retreat?;
    let q_retreat = retreat.last().cloned().unwrap_or_else(|| q_place.clone());
    push(&mut stages, "retreat", retreat, (&open, &open), None);
    let retract =
        joint_stage(world, &q_retreat, &task.home, options, budget, 3).map_err(fail("retract"))?;
    push(&mut stages, "retract", retract, (&open, &open), None);
    Ok(PickPlacePlan {
        stages,
        q_grasp,
        q_place,
        world_from_object_placed: crate::robot::affine_from_pose(&placed),
    })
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
}
