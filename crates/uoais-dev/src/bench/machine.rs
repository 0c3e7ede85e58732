//! The machine a benchmark ran on, in one line: figures from different machines must not be
//! compared, so every `uoais bench` run names its CPU; and the process's peak memory.

/// CPU model, usable cores and the vector extensions the kernels dispatch on, e.g.
/// "AMD EPYC, 2 cores, AVX2 FMA, no AVX-512".
pub fn describe() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| s.lines().find_map(|l| l.strip_prefix("model name").map(|v| v.trim_start_matches([' ', '\t', ':']).trim().to_string())))
        .filter(|m| !m.is_empty())
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{model}, {cores} cores, {}", simd())
}

/// One core's speed right now, GFLOP/s: the best of seven single-threaded 512³ f32 gemms by the
/// gemm the kernels use. Shared machines change speed by up to 2× within an hour, so a table
/// compares with another only when this figure was about the same.
pub fn core_gflops() -> f64 {
    use uoais::ops::conv::native::gemm::{sgemm, MatRef};
    let n = 512;
    let (a, b) = (vec![0.5f32; n * n], vec![0.25f32; n * n]);
    let mut c = vec![0f32; n * n];
    let mut best = f64::INFINITY;
    for _ in 0..7 {
        let t = std::time::Instant::now();
        sgemm(MatRef::new(&a, n, n, n), MatRef::new(&b, n, n, n), &mut c, n);
        best = best.min(t.elapsed().as_secs_f64());
    }
    assert!(c.iter().all(|&v| v == 0.125 * n as f32), "gemm probe: wrong product");
    2.0 * (n * n * n) as f64 / best / 1e9
}

/// Peak resident memory of this process so far (Linux VmHWM), MiB; `None` elsewhere.
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

#[cfg(target_arch = "x86_64")]
fn simd() -> String {
    let mut have: Vec<&str> = Vec::new();
    if is_x86_feature_detected!("avx2") {
        have.push("AVX2");
    }
    if is_x86_feature_detected!("fma") {
        have.push("FMA");
    }
    let avx512 = is_x86_feature_detected!("avx512f");
    if avx512 {
        have.push("AVX-512");
    }
    let list = if have.is_empty() { "no AVX2".to_string() } else { have.join(" ") };
    if avx512 {
        list
    } else {
        format!("{list}, no AVX-512")
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn simd() -> String {
    std::env::consts::ARCH.to_string()
}

#[cfg(test)]
mod tests {
    #[test]
    fn core_speed_is_a_positive_rate() {
        let g = super::core_gflops();
        assert!(g.is_finite() && g > 0.1, "{g}");
    }

    #[test]
    fn names_the_core_count() {
        let cores = std::thread::available_parallelism().unwrap().get();
        let line = super::describe();
        assert!(line.contains(&format!(", {cores} cores, ")), "{line}");
    }
}
