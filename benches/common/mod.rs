//! What every bench target shares: one JSON line per figure (name, config, median, p90, min,
//! max, unit, threads, backend) and the process's peak memory.

#![allow(dead_code)]

/// Prints one figure as a JSON line; `values` are the repetitions (sorted here).
pub fn figure(name: &str, config: serde_json::Value, values: &[f64], unit: &str, threads: usize, backend: &str) {
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    let round = |x: f64| (x * 1e4).round() / 1e4;
    let line = serde_json::json!({
        "name": name,
        "config": config,
        "median": round(s[s.len() / 2]),
        "p90": round(s[((s.len() as f64 * 0.9).ceil() as usize).clamp(1, s.len()) - 1]),
        "min": round(s[0]),
        "max": round(s[s.len() - 1]),
        "unit": unit,
        "threads": threads,
        "backend": backend,
    });
    println!("{line}");
}

/// Peak resident memory of this process so far (VmHWM), MiB; 0 where /proc is missing.
pub fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok()))
        .map_or(0.0, |kb| kb / 1024.0)
}

/// `--quick` on the command line.
pub fn quick() -> bool {
    std::env::args().any(|a| a == "--quick")
}

/// Worker threads rayon uses.
pub fn threads() -> usize {
    rayon::current_num_threads()
}
