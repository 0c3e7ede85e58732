//! Timing of pipeline stages (`uoais bench`): a list of named stages, each run a few times
//! after one warm-up, reported as mean/min wall time.

pub mod eval_scoring;
pub mod load;
pub mod machine;
pub mod pipeline;
pub mod random_weights;
pub mod train_step;

pub use machine::peak_rss_mib;
pub use uoais::util::timing::process_cpu_time;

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

