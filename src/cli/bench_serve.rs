//! `uoais bench --stage serve`: requests/s and p50/p99 latency of `uoais serve` (in this
//! process, on the loopback, loaded as `uoais serve` loads it) for 1, 2, 4 concurrent clients,
//! against the same frame through `uoais infer` per call (a process per call: model loading
//! included, which is what the service saves).

use super::bench::Args;
use super::common::{load_config, load_predictor};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;
use uoais_dev::bench::load::{load_table_header, run_load};
use uoais_dev::bench::pipeline::load_average;
use uoais_dev::http::{post_multipart, Part};
use uoais_serve::{ModelSegmenter, RunningServer, ServeOptions};

fn frame(a: &Args) -> (PathBuf, PathBuf) {
    let tiny = Path::new("tests/fixtures/tiny_rgbd");
    (a.rgb.clone().unwrap_or_else(|| tiny.join("rgb.png")), a.depth.clone().unwrap_or_else(|| tiny.join("depth.png")))
}

pub fn run(a: &Args) -> Result<()> {
    let clients: Vec<usize> = a.clients.split(',').map(|c| c.trim().parse()).collect::<Result<_, _>>().context("--clients: comma-separated numbers")?;
    if clients.iter().any(|&c| c == 0) || a.requests == 0 || a.infer_runs == 0 || a.workers == 0 {
        bail!("--clients, --requests, --infer-runs and --workers must be positive");
    }
    let (rgb, depth) = frame(a);
    let parts = vec![
        Part::file("rgb", &rgb.file_name().unwrap_or_default().to_string_lossy(), std::fs::read(&rgb).with_context(|| format!("cannot read {}", rgb.display()))?),
        Part::file("depth", &depth.file_name().unwrap_or_default().to_string_lossy(), std::fs::read(&depth).with_context(|| format!("cannot read {}", depth.display()))?),
    ];
    let cfg = load_config(&a.config, 0.5, 0.5)?;
    let predictor = load_predictor(&cfg, &a.weights, &candle_core::Device::Cpu)?;
    let segmenter = ModelSegmenter::new(predictor, None, &a.config, uoais_serve::WeightsSource::File(&a.weights), "cpu")?;
    let max_clients = clients.iter().copied().max().unwrap_or(1);
    let opts = ServeOptions { workers: a.workers, queue: max_clients, request_timeout: Duration::from_secs(600), ..ServeOptions::default() };
    let server = RunningServer::start("127.0.0.1:0".parse()?, Arc::new(segmenter), opts)?;
    let addr = server.addr;
    let one = |_: usize, _: usize| -> Result<()> {
        let r = post_multipart(addr, "/v1/segment", &parts, &[])?;
        if r.status != 200 {
            bail!("POST /v1/segment answered {}: {}", r.status, r.text());
        }
        Ok(())
    };
    // Warm-up (first-touch allocations, caches).
    run_load(1, 2, one)?;

    let exe = std::env::current_exe()?;
    let out = tempfile::tempdir()?;
    let infer = |c: usize, i: usize| -> Result<()> {
        let o = Command::new(&exe)
            .args(["infer", "--config", &a.config, "--no-vis", "--threads", &a.threads.to_string()])
            .arg("--weights")
            .arg(&a.weights)
            .arg("--rgb")
            .arg(&rgb)
            .arg("--depth")
            .arg(&depth)
            .arg("--out")
            .arg(out.path().join(format!("{c}-{i}")))
            .output()?;
        if !o.status.success() {
            bail!("uoais infer failed: {}", String::from_utf8_lossy(&o.stderr));
        }
        Ok(())
    };

    let load_before = load_average().unwrap_or_else(|| "?".into());
    println!(
        "serve: {} + {} on {} | {} ({} cores, {} threads, {} workers); loopback, closed loop, one connection per request",
        a.config,
        a.weights.display(),
        rgb.display(),
        depth.display(),
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        a.threads,
        a.workers
    );
    println!("{}", load_table_header());
    for &c in &clients {
        let r = run_load(c, a.requests.div_ceil(c), one)?;
        println!("{}", r.row("uoais serve"));
    }
    for &c in &clients {
        let r = run_load(c, a.infer_runs.div_ceil(c), infer)?;
        println!("{}", r.row("uoais infer per call"));
    }
    println!("load average {load_before} before / {} after", load_average().unwrap_or_else(|| "?".into()));
    server.shutdown()?;
    Ok(())
}
