//! Closed-loop load: `clients` threads each send `requests` requests back to back (a request
//! is any closure: an HTTP call, a process run); latency percentiles and throughput.

use anyhow::{bail, Result};
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct LoadResult {
    pub clients: usize,
    pub latencies: Vec<Duration>,
    pub wall: Duration,
}

impl LoadResult {
    pub fn requests(&self) -> usize {
        self.latencies.len()
    }

    pub fn per_second(&self) -> f64 {
        self.requests() as f64 / self.wall.as_secs_f64().max(1e-9)
    }

    /// Nearest-rank percentile `p` (0–100) of the latencies.
    pub fn percentile(&self, p: f64) -> Duration {
        let mut v = self.latencies.clone();
        v.sort();
        if v.is_empty() {
            return Duration::ZERO;
        }
        let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
        v[rank.clamp(1, v.len()) - 1]
    }

    /// `label | clients | requests | req/s | p50 ms | p99 ms` (see [`load_table_header`]).
    pub fn row(&self, label: &str) -> String {
        format!(
            "{label:<22} {:>7} {:>8} {:>8.2} {:>9.1} {:>9.1}",
            self.clients,
            self.requests(),
            self.per_second(),
            self.percentile(50.0).as_secs_f64() * 1e3,
            self.percentile(99.0).as_secs_f64() * 1e3
        )
    }
}

pub fn load_table_header() -> String {
    format!("{:<22} {:>7} {:>8} {:>8} {:>9} {:>9}", "mode", "clients", "requests", "req/s", "p50 ms", "p99 ms")
}

/// Runs `one(client, i)` `requests` times on each of `clients` threads at once; any failure
/// fails the run.
pub fn run_load<F>(clients: usize, requests: usize, one: F) -> Result<LoadResult>
where
    F: Fn(usize, usize) -> Result<()> + Sync,
{
    if clients == 0 || requests == 0 {
        bail!("clients and requests must be positive");
    }
    let start = Instant::now();
    let per_client: Vec<Result<Vec<Duration>>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..clients)
            .map(|c| {
                let one = &one;
                s.spawn(move || -> Result<Vec<Duration>> {
                    let mut lat = Vec::with_capacity(requests);
                    for i in 0..requests {
                        let t = Instant::now();
                        one(c, i)?;
                        lat.push(t.elapsed());
                    }
                    Ok(lat)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| bail!("a load client panicked"))).collect()
    });
    let wall = start.elapsed();
    let mut latencies = Vec::new();
    for r in per_client {
        latencies.extend(r?);
    }
    Ok(LoadResult { clients, latencies, wall })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let r = LoadResult { clients: 1, latencies: (1..=100).map(Duration::from_millis).collect(), wall: Duration::from_secs(2) };
        assert_eq!(r.percentile(50.0), Duration::from_millis(50));
        assert_eq!(r.percentile(99.0), Duration::from_millis(99));
        assert_eq!(r.per_second(), 50.0);
        let l = run_load(2, 3, |_, _| Ok(())).unwrap();
        assert_eq!(l.requests(), 6);
    }
}
