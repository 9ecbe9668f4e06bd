//! Criterion benchmark of the analytical grasp planner: the candidate heap (BVH + geometric
//! search + the default best 32 scored) for the built-in objects with the grippers the thesis
//! uses on them, the pair search alone, and one Ferrari–Canny epsilon
//! (`cargo bench -p flexgrasp-core --bench grasp`).

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use std::hint::black_box;

    use criterion::{Criterion, criterion_group};
    use flexgrasp_core::grasp::two_finger::{self, WidthRange};
    use flexgrasp_core::grasp::{
        Contact, FrictionModel, GraspMesh, GraspOptions, find_candidates, grasp_quality,
        pads::PadFootprint,
    };
    use flexgrasp_core::gripper::Gripper;
    use flexgrasp_core::shapes::BuiltinObject;
    use glam::DVec3;

    fn gripper(name: &str) -> Gripper {
        match Gripper::builtin(name) {
            Some(gripper) => gripper,
            None => panic!("built-in gripper {name}"),
        }
    }

    fn grasp(c: &mut Criterion) {
        use BuiltinObject::*;
        let cases: &[(BuiltinObject, &str, &str)] = &[
            (Cube, "two_finger_adaptive", "pinch"),
            (Bottle, "two_finger_adaptive", "pinch"),
            (LightBulb, "two_finger_adaptive", "pinch"),
            (Flashlight, "two_finger_adaptive", "pinch"),
            (Cylinder, "three_finger_parallel", "three_jaw"),
            (Sphere, "three_finger_parallel", "three_jaw"),
            (Bottle, "robotiq_three_finger", "basic"),
        ];
        let mut group = c.benchmark_group("grasp_candidates");
        for &(object, name, mode) in cases {
            let mesh = object.mesh();
            let gripper = gripper(name);
            let Some(mode_index) = gripper.mode_index(mode) else {
                panic!("{name} has no mode {mode}")
            };
            let fingers = gripper.spec().modes[mode_index].fingers.len();
            let options = GraspOptions::for_fingers(fingers);
            group.bench_function(format!("{}_{name}_{mode}", object.file_stem()), |b| {
                b.iter(|| {
                    GraspMesh::new(black_box(&mesh))
                        .and_then(|m| find_candidates(&m, &gripper, mode_index, &options))
                        .map(|found| found.candidates.len())
                })
            });
        }
        // The geometric pair search alone (no scoring) on a prepared mesh.
        let flashlight = Flashlight.mesh();
        let two = gripper("two_finger_adaptive");
        let options = GraspOptions::two_finger();
        if let (Ok(mesh), Some(widths), Some(pad)) = (
            GraspMesh::new(&flashlight),
            WidthRange::for_mode(&two, 0, options.clearance_m),
            PadFootprint::for_mode(&two, 0),
        ) {
            group.bench_function("flashlight_pair_search_only", |b| {
                b.iter(|| {
                    two_finger::search(black_box(&mesh), &widths, &pad, &options)
                        .0
                        .len()
                })
            });
        }
        group.bench_function("bottle_grasp_mesh_new", |b| {
            let bottle = Bottle.mesh();
            b.iter(|| GraspMesh::new(black_box(&bottle)).is_ok())
        });
        // One epsilon: an antipodal pair and a three-finger ring on a 5 cm object.
        let friction = FrictionModel::default();
        let pair = [
            Contact {
                point: DVec3::new(0.025, 0.004, 0.003),
                outward_normal: DVec3::X,
            },
            Contact {
                point: DVec3::new(-0.025, 0.004, 0.003),
                outward_normal: -DVec3::X,
            },
        ];
        group.bench_function("epsilon_pair", |b| {
            b.iter(|| grasp_quality(black_box(&pair), &friction, DVec3::ZERO, 0.0433).epsilon)
        });
        let ring: Vec<Contact> = (0..3)
            .map(|k| {
                let a = std::f64::consts::TAU * f64::from(k) / 3.0;
                let n = DVec3::new(a.cos(), a.sin(), 0.0);
                Contact {
                    point: 0.03 * n,
                    outward_normal: n,
                }
            })
            .collect();
        group.bench_function("epsilon_triple", |b| {
            b.iter(|| grasp_quality(black_box(&ring), &friction, DVec3::ZERO, 0.0433).epsilon)
        });
        group.finish();
    }

    criterion_group!(benches, grasp);

    pub fn main() {
        benches();
        Criterion::default().configure_from_args().final_summary();
    }
}

fn main() {
    #[cfg(not(target_arch = "wasm32"))]
    native::main();
}
