//! Criterion benchmark of the iiwa14 kinematics and IK: forward kinematics of every link, the
//! Jacobian of link7, and full-pose IK of random link7 poses from the fixed start of
//! `flexgrasp bench ik` (`cargo bench -p flexgrasp-core --bench ik`). The CLI benchmark measures
//! success rate and per-solve time percentiles on the same protocol.

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use std::hint::black_box;

    use criterion::{Criterion, criterion_group};
    use flexgrasp_core::ik::{Constraint, IkOptions, solve};
    use flexgrasp_core::robot::{SplitMix64, iiwa14};
    use glam::{DAffine3, DVec3};

    const LINK7: usize = 7;
    const FLANGE: usize = 8;

    fn kinematics_and_ik(c: &mut Criterion) {
        let robot = iiwa14::model();
        let mut rng = SplitMix64::new(1);
        let configurations: Vec<Vec<f64>> = (0..256)
            .map(|_| robot.random_configuration(&mut rng))
            .collect();
        let targets: Vec<DAffine3> = configurations
            .iter()
            .map(|q| match robot.world_from_link(q, LINK7) {
                Ok(frame) => frame,
                Err(e) => panic!("fk: {e}"),
            })
            .collect();
        let mut group = c.benchmark_group("iiwa14");
        let mut frames = vec![DAffine3::IDENTITY; robot.links().len()];
        let mut i = 0;
        group.bench_function("fk_all_links", |b| {
            b.iter(|| {
                i = (i + 1) % configurations.len();
                robot.forward_kinematics_into(black_box(&configurations[i]), &mut frames)
            })
        });
        let mut columns = vec![[0.0; 6]; robot.dof()];
        group.bench_function("fk_and_jacobian_flange", |b| {
            b.iter(|| {
                i = (i + 1) % configurations.len();
                let _ = robot.forward_kinematics_into(black_box(&configurations[i]), &mut frames);
                robot.jacobian_from_frames(&frames, FLANGE, DVec3::ZERO, &mut columns)
            })
        });
        let options = IkOptions {
            seed: 1,
            ..IkOptions::default()
        };
        group.bench_function("ik_pose_link7_from_home", |b| {
            b.iter(|| {
                i = (i + 1) % targets.len();
                let constraints = [Constraint::pose(LINK7, black_box(targets[i]))];
                solve(&robot, &constraints, &iiwa14::HOME, &options).map(|s| s.iterations)
            })
        });
        group.bench_function("ik_point_flange_from_home", |b| {
            b.iter(|| {
                i = (i + 1) % targets.len();
                let target = targets[i].transform_point3(DVec3::new(0.0, 0.0, 0.045));
                let constraints = [Constraint::point(FLANGE, DVec3::ZERO, black_box(target))];
                solve(&robot, &constraints, &iiwa14::HOME, &options).map(|s| s.iterations)
            })
        });
        group.finish();
    }

    criterion_group!(benches, kinematics_and_ik);

    pub fn main() {
        benches();
        Criterion::default().configure_from_args().final_summary();
    }
}

fn main() {
    #[cfg(not(target_arch = "wasm32"))]
    native::main();
}
