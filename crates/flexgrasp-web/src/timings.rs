//! Named timings of the page's main thread (a frame, drawing it, handling a worker message,
//! building a playback), for finding what makes a frame long: `window.flexgrasp.timings()`
//! reports them, and the performance tests write them to their artefacts.
//!
//! A per-thread recorder: [`time`] runs a closure and books its duration under a name,
//! [`record`] books a duration measured elsewhere. The clock is `performance.now()` in the
//! browser (the page or a worker) and a monotonic clock natively. Recording is a map lookup and a
//! few additions, cheap enough to stay on in release builds. Not a profiler: it only knows the
//! spans the code names.

use std::cell::RefCell;
use std::collections::BTreeMap;

use serde::Serialize;

/// How many recent durations of each name are kept (for medians).
pub const RECENT: usize = 512;

/// The durations booked under one name (ms).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Span {
    /// How many were booked.
    pub count: u64,
    /// Their sum.
    pub total_ms: f64,
    /// The longest.
    pub max_ms: f64,
    /// The most recent ones, oldest first (at most [`RECENT`]).
    pub recent_ms: Vec<f64>,
}

impl Span {
    fn book(&mut self, ms: f64) {
        let ms = if ms.is_finite() { ms.max(0.0) } else { 0.0 };
        self.count += 1;
        self.total_ms += ms;
        self.max_ms = self.max_ms.max(ms);
        if self.recent_ms.len() == RECENT {
            self.recent_ms.remove(0);
        }
        self.recent_ms.push(ms);
    }
}

thread_local! {
    static SPANS: RefCell<BTreeMap<&'static str, Span>> = const { RefCell::new(BTreeMap::new()) };
}

/// The thread's clock in milliseconds.
pub fn now_ms() -> f64 {
    #[cfg(target_arch = "wasm32")]
    {
        use wasm_bindgen::JsCast;
        js_sys::Reflect::get(
            &js_sys::global(),
            &wasm_bindgen::JsValue::from_str("performance"),
        )
        .ok()
        .and_then(|p| p.dyn_into::<web_sys::Performance>().ok())
        .map_or(0.0, |p| p.now())
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        use std::sync::OnceLock;
        static START: OnceLock<std::time::Instant> = OnceLock::new();
        START
            .get_or_init(std::time::Instant::now)
            .elapsed()
            .as_secs_f64()
            * 1e3
    }
}

/// Books `ms` under `name`.
pub fn record(name: &'static str, ms: f64) {
    SPANS.with(|spans| spans.borrow_mut().entry(name).or_default().book(ms));
}

/// Runs `f`, booking its duration under `name`.
pub fn time<T>(name: &'static str, f: impl FnOnce() -> T) -> T {
    let started = now_ms();
    let value = f();
    record(name, now_ms() - started);
    value
}

/// Everything booked on this thread so far, by name.
pub fn snapshot() -> BTreeMap<&'static str, Span> {
    SPANS.with(|spans| spans.borrow().clone())
}

/// Forgets everything booked on this thread.
pub fn reset() {
    SPANS.with(|spans| spans.borrow_mut().clear());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn spans_count_sum_and_keep_the_recent_durations() {
        reset();
        record("a", 2.0);
        record("a", 5.0);
        record("a", f64::NAN);
        let value = time("b", || 7);
        assert_eq!(value, 7);
        let spans = snapshot();
        let a = &spans["a"];
        assert_eq!(a.count, 3);
        assert_eq!(a.total_ms, 7.0);
        assert_eq!(a.max_ms, 5.0);
        assert_eq!(a.recent_ms, vec![2.0, 5.0, 0.0]);
        assert_eq!(spans["b"].count, 1);
        for i in 0..RECENT + 3 {
            record("c", i as f64);
        }
        let c = &snapshot()["c"];
        assert_eq!(c.recent_ms.len(), RECENT);
        assert_eq!(c.recent_ms[0], 3.0);
        reset();
        assert!(snapshot().is_empty());
    }
}
