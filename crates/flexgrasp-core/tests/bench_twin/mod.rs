//! What the browser benchmark tests (`tests/browser_*_bench.rs`) share: the fields that compare a
//! browser run with its native twin (`scripts/dev.sh bench-ik|bench-plan|bench-task`).

/// The JSON fields (each with a leading comma) comparing the browser's `median` and `mean` with
/// the native twin's, given to the build as `native` = `"median,mean"` in `unit` (`us` or `ms`):
/// `native_time_<unit>_median`, `native_time_<unit>_mean`, `ratio_median`, `ratio_mean`. Empty
/// without a native line, or when it does not parse.
pub fn native_ratio_fields(native: Option<&str>, unit: &str, median: f64, mean: f64) -> String {
    let parsed: Vec<f64> = native
        .unwrap_or_default()
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let [native_median, native_mean] = parsed[..] else {
        return String::new();
    };
    format!(
        ",\"native_time_{unit}_median\":{native_median},\"native_time_{unit}_mean\":{native_mean},\
         \"ratio_median\":{:.2},\"ratio_mean\":{:.2}",
        median / native_median,
        mean / native_mean
    )
}
