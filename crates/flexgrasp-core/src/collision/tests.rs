//! Tests of the collision world: known verdicts, edges, padding, grasping, forbidden faces and the
//! example scenes.

use std::f64::consts::FRAC_PI_2;

use glam::{DQuat, DVec3};

use super::*;
use crate::robot::SplitMix64;
use crate::scene::Scene;

const HOME: [f64; 7] = crate::robot::iiwa14::HOME;
/// Shoulder and elbow folded down: the wrist hits the base.
const FOLDED: [f64; 7] = [0.0, 2.0, 0.0, -2.0, 0.0, 0.0, 0.0];
/// Reaching down through the table top in front of the robot.
const INTO_TABLE: [f64; 7] = [0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0];

const ROBOT: &str = r#"{"name": "iiwa", "model": "iiwa14", "gripper": "two_finger_adaptive"}"#;
const FLOOR: &str = r#"{"name": "floor", "shape": {"plane": {}}}"#;
const TABLE: &str = r#"{"name": "table", "shape": {"box": {"size": [0.6, 1.2, 0.2]}},
    "pose": {"position": [0.65, 0, 0.1], "quaternion_xyzw": [0, 0, 0, 1]}}"#;

fn scene(padding: f64, obstacles: &[&str], objects: &[&str]) -> Scene {
    let text = format!(
        r#"{{"name": "test", "padding": {padding}, "robots": [{ROBOT}],
            "obstacles": [{}], "objects": [{}]}}"#,
        obstacles.join(","),
        objects.join(",")
    );
    Scene::from_json(&text).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

fn world_of(scene: &Scene) -> CollisionWorld {
    let resolved = scene.resolve_builtin().expect("resolve");
    CollisionWorld::from_scene(&resolved, CollisionOptions::default()).expect("world")
}

fn world(padding: f64, obstacles: &[&str], objects: &[&str]) -> CollisionWorld {
    world_of(&scene(padding, obstacles, objects))
}

fn with_q2(q2: f64) -> [f64; 7] {
    let mut q = HOME;
    q[1] = q2;
    q
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn known_free_and_colliding_configurations() {
    let world = world(0.01, &[FLOOR, TABLE], &[]);
    assert!(world.is_free(&HOME));
    assert!(world.check(&HOME).is_free());
    assert_eq!(world.check(&HOME).to_string(), "free");

    assert!(!world.is_free(&INTO_TABLE));
    let first = world.check(&INTO_TABLE);
    assert_eq!(first.collisions.len(), 1, "check stops at the first pair");
    let all = world.check_all(&INTO_TABLE);
    assert!(all.collisions.len() > 1, "{all}");
    assert!(
        all.collisions
            .iter()
            .all(|c| c.kind == PairKind::RobotObstacle)
    );
    assert!(
        all.collisions
            .iter()
            .any(|c| c.to_string() == "gripper body vs table" && c.b == Body::Obstacle(1)),
        "{all}"
    );
    assert!(
        all.collisions
            .iter()
            .any(|c| c.to_string() == "pad left vs table")
    );

    // Robot-obstacle checks off: the same configuration is free.
    let mut world = world;
    world.set_filter(PairFilter {
        robot_obstacle: false,
        ..PairFilter::ALL
    });
    assert!(world.is_free(&INTO_TABLE));

    // Unusable configurations are reported, never free.
    let world = self::world(0.0, &[], &[]);
    let short = world.check(&[0.0; 6]);
    assert!(matches!(
        short.invalid,
        Some(ConfigurationError::Robot(
            RobotError::ConfigurationLength { .. }
        ))
    ));
    let mut nan = HOME;
    nan[3] = f64::NAN;
    assert!(!world.is_free(&nan));
    let mut beyond = HOME;
    beyond[1] = 2.2;
    let report = world.check(&beyond);
    assert!(
        matches!(
            report.invalid,
            Some(ConfigurationError::OutsideLimits { variable: 1, .. })
        ),
        "{report}"
    );
    assert!(!report.is_free());
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn folded_arm_collides_with_itself() {
    let mut world = world(0.01, &[], &[]);
    let report = world.check_all(&FOLDED);
    let names: Vec<String> = report.collisions.iter().map(ToString::to_string).collect();
    assert!(names.contains(&"link0 vs link5".to_owned()), "{names:?}");
    assert!(
        report
            .collisions
            .iter()
            .all(|c| c.kind == PairKind::SelfCollision)
    );
    assert_eq!(report.collisions[0].a, Body::Link(0));
    world.set_filter(PairFilter {
        robot_self: false,
        ..PairFilter::ALL
    });
    assert!(world.is_free(&FOLDED));
    // The gripper folded back onto the upper arm (joints 4 and 6 at their limits).
    world.set_filter(PairFilter::ALL);
    let gripper_on_arm = [0.0, 0.0, 0.0, -2.09, 0.0, 2.09, 0.0];
    let report = world.check_all(&gripper_on_arm);
    assert!(
        report
            .collisions
            .iter()
            .any(|c| matches!(c.a, Body::Gripper { .. }) && c.kind == PairKind::SelfCollision),
        "{report}"
    );
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn straight_edge_through_a_thin_wall_is_rejected() {
    // A 1 cm wall in the plane y = 0, in front of the robot.
    let wall = r#"{"name": "wall", "shape": {"box": {"size": [0.7, 0.01, 1.0]}},
        "pose": {"position": [0.65, 0, 0.5], "quaternion_xyzw": [0, 0, 0, 1]}}"#;
    let world = world(0.0, &[FLOOR, wall], &[]);
    let mut a = HOME;
    a[0] = -0.6;
    let mut b = HOME;
    b[0] = 0.6;
    assert!(world.is_free(&a) && world.is_free(&b));
    world.reset_collision_checks();
    let hit = world
        .check_edge(&a, &b, DEFAULT_EDGE_RESOLUTION_RAD)
        .expect_err("the wall is in the way");
    // Bisection: both ends, then the midpoint, which is in the wall.
    assert_eq!(hit.t, 0.5);
    assert_eq!(world.collision_checks(), 4, "3 samples + the report");
    assert!(
        hit.report
            .collisions
            .iter()
            .all(|c| c.b_name == "wall" && c.kind == PairKind::RobotObstacle),
        "{hit}"
    );
    assert!((hit.q[0] - 0.0).abs() < 1e-12);
    assert_eq!(world.edge_samples(&a, &b, 0.02), 61);
    // A coarse resolution only looks at the ends and misses the wall.
    assert!(world.check_edge(&a, &b, 2.0).is_ok());
    // Where the wall is off the middle, the fine resolution still finds it.
    let mut c = HOME;
    c[0] = 0.5;
    assert!(world.is_free(&c));
    let hit = world.check_edge(&a, &c, 0.02).expect_err("wall");
    assert!(hit.t > 0.0 && hit.t < 1.0);
    assert!(!world.is_free(&hit.q));

    // A path going up and over: lift the arm straight, turn, come down.
    let up = |q1: f64| [q1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(world.check_path(&[a, up(-0.6), up(0.6), b]).is_ok());
    let failed = world
        .check_path(&[a.to_vec(), b.to_vec()])
        .expect_err("wall");
    assert_eq!(failed.segment, 0);
    let failed = world.check_path(&[a, up(-0.6), b]).expect_err("wall");
    assert_eq!(failed.segment, 1, "{failed}");
    // Waypoints are checked too.
    let failed = world
        .check_path(&[a, HOME, b])
        .expect_err("home is in the wall");
    assert_eq!((failed.segment, failed.t), (0, 1.0));
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn padding_changes_verdicts() {
    let mut world = world(0.0, &[FLOOR, TABLE], &[]);
    // Lower the arm towards the table until the gripper is within 5 cm of it.
    let q = (0..=60)
        .map(|k| with_q2(0.4 + 0.005 * f64::from(k)))
        .find(|q| {
            world.set_padding(0.05).expect("padding");
            let close = !world.is_free(q);
            world.set_padding(0.0).expect("padding");
            close
        })
        .expect("the gripper comes within 5 cm of the table");
    assert!(world.is_free(&q), "free without padding");
    world.set_padding(0.05).expect("padding");
    let report = world.check(&q);
    assert_eq!(
        report.first().map(|c| c.b_name.as_str()),
        Some("table"),
        "{report}"
    );
    // The same through the table's own padding.
    world.set_padding(0.0).expect("padding");
    world.set_obstacle_padding(1, 0.05).expect("padding");
    assert!(!world.is_free(&q));
    world.set_obstacle_padding(1, 0.0).expect("padding");
    assert!(world.is_free(&q));
    // And through the scene's padding.
    let padded = self::world(0.05, &[FLOOR, TABLE], &[]);
    assert!(!padded.is_free(&q));
    assert!(world.set_padding(-1.0).is_err());
    // Self padding: folding the arm down, the wrist comes within 2 cm of the base before it
    // touches it.
    let base_pair = |world: &CollisionWorld, q: &[f64]| {
        world
            .check_all(q)
            .collisions
            .iter()
            .any(|c| c.a == Body::Link(0) && c.kind == PairKind::SelfCollision)
    };
    let near = (0..=40)
        .map(|k| {
            let s = 1.5 + 0.0125 * f64::from(k);
            [0.0, s, 0.0, -s, 0.0, 0.0, 0.0]
        })
        .find(|q| {
            world.set_self_padding(0.02).expect("padding");
            let close = base_pair(&world, q);
            world.set_self_padding(0.0).expect("padding");
            close
        })
        .expect("the wrist comes near the base");
    assert!(!base_pair(&world, &near));
    assert!(base_pair(&world, &FOLDED));
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn held_object_moves_with_the_gripper() {
    let brick = r#"{"name": "brick", "shape": {"box": {"size": [0.05, 0.05, 0.15]}},
        "pose": {"position": [0.65, -0.3, 0.275], "quaternion_xyzw": [0, 0, 0, 1]}}"#;
    let other = r#"{"name": "other", "shape": {"builtin": "cube"},
        "pose": {"position": [0.5, 0.3, 0.2], "quaternion_xyzw": [0, 0, 0, 1]}}"#;
    let mut world = world(0.0, &[FLOOR, TABLE], &[brick, other]);
    // The 15 cm brick between the pads, sticking out 11.5 cm ahead, fingers closed on it.
    let tcp_from_cube = DAffine3::from_translation(DVec3::new(0.0, 0.0, 0.04));
    world.set_gripper(0, &[0.02, 0.02]).expect("gripper");
    let world_from_tcp = world.world_from_tcp(&HOME).expect("tcp");
    world
        .set_object_pose(0, pose_from_affine(&(world_from_tcp * tcp_from_cube)))
        .expect("move the cube");
    // Not held: the closed pads touch it.
    let report = world.check(&HOME);
    assert_eq!(
        report.first().map(|c| c.kind),
        Some(PairKind::RobotObject),
        "{report}"
    );
    let back = world.attach_at(0, &HOME).expect("attach");
    assert!(back.abs_diff_eq(tcp_from_cube, 1e-6));
    assert!(world.is_free(&HOME), "{}", world.check(&HOME));
    assert!(matches!(
        world.attach(1, tcp_from_cube),
        Err(CollisionError::AlreadyHolding(_))
    ));

    // Lower the arm until something hits the table: the brick, which sticks out past the pads.
    let q = (0..=100)
        .map(|k| with_q2(0.4 + 0.004 * f64::from(k)))
        .find(|q| !world.is_free(q))
        .expect("reaches the table");
    let report = world.check(&q);
    let first = report.first().expect("collision");
    assert_eq!(first.to_string(), "brick vs table", "{report}");
    assert_eq!(
        (first.kind, first.a),
        (PairKind::ObjectObstacle, Body::Object(0))
    );
    world.set_filter(PairFilter {
        object_obstacle: false,
        ..PairFilter::ALL
    });
    assert!(world.is_free(&q));
    world.set_filter(PairFilter::ALL);
    world.allow_touch(Group::Object(0), Group::Obstacle(1));
    assert!(world.is_free(&q));
    world.clear_allowed_touches();

    // Put it down there (in the table): it stays, and becomes an obstacle to the (now empty)
    // gripper.
    let placed = world.detach_at(&q).expect("detach");
    assert!(world.held().is_none());
    let expected = world.world_from_tcp(&q).expect("tcp") * tcp_from_cube;
    assert!((placed.position.as_dvec3() - expected.translation).length() < 1e-5);
    let report = world.check_all(&q);
    assert!(
        report
            .collisions
            .iter()
            .any(|c| c.kind == PairKind::RobotObject && c.b_name == "brick"),
        "{report}"
    );
    world.allow_touch(Group::Gripper, Group::Object(0));
    assert!(
        !world
            .check_all(&q)
            .collisions
            .iter()
            .any(|c| c.b_name == "brick")
    );
    assert!(matches!(
        world.detach_at(&q),
        Err(CollisionError::NotHolding)
    ));

    // Object against object: carry the cube into the placed brick.
    world.clear_allowed_touches();
    let mut lifted = q;
    lifted[1] -= 0.15;
    let world_from_tcp = world.world_from_tcp(&lifted).expect("tcp");
    let cube_pose = world.object_pose(0).expect("pose");
    world
        .set_object_pose(1, cube_pose)
        .expect("other cube into the first");
    world
        .attach(1, world_from_tcp.inverse() * affine_from_pose(&cube_pose))
        .expect("attach");
    let report = world.check_all(&lifted);
    assert!(
        report
            .collisions
            .iter()
            .any(|c| c.kind == PairKind::ObjectObject && c.to_string() == "other vs brick"),
        "{report}"
    );
    world.set_filter(PairFilter {
        object_object: false,
        ..PairFilter::ALL
    });
    assert!(
        !world
            .check_all(&lifted)
            .collisions
            .iter()
            .any(|c| c.kind == PairKind::ObjectObject)
    );
}

/// `tcp_from_bottle` for a side grasp of the bottle at height `z` (m): its axis along the TCP's
/// y axis, the closing axis (TCP x) across it.
fn side_grasp(z: f64) -> DAffine3 {
    DAffine3::from_rotation_translation(
        DQuat::from_rotation_x(-FRAC_PI_2),
        DVec3::new(0.0, -z, 0.0),
    )
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn forbidden_faces_collide_with_the_gripper() {
    let bottle = r#"{"name": "bottle", "shape": {"builtin": "bottle"}}"#;
    let mut world = world(0.005, &[], &[bottle]);
    let world_from_tcp = world.world_from_tcp(&HOME).expect("tcp");
    let radius = f64::from(crate::shapes::builtin::BOTTLE_DIAMETER_M) / 2.0;
    // Pads pressed 1 mm into the body (z = 8 cm, allowed faces).
    let grasp_body = |world: &mut CollisionWorld| {
        world
            .set_object_pose(0, pose_from_affine(&(world_from_tcp * side_grasp(0.08))))
            .expect("pose");
        let travel = 0.045 - radius + 0.001;
        world.set_gripper(0, &[travel, travel]).expect("gripper");
    };
    // Pads pressed 1 mm into the neck (z = 21 cm, radius 13.5 mm, forbidden faces).
    let grasp_neck = |world: &mut CollisionWorld| {
        world
            .set_object_pose(0, pose_from_affine(&(world_from_tcp * side_grasp(0.21))))
            .expect("pose");
        let travel = 0.045 - 0.0135 + 0.001;
        world.set_gripper(0, &[travel, travel]).expect("gripper");
    };

    grasp_body(&mut world);
    let report = world.check(&HOME);
    let first = report.first().expect("the pads touch the bottle");
    assert_eq!(first.kind, PairKind::RobotObject, "{report}");
    assert_eq!(first.b_name, "bottle");
    // The touch allowed: free, the body's faces are not forbidden.
    world.allow_touch(Group::Gripper, Group::Object(0));
    assert!(world.is_free(&HOME), "{}", world.check_all(&HOME));

    grasp_neck(&mut world);
    let report = world.check_all(&HOME);
    let forbidden: Vec<&Collision> = report
        .collisions
        .iter()
        .filter(|c| c.kind == PairKind::ForbiddenFace)
        .collect();
    assert!(!forbidden.is_empty(), "{report}");
    let mesh = crate::shapes::BuiltinObject::Bottle.mesh();
    for collision in &forbidden {
        let Body::ForbiddenFace { object: 0, face } = collision.b else {
            panic!("{collision:?}");
        };
        assert!(mesh.forbidden()[face], "face {face} is not forbidden");
        assert_eq!(collision.b_name, format!("forbidden face {face} of bottle"));
    }
    let names: Vec<&str> = forbidden.iter().map(|c| c.a_name.as_str()).collect();
    assert!(
        names.contains(&"pad left") && names.contains(&"pad right"),
        "{names:?}"
    );
    assert!(
        report.to_string().contains("pad left vs forbidden face"),
        "{report}"
    );
    // Held at the neck: forbidden in every configuration.
    world.attach_at(0, &HOME).expect("attach");
    let elsewhere = [0.5, 0.2, 0.0, -1.0, 0.3, 1.0, 0.0];
    for q in [HOME, elsewhere] {
        let report = world.check(&q);
        assert_eq!(
            report.first().map(|c| c.kind),
            Some(PairKind::ForbiddenFace),
            "{report}"
        );
    }
    // Forbidden faces switched off (a grasp that ignores fragility).
    world.set_filter(PairFilter {
        forbidden_faces: false,
        ..PairFilter::ALL
    });
    assert!(world.is_free(&HOME), "{}", world.check_all(&HOME));
    world.set_filter(PairFilter::ALL);

    // Held by the body: free, and the bottle moves with the arm.
    world.detach_at(&HOME).expect("detach");
    grasp_body(&mut world);
    world.attach_at(0, &HOME).expect("attach");
    assert!(world.is_free(&HOME), "{}", world.check_all(&HOME));
    assert!(world.is_free(&elsewhere), "{}", world.check_all(&elsewhere));
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn example_scenes_build_worlds() {
    let scenes = [
        include_str!("../../../../assets/scenes/simple.json"),
        include_str!("../../../../assets/scenes/near_wall.json"),
        include_str!("../../../../assets/scenes/in_box.json"),
        include_str!("../../../../assets/scenes/table_wall.json"),
    ];
    for text in scenes {
        let scene = Scene::from_json(text).expect("scene");
        let world = world_of(&scene);
        let home = world.robot().home().to_vec();
        assert!(
            world.is_free(&home),
            "{}: home {}",
            scene.name,
            world.check_all(&home)
        );
        // The objects rest on the table: touching, but nothing moves them.
        for (i, object) in scene.objects.iter().enumerate() {
            let pose = world.object_pose(i).expect("pose");
            assert!((pose.position - object.pose.position).length() < 1e-6);
        }
    }
    // The benchmark: a straight line from above the cube to above the goals crosses the wall.
    let scene = Scene::from_json(scenes[3]).expect("scene");
    let world = world_of(&scene);
    let mut start = HOME;
    start[0] = -0.5;
    let mut goal = HOME;
    goal[0] = 0.5;
    assert!(world.is_free(&start) && world.is_free(&goal));
    let hit = world.check_edge(&start, &goal, 0.02).expect_err("the wall");
    assert!(
        hit.report.collisions.iter().any(|c| c.b_name == "wall"),
        "{hit}"
    );
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn other_robots_and_mesh_obstacles() {
    // A second iiwa standing 1.1 m in front of the first, reaching away from it.
    let text = format!(
        r#"{{"name": "two", "padding": 0, "robots": [{ROBOT},
            {{"name": "kuka2", "model": "iiwa14", "base":
              {{"position": [1.1, 0, 0], "quaternion_xyzw": [0, 0, 0, 1]}}}}]}}"#
    );
    let scene = Scene::from_json(&text).expect("scene");
    let resolved = scene.resolve_builtin().expect("resolve");
    let world = CollisionWorld::from_scene(&resolved, CollisionOptions::default()).expect("world");
    assert!(world.is_free(&HOME), "{}", world.check_all(&HOME));
    // Lean forward until the first robot reaches the second.
    let q = (0..=80)
        .map(|k| [0.0, 0.02 * f64::from(k), 0.0, -0.3, 0.0, 0.0, 0.0])
        .find(|q| !world.is_free(q))
        .expect("reaches the other robot");
    let report = world.check_all(&q);
    assert!(
        report
            .collisions
            .iter()
            .all(|c| c.kind == PairKind::RobotRobot && c.b_name.starts_with("kuka2/")),
        "{report}"
    );
    // The second robot is the active one instead (it has no gripper).
    let robots = vec![
        CollisionRobot::from_scene(&scene, 0).expect("robot"),
        CollisionRobot::from_scene(&scene, 1).expect("robot"),
    ];
    let second =
        CollisionWorld::new(&resolved, robots, 1, CollisionOptions::default()).expect("world");
    assert!(second.gripper().is_none());
    assert!(second.is_free(&HOME), "{}", second.check_all(&HOME));
    assert!(matches!(
        CollisionWorld::new(&resolved, Vec::new(), 0, CollisionOptions::default()),
        Err(CollisionError::NoSuchRobot { .. })
    ));

    // Mesh obstacles: a convex box mesh (a polyhedron) and a bottle (not convex: a triangle mesh),
    // each where the gripper is at INTO_TABLE.
    let text = format!(
        r#"{{"name": "meshes", "padding": 0, "robots": [{ROBOT}], "obstacles": [
            {{"name": "block", "shape": {{"mesh": {{"file": "cube.off", "scale": [0.2, 0.2, 0.1]}}}},
              "pose": {{"position": [0.65, -0.1, 0.0], "quaternion_xyzw": [0, 0, 0, 1]}}}},
            {{"name": "vase", "shape": {{"builtin": "bottle"}},
              "pose": {{"position": [0.78, 0.0, 0.0], "quaternion_xyzw": [0, 0, 0, 1]}}}}]}}"#
    );
    let scene = Scene::from_json(&text).expect("scene");
    let resolved = scene
        .resolve_meshes(|_| {
            let raw = crate::shapes::box_mesh(glam::Vec3::ONE, 1);
            crate::mesh::TriangleMesh::from_raw(raw).map(|(mesh, _)| mesh)
        })
        .expect("resolve");
    let world = CollisionWorld::from_scene(&resolved, CollisionOptions::default()).expect("world");
    assert!(world.obstacles[0].shape.as_convex_polyhedron().is_some());
    assert!(world.obstacles[1].shape.as_trimesh().is_some());
    let report = world.check_all(&INTO_TABLE);
    assert!(
        report.collisions.iter().any(|c| c.b_name == "vase"),
        "{report}"
    );
    assert!(world.is_free(&HOME), "{}", world.check_all(&HOME));
    // Build errors are typed.
    let mut short = resolved.clone();
    short.obstacle_meshes.pop();
    assert!(matches!(
        CollisionWorld::from_scene(&short, CollisionOptions::default()),
        Err(CollisionError::MeshCount { .. })
    ));
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn checks_agree_with_exact_queries() {
    // On random configurations, the broad and middle phases never hide a collision: the verdict
    // equals a brute-force pass over every pair with parry3d alone.
    let world = world(0.01, &[FLOOR, TABLE], &[]);
    let robot = world.robot();
    let mut rng = SplitMix64::new(7);
    let mut colliding = 0;
    for _ in 0..300 {
        let q = robot.random_configuration(&mut rng);
        let frames = robot.forward_kinematics(&q).expect("fk");
        let pose = |m: &Mover| parry_pose(&frames[m.link]) * m.link_from_shape;
        let plan = &world.plan;
        let self_hit = plan.self_pairs.iter().any(|p| {
            let (a, b) = (&plan.movers[p.a], &plan.movers[p.b]);
            within(
                &pose(a),
                a.shape.as_ref(),
                &pose(b),
                b.shape.as_ref(),
                p.margin,
            )
        });
        let static_hit = plan.static_pairs.iter().any(|p| {
            let m = &plan.movers[p.mover];
            let Target::Obstacle(o) = p.target else {
                return false;
            };
            let o = &world.obstacles[o];
            static_within(&o.pose, &o.shape, &pose(m), m.shape.as_ref(), p.margin).is_some()
        });
        let expected = self_hit || static_hit;
        assert_eq!(
            world.is_free(&q),
            !expected,
            "{q:?}: {}",
            world.check_all(&q)
        );
        colliding += usize::from(expected);
    }
    assert!(
        colliding > 20 && colliding < 280,
        "{colliding} of 300 collide"
    );
    assert_eq!(world.collision_checks(), 300);
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn box_overlap_test_matches_parry() {
    use parry3d::shape::Cuboid;
    let mut rng = SplitMix64::new(3);
    let mut random = |lo: f64, hi: f64| rng.uniform(lo, hi) as f32;
    let (mut overlapping, mut apart) = (0, 0);
    for _ in 0..2000 {
        let mut pose = || {
            let axis = Vec3::new(random(-1.0, 1.0), random(-1.0, 1.0), random(-1.0, 1.0));
            let rotation =
                glam::Quat::from_axis_angle(axis.normalize_or(Vec3::X), random(-3.0, 3.0));
            let translation = Vec3::new(random(-0.3, 0.3), random(-0.3, 0.3), random(-0.3, 0.3));
            ParryPose::from_parts(translation, rotation)
        };
        let (pa, pb) = (pose(), pose());
        let ha = Vec3::new(random(0.01, 0.2), random(0.01, 0.2), random(0.01, 0.2));
        let hb = Vec3::new(random(0.01, 0.2), random(0.01, 0.2), random(0.01, 0.2));
        let ours = boxes_overlap(
            pa.translation,
            &Mat3::from_quat(pa.rotation),
            ha,
            pb.translation,
            &Mat3::from_quat(pb.rotation),
            hb,
        );
        let parry = within(&pa, &Cuboid::new(ha), &pb, &Cuboid::new(hb), 0.0);
        assert_eq!(ours, parry, "{pa:?} {ha} {pb:?} {hb}");
        if parry {
            overlapping += 1;
        } else {
            apart += 1;
        }
    }
    assert!(overlapping > 200 && apart > 200, "{overlapping} / {apart}");
}

/// Resolutions and steps too fine to check an edge in any planning budget are refused.
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn too_fine_edge_checks_are_refused() {
    let resolved = scene(0.01, &[FLOOR], &[])
        .resolve_builtin()
        .expect("resolve");
    let with = |edge_resolution: f64, max_step_m: Option<f64>| {
        CollisionWorld::from_scene(
            &resolved,
            CollisionOptions {
                edge_resolution,
                max_step_m,
                ..CollisionOptions::default()
            },
        )
    };
    assert!(with(MIN_EDGE_STEP, Some(MIN_EDGE_STEP)).is_ok());
    let e = with(1e-7, None).expect_err("1e-7 rad");
    assert!(matches!(e, CollisionError::TooFine { .. }), "{e}");
    assert!(e.to_string().contains("edge resolution (rad)"), "{e}");
    let e = with(0.02, Some(1e-7)).expect_err("1e-7 m");
    assert!(e.to_string().contains("max step (m)"), "{e}");
    for bad in [-1.0, f64::NAN] {
        let e = with(0.02, Some(bad)).expect_err("bad step");
        assert!(matches!(e, CollisionError::BadValue { .. }), "{e}");
    }
}
