//! The planning benchmark (`flexgrasp bench plan`'s wall queries, RRT-Connect) in headless
//! Chromium and, with the very same code, natively, to compare browser and native planning
//! speed like for like (`scripts/dev.sh bench-plan` runs both and prints the ratio).
//!
//! A benchmark, not a timed test: it prints numbers and asserts only that every query is solved.
//!
//! Protocol (both sides): the 50 queries of `assets/scenes/table_wall_queries.json` in
//! `table_wall.json`, RRT-Connect with the default options, query k with seed 1 + k and an
//! iteration budget (no clock inside the search), so both sides do exactly the same work: the
//! same samples, the same collision checks, the same path.
//! 1. Warm-up: untimed passes over all queries for at least [`WARMUP_MS`] (Chromium tiers its
//!    wasm compilation up during the first seconds).
//! 2. Timed pass: each query planned [`REPEATS`] times back to back, the batch timed once (the
//!    browser's clock is coarsened to 5–100 µs); its per-plan time is batch / REPEATS.
//!    `time_ms_median` and `time_ms_mean` are over those per-query times.
//!
//! Native twin: `cargo test --release -p flexgrasp-core --test browser_plan_bench -- --ignored
//! --nocapture`. If `FLEXGRASP_NATIVE_PLAN_BENCH` is set at build time to the native line's
//! `median_ms,mean_ms`, the browser run also prints `ratio_median` and `ratio_mean`.

#[cfg(target_arch = "wasm32")]
mod bench_twin;

use flexgrasp_core::collision::{CollisionOptions, CollisionWorld};
use flexgrasp_core::planning::queries::QuerySet;
use flexgrasp_core::planning::{Budget, PlannerOptions, RrtConnect, plan_path};
use flexgrasp_core::scene::Scene;

const SCENE: &str = include_str!("../../../assets/scenes/table_wall.json");
const QUERIES: &str = include_str!("../../../assets/scenes/table_wall_queries.json");
/// Plans of one query per timed batch.
const REPEATS: usize = 3;
/// Untimed warm-up, at least this long (ms), and at least one pass over the queries.
const WARMUP_MS: f64 = 3000.0;
/// Iterations per query: far more than any needs (a few hundred), so none runs out.
const MAX_ITERATIONS: u64 = 100_000;

/// What one run measured.
struct Report {
    queries: usize,
    solved: usize,
    warmup_passes: usize,
    time_ms_median: f64,
    time_ms_mean: f64,
    collision_checks_median: u64,
}

/// Runs the protocol with a clock in ms (`performance.now()` or `Instant`).
fn run(now_ms: &dyn Fn() -> f64) -> Report {
    let scene = Scene::from_json(SCENE).expect("benchmark scene");
    let resolved = scene.resolve_builtin().expect("built-in scene");
    let world = CollisionWorld::from_scene(&resolved, CollisionOptions::default()).expect("world");
    let set: QuerySet = serde_json::from_str(QUERIES).expect("queries");
    // A debug build (plain `make test`) only checks that the bench runs: 5 queries, no warm-up.
    let (queries, warmup_ms, repeats) = if cfg!(debug_assertions) {
        (&set.queries[..5], 0.0, 1)
    } else {
        (&set.queries[..], WARMUP_MS, REPEATS)
    };
    let options = PlannerOptions::default();
    let plan = |k: usize| {
        let q = &queries[k];
        let mut planner = RrtConnect::new(&options);
        world.reset_collision_checks();
        plan_path(
            &world,
            &q.start,
            &q.goal,
            &mut planner,
            &options,
            &Budget::iterations(MAX_ITERATIONS),
            1 + k as u64,
        )
    };
    let warmup_started = now_ms();
    let mut warmup_passes = 0;
    loop {
        for k in 0..queries.len() {
            std::hint::black_box(plan(k).is_ok());
        }
        warmup_passes += 1;
        if now_ms() - warmup_started >= warmup_ms {
            break;
        }
    }
    let mut times = Vec::with_capacity(queries.len());
    let mut checks = Vec::with_capacity(queries.len());
    let mut solved = 0;
    for k in 0..queries.len() {
        let started = now_ms();
        let mut last = None;
        for _ in 0..repeats {
            last = Some(std::hint::black_box(plan(k)));
        }
        times.push((now_ms() - started) / repeats as f64);
        if let Some(Ok(planned)) = last {
            solved += 1;
            checks.push(planned.collision_checks);
        }
    }
    let time_ms_mean = times.iter().sum::<f64>() / times.len() as f64;
    times.sort_by(f64::total_cmp);
    checks.sort_unstable();
    Report {
        queries: queries.len(),
        solved,
        warmup_passes,
        time_ms_median: times[times.len() / 2],
        time_ms_mean,
        collision_checks_median: checks.get(checks.len() / 2).copied().unwrap_or(0),
    }
}

/// The report as one line: `bench plan (<where>): {json}`.
fn line(place: &str, r: &Report, extra: &str) -> String {
    format!(
        "bench plan ({place}): {{\"scene\":\"table_wall\",\"planner\":\"rrt-connect\",\"queries\":{},\
         \"solved\":{},\"repeats\":{},\"optimised\":{},\"warmup_passes\":{},\"time_ms_median\":{:.3},\
         \"time_ms_mean\":{:.3},\"collision_checks_median\":{}{extra}}}",
        r.queries,
        r.solved,
        if cfg!(debug_assertions) { 1 } else { REPEATS },
        !cfg!(debug_assertions),
        r.warmup_passes,
        r.time_ms_median,
        r.time_ms_mean,
        r.collision_checks_median,
    )
}

#[cfg(target_arch = "wasm32")]
mod browser {
    use wasm_bindgen_test::{console_log, wasm_bindgen_test, wasm_bindgen_test_configure};

    wasm_bindgen_test_configure!(run_in_browser);

    #[wasm_bindgen_test]
    fn plan_benchmark_in_the_browser() {
        let performance = web_sys::window()
            .and_then(|w| w.performance())
            .expect("performance");
        let report = super::run(&|| performance.now());
        // The native twin's `median,mean` (ms), when the build was given it.
        let extra = crate::bench_twin::native_ratio_fields(
            option_env!("FLEXGRASP_NATIVE_PLAN_BENCH"),
            "ms",
            report.time_ms_median,
            report.time_ms_mean,
        );
        console_log!("{}", super::line("browser", &report, &extra));
        assert_eq!(report.solved, report.queries, "every query solved");
    }
}

#[cfg(not(target_arch = "wasm32"))]
#[test]
#[ignore = "a benchmark: run with --release -- --ignored --nocapture"]
fn plan_benchmark_native_twin() {
    let epoch = std::time::Instant::now();
    let report = run(&|| epoch.elapsed().as_secs_f64() * 1e3);
    println!("{}", line("native", &report, ""));
    assert_eq!(report.solved, report.queries, "every query solved");
}
