//! The training loop (detectron2 `SimpleTrainer.run_step` under `DefaultTrainer`, TRAINING.md
//! §8): load batch → forward losses → sum → backward → clip + SGD step with the iteration's LR;
//! metrics, progress, periodic checkpoints, resume.

use super::checkpointing::{self, checkpoint_name, Resume, TrainState, STATE_VERSION};
use super::loader::{Loader, SampleSource};
use super::losses::LossDict;
use super::lr_schedule::WarmupMultiStepLr;
use super::mapper::{Mapper, TrainSample};
use super::metrics::{MetricsLog, Record};
use super::params::ParamStore;
use super::rng::{seeded, TrainRng};
use super::solver::Sgd;
use crate::config::UoaisConfig;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

/// A model that turns a batch into the loss dict. `rng` drives its random choices (anchor and
/// ROI sampling); it is seeded per iteration by the trainer.
pub trait TrainModel {
    fn losses(&self, batch: &[TrainSample], rng: &mut TrainRng) -> Result<LossDict>;
}

/// Work done between iterations (e.g. periodic evaluation), after the iteration's checkpoint
/// is written. Its time is kept out of the iteration timings and the run's it/s. A hook must
/// not draw from the training streams; since every training draw is a function of
/// (seed, iteration) or (seed, sample index), a hook that only reads the weights cannot
/// disturb a bit-identical resume.
pub trait TrainHook {
    /// Called once before the loop with the first iteration to run (0, or the resume point).
    fn begin(&mut self, start: u64) -> Result<()>;
    /// Called after the 0-based iteration `t` of a run of `max_iter` iterations.
    fn after_iteration(&mut self, t: u64, max_iter: u64, store: &ParamStore) -> Result<()>;
}

/// Salt of the per-iteration sampling streams.
const SAMPLING_SALT: u64 = 0x5A5A_0000_0000_0000;
/// Stream of the from-scratch initialisation.
pub const INIT_STREAM: u64 = 1 << 41;

#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub out_dir: PathBuf,
    pub max_iter: u64,
    pub checkpoint_period: u64,
    /// Metrics every this many iterations (official: 20); the last iteration is always logged.
    pub log_period: u64,
    pub seed: u64,
    pub ims_per_batch: usize,
    pub workers: usize,
    pub progress: bool,
    /// Stop before running this iteration without saving (simulates a killed run in tests).
    pub stop_before: Option<u64>,
}

impl TrainOptions {
    pub fn from_config(cfg: &UoaisConfig, out_dir: PathBuf) -> Self {
        TrainOptions {
            out_dir,
            max_iter: cfg.solver.max_iter as u64,
            checkpoint_period: cfg.solver.checkpoint_period.max(1) as u64,
            log_period: 20,
            seed: if cfg.seed < 0 { 7 } else { cfg.seed as u64 },
            ims_per_batch: cfg.solver.ims_per_batch,
            workers: 2,
            progress: true,
            stop_before: None,
        }
    }
}

#[derive(Debug, Clone)]
pub struct TrainSummary {
    pub start_iteration: u64,
    pub iterations_run: u64,
    pub last_losses: Vec<(String, f32)>,
    pub seconds: f64,
    /// Mean iterations per second of the run (data loading included, hooks excluded).
    pub iterations_per_second: f64,
    /// Time spent in the hooks (e.g. periodic evaluation), included in `seconds`.
    pub hook_seconds: f64,
}

/// The store the model is built on: the newest checkpoint's weights when resuming from one,
/// else `initial` (missing tensors initialised from the seed by the official rules).
pub fn open_store(
    opts: &TrainOptions,
    cfg: &UoaisConfig,
    resume: bool,
    initial: impl FnOnce() -> Result<std::collections::HashMap<String, candle_core::Tensor>>,
    device: &candle_core::Device,
) -> Result<(Arc<ParamStore>, Option<Resume>)> {
    if resume {
        if let Some(r) = checkpointing::load_latest(&opts.out_dir)? {
            crate::checkpoint::check_finite(&r.weights, &format!("checkpoint {} in {}", r.name, opts.out_dir.display()))?;
            let weights = r.weights.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
            return Ok((Arc::new(ParamStore::new(weights, cfg, None, device)), Some(r)));
        }
    }
    let init = seeded(opts.seed, INIT_STREAM);
    Ok((Arc::new(ParamStore::new(initial()?, cfg, Some(init), device)), None))
}

fn short(name: &str) -> &str {
    name.strip_prefix("loss_").unwrap_or(name)
}

/// Runs the loop from the resume point (or 0) to `opts.max_iter`.
pub fn train(
    model: &dyn TrainModel,
    store: &ParamStore,
    resume: Option<Resume>,
    source: Arc<dyn SampleSource>,
    mapper: Mapper,
    cfg: &UoaisConfig,
    opts: &TrainOptions,
) -> Result<TrainSummary> {
    train_with_hooks(model, store, resume, source, mapper, cfg, opts, &mut [])
}

/// [`train`] with `hooks` run after every iteration.
#[allow(clippy::too_many_arguments)]
pub fn train_with_hooks(
    model: &dyn TrainModel,
    store: &ParamStore,
    resume: Option<Resume>,
    source: Arc<dyn SampleSource>,
    mapper: Mapper,
    cfg: &UoaisConfig,
    opts: &TrainOptions,
    hooks: &mut [&mut dyn TrainHook],
) -> Result<TrainSummary> {
    std::fs::create_dir_all(&opts.out_dir).with_context(|| format!("cannot create {}", opts.out_dir.display()))?;
    let mut sched_cfg = cfg.solver.clone();
    sched_cfg.max_iter = opts.max_iter as usize;
    let sched = WarmupMultiStepLr::new(&sched_cfg)?;
    let mut sgd = Sgd::new(store.trainable(), &cfg.solver)?;
    if sgd.params().is_empty() {
        bail!("the model has no trainable parameter");
    }
    let (start, samples) = match resume {
        Some(r) => {
            if r.state.seed != opts.seed || r.state.ims_per_batch != opts.ims_per_batch as u64 {
                bail!(
                    "checkpoint {} was made with seed {} and batch {}, this run uses seed {} and batch {}",
                    r.name,
                    r.state.seed,
                    r.state.ims_per_batch,
                    opts.seed,
                    opts.ims_per_batch
                );
            }
            sgd.load_momentum_state(r.momentum)?;
            (r.state.iteration, r.state.samples_consumed)
        }
        None => (0, 0),
    };
    let mut log = MetricsLog::open(&opts.out_dir, start)?;
    for h in hooks.iter_mut() {
        h.begin(start)?;
    }
    let mut loader = Loader::spawn(source, mapper, opts.seed, true, samples, opts.workers)?;
    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new(opts.max_iter);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} [{elapsed_precise}<{eta_precise}] {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_position(start);
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let t_run = Instant::now();
    let mut hook_seconds = 0.0;
    let mut last_losses = Vec::new();
    let mut t = start;
    while t < opts.max_iter {
        if opts.stop_before == Some(t) {
            break;
        }
        let lr = sched.lr(t as usize);
        let t0 = Instant::now();
        let batch = loader.next_batch(opts.ims_per_batch)?;
        let data_time = t0.elapsed().as_secs_f64();
        let mut rng = seeded(opts.seed ^ SAMPLING_SALT, t);
        let losses = model.losses(&batch, &mut rng).with_context(|| format!("iteration {t}"))?;
        let total = losses.total()?;
        let values = losses.values()?;
        let total_v = total.to_dtype(candle_core::DType::F32)?.to_scalar::<f32>()?;
        if !total_v.is_finite() {
            bail!("loss became infinite or NaN at iteration {t}: total {total_v}, loss dict {values:?}");
        }
        let grads = total.backward()?;
        sgd.step(&grads, lr)?;
        drop(grads);
        let time = t0.elapsed().as_secs_f64();
        let done = t + 1;
        if done % opts.log_period.max(1) == 0 || done == opts.max_iter || t == start {
            log.append(Record { iteration: t, lr, total_loss: total_v, losses: values.clone(), time, data_time })?;
        }
        let msg: Vec<String> = values.iter().map(|(n, v)| format!("{} {v:.3}", short(n))).collect();
        bar.set_message(format!("lr {lr:.2e} total {total_v:.3} | {}", msg.join(" ")));
        bar.set_position(done);
        last_losses = values;
        if done % opts.checkpoint_period == 0 || done == opts.max_iter {
            let state = TrainState {
                version: STATE_VERSION,
                iteration: done,
                samples_consumed: loader.position(),
                seed: opts.seed,
                max_iter: opts.max_iter,
                ims_per_batch: opts.ims_per_batch as u64,
            };
            checkpointing::save(&opts.out_dir, &checkpoint_name(t), &store.state_dict(), &sgd.momentum_state(), &state)?;
            log.plot(&opts.out_dir.join("loss_curve.png"))?;
        }
        if !hooks.is_empty() {
            let t_hooks = Instant::now();
            for h in hooks.iter_mut() {
                bar.suspend(|| h.after_iteration(t, opts.max_iter, store))?;
            }
            hook_seconds += t_hooks.elapsed().as_secs_f64();
        }
        t = done;
    }
    bar.finish_and_clear();
    if t == opts.max_iter {
        checkpointing::save_weights(&opts.out_dir.join("model_final.safetensors"), &store.state_dict(), t)?;
        log.plot(&opts.out_dir.join("loss_curve.png"))?;
    }
    let seconds = t_run.elapsed().as_secs_f64();
    let run = t - start;
    let loop_seconds = seconds - hook_seconds;
    Ok(TrainSummary {
        start_iteration: start,
        iterations_run: run,
        last_losses,
        seconds,
        iterations_per_second: if loop_seconds > 0.0 { run as f64 / loop_seconds } else { 0.0 },
        hook_seconds,
    })
}
