//! The `flexgrasp bench ik` protocol in headless Chromium and, with the very same code, natively,
//! to compare browser and native IK speed like for like (`scripts/dev.sh bench-ik` runs both and
//! prints the ratio; README "Benchmarks").
//!
//! A benchmark, not a timed test: it prints numbers and asserts only the success rate.
//!
//! Protocol (both sides): n = 2000 random in-limit iiwa14 configurations from seed 1, their link7
//! pose as targets, solved from the fixed start `iiwa14::HOME` with `IkOptions { seed: 1, .. }`,
//! success = position error < 1 mm, rotation error < 0.01 rad, within limits (as the CLI).
//! 1. Warm-up: untimed passes over all targets for at least [`WARMUP_MS`]. Chromium compiles wasm
//!    lazily in tiers (Liftoff first, TurboFan for hot functions a while later), so the first
//!    pass runs partly in baseline code; its mean is printed as `cold_pass_us_mean`. Then one
//!    more pass, timed as a whole (`warm_pass_us_mean`: the mean without repeats).
//! 2. Timed pass: each target is solved [`REPEATS`] times back to back and that batch is timed
//!    once. `performance.now()` is coarsened by Chromium (5 µs when cross-origin isolated, as the
//!    wasm-bindgen test server is, 100 µs otherwise), too coarse for one ~5 µs solve, so a
//!    target's per-solve time is its batch time / REPEATS. `time_us_median` and `time_us_mean`
//!    are over those per-target times (the statistics `flexgrasp bench ik` reports, where each
//!    solve is timed alone with `Instant`).
//!
//! Native twin: `cargo test --release -p flexgrasp-core --test browser_ik_bench -- --ignored
//! --nocapture`. If `FLEXGRASP_NATIVE_IK_BENCH` is set at build time to the native line's
//! `median_us,mean_us`, the browser run also prints `ratio_median` and `ratio_mean`.

#[cfg(target_arch = "wasm32")]
mod bench_twin;

use flexgrasp_core::ik::{self, Constraint, IkOptions};
use flexgrasp_core::robot::{SplitMix64, iiwa14};

const SOLVES: usize = 2000;
const SEED: u64 = 1;
/// Solves of one target per timed batch (50 × ~5–10 µs ≫ the 5 µs clock step).
const REPEATS: usize = 50;
/// Untimed warm-up, at least this long (ms), and at least one pass over the targets.
const WARMUP_MS: f64 = 3000.0;

/// What one run measured.
struct Report {
    clock_resolution_us: f64,
    warmup_passes: usize,
    cold_pass_us_mean: f64,
    warm_pass_us_mean: f64,
    time_us_median: f64,
    time_us_mean: f64,
    success_rate: f64,
}

/// Runs the protocol with a clock in ms (`performance.now()` or `Instant`).
fn run(now_ms: &dyn Fn() -> f64) -> Report {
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
    let solve = |target: &glam::DAffine3| {
        let constraints = [Constraint::pose(link7, *target)];
        ik::solve(&robot, &constraints, &iiwa14::HOME, &options)
    };

    let clock_resolution_us = clock_resolution_ms(now_ms) * 1e3;
    // A debug build (plain `make test`) only checks that the bench runs: no warm-up, one repeat.
    let (warmup_ms, repeats) = if cfg!(debug_assertions) {
        (0.0, 1)
    } else {
        (WARMUP_MS, REPEATS)
    };

    let warmup_started = now_ms();
    let mut warmup_passes = 0;
    let mut cold_pass_us_mean = 0.0;
    loop {
        let pass_started = now_ms();
        for target in &targets {
            std::hint::black_box(solve(std::hint::black_box(target)).is_ok());
        }
        if warmup_passes == 0 {
            cold_pass_us_mean = (now_ms() - pass_started) * 1e3 / SOLVES as f64;
        }
        warmup_passes += 1;
        if now_ms() - warmup_started >= warmup_ms {
            break;
        }
    }

    // One more pass, each target solved once and the whole pass timed: a mean without repeats.
    let pass_started = now_ms();
    for target in &targets {
        std::hint::black_box(solve(std::hint::black_box(target)).is_ok());
    }
    let warm_pass_us_mean = (now_ms() - pass_started) * 1e3 / SOLVES as f64;

    let mut per_solve_us = Vec::with_capacity(SOLVES);
    let mut successes = 0usize;
    for target in &targets {
        let started = now_ms();
        for _ in 0..repeats {
            std::hint::black_box(solve(std::hint::black_box(target)).is_ok());
        }
        per_solve_us.push((now_ms() - started) * 1e3 / repeats as f64);
        if let Ok(solution) = solve(target) {
            let reached = robot.world_from_link(&solution.q, link7).expect("FK");
            let (position_m, rotation_rad) = ik::pose_error(&reached, target);
            if position_m < 1e-3 && rotation_rad < 0.01 && robot.within_limits(&solution.q, 0.0) {
                successes += 1;
            }
        }
    }
    let time_us_mean = per_solve_us.iter().sum::<f64>() / SOLVES as f64;
    per_solve_us.sort_by(f64::total_cmp);
    Report {
        clock_resolution_us,
        warmup_passes,
        cold_pass_us_mean,
        warm_pass_us_mean,
        // The CLI's median: the sample at index n / 2 of the sorted samples.
        time_us_median: per_solve_us[SOLVES / 2],
        time_us_mean,
        success_rate: successes as f64 / SOLVES as f64,
    }
}

/// The clock's step (ms): the median of 64 smallest non-zero differences between readings.
fn clock_resolution_ms(now_ms: &dyn Fn() -> f64) -> f64 {
    let mut steps: Vec<f64> = (0..64)
        .map(|_| {
            let first = now_ms();
            loop {
                let next = now_ms();
                if next > first {
                    break next - first;
                }
            }
        })
        .collect();
    steps.sort_by(f64::total_cmp);
    steps[steps.len() / 2]
}

/// The report as one line: `bench ik (<where>): {json}`.
fn line(place: &str, r: &Report, extra: &str) -> String {
    format!(
        "bench ik ({place}): {{\"n\":{SOLVES},\"seed\":{SEED},\"repeats\":{},\"optimised\":{},\
         \"clock_resolution_us\":{:.3},\"warmup_passes\":{},\"cold_pass_us_mean\":{:.2},\
         \"warm_pass_us_mean\":{:.2},\"time_us_median\":{:.2},\"time_us_mean\":{:.2},\"success_rate\":{}{extra}}}",
        if cfg!(debug_assertions) { 1 } else { REPEATS },
        !cfg!(debug_assertions),
        r.clock_resolution_us,
        r.warmup_passes,
        r.cold_pass_us_mean,
        r.warm_pass_us_mean,
        r.time_us_median,
        r.time_us_mean,
        r.success_rate,
    )
}

#[cfg(target_arch = "wasm32")]
mod browser {
    use wasm_bindgen_test::{console_log, wasm_bindgen_test, wasm_bindgen_test_configure};

    wasm_bindgen_test_configure!(run_in_browser);

    #[wasm_bindgen_test]
    fn ik_benchmark_in_the_browser() {
        let performance = web_sys::window()
            .and_then(|w| w.performance())
            .expect("performance");
        let isolated = js_sys::Reflect::get(&js_sys::global(), &"crossOriginIsolated".into())
            .ok()
            .and_then(|v| v.as_bool())
            .unwrap_or(false);
        let report = super::run(&|| performance.now());
        let mut extra = format!(",\"cross_origin_isolated\":{isolated}");
        // The native twin's `median,mean` (µs), when the build was given it.
        extra += &crate::bench_twin::native_ratio_fields(
            option_env!("FLEXGRASP_NATIVE_IK_BENCH"),
            "us",
            report.time_us_median,
            report.time_us_mean,
        );
        console_log!("{}", super::line("browser", &report, &extra));
        assert!(
            report.success_rate >= 0.999,
            "success rate {}",
            report.success_rate
        );
    }
}

#[cfg(not(target_arch = "wasm32"))]
#[test]
#[ignore = "a benchmark: run with --release -- --ignored --nocapture"]
fn ik_benchmark_native_twin() {
    let epoch = std::time::Instant::now();
    let report = run(&|| epoch.elapsed().as_secs_f64() * 1e3);
    println!("{}", line("native", &report, ""));
    assert!(
        report.success_rate >= 0.999,
        "success rate {}",
        report.success_rate
    );
}
