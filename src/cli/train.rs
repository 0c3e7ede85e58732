//! `uoais train`: trains UOAIS-Net on a UOAIS-Sim-layout folder (TRAINING.md).

use uoais::ops::conv::TrainingPrecision;
use anyhow::{bail, Context, Result};
use candle_core::Device;
use std::path::PathBuf;
use uoais::config::yaml::resolve_config;
use uoais::eval::dataset::DatasetKind;
use uoais::train::job::{run_training, InitMode as JobInit, PeriodicEvalSpec, TrainJob};
use uoais::train::trainer::TrainOptions;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Preset (rgbd, depth, rgb, amodal_mrcnn, orcnn, asn, or tiny_ + one of them: the fixtures' reduced
    /// widths) or YAML config file.
    #[arg(long, default_value = "rgbd")]
    pub config: String,
    /// UOAIS-Sim root (`annotations/coco_anns_uoais_sim_<split>.json` and `<split>/`).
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
    #[arg(long, allow_negative_numbers = true)]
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
    /// `reference`: the backbone and FPN convs sum in f64, as the training-step parity needs;
    /// `fast`: every conv sums in f32 (quicker; gradients as close to the reference as two f32
    /// PyTorch runs). A resumed run may change it; it is then no longer bit-identical to one
    /// that never did.
    #[arg(long, value_enum, default_value_t = Precision::Reference)]
    pub precision: Precision,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    Reference,
    Fast,
}

impl From<Precision> for TrainingPrecision {
    fn from(p: Precision) -> Self {
        match p {
            Precision::Reference => TrainingPrecision::Reference,
            Precision::Fast => TrainingPrecision::Fast,
        }
    }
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

impl From<InitMode> for JobInit {
    fn from(m: InitMode) -> JobInit {
        match m {
            InitMode::Auto => JobInit::Auto,
            InitMode::Calibrate => JobInit::Calibrate,
            InitMode::Plain => JobInit::Plain,
        }
    }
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
    cfg.conv.training_precision = a.precision.into();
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
    let device = device(&a.device)?;
    let mut options = TrainOptions::from_config(&cfg, a.out.clone());
    if let Some(p) = a.checkpoint_period {
        options.checkpoint_period = p.max(1);
    }
    if let Some(s) = a.seed {
        options.seed = s;
    }
    options.workers = a.workers.max(1);
    options.progress = !a.quiet;
    let job = TrainJob {
        cfg,
        data: a.data.clone(),
        split: a.split.clone(),
        options,
        weights: a.weights.clone(),
        resume: a.resume,
        init: a.init.into(),
        calibration_images: a.calibration_images,
        eval: a.eval.as_ref().map(|root| PeriodicEvalSpec { dataset: a.eval_dataset.into(), root: root.clone(), period: a.eval_period.unwrap_or(0) }),
        device,
    };
    eprintln!("config {}", a.config);
    let report = run_training(&job, &mut |line| eprintln!("{line}"))?;
    let s = &report.summary;
    eprintln!(
        "ran iterations {}..{} in {:.1} s ({:.3} it/s); last losses:",
        s.start_iteration,
        s.start_iteration + s.iterations_run,
        s.seconds,
        s.iterations_per_second
    );
    for (name, value) in &s.last_losses {
        eprintln!("  {name:<24} {value:.4}");
    }
    if let Some((runs, seconds, images)) = report.evaluations {
        let per_image = seconds / (runs * images) as f64;
        eprintln!("{runs} evaluations in {seconds:.1} s ({per_image:.3} s per image, not counted in it/s); rows in {}", report.eval_log.display());
    }
    Ok(())
}
