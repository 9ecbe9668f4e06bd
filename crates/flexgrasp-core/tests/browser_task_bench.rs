//! The page's pick-and-place plan (`flexgrasp plan --scene S --object O --goal a --gripper
//! two-finger --seed 0`) in headless Chromium and, with the very same code, natively, to compare
//! browser and native task planning like for like (`scripts/dev.sh bench-task` runs both and
//! prints the ratio; issue 7's "a plan within 2× of native").
//!
//! A benchmark, not a timed test: it prints numbers and asserts only that every plan succeeds and
//! that repeats choose the same grasp.
//!
//! Protocol (both sides): the scenes `simple`, `near_wall` and `in_box` of `assets/scenes/`, each
//! planned for its first object to goal `a` with the two-finger gripper, the analytical
//! algorithm, the default task options and seed 0, under a 60 s budget read from the clock (as
//! the CLI and the page plan), so both sides do exactly the same work: nothing runs out of time.
//! The clock calls a plan makes are counted (`clock_calls_per_plan`).
//! 1. Warm-up: untimed passes over the scenes for at least [`WARMUP_MS`] (Chromium tiers its wasm
//!    compilation up during the first seconds).
//! 2. Timed pass: each scene planned [`REPEATS`] times, each plan timed alone (a plan takes
//!    milliseconds, far above the browser's coarsened clock). Per scene the median is reported;
//!    `time_ms_median` and `time_ms_mean` are over every timed plan of every scene.
//!
//! Native twin: `cargo test --release -p flexgrasp-core --test browser_task_bench -- --ignored
//! --nocapture`. If `FLEXGRASP_NATIVE_TASK_BENCH` is set at build time to the native line's
//! `median_ms,mean_ms`, the browser run also prints `ratio_median` and `ratio_mean`.

#[cfg(target_arch = "wasm32")]
mod bench_twin;

use flexgrasp_core::planning::Budget;
use flexgrasp_core::scene::Scene;
use flexgrasp_core::task::{Algorithm, Goal, TaskOptions, TaskRequest, plan_task};

const SCENES: [(&str, &str); 3] = [
    ("simple", include_str!("../../../assets/scenes/simple.json")),
    (
        "near_wall",
        include_str!("../../../assets/scenes/near_wall.json"),
    ),
    ("in_box", include_str!("../../../assets/scenes/in_box.json")),
];
/// Timed plans per scene.
const REPEATS: usize = 7;
/// Untimed warm-up, at least this long (ms), and at least one pass over the scenes.
const WARMUP_MS: f64 = 3000.0;
/// The planner's time budget (s): far more than a plan needs, so none runs out.
const TIMEOUT_SECS: f64 = 60.0;

/// What one run measured.
struct Report {
    plans: usize,
    warmup_passes: usize,
    /// Per scene: (name, median ms, grasp faces).
    scenes: Vec<(&'static str, f64, Vec<usize>)>,
    time_ms_median: f64,
    time_ms_mean: f64,
    clock_calls_per_plan: f64,
}

/// Runs the protocol with a clock in ms (`performance.now()` or `Instant`).
fn run(now_ms: &dyn Fn() -> f64) -> Report {
    // A debug build (plain `make test`) only checks that the bench runs: one plan, no warm-up.
    let (scenes, warmup_ms, repeats) = if cfg!(debug_assertions) {
        (&SCENES[..1], 0.0, 1)
    } else {
        (&SCENES[..], WARMUP_MS, REPEATS)
    };
    let prepared: Vec<_> = scenes
        .iter()
        .map(|(name, json)| {
            let scene = Scene::from_json(json).expect("benchmark scene");
            let resolved = scene.resolve_builtin().expect("built-in scene");
            let request = TaskRequest {
                object: resolved.scene.objects[0].name.clone(),
                goal: Goal::Named("a".into()),
                robot: None,
                gripper: Some("two_finger_adaptive".into()),
                mode: None,
            };
            (*name, resolved, request)
        })
        .collect();
    let mut options = TaskOptions::default();
    options.pick_place.seed = 0;
    let clock_calls = std::cell::Cell::new(0u64);
    let clock = || {
        clock_calls.set(clock_calls.get() + 1);
        now_ms() / 1e3
    };
    let plan = |k: usize| {
        let (name, resolved, request) = &prepared[k];
        let planned = plan_task(
            resolved,
            request,
            Algorithm::Analytical,
            &options,
            &Budget::timed(TIMEOUT_SECS, &clock),
        )
        .unwrap_or_else(|error| panic!("{name}: {error}"));
        planned.grasp.faces.clone()
    };
    let warmup_started = now_ms();
    let mut warmup_passes = 0;
    loop {
        for k in 0..prepared.len() {
            std::hint::black_box(plan(k));
        }
        warmup_passes += 1;
        if now_ms() - warmup_started >= warmup_ms {
            break;
        }
    }
    let mut all = Vec::new();
    let mut per_scene = Vec::new();
    clock_calls.set(0);
    for (k, (name, _, _)) in prepared.iter().enumerate() {
        let mut times = Vec::with_capacity(repeats);
        let mut faces = None;
        for _ in 0..repeats {
            let started = now_ms();
            let chosen = std::hint::black_box(plan(k));
            times.push(now_ms() - started);
            if let Some(first) = &faces {
                assert_eq!(
                    first, &chosen,
                    "{}: the same grasp every time",
                    prepared[k].0
                );
            }
            faces = Some(chosen);
        }
        all.extend_from_slice(&times);
        times.sort_by(f64::total_cmp);
        per_scene.push((*name, times[times.len() / 2], faces.unwrap_or_default()));
    }
    let time_ms_mean = all.iter().sum::<f64>() / all.len() as f64;
    let clock_calls_per_plan = clock_calls.get() as f64 / all.len() as f64;
    all.sort_by(f64::total_cmp);
    Report {
        clock_calls_per_plan,
        plans: all.len(),
        warmup_passes,
        scenes: per_scene,
        time_ms_median: all[all.len() / 2],
        time_ms_mean,
    }
}

/// The report as one line: `bench task (<where>): {json}`.
fn line(place: &str, r: &Report, extra: &str) -> String {
    let scenes: Vec<String> = r
        .scenes
        .iter()
        .map(|(name, median, faces)| {
            format!("\"{name}\":{{\"time_ms_median\":{median:.3},\"grasp_faces\":{faces:?}}}")
        })
        .collect();
    format!(
        "bench task ({place}): {{\"gripper\":\"two-finger\",\"seed\":0,\"plans\":{},\"optimised\":{},\
         \"warmup_passes\":{},\"scenes\":{{{}}},\"time_ms_median\":{:.3},\"time_ms_mean\":{:.3},\"clock_calls_per_plan\":{:.0}{extra}}}",
        r.plans,
        !cfg!(debug_assertions),
        r.warmup_passes,
        scenes.join(","),
        r.time_ms_median,
        r.time_ms_mean,
        r.clock_calls_per_plan,
    )
}

#[cfg(target_arch = "wasm32")]
mod browser {
    use wasm_bindgen_test::{console_log, wasm_bindgen_test, wasm_bindgen_test_configure};

    wasm_bindgen_test_configure!(run_in_browser);

    #[wasm_bindgen_test]
    fn task_benchmark_in_the_browser() {
        let performance = web_sys::window()
            .and_then(|w| w.performance())
            .expect("performance");
        let report = super::run(&|| performance.now());
        // The native twin's `median,mean` (ms), when the build was given it.
        let extra = crate::bench_twin::native_ratio_fields(
            option_env!("FLEXGRASP_NATIVE_TASK_BENCH"),
            "ms",
            report.time_ms_median,
            report.time_ms_mean,
        );
        console_log!("{}", super::line("browser", &report, &extra));
        assert!(report.plans > 0);
    }
}

#[cfg(not(target_arch = "wasm32"))]
#[test]
#[ignore = "a benchmark: run with --release -- --ignored --nocapture"]
fn task_benchmark_native_twin() {
    let epoch = std::time::Instant::now();
    let report = run(&|| epoch.elapsed().as_secs_f64() * 1e3);
    println!("{}", line("native", &report, ""));
    assert!(report.plans > 0);
}
