//! Tests of the planners on the example scenes.

use std::cell::Cell;

use glam::DVec3;

use super::queries::{Query, QuerySet, Region, blocked_queries};
use super::*;
use crate::collision::{CollisionOptions, CollisionWorld};
use crate::scene::Scene;

const TABLE_WALL: &str = include_str!("../../../../assets/scenes/table_wall.json");
const TABLE_WALL_QUERIES: &str = include_str!("../../../../assets/scenes/table_wall_queries.json");

fn world(text: &str) -> CollisionWorld {
    let scene = Scene::from_json(text).expect("scene parses");
    let resolved = scene.resolve_builtin().expect("built-in scene");
    CollisionWorld::from_scene(&resolved, CollisionOptions::default()).expect("world")
}

fn queries() -> Vec<Query> {
    let set: QuerySet = serde_json::from_str(TABLE_WALL_QUERIES).expect("queries parse");
    set.queries
}

/// The benchmark scene's world (for the planners' own tests).
pub(super) fn table_wall_world() -> CollisionWorld {
    world(TABLE_WALL)
}

/// The benchmark queries (for the planners' own tests).
pub(super) fn table_wall_queries() -> Vec<Query> {
    queries()
}

/// The committed benchmark queries are what the generator gives, free, and blocked.
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn benchmark_queries_are_hard() {
    let world = world(TABLE_WALL);
    let queries = queries();
    assert_eq!(queries.len(), 50);
    for (k, q) in queries.iter().enumerate() {
        assert!(world.is_free(&q.start), "query {k} start collides");
        assert!(world.is_free(&q.goal), "query {k} goal collides");
        assert!(
            !world.is_edge_free(&q.start, &q.goal, DEFAULT_RESOLUTION),
            "query {k}: the straight line is free"
        );
    }
}

/// Every planner solves the first queries of every example scene.
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn every_planner_solves_every_scene() {
    for (scene, queries) in [
        (
            include_str!("../../../../assets/scenes/simple.json"),
            include_str!("../../../../assets/scenes/simple_queries.json"),
        ),
        (
            include_str!("../../../../assets/scenes/near_wall.json"),
            include_str!("../../../../assets/scenes/near_wall_queries.json"),
        ),
        (
            include_str!("../../../../assets/scenes/in_box.json"),
            include_str!("../../../../assets/scenes/in_box_queries.json"),
        ),
    ] {
        let world = world(scene);
        let set: QuerySet = serde_json::from_str(queries).expect("queries parse");
        for kind in PlannerKind::ALL {
            for (k, query) in set.queries.iter().take(2).enumerate() {
                let planned = plan(&world, kind, query, k as u64)
                    .unwrap_or_else(|e| panic!("{kind} query {k}: {e}"));
                assert!(world.check_path(&planned.path).is_ok());
            }
        }
    }
}

/// The other scenes' query sets hold free configurations of their scene.
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn scene_queries_are_free() {
    for (scene, queries) in [
        (
            include_str!("../../../../assets/scenes/simple.json"),
            include_str!("../../../../assets/scenes/simple_queries.json"),
        ),
        (
            include_str!("../../../../assets/scenes/near_wall.json"),
            include_str!("../../../../assets/scenes/near_wall_queries.json"),
        ),
        (
            include_str!("../../../../assets/scenes/in_box.json"),
            include_str!("../../../../assets/scenes/in_box_queries.json"),
        ),
    ] {
        let world = world(scene);
        let set: QuerySet = serde_json::from_str(queries).expect("queries parse");
        assert_eq!(set.queries.len(), 20);
        for q in &set.queries {
            assert!(world.is_free(&q.start) && world.is_free(&q.goal));
        }
    }
}

const DEFAULT_RESOLUTION: f64 = crate::collision::DEFAULT_EDGE_RESOLUTION_RAD;

/// Regions either side of the wall of `table_wall.json`, above the table.
pub(crate) fn wall_regions() -> (Region, Region) {
    (
        Region {
            min: DVec3::new(0.4, -0.55, 0.25),
            max: DVec3::new(0.9, -0.08, 0.6),
        },
        Region {
            min: DVec3::new(0.4, 0.08, 0.25),
            max: DVec3::new(0.9, 0.55, 0.6),
        },
    )
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn generator_is_deterministic() {
    let world = world(TABLE_WALL);
    let (a, b) = wall_regions();
    let first = blocked_queries(&world, a, b, 3, 7, 200_000);
    let second = blocked_queries(&world, a, b, 3, 7, 200_000);
    assert_eq!(first.len(), 3);
    assert_eq!(first, second);
}

fn plan(
    world: &CollisionWorld,
    kind: PlannerKind,
    query: &Query,
    seed: u64,
) -> Result<PlannedPath, PlanError> {
    // Small PRM* batches and a short RRT* optimisation keep the tests quick in debug builds and
    // in the browser (the benchmarks run the defaults).
    let options = PlannerOptions {
        batch: 60,
        optimise_iterations: 200,
        ..PlannerOptions::default()
    };
    let mut planner = kind.create(&options);
    plan_path(
        world,
        &query.start,
        &query.goal,
        planner.as_mut(),
        &options,
        &Budget::iterations(20_000),
        seed,
    )
}

/// Every planner solves the first benchmark queries, and every path passes an independent
/// check at a finer resolution than the planners used.
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn every_planner_solves_the_wall_queries() {
    let world = world(TABLE_WALL);
    let fine = {
        let scene = Scene::from_json(TABLE_WALL).expect("scene");
        let resolved = scene.resolve_builtin().expect("resolved");
        let options = CollisionOptions {
            edge_resolution: 0.005,
            ..CollisionOptions::default()
        };
        CollisionWorld::from_scene(&resolved, options).expect("world")
    };
    for kind in PlannerKind::ALL {
        for (k, query) in queries().iter().take(3).enumerate() {
            let planned = plan(&world, kind, query, k as u64)
                .unwrap_or_else(|e| panic!("{kind} query {k}: {e}"));
            assert_eq!(planned.path.first(), Some(&query.start), "{kind} query {k}");
            assert_eq!(planned.path.last(), Some(&query.goal), "{kind} query {k}");
            assert!(
                !planned.direct,
                "{kind} query {k}: the straight line is blocked"
            );
            assert!(planned.path.len() >= 3, "{kind} query {k}: needs a detour");
            if let Err(c) = fine.check_path(&planned.path) {
                panic!("{kind} query {k}: path collides at 5 mrad resolution: {c}");
            }
            let length = path_length(&planned.path);
            assert!((planned.path_length_rad - length).abs() < 1e-9);
            assert!(length >= Space::distance(&query.start, &query.goal) - 1e-9);
            assert!(planned.collision_checks > 0);
        }
    }
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn same_seed_same_path() {
    let world = world(TABLE_WALL);
    let query = &queries()[1];
    for kind in PlannerKind::ALL {
        let a = plan(&world, kind, query, 5).expect("solved");
        let b = plan(&world, kind, query, 5).expect("solved");
        assert_eq!(a.path, b.path, "{kind}");
        assert_eq!(a.iterations, b.iterations, "{kind}");
    }
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn bad_queries_are_reported() {
    let world = world(TABLE_WALL);
    let query = &queries()[0];
    let options = PlannerOptions::default();
    let mut planner = RrtConnect::new(&options);
    let budget = Budget::iterations(100);
    let run = |start: &[f64], goal: &[f64], planner: &mut RrtConnect| {
        plan_path(&world, start, goal, planner, &options, &budget, 1)
    };
    let e = run(&query.start[..6], &query.goal, &mut planner).expect_err("short start");
    assert_eq!(e.kind(), "wrong_length");
    let mut out = query.goal.clone();
    out[3] = 2.5; // beyond ±120°
    let e = run(&query.start, &out, &mut planner).expect_err("out of limits");
    assert!(
        matches!(
            e,
            PlanError::OutOfLimits {
                which: Endpoint::Goal,
                joint: 3,
                ..
            }
        ),
        "{e}"
    );
    // Elbow folded down into the table.
    let into_table = [0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 0.0];
    let e = run(&into_table, &query.goal, &mut planner).expect_err("start collides");
    assert_eq!(e.kind(), "start_in_collision");
    assert!(
        e.to_string().contains(" vs "),
        "names the colliding pair: {e}"
    );
    let mut nan = query.start.clone();
    nan[0] = f64::NAN;
    let e = run(&nan, &query.goal, &mut planner).expect_err("NaN");
    assert_eq!(e.kind(), "out_of_limits");
}

/// Budgets end searches: an iteration limit, a (fake) clock, a stop signal.
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn budgets_are_respected() {
    let world = world(TABLE_WALL);
    let query = &queries()[0];
    let options = PlannerOptions::default();
    for kind in PlannerKind::ALL {
        let mut planner = kind.create(&options);
        let e = plan_path(
            &world,
            &query.start,
            &query.goal,
            planner.as_mut(),
            &options,
            &Budget::iterations(1),
            1,
        );
        // One iteration may be enough for a lucky RRT-Connect; never more than one is run.
        match e {
            Ok(p) => assert!(p.iterations <= 1, "{kind}"),
            Err(e) => assert!(
                matches!(e, PlanError::IterationLimit { iterations: 1, .. }),
                "{kind}: {e}"
            ),
        }
        // A clock that advances 1 ms per reading, with a 5 ms limit.
        let ticks = Cell::new(0u32);
        let clock = || {
            ticks.set(ticks.get() + 1);
            f64::from(ticks.get()) * 1e-3
        };
        let mut planner = kind.create(&options);
        let budget = Budget::timed(0.005, &clock);
        let e = plan_path(
            &world,
            &query.start,
            &query.goal,
            planner.as_mut(),
            &options,
            &budget,
            1,
        );
        if let Err(e) = &e {
            assert_eq!(e.kind(), "timed_out", "{kind}: {e}");
        }
        assert!(
            ticks.get() <= 12,
            "{kind}: read the clock {} times",
            ticks.get()
        );
        let stop = || true;
        let mut planner = kind.create(&options);
        let budget = Budget::iterations(1_000).with_stop(&stop);
        let e = plan_path(
            &world,
            &query.start,
            &query.goal,
            planner.as_mut(),
            &options,
            &budget,
            1,
        )
        .expect_err("stopped");
        assert!(
            matches!(e, PlanError::Stopped { iterations: 0 }),
            "{kind}: {e}"
        );
    }
}

/// A 4 mm wall between start and goal, conservative edges (no point moves more than twice the
/// 1 cm padding between samples): whatever the planner, the returned path never lets the
/// unpadded robot touch the wall, checked at a resolution 20 times finer than the planner's.
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn thin_wall_is_never_crossed() {
    let thin = TABLE_WALL.replace("[0.6, 0.02, 0.3]", "[0.6, 0.004, 0.3]");
    assert_ne!(thin, TABLE_WALL);
    let scene = Scene::from_json(&thin).expect("scene");
    let resolved = scene.resolve_builtin().expect("resolved");
    let conservative = CollisionOptions {
        max_step_m: Some(2.0 * scene.padding),
        ..CollisionOptions::default()
    };
    let world = CollisionWorld::from_scene(&resolved, conservative).expect("world");
    assert!(world.reach_m().iter().all(|r| *r > 0.0 && *r < 2.0));
    let mut fine = CollisionWorld::from_scene(
        &resolved,
        CollisionOptions {
            edge_resolution: 0.001,
            ..CollisionOptions::default()
        },
    )
    .expect("world");
    fine.set_padding(0.0).expect("padding");
    let mut solved = 0;
    for (k, query) in queries().iter().take(3).enumerate() {
        for kind in [
            PlannerKind::RrtConnect,
            PlannerKind::Sbl,
            PlannerKind::LazyPrmStar,
        ] {
            if let Ok(planned) = plan(&world, kind, query, 11 + k as u64) {
                solved += 1;
                if let Err(c) = fine.check_path(&planned.path) {
                    panic!("{kind} query {k} touches the thin wall: {c}");
                }
            }
        }
    }
    assert!(solved >= 6, "only {solved} of 9 solved");
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn shortcutting_never_lengthens() {
    let world = world(TABLE_WALL);
    let space = Space::new(&world);
    let options = PlannerOptions {
        shortcut_attempts: 0,
        ..PlannerOptions::default()
    };
    let query = &queries()[2];
    let mut planner = RrtConnect::new(&options);
    let mut rng = SplitMix64::new(3);
    let found = planner
        .search(
            &space,
            &query.start,
            &query.goal,
            &mut rng,
            &Budget::iterations(20_000),
        )
        .expect("found");
    let raw = found.path.clone();
    let short = shortcut::shortcut(&space, found.path, 100, &mut rng);
    assert!(path_length(&short) <= path_length(&raw) + 1e-9);
    assert!(short.len() <= raw.len());
    assert_eq!(short.first(), raw.first());
    assert_eq!(short.last(), raw.last());
}

#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
#[cfg_attr(not(target_arch = "wasm32"), test)]
fn trajectory_respects_limits_and_passes_waypoints() {
    let path = vec![
        vec![0.0, 0.0],
        vec![1.0, 0.5],
        vec![1.0, -0.5],
        vec![1.01, -0.5],
    ];
    let velocity = [1.0, 2.0];
    let acceleration = [4.0, 4.0];
    let trajectory = Trajectory::new(&path, &velocity, &acceleration).expect("timed");
    assert!(trajectory.peak_velocity_ratio(&velocity) <= 1.0 + 1e-9);
    for (q, &t) in path.iter().zip(trajectory.times_secs()) {
        let at = trajectory.sample(t);
        assert!(Space::distance(q, &at) < 1e-9, "at {t}: {at:?} vs {q:?}");
    }
    // Segment 1: joint 0 moves 1 rad at ≤ 1 rad/s, 4 rad/s²: 0.25 s ramps, 1.25 s in all.
    assert!((trajectory.times_secs()[1] - 1.25).abs() < 1e-9);
    // Sampled finely, no joint moves faster than its limit.
    let dt = 1e-3;
    let mut t = 0.0;
    let mut last = trajectory.sample(0.0);
    while t < trajectory.duration_secs() {
        t += dt;
        let q = trajectory.sample(t);
        for j in 0..2 {
            assert!(
                (q[j] - last[j]).abs() / dt <= velocity[j] * 1.001 + 1e-9,
                "joint {j} at {t}"
            );
        }
        last = q;
    }
    assert!(Trajectory::new(&[], &velocity, &acceleration).is_err());
    assert!(Trajectory::new(&path, &[1.0, 0.0], &acceleration).is_err());
}
