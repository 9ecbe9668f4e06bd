//! Criterion benchmark of collision checking for the iiwa14 with the two-finger gripper in the
//! benchmark scene `assets/scenes/table_wall.json` (floor, table, wall across it, a cube):
//! one configuration check on free and on random configurations, with a held object, a full
//! report, and edge checks at 0.02 rad (`cargo bench -p flexgrasp-core --bench collision`).

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use std::hint::black_box;

    use criterion::{Criterion, criterion_group};
    use flexgrasp_core::collision::{
        CollisionOptions, CollisionWorld, DEFAULT_EDGE_RESOLUTION_RAD,
    };
    use flexgrasp_core::robot::SplitMix64;
    use flexgrasp_core::scene::Scene;
    use glam::{DAffine3, DVec3};

    const SCENE: &str = include_str!("../../../assets/scenes/table_wall.json");

    fn world() -> CollisionWorld {
        let scene = match Scene::from_json(SCENE) {
            Ok(scene) => scene,
            Err(e) => panic!("benchmark scene: {e}"),
        };
        let resolved = match scene.resolve_builtin() {
            Ok(resolved) => resolved,
            Err(e) => panic!("benchmark scene: {e}"),
        };
        match CollisionWorld::from_scene(&resolved, CollisionOptions::default()) {
            Ok(world) => world,
            Err(e) => panic!("benchmark world: {e}"),
        }
    }

    fn collision(c: &mut Criterion) {
        let mut world = world();
        let robot = world.robot().clone();
        let mut rng = SplitMix64::new(1);
        let random: Vec<Vec<f64>> = (0..1024)
            .map(|_| robot.random_configuration(&mut rng))
            .collect();
        let free: Vec<Vec<f64>> = random
            .iter()
            .filter(|q| world.is_free(q))
            .cloned()
            .collect();
        let colliding: Vec<Vec<f64>> = random
            .iter()
            .filter(|q| !world.is_free(q))
            .cloned()
            .collect();
        println!(
            "table_wall: {} of {} random configurations free",
            free.len(),
            random.len()
        );
        let mut group = c.benchmark_group("collision_table_wall");
        let mut i = 0;
        group.bench_function("is_free_free_configuration", |b| {
            b.iter(|| {
                i = (i + 1) % free.len();
                world.is_free(black_box(&free[i]))
            })
        });
        group.bench_function("is_free_random_configuration", |b| {
            b.iter(|| {
                i = (i + 1) % random.len();
                world.is_free(black_box(&random[i]))
            })
        });
        group.bench_function("check_all_colliding_configuration", |b| {
            b.iter(|| {
                i = (i + 1) % colliding.len();
                world.check_all(black_box(&colliding[i])).collisions.len()
            })
        });
        // From above the cube (y < 0) to above the goals (y > 0): the wall is in the way.
        let mut start = robot.home().to_vec();
        start[0] = -0.5;
        let mut goal = start.clone();
        goal[0] = 0.5;
        group.bench_function("check_edge_through_wall", |b| {
            b.iter(|| {
                world
                    .check_edge(black_box(&start), &goal, DEFAULT_EDGE_RESOLUTION_RAD)
                    .is_err()
            })
        });
        // A free edge of 0.5 rad: 26 configurations.
        let mut lower = start.clone();
        lower[3] += 0.5;
        group.bench_function("is_edge_free_free_half_radian", |b| {
            b.iter(|| world.is_edge_free(black_box(&start), &lower, DEFAULT_EDGE_RESOLUTION_RAD))
        });
        // Holding the cube between the pads.
        if world.set_gripper(0, &[0.02, 0.02]).is_ok()
            && world
                .attach(0, DAffine3::from_translation(DVec3::new(0.0, 0.0, -0.025)))
                .is_ok()
        {
            let free_holding: Vec<Vec<f64>> = random
                .iter()
                .filter(|q| world.is_free(q))
                .cloned()
                .collect();
            group.bench_function("is_free_holding_cube", |b| {
                b.iter(|| {
                    i = (i + 1) % free_holding.len();
                    world.is_free(black_box(&free_holding[i]))
                })
            });
        }
        group.finish();
    }

    criterion_group!(benches, collision);

    pub fn main() {
        benches();
        Criterion::default().configure_from_args().final_summary();
    }
}

fn main() {
    #[cfg(not(target_arch = "wasm32"))]
    native::main();
}
