//! Helpers shared by the benches.

/// This thread's on-CPU time so far (ms), from `/proc/thread-self/schedstat`: insensitive to
/// waiting for a core on a shared machine. NaN where the file is missing.
pub fn cpu_ms() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .next()
                .and_then(|t| t.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |ns| ns / 1e6)
}
