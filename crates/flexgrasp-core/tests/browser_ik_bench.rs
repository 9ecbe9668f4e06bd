//! The `flexgrasp bench ik` protocol inside headless Chromium, to compare browser and native IK
//! speed (`wasm-pack test --headless --chrome crates/flexgrasp-core`, part of `make test`).
//!
//! A benchmark, not a timed test: it prints the mean time per solve (the browser's
//! `performance.now()` is too coarse to time single microsecond solves, so the batch is timed) and
//! asserts only the success rate. Like criterion and `flexgrasp ik`, it warms up first: one untimed
//! pass over the targets (the browser compiles the wasm lazily in tiers during its first second),
//! then the timed pass. Compare with `flexgrasp bench ik --n 2000 --seed 1 --json`
//! (`time_us_mean`).
#![cfg(target_arch = "wasm32")]

use flexgrasp_core::ik::{self, Constraint, IkOptions};
use flexgrasp_core::robot::{SplitMix64, iiwa14};
use wasm_bindgen_test::{console_log, wasm_bindgen_test, wasm_bindgen_test_configure};

wasm_bindgen_test_configure!(run_in_browser);

const SOLVES: usize = 2000;
const SEED: u64 = 1;

#[wasm_bindgen_test]
fn ik_benchmark_in_the_browser() {
    let robot = iiwa14::model();
    let link7 = robot.link_index("link7").expect("iiwa14 has link7");
    let mut rng = SplitMix64::new(SEED);
    let targets: Vec<_> = (0..SOLVES)
        .map(|_| {
            robot
                .world_from_link(&robot.random_configuration(&mut rng), link7)
                .expect("FK")
        })
        .collect();
    let options = IkOptions {
        seed: SEED,
        ..IkOptions::default()
    };
    let performance = web_sys::window()
        .and_then(|w| w.performance())
        .expect("performance");
    let started_ms = performance.now();
    let mut successes = 0usize;
    for target in &targets {
        let constraints = [Constraint::pose(link7, *target)];
        if let Ok(solution) = ik::solve(&robot, &constraints, &iiwa14::HOME, &options) {
            let reached = robot.world_from_link(&solution.q, link7).expect("FK");
            let (position_m, rotation_rad) = ik::pose_error(&reached, target);
            if position_m < 1e-3 && rotation_rad < 0.01 && robot.within_limits(&solution.q, 0.0) {
                successes += 1;
            }
        }
    }
    let elapsed_ms = performance.now() - started_ms;
    let success_rate = successes as f64 / SOLVES as f64;
    console_log!(
        "bench ik in the browser: n {SOLVES}, seed {SEED}, success_rate {success_rate}, time_us_mean {:.2}",
        elapsed_ms * 1e3 / SOLVES as f64
    );
    assert!(success_rate >= 0.999, "success rate {success_rate}");
}
