//! Counters behind `GET /metrics`, written in the Prometheus text format (0.0.4) by hand.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Duration;

/// Upper bounds (seconds) of the `/v1/segment` latency histogram.
pub const LATENCY_BUCKETS: [f64; 12] = [0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0];

#[derive(Default)]
struct Histogram {
    counts: [u64; LATENCY_BUCKETS.len()],
    sum: f64,
    count: u64,
}

#[derive(Default)]
pub struct Metrics {
    requests: Mutex<BTreeMap<(&'static str, u16), u64>>,
    latency: Mutex<Histogram>,
    stages: Mutex<BTreeMap<&'static str, (f64, u64)>>,
    /// Jobs accepted and not yet picked up by a worker.
    pub queue_depth: AtomicI64,
    /// Workers running a job.
    pub busy: AtomicI64,
    /// `/v1/segment` requests being answered.
    pub in_flight: AtomicI64,
    pub worker_restarts: AtomicU64,
    /// Jobs dropped unrun because their request had already timed out.
    pub abandoned: AtomicU64,
    pub workers: AtomicI64,
    pub queue_capacity: AtomicI64,
}

impl Metrics {
    pub fn record_request(&self, endpoint: &'static str, status: u16) {
        *self.requests.lock().unwrap_or_else(|e| e.into_inner()).entry((endpoint, status)).or_default() += 1;
    }

    pub fn record_latency(&self, d: Duration) {
        let s = d.as_secs_f64();
        let mut h = self.latency.lock().unwrap_or_else(|e| e.into_inner());
        for (i, b) in LATENCY_BUCKETS.iter().enumerate() {
            if s <= *b {
                h.counts[i] += 1;
            }
        }
        h.sum += s;
        h.count += 1;
    }

    pub fn record_stages(&self, stages: &[(&'static str, Duration)]) {
        let mut m = self.stages.lock().unwrap_or_else(|e| e.into_inner());
        for (name, d) in stages {
            let e = m.entry(*name).or_default();
            e.0 += d.as_secs_f64();
            e.1 += 1;
        }
    }

    /// Mean `/v1/segment` latency so far (for `Retry-After`).
    pub fn mean_latency(&self) -> Option<f64> {
        let h = self.latency.lock().unwrap_or_else(|e| e.into_inner());
        (h.count > 0).then(|| h.sum / h.count as f64)
    }

    /// How many requests ended with `status` on `endpoint`.
    pub fn requests(&self, endpoint: &str, status: u16) -> u64 {
        let m = self.requests.lock().unwrap_or_else(|e| e.into_inner());
        m.iter().filter(|((e, s), _)| *e == endpoint && *s == status).map(|(_, n)| *n).sum()
    }

    pub fn render(&self) -> String {
        let mut o = String::new();
        let g = |v: &AtomicI64| v.load(Ordering::Relaxed);
        o += "# HELP uoais_requests_total HTTP requests answered, by endpoint and status.\n# TYPE uoais_requests_total counter\n";
        for ((e, s), n) in self.requests.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            let _ = writeln!(o, "uoais_requests_total{{endpoint=\"{e}\",status=\"{s}\"}} {n}");
        }
        {
            let h = self.latency.lock().unwrap_or_else(|e| e.into_inner());
            o += "# HELP uoais_segment_duration_seconds Time from receiving a /v1/segment request to its answer.\n# TYPE uoais_segment_duration_seconds histogram\n";
            for (b, c) in LATENCY_BUCKETS.iter().zip(h.counts) {
                let _ = writeln!(o, "uoais_segment_duration_seconds_bucket{{le=\"{b}\"}} {c}");
            }
            let _ = writeln!(o, "uoais_segment_duration_seconds_bucket{{le=\"+Inf\"}} {}", h.count);
            let _ = writeln!(o, "uoais_segment_duration_seconds_sum {}", h.sum);
            let _ = writeln!(o, "uoais_segment_duration_seconds_count {}", h.count);
        }
        o += "# HELP uoais_model_stage_seconds Time spent in each model stage (decode, preprocess, backbone+FPN, RPN, box head, mask heads, post-process, cgnet, encode).\n# TYPE uoais_model_stage_seconds summary\n";
        for (s, (sum, n)) in self.stages.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            let _ = writeln!(o, "uoais_model_stage_seconds_sum{{stage=\"{s}\"}} {sum}");
            let _ = writeln!(o, "uoais_model_stage_seconds_count{{stage=\"{s}\"}} {n}");
        }
        let gauges: [(&str, &str, i64); 5] = [
            ("uoais_queue_depth", "Accepted requests waiting for a worker.", g(&self.queue_depth).max(0)),
            ("uoais_queue_capacity", "Requests that may wait for a worker (--queue).", g(&self.queue_capacity)),
            ("uoais_workers", "Model workers (--workers).", g(&self.workers)),
            ("uoais_workers_busy", "Model workers running a request.", g(&self.busy).max(0)),
            ("uoais_requests_in_flight", "/v1/segment requests being answered.", g(&self.in_flight).max(0)),
        ];
        for (name, help, v) in gauges {
            let _ = write!(o, "# HELP {name} {help}\n# TYPE {name} gauge\n{name} {v}\n");
        }
        let counters = [
            ("uoais_worker_restarts_total", "Workers replaced after a panic.", self.worker_restarts.load(Ordering::Relaxed)),
            ("uoais_jobs_abandoned_total", "Queued requests dropped unrun because they had timed out.", self.abandoned.load(Ordering::Relaxed)),
        ];
        for (name, help, v) in counters {
            let _ = write!(o, "# HELP {name} {help}\n# TYPE {name} counter\n{name} {v}\n");
        }
        o
    }
}
