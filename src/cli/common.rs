//! What the commands that run the model (`infer`, `eval`, `serve`, `plan --depth`) share: device
//! and thread selection, which model runs (the shipped one, or config + weights) with the
//! official threshold overrides, reading one RGB-D frame, and the CG-Net foreground filter.

use anyhow::{bail, Context, Result};
use candle_core::Device;
use std::path::{Path, PathBuf};
use uoais::config::yaml::resolve_config;
use uoais::config::UoaisConfig;
use uoais::ops::conv::{ConvPolicy, Tile};
use uoais::predictor::Predictor;
use uoais::{ShippedModel, DEFAULT_MODEL};
use uoais::preprocess::{check_pair, read_depth_with, read_rgb, DepthImage, DepthOptions, InputError, RgbImage};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DeviceKind {
    /// The CPU, on --threads threads.
    #[default]
    Cpu,
    /// CUDA device 0 (needs a build with `--features cuda`).
    Cuda,
}

/// Where and how wide the model runs; flattened into every command that runs it.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Where the model runs: `cpu`, or `cuda` (GPU 0; needs a build with `--features cuda`).
    #[arg(long, value_enum, default_value_t)]
    pub device: DeviceKind,
    /// CPU threads (rayon pool; default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

impl RunArgs {
    /// Sets the thread count (must come before any parallel work) and opens the device.
    pub fn setup(&self) -> Result<Device> {
        if let Some(n) = self.threads {
            if n == 0 {
                bail!("--threads must be at least 1");
            }
            super::threads::set_threads(n)?;
        }
        open_device(self.device)
    }
}

pub fn open_device(kind: DeviceKind) -> Result<Device> {
    match kind {
        DeviceKind::Cpu => Ok(Device::Cpu),
        DeviceKind::Cuda => cuda_device(),
    }
}

#[cfg(feature = "cuda")]
fn cuda_device() -> Result<Device> {
    Device::new_cuda(0).context("cannot open CUDA device 0")
}

#[cfg(not(feature = "cuda"))]
fn cuda_device() -> Result<Device> {
    bail!("this build has no CUDA support; rebuild with `cargo build --release --features cuda`")
}

/// Which model a command runs: the shipped default (neither `--config` nor `--weights`), or
/// the files given.
#[derive(Debug, Clone)]
pub enum ModelSource {
    Shipped(ShippedModel),
    Files { config: String, weights: PathBuf },
}

impl ModelSource {
    /// The library's [`uoais::ModelChoice`] rule, in the CLI's words.
    pub fn from_args(config: Option<&str>, weights: Option<&Path>) -> Result<ModelSource> {
        match uoais::ModelChoice::from_options(config, weights) {
            uoais::ModelChoice::Shipped(m) => Ok(ModelSource::Shipped(m)),
            uoais::ModelChoice::Files { config, weights } => Ok(ModelSource::Files { config: config.to_string(), weights: weights.to_path_buf() }),
            uoais::ModelChoice::ConfigWithoutWeights(c) => bail!(
                "--config {c} needs --weights (the config names the architecture, the weights the trained model); \
                 leave both out to use the shipped model ({})",
                DEFAULT_MODEL.name
            ),
        }
    }

    /// The config as the user named it (a preset, a YAML path or the shipped model's label).
    pub fn config_name(&self) -> String {
        match self {
            ModelSource::Shipped(m) => m.label(),
            ModelSource::Files { config, .. } => config.clone(),
        }
    }

    /// For the service's `/v1/model`.
    pub fn weights(&self) -> uoais_serve::WeightsSource<'_> {
        match self {
            ModelSource::Shipped(m) => uoais_serve::WeightsSource::Shipped(m),
            ModelSource::Files { weights, .. } => uoais_serve::WeightsSource::File(weights),
        }
    }

    /// The one line a command prints when it runs the shipped model.
    pub fn announcement(&self) -> Option<String> {
        let ModelSource::Shipped(m) = self else { return None };
        let iters = m.iterations().map(|i| format!(", {i} training iterations")).unwrap_or_default();
        Some(format!("no --weights given: using the shipped model {}{iters} — {}", m.name, m.summary))
    }

    /// Config (thresholds overridden) and predictor.
    pub fn load(&self, score_thresh: f32, nms_thresh: f32, device: &Device) -> Result<(UoaisConfig, Predictor)> {
        match self {
            ModelSource::Files { config, weights } => {
                let cfg = load_config(config, score_thresh, nms_thresh)?;
                let predictor = load_predictor(&cfg, weights, device)?;
                Ok((cfg, predictor))
            }
            ModelSource::Shipped(m) => {
                check_thresholds(score_thresh, nms_thresh)?;
                let mut cfg = m.config()?;
                apply_overrides(&mut cfg, score_thresh, nms_thresh)?;
                let predictor = m.predictor(&cfg, device)?;
                Ok((cfg, predictor))
            }
        }
    }
}

/// The config by preset name or YAML path, with ROI score and NMS thresholds overridden as the
/// official scripts do (`--confidence-threshold` sets both).
pub fn load_config(spec: &str, score_thresh: f32, nms_thresh: f32) -> Result<UoaisConfig> {
    check_thresholds(score_thresh, nms_thresh)?;
    // The loader's errors name the file (and the key) already.
    let mut cfg = resolve_config(spec)?;
    apply_overrides(&mut cfg, score_thresh, nms_thresh)?;
    Ok(cfg)
}

fn check_thresholds(score_thresh: f32, nms_thresh: f32) -> Result<()> {
    for (name, v) in [("score threshold", score_thresh), ("NMS threshold", nms_thresh)] {
        if !(0.0..=1.0).contains(&v) {
            bail!("the {name} must be within [0, 1], got {v}");
        }
    }
    Ok(())
}

fn apply_overrides(cfg: &mut UoaisConfig, score_thresh: f32, nms_thresh: f32) -> Result<()> {
    cfg.conv = conv_policy_from_env()?;
    cfg.roi_heads.score_thresh_test = score_thresh;
    cfg.roi_heads.nms_thresh_test = nms_thresh;
    Ok(())
}

/// The convolution policy the environment asks for (a developer's switch for comparisons):
/// `UOAIS_CONV=native|im2col|candle` (default native: Winograd where it pays off),
/// `UOAIS_WINOGRAD=2|4|5|best` (the native Winograd tile), `UOAIS_CONV_TRACE=1` (one stderr
/// line per convolution). The library itself reads no environment variable.
/// The clap parser of a library enum (the library does not depend on clap): its values by
/// name, listed in `--help` and in the error for any other word.
pub fn choices<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
) -> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(all.iter().map(|&v| name(v)))
        .try_map(move |word| all.iter().copied().find(|&v| name(v) == word).ok_or("not one of the listed values"))
}

pub fn conv_policy_from_env() -> Result<ConvPolicy> {
    let var = |name: &str| std::env::var(name).ok().filter(|v| !v.is_empty());
    let mut policy = match var("UOAIS_CONV").as_deref() {
        None | Some("native") | Some("auto") => ConvPolicy::default(),
        Some("im2col") => ConvPolicy::im2col(),
        Some("candle") => ConvPolicy::candle(),
        Some(other) => bail!("UOAIS_CONV={other:?}: use native, im2col or candle"),
    };
    if policy.winograd.is_some() {
        policy.winograd = Some(match var("UOAIS_WINOGRAD").as_deref() {
            None | Some("best") => Tile::Best,
            Some("2") => Tile::F2x2,
            Some("4") => Tile::F4x4,
            Some("5") => Tile::F5x5,
            Some(other) => bail!("UOAIS_WINOGRAD={other:?}: use 2, 4, 5 or best"),
        });
    }
    policy.trace = var("UOAIS_CONV_TRACE").is_some_and(|v| v != "0");
    Ok(policy)
}

pub fn load_predictor(cfg: &UoaisConfig, weights: &Path, device: &Device) -> Result<Predictor> {
    if weights.is_dir() {
        let inside = weights.join("model_final.pth");
        let hint = if inside.is_file() { format!(": did you mean {}?", inside.display()) } else { String::new() };
        bail!("weights {} is a directory; give the checkpoint file (model_final.pth or .safetensors){hint}", weights.display());
    }
    if !weights.is_file() {
        bail!("weights file {} does not exist", weights.display());
    }
    // The loader's errors name the file already.
    Predictor::load(cfg, weights, device).context("cannot load UOAIS-Net weights")
}

/// One frame as read from disk, at its own resolution.
pub struct Frame {
    pub rgb: Option<RgbImage>,
    pub depth: Option<DepthImage>,
}

impl Frame {
    /// Reads whichever images are given; colour and depth must have the same size.
    pub fn read(rgb: Option<&Path>, depth: Option<&Path>, opts: &DepthOptions) -> Result<Frame> {
        let rgb_img = rgb.map(read_rgb).transpose().map_err(input_error)?;
        let depth_img = depth.map(|p| read_depth_with(p, opts)).transpose().map_err(input_error)?;
        if let (Some(rp), Some(r), Some(dp), Some(d)) = (rgb, &rgb_img, depth, &depth_img) {
            check_pair(rp, r, dp, d).map_err(input_error)?;
        }
        Ok(Frame { rgb: rgb_img, depth: depth_img })
    }

    /// (height, width) of the frame.
    pub fn size(&self) -> Option<(usize, usize)> {
        self.rgb.as_ref().map(|r| (r.height, r.width)).or(self.depth.as_ref().map(|d| (d.height, d.width)))
    }
}

/// The message alone (it already quotes its I/O cause, which the error chain would repeat),
/// naming the command-line flag where the library message cannot.
fn input_error(e: InputError) -> anyhow::Error {
    match e {
        InputError::NonFinite { .. } => anyhow::anyhow!("{e} (--nan-as-invalid)"),
        e => anyhow::anyhow!("{e}"),
    }
}
