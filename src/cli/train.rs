//! `uoais train`: trains UOAIS-Net on a UOAIS-Sim-layout folder (TRAINING.md).

use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use uoais::config::yaml::resolve_config;
use uoais::eval::dataset::DatasetKind;
use uoais::train::calibrate::calibrate_on_source;
use uoais::train::periodic_eval::PeriodicEval;
use uoais::train::trainer::TrainHook;
use uoais::train::dataset::UoaisSimSource;
use uoais::train::mapper::Mapper;
use uoais::train::model_train::RebuildingModel;
use uoais::train::params::var_builder;
use uoais::train::pretrained::initial_weights;
use uoais::train::trainer::{open_store, train_with_hooks, TrainOptions};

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
    /// Evaluate the weights during training on this held-out folder (OSD layout, e.g. written
    /// by `uoais synth --layout osd`, or OCID); one JSON row per evaluation in OUT/eval.jsonl.
    #[arg(long)]
    pub eval: Option<PathBuf>,
    /// Evaluate every N iterations (default: only after the last one, as the official
    /// TEST.EVAL_PERIOD = MAX_ITER).
    #[arg(long, requires = "eval")]
    pub eval_period: Option<u64>,
    /// Layout of the --eval folder.
    #[arg(long, value_enum, default_value_t = EvalLayout::Osd, requires = "eval")]
    pub eval_dataset: EvalLayout,
    /// CPU threads (rayon pool; default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum InitMode {
    Auto,
    Calibrate,
    Plain,
}

/// The dataset layouts the evaluation during training reads.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum EvalLayout {
    Osd,
    Ocid,
}

impl From<EvalLayout> for DatasetKind {
    fn from(l: EvalLayout) -> DatasetKind {
        match l {
            EvalLayout::Osd => DatasetKind::Osd,
            EvalLayout::Ocid => DatasetKind::Ocid,
        }
    }
}

fn device(name: &str) -> Result<Device> {
    match name {
        "cpu" => Ok(Device::Cpu),
        "cuda" => Device::new_cuda(0).context("cannot open CUDA device 0 (is the binary built with --features cuda?)"),
        d => bail!("--device {d}: expected cpu or cuda"),
    }
}

pub fn run(a: Args) -> Result<()> {
    if let Some(n) = a.threads {
        if n == 0 {
            bail!("--threads must be at least 1");
        }
        super::threads::set_threads(n)?;
    }
    let mut cfg = resolve_config(&a.config)?;
    cfg.conv = super::common::conv_policy_from_env()?;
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
                    uoais::checkpoint::check_finite(&sd, &p.display().to_string()).context("--weights")?;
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
    let unused = store.unused_loaded();
    if !unused.is_empty() {
        eprintln!("{} tensors of --weights are not used by this model (e.g. {})", unused.len(), unused[..unused.len().min(3)].join(", "));
    }
    let calibrate = match a.init {
        InitMode::Auto => a.weights.is_none(),
        InitMode::Calibrate => true,
        InitMode::Plain => false,
    };
    if calibrate && resume.is_none() {
        let layers = calibrate_on_source(&store, &cfg, &source, a.calibration_images)?;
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
    let mut eval = match &a.eval {
        Some(dir) => Some(PeriodicEval::new(a.eval_dataset.into(), dir, a.eval_period.unwrap_or(0), &cfg, &opts.out_dir, &dev)?),
        None => None,
    };
    let mut hooks: Vec<&mut dyn TrainHook> = eval.iter_mut().map(|e| e as &mut dyn TrainHook).collect();
    let summary = train_with_hooks(&model, &store, resume, Arc::new(source), mapper, &cfg, &opts, &mut hooks)?;
    eprintln!(
        "ran iterations {}..{} in {:.1} s ({:.3} it/s); last losses {:?}",
        summary.start_iteration,
        summary.start_iteration + summary.iterations_run,
        summary.seconds,
        summary.iterations_per_second,
        summary.last_losses
    );
    if let Some(e) = &eval {
        if e.runs > 0 {
            let per_image = e.seconds / (e.runs * e.num_images()) as f64;
            eprintln!("{} evaluations in {:.1} s ({per_image:.3} s per image, not counted in it/s); rows in {}", e.runs, e.seconds, opts.out_dir.join(uoais::train::periodic_eval::EVAL_LOG).display());
        }
    }
    Ok(())
}
