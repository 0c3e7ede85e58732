//! Per-stage wall-clock (and process CPU) timing for `uoais bench` and `infer --timings`.

use std::time::{Duration, Instant};

/// CPU time (user + system, all threads) this process has used so far, at nanosecond
/// resolution (`CLOCK_PROCESS_CPUTIME_ID`); `None` where the clock is unavailable.
pub fn process_cpu_time() -> Option<Duration> {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes into it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    (rc == 0).then(|| Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32))
}

/// One stage's accumulated wall and process-CPU time.
#[derive(Debug, Clone, Copy)]
struct Entry {
    stage: &'static str,
    wall: Duration,
    cpu: Duration,
}

/// Waits until the device has finished the work queued so far. On a GPU, ops return before
/// their kernels ran: without it a stage's time would land in whichever stage next reads back.
pub type SyncHook = Box<dyn Fn() + Send + Sync>;

/// Accumulates (stage, duration) pairs in the order the stages ran.
#[derive(Default)]
pub struct StageTimer {
    enabled: bool,
    entries: Vec<Entry>,
    /// Kept in step with `entries` so [`StageTimer::entries`] can lend a slice.
    walls: Vec<(&'static str, Duration)>,
    sync: Option<SyncHook>,
}

impl std::fmt::Debug for StageTimer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StageTimer").field("enabled", &self.enabled).field("walls", &self.walls).field("sync", &self.sync.is_some()).finish()
    }
}

impl StageTimer {
    pub fn new() -> Self {
        StageTimer { enabled: true, ..Default::default() }
    }

    pub fn disabled() -> Self {
        StageTimer::default()
    }

    /// A timer that calls `sync` before and after every stage (a GPU's synchronize).
    pub fn with_sync(mut self, sync: SyncHook) -> Self {
        self.sync = Some(sync);
        self
    }

    /// Runs `f`, recording its duration under `stage` (durations of a repeated stage add up).
    pub fn time<T>(&mut self, stage: &'static str, f: impl FnOnce() -> T) -> T {
        if !self.enabled {
            return f();
        }
        if let Some(sync) = &self.sync {
            sync();
        }
        let cpu0 = process_cpu_time();
        let start = Instant::now();
        let out = f();
        if let Some(sync) = &self.sync {
            sync();
        }
        let wall = start.elapsed();
        let cpu = match (cpu0, process_cpu_time()) {
            (Some(a), Some(b)) => b.saturating_sub(a),
            _ => Duration::ZERO,
        };
        match self.entries.iter().position(|e| e.stage == stage) {
            Some(i) => {
                self.entries[i].wall += wall;
                self.entries[i].cpu += cpu;
                self.walls[i].1 += wall;
            }
            None => {
                self.entries.push(Entry { stage, wall, cpu });
                self.walls.push((stage, wall));
            }
        }
        out
    }

    /// (stage, wall time) in the order the stages first ran.
    pub fn entries(&self) -> &[(&'static str, Duration)] {
        &self.walls
    }

    /// Process CPU time of `stage` (all threads, spin-waiting included), if it ran.
    pub fn cpu(&self, stage: &str) -> Option<Duration> {
        self.entries.iter().find(|e| e.stage == stage).map(|e| e.cpu)
    }

    pub fn total(&self) -> Duration {
        self.walls.iter().map(|(_, d)| *d).sum()
    }
}
