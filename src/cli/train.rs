//! `uoais train`: trains UOAIS-Net on a UOAIS-Sim-layout folder (TRAINING.md).

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use uoais::config::yaml::resolve_config;
use uoais::train::calibrate::calibrate_on_source;
use uoais::train::dataset::UoaisSimSource;
use uoais::train::mapper::Mapper;
use uoais::train::model_train::RebuildingModel;
use uoais::train::params::var_builder;
use uoais::train::pretrained::initial_weights;
use uoais::train::trainer::{open_store, train, TrainOptions};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Preset (rgbd, depth, tiny_rgbd, tiny_depth) or YAML config file.
    #[arg(long, default_value = "rgbd")]
    pub config: String,
    /// UOAIS-Sim root (annotations/coco_anns_uoais_sim_<split>.json and <split>/).
    #[arg(long)]
    pub data: PathBuf,
    /// Split to train on.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Output folder: checkpoints, metrics.jsonl, loss_curve.png, model_final.safetensors.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of iterations (default: SOLVER.MAX_ITER).
    #[arg(long)]
    pub iters: Option<u64>,
    /// Continue from the newest checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
    /// cpu or cuda.
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// Images per batch (default: SOLVER.IMS_PER_BATCH).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Initial weights: a UOAIS-Net checkpoint, or an ImageNet ResNet-50 (torchvision or
    /// detectron2 names) for the RGB / single backbone. Default: from scratch.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Base learning rate (default: SOLVER.BASE_LR).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Checkpoint period in iterations (default: SOLVER.CHECKPOINT_PERIOD).
    #[arg(long)]
    pub checkpoint_period: Option<u64>,
    /// Random seed (default: SEED).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Data-loading threads.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// FrozenBN statistics of a fresh run: `calibrate` sets them from a few training images
    /// (needed to train from scratch: identity BNs make a random ResNet explode), `plain`
    /// keeps the official identity init, `auto` calibrates when no --weights are given.
    #[arg(long, value_enum, default_value_t = InitMode::Auto)]
    pub init: InitMode,
    /// Training images the calibration looks at.
    #[arg(long, default_value_t = 8)]
    pub calibration_images: usize,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum InitMode {
    Auto,
    Calibrate,
    Plain,
}

fn device(name: &str) -> Result<Device> {
    match name {
        "cpu" => Ok(Device::Cpu),
        "cuda" => Device::new_cuda(0).context("cannot open CUDA device 0 (is the binary built with --features cuda?)"),
        d => bail!("--device {d}: expected cpu or cuda"),
    }
}

pub fn run(a: Args) -> Result<()> {
    let mut cfg = resolve_config(&a.config)?;
    if let Some(b) = a.batch {
        if b == 0 {
            bail!("--batch must be positive");
        }
        cfg.solver.ims_per_batch = b;
    }
    if let Some(lr) = a.lr {
        cfg.solver.base_lr = lr;
    }
    if let Some(i) = a.iters {
        cfg.solver.max_iter = i as usize;
    }
    let dev = device(&a.device)?;
    let mut opts = TrainOptions::from_config(&cfg, a.out.clone());
    if let Some(p) = a.checkpoint_period {
        opts.checkpoint_period = p.max(1);
    }
    if let Some(s) = a.seed {
        opts.seed = s;
    }
    opts.workers = a.workers.max(1);
    opts.progress = !a.quiet;
    let source = UoaisSimSource::open(&a.data, &a.split)?;
    if source.dropped() > 0 {
        eprintln!("{} images without non-crowd annotations skipped", source.dropped());
    }
    let weights = a.weights.clone();
    let cfg_ref = &cfg;
    let (store, resume) = open_store(
        &opts,
        &cfg,
        a.resume,
        move || -> Result<HashMap<String, Tensor>> {
            match weights {
                None => Ok(HashMap::new()),
                Some(p) => {
                    let sd = uoais::checkpoint::load_state_dict(&p).with_context(|| format!("--weights {}", p.display()))?;
                    initial_weights(sd.into_iter().collect(), cfg_ref)
                }
            }
        },
        &dev,
    )?;
    if let Some(r) = &resume {
        eprintln!("resuming from {} (iteration {})", r.name, r.state.iteration);
    }
    let model = RebuildingModel::new(&cfg, var_builder(store.clone()))?;
    let calibrate = match a.init {
        InitMode::Auto => a.weights.is_none(),
        InitMode::Calibrate => true,
        InitMode::Plain => false,
    };
    if calibrate && resume.is_none() {
        let layers = calibrate_on_source(&store, &cfg, &model.build()?, &source, a.calibration_images)?;
        let worst = layers.iter().map(|l| l.mean_std).fold(0f32, f32::max);
        eprintln!(
            "calibrated {} FrozenBN layers on {} images (largest pre-calibration activation std {worst:.3e})",
            layers.len(),
            a.calibration_images
        );
    }
    let mapper = Mapper::new(&cfg.input, true)?;
    let n_images = {
        use uoais::train::loader::SampleSource;
        source.len()
    };
    eprintln!(
        "training {} on {n_images} images: {} iterations, batch {}, {} trainable tensors",
        a.config,
        opts.max_iter,
        opts.ims_per_batch,
        store.trainable().len()
    );
    let summary = train(&model, &store, resume, Arc::new(source), mapper, &cfg, &opts)?;
    eprintln!(
        "ran iterations {}..{} in {:.1} s ({:.3} it/s); last losses {:?}",
        summary.start_iteration,
        summary.start_iteration + summary.iterations_run,
        summary.seconds,
        summary.iterations_per_second,
        summary.last_losses
    );
    Ok(())
}
