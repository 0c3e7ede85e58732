//! The training entry: one call that does what `uoais train` does — open the data, build or
//! resume the parameter store, calibrate a from-scratch run, train with the optional periodic
//! evaluation — so the CLI and any other caller (a notebook, a service) run the same code.

use super::calibrate::calibrate_on_source;
use super::dataset::UoaisSimSource;
use super::loader::SampleSource;
use super::mapper::Mapper;
use super::model_train::RebuildingModel;
use super::params::var_builder;
use super::periodic_eval::{PeriodicEval, EVAL_LOG};
use super::pretrained::initial_weights;
use super::trainer::{open_store, train_with_hooks, TrainHook, TrainOptions, TrainSummary};
use crate::config::UoaisConfig;
use crate::eval::dataset::DatasetKind;
use anyhow::{Context, Result};
use candle_core::{Device, Tensor};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// How a fresh run's FrozenBN statistics start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitMode {
    /// Calibrate when no initial weights are given.
    Auto,
    /// Set them from a few training images (needed from scratch: identity BNs make a random
    /// ResNet explode).
    Calibrate,
    /// The official identity init.
    Plain,
}

/// Evaluation on a held-out folder during training (one row per evaluation in `eval.jsonl`).
#[derive(Debug, Clone)]
pub struct PeriodicEvalSpec {
    pub dataset: DatasetKind,
    pub root: PathBuf,
    /// Every this many iterations; 0 = only after the last one (the official
    /// TEST.EVAL_PERIOD = MAX_ITER).
    pub period: u64,
}

/// Everything one training run needs; `options` comes from [`TrainOptions::from_config`].
pub struct TrainJob {
    pub cfg: UoaisConfig,
    /// UOAIS-Sim root (`annotations/coco_anns_uoais_sim_<split>.json` and `<split>/`).
    pub data: PathBuf,
    pub split: String,
    pub options: TrainOptions,
    /// A UOAIS-Net checkpoint or an ImageNet ResNet-50; `None` = from scratch.
    pub weights: Option<PathBuf>,
    /// Continue from the newest checkpoint in the output folder.
    pub resume: bool,
    pub init: InitMode,
    pub calibration_images: usize,
    pub eval: Option<PeriodicEvalSpec>,
    pub device: Device,
}

/// What a run did: the trainer's summary and, with periodic evaluation, its cost.
pub struct TrainReport {
    pub summary: TrainSummary,
    /// (evaluations, seconds, images per evaluation).
    pub evaluations: Option<(usize, f64, usize)>,
    pub eval_log: PathBuf,
}

/// Runs `job`; `log` receives the progress lines a user wants to see (resume point, unused
/// weights, calibration, dataset size).
pub fn run_training(job: &TrainJob, log: &mut dyn FnMut(String)) -> Result<TrainReport> {
    let (cfg, opts) = (&job.cfg, &job.options);
    let source = UoaisSimSource::open(&job.data, &job.split)?;
    if source.dropped() > 0 {
        log(format!("{} images without non-crowd annotations skipped", source.dropped()));
    }
    let weights = job.weights.clone();
    let (store, resume) = open_store(
        opts,
        cfg,
        job.resume,
        move || -> Result<HashMap<String, Tensor>> {
            match weights {
                None => Ok(HashMap::new()),
                Some(p) => {
                    let sd = crate::checkpoint::load_state_dict(&p).with_context(|| format!("--weights {}", p.display()))?;
                    crate::checkpoint::check_finite(&sd, &p.display().to_string()).context("--weights")?;
                    initial_weights(sd.into_iter().collect(), cfg)
                }
            }
        },
        &job.device,
    )?;
    if let Some(r) = &resume {
        log(format!("resuming from {} (iteration {})", r.name, r.state.iteration));
    }
    let model = RebuildingModel::new(cfg, var_builder(store.clone()))?;
    let unused = store.unused_loaded();
    if !unused.is_empty() {
        log(format!("{} tensors of --weights are not used by this model (e.g. {})", unused.len(), unused[..unused.len().min(3)].join(", ")));
    }
    let calibrate = match job.init {
        InitMode::Auto => job.weights.is_none(),
        InitMode::Calibrate => true,
        InitMode::Plain => false,
    };
    if calibrate && resume.is_none() {
        let layers = calibrate_on_source(&store, cfg, &source, job.calibration_images)?;
        let worst = layers.iter().map(|l| l.mean_std).fold(0f32, f32::max);
        log(format!(
            "calibrated {} FrozenBN layers on {} images (largest pre-calibration activation std {worst:.3e})",
            layers.len(),
            job.calibration_images
        ));
    }
    let mapper = Mapper::new(&cfg.input, true)?;
    log(format!(
        "training on {} images: {} iterations, batch {}, {} trainable tensors",
        source.len(),
        opts.max_iter,
        opts.ims_per_batch,
        store.trainable().len()
    ));
    let mut eval = match &job.eval {
        Some(e) => Some(PeriodicEval::new(e.dataset, &e.root, e.period, cfg, &opts.out_dir, &job.device)?),
        None => None,
    };
    let mut hooks: Vec<&mut dyn TrainHook> = eval.iter_mut().map(|e| e as &mut dyn TrainHook).collect();
    let summary = train_with_hooks(&model, &store, resume, Arc::new(source), mapper, cfg, opts, &mut hooks)?;
    let evaluations = eval.as_ref().filter(|e| e.runs > 0).map(|e| (e.runs, e.seconds, e.num_images()));
    Ok(TrainReport { summary, evaluations, eval_log: opts.out_dir.join(EVAL_LOG) })
}
