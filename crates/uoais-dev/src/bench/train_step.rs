//! Training throughput (`uoais bench --stage train`): full SGD iterations of a preset at its
//! input size on a small synthetic UOAIS-Sim set written to a temporary folder, from the
//! calibrated from-scratch init, split into data mapping, forward + losses, backward and the
//! optimizer step.

use super::peak_rss_mib;
use uoais::config::UoaisConfig;
use uoais::synth::dataset::{write_dataset, DatasetOptions, Layout};
use uoais::synth::generate::SynthConfig;
use uoais::train::calibrate::calibrate_on_source;
use uoais::train::dataset::UoaisSimSource;
use uoais::train::loader::SampleSource;
use uoais::train::mapper::Mapper;
use uoais::train::model_train::RebuildingModel;
use uoais::train::params::{var_builder, ParamStore};
use uoais::train::rng::seeded;
use uoais::train::solver::Sgd;
use uoais::train::trainer::{TrainModel, INIT_STREAM};
use uoais::util::timing::StageTimer;
use anyhow::{Context, Result};
use candle_core::Device;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

pub const TRAIN_STAGES: [&str; 4] = ["data", "forward", "backward", "sgd step"];

pub struct TrainTiming {
    pub timer: StageTimer,
    pub iterations: usize,
    pub batch: usize,
    pub warmup: Duration,
    /// Peak resident memory of the process (Linux VmHWM), MiB.
    pub peak_rss_mib: Option<f64>,
}

/// `iters` timed iterations (after one warm-up) of `cfg` with batch `cfg.solver.ims_per_batch`.
pub fn time_train_steps(cfg: &UoaisConfig, iters: usize, seed: u64, dev: &Device) -> Result<TrainTiming> {
    let batch = cfg.solver.ims_per_batch.max(1);
    let dir = tempfile::tempdir().context("temporary folder for the synthetic training set")?;
    let (width, height) = cfg.input.img_size;
    write_dataset(&DatasetOptions {
        out: dir.path().to_path_buf(),
        num: (batch * (iters + 1)) as u64,
        seed,
        split: "train".into(),
        layout: Layout::UoaisSim,
        config: SynthConfig { width, height, min_objects: 5, max_objects: 15, ..SynthConfig::default() },
        threads: None,
        preview: 0,
        progress: false,
    })?;
    let source = UoaisSimSource::open(dir.path(), "train")?;
    let store = Arc::new(ParamStore::new(HashMap::new(), cfg, Some(seeded(seed, INIT_STREAM)), dev));
    let model = RebuildingModel::new(cfg, var_builder(store.clone()))?;
    calibrate_on_source(&store, cfg, &source, 2)?;
    let mut sgd = Sgd::new(store.trainable(), &cfg.solver)?;
    let mapper = Mapper::new(&cfg.input, true)?;
    // A warm-up-sized rate: the timing should not depend on a diverging model.
    let lr = cfg.solver.base_lr * cfg.solver.warmup_factor;
    let mut timer = StageTimer::disabled();
    let mut warmup = Duration::ZERO;
    for it in 0..=iters {
        if it == 1 {
            timer = crate::bench::pipeline::device_timer(dev);
        }
        let t0 = Instant::now();
        let mut rng = seeded(seed, it as u64);
        let samples = timer.time("data", || -> Result<Vec<_>> {
            (0..batch).map(|b| mapper.map(&source.load((it * batch + b) % source.len())?, &mut rng)).collect()
        })?;
        let total = timer.time("forward", || -> Result<_> { model.losses(&samples, &mut rng)?.total() })?;
        let grads = timer.time("backward", || total.backward())?;
        timer.time("sgd step", || sgd.step(&grads, lr))?;
        if it == 0 {
            warmup = t0.elapsed();
        }
    }
    Ok(TrainTiming { timer, iterations: iters, batch, warmup, peak_rss_mib: peak_rss_mib() })
}

impl TrainTiming {
    /// Mean wall / CPU seconds per iteration of each stage and in total, and what the
    /// official schedule (`max_iter` iterations) would take at that pace.
    pub fn table(&self, max_iter: usize) -> String {
        let n = self.iterations.max(1) as f64;
        let mut s = format!("{:<10} {:>12} {:>12}\n", "stage", "wall [s/it]", "cpu [s/it]");
        let (mut wall, mut cpu) = (0.0, 0.0);
        for stage in TRAIN_STAGES {
            let w = self.timer.entries().iter().find(|(n, _)| *n == stage).map_or(0.0, |(_, d)| d.as_secs_f64()) / n;
            let c = self.timer.cpu(stage).map_or(0.0, |d| d.as_secs_f64()) / n;
            s += &format!("{stage:<10} {w:>12.3} {c:>12.3}\n");
            wall += w;
            cpu += c;
        }
        s += &format!("{:<10} {wall:>12.3} {cpu:>12.3}\n", "total");
        let days = wall * max_iter as f64 / 86400.0;
        s += &format!(
            "{:.4} iterations/s (batch {}); SOLVER.MAX_ITER {max_iter} at this pace: {:.1} h = {days:.1} days\n",
            1.0 / wall.max(1e-12),
            self.batch,
            days * 24.0,
        );
        s
    }
}
