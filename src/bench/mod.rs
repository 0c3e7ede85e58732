//! Timing of pipeline stages (`uoais bench`): a list of named stages, each run a few times
//! after one warm-up, reported as mean/min wall time.

pub mod pipeline;
pub mod random_weights;
pub mod train_step;

pub use crate::util::timing::process_cpu_time;

use anyhow::Result;
use std::time::{Duration, Instant};

/// One timed stage: a name and the work of one iteration.
pub struct Stage<'a> {
    pub name: String,
    pub run: Box<dyn FnMut() -> Result<()> + 'a>,
}

impl<'a> Stage<'a> {
    pub fn new(name: impl Into<String>, run: impl FnMut() -> Result<()> + 'a) -> Self {
        Stage { name: name.into(), run: Box::new(run) }
    }
}

#[derive(Debug, Clone)]
pub struct Timing {
    pub name: String,
    pub warmup: Duration,
    pub times: Vec<Duration>,
    /// CPU time of the whole process over the timed iterations (all threads; None if unknown).
    /// With other jobs on the machine, wall time overstates the work: this is the better
    /// basis for comparing lowerings (spin-waiting threads count too, though).
    pub cpu: Option<Duration>,
}

impl Timing {
    pub fn mean(&self) -> Duration {
        if self.times.is_empty() {
            return Duration::ZERO;
        }
        self.times.iter().sum::<Duration>() / self.times.len() as u32
    }

    pub fn min(&self) -> Duration {
        self.times.iter().copied().min().unwrap_or(Duration::ZERO)
    }
}

/// Runs each stage once to warm up, then `iters` timed times.
pub fn time_stages(stages: &mut [Stage<'_>], iters: usize) -> Result<Vec<Timing>> {
    let mut out = Vec::with_capacity(stages.len());
    for s in stages.iter_mut() {
        let t0 = Instant::now();
        (s.run)()?;
        let warmup = t0.elapsed();
        let mut times = Vec::with_capacity(iters);
        let cpu0 = process_cpu_time();
        for _ in 0..iters {
            let t = Instant::now();
            (s.run)()?;
            times.push(t.elapsed());
        }
        let cpu = match (cpu0, process_cpu_time()) {
            (Some(a), Some(b)) => Some(b.saturating_sub(a)),
            _ => None,
        };
        out.push(Timing { name: s.name.clone(), warmup, times, cpu });
    }
    Ok(out)
}

/// The result table: stage, mean, min, warm-up, CPU time per iteration, iterations, threads.
pub fn format_table(timings: &[Timing], threads: usize) -> String {
    let mut s = format!(
        "{:<24} {:>10} {:>10} {:>10} {:>12} {:>6} {:>8}\n",
        "stage", "mean [s]", "min [s]", "warmup [s]", "cpu/iter [s]", "iters", "threads"
    );
    for t in timings {
        let cpu = match t.cpu {
            Some(c) if !t.times.is_empty() => format!("{:.3}", c.as_secs_f64() / t.times.len() as f64),
            _ => "-".to_string(),
        };
        s += &format!(
            "{:<24} {:>10.3} {:>10.3} {:>10.3} {:>12} {:>6} {:>8}\n",
            t.name,
            t.mean().as_secs_f64(),
            t.min().as_secs_f64(),
            t.warmup.as_secs_f64(),
            cpu,
            t.times.len(),
            threads
        );
    }
    s
}

/// Makes candle use `n` threads. What decides candle 0.11's CPU threading:
/// * `gemm` (matmul, hence every conv) gets `candle_core::utils::get_num_threads()` workers,
///   which reads `RAYON_NUM_THREADS` on every call (else the number of physical cores), and
///   runs them on rayon's global pool;
/// * elementwise ops run on candle's own spin-waiting "barrier pool", sized once from
///   `CANDLE_NUM_THREADS`, else `RAYON_NUM_THREADS`;
/// * the other parallel kernels use rayon's global pool.
///
/// So this sets `RAYON_NUM_THREADS` and builds the global pool with `n` threads; call it before
/// any tensor work. An existing `CANDLE_NUM_THREADS` is left alone: on a machine shared with
/// other jobs, `CANDLE_NUM_THREADS=1` avoids the barrier pool's spin-waiting and was faster.
pub fn set_threads(n: usize) -> Result<()> {
    let n = n.max(1);
    std::env::set_var("RAYON_NUM_THREADS", n.to_string());
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
        .map_err(|e| anyhow::anyhow!("cannot configure the rayon pool for {n} threads: {e}"))?;
    let got = candle_core::utils::get_num_threads();
    if got != n {
        anyhow::bail!("candle reports {got} threads after asking for {n}");
    }
    Ok(())
}

/// The elementwise thread count candle will use (`CANDLE_NUM_THREADS`, else `RAYON_NUM_THREADS`).
pub fn elementwise_threads() -> String {
    std::env::var("CANDLE_NUM_THREADS")
        .or_else(|_| std::env::var("RAYON_NUM_THREADS"))
        .unwrap_or_else(|_| "default".into())
}
