//! The library's main entry: load a model once, then turn RGB-D images into `AmodalInstances`
//! exactly as the official inference scripts do (preprocess → UOAIS-Net → both post-processing
//! stages).

use crate::checkpoint::{self, StateDict};
use crate::config::UoaisConfig;
use crate::modeling::uoais_net::UoaisNet;
use crate::postprocess::detector_postprocess::postprocess;
use crate::structures::instances::AmodalInstances;
use crate::preprocess::image::{DepthImage, RgbImage};
use crate::preprocess::input::{prepare_with, InputSpec, ModelInput};
use crate::util::timing::StageTimer;
use crate::util::trace::Trace;
use anyhow::{Context, Result};
use candle_core::Device;
use std::path::Path;

pub struct Predictor {
    net: UoaisNet,
    spec: InputSpec,
    device: Device,
}

/// One image's result, with the network input it was computed from (for visualisation).
pub struct Prediction {
    pub instances: AmodalInstances,
    pub input: ModelInput,
    pub num_proposals: usize,
}

impl Predictor {
    /// Loads weights (`.pth` or `.safetensors`) strictly: any missing, unexpected or mis-shaped
    /// tensor is an error listing them.
    pub fn load(cfg: &UoaisConfig, weights: &Path, device: &Device) -> Result<Predictor> {
        let state = checkpoint::load_state_dict(weights)?;
        Self::from_state_dict(cfg, &state, weights, device)
    }

    /// Like [`load`](Self::load) from an already read state dict; weights holding NaN or ±inf
    /// are refused (they would run and silently produce garbage).
    pub fn from_state_dict(cfg: &UoaisConfig, state: &StateDict, label: &Path, device: &Device) -> Result<Predictor> {
        checkpoint::check_finite(state, &label.display().to_string())?;
        let net = checkpoint::StrictLoader::new(state)
            .checkpoint(label.display().to_string())
            .build(device, |vb| UoaisNet::load(cfg, vb))?;
        Self::from_net(net, device)
    }

    pub fn from_net(net: UoaisNet, device: &Device) -> Result<Predictor> {
        let spec = InputSpec::from_config(net.config())?;
        Ok(Predictor { net, spec, device: device.clone() })
    }

    pub fn net(&self) -> &UoaisNet {
        &self.net
    }

    pub fn input_spec(&self) -> &InputSpec {
        &self.spec
    }

    /// Runs the whole pipeline; results are in network-input coordinates (640×480 for the
    /// official configs), like the official scripts.
    pub fn predict(&self, rgb: Option<&RgbImage>, depth: Option<&DepthImage>) -> Result<Prediction> {
        self.predict_traced(rgb, depth, &mut Trace::off(), &mut StageTimer::disabled())
    }

    pub fn predict_traced(
        &self,
        rgb: Option<&RgbImage>,
        depth: Option<&DepthImage>,
        trace: &mut Trace,
        timer: &mut StageTimer,
    ) -> Result<Prediction> {
        self.predict_at(rgb, depth, None, trace, timer)
    }

    /// `predict_traced` with the results mapped to `output_hw` = (H, W) instead of the network
    /// size (e.g. the camera resolution; the WISDOM evaluation's annotation size): boxes are
    /// scaled by output / network size and the masks pasted at the output size (spec §9).
    /// `None` keeps the network size. `Prediction::input` stays at the network size.
    pub fn predict_at(
        &self,
        rgb: Option<&RgbImage>,
        depth: Option<&DepthImage>,
        output_hw: Option<(usize, usize)>,
        trace: &mut Trace,
        timer: &mut StageTimer,
    ) -> Result<Prediction> {
        if let Some((h, w)) = output_hw {
            if h == 0 || w == 0 || h.saturating_mul(w) > crate::structures::MAX_IMAGE_PIXELS {
                anyhow::bail!("output size {h}x{w} (HxW) is empty or implausibly large");
            }
        }
        let (input, x) = timer.time("preprocess", || -> Result<_> {
            let input = prepare_with(rgb, depth, &self.spec)?;
            let x = input.to_tensor_with(&self.spec, &self.device)?;
            Ok((input, x))
        })?;
        let out = self.net.forward_timed(&x, input.image_size(), trace, timer)?;
        let instances = timer
            .time("post-process", || postprocess(&out.detections, output_hw.unwrap_or(input.image_size())))
            .context("post-processing failed")?;
        Ok(Prediction { instances, input, num_proposals: out.num_proposals })
    }
}
