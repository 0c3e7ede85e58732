//! The library's main entry: load a model once, then turn RGB-D images into `AmodalInstances`
//! exactly as the official inference scripts do (preprocess → UOAIS-Net → both post-processing
//! stages).

use crate::checkpoint::{self, StateDict};
use crate::config::UoaisConfig;
use crate::modeling::roi_heads::fast_rcnn::RoiThresholds;
use crate::modeling::uoais_net::UoaisNet;
use crate::output::visualize;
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

/// Per-call options of [`Predictor::predict_with`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PredictOptions {
    /// Results at this (H, W) (e.g. the camera's) instead of the network size.
    pub output_hw: Option<(usize, usize)>,
    /// ROI score threshold (`MODEL.ROI_HEADS.SCORE_THRESH_TEST`); `None`: the loaded one.
    pub score_thresh: Option<f32>,
    /// ROI NMS IoU threshold (`MODEL.ROI_HEADS.NMS_THRESH_TEST`); `None`: the loaded one.
    pub nms_thresh: Option<f32>,
}

impl Prediction {
    /// The colour and grey depth panels of the visualisation at the network size (the images
    /// the model saw); a depth-only model's colour panel is its depth in grey.
    pub fn network_panels(&self) -> Result<(image::RgbImage, image::GrayImage)> {
        let depth = self.input.depth.as_ref().map(visualize::first_channel).transpose()?;
        let rgb = match (&self.input.bgr, &depth) {
            (Some(bgr), _) => visualize::rgb_buffer(&bgr.reversed_channels())?,
            (None, Some(d)) => visualize::grey_to_rgb(d),
            (None, None) => anyhow::bail!("the model input holds neither colour nor depth"),
        };
        let depth = depth.unwrap_or_else(|| image::GrayImage::new(rgb.width(), rgb.height()));
        Ok((rgb, depth))
    }

    /// The visualisation (colour | depth | predictions) as `uoais infer` writes it: at the
    /// network size, or — `original` = the frame's colour and depth — at the input's size
    /// (the instances must then be at that size too).
    pub fn visualization(&self, original: Option<(Option<&RgbImage>, Option<&DepthImage>)>) -> Result<image::RgbImage> {
        let (rgb, depth) = match original {
            Some((rgb, depth)) => visualize::original_panels(rgb, depth)?,
            None => self.network_panels()?,
        };
        visualize::render(&rgb, &depth, &self.instances)
    }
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

    /// Where the model runs.
    pub fn device(&self) -> &Device {
        &self.device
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
        self.predict_with(rgb, depth, &PredictOptions { output_hw, ..PredictOptions::default() }, trace, timer)
    }

    /// The ROI score and NMS IoU thresholds this predictor was loaded with.
    pub fn thresholds(&self) -> RoiThresholds {
        self.net.box_branch.thresholds()
    }

    /// The whole pipeline with this call's options: output size and ROI thresholds (those
    /// left `None` are the loaded config's). The same model answers any thresholds, and gives
    /// what a model loaded with them would.
    pub fn predict_with(
        &self,
        rgb: Option<&RgbImage>,
        depth: Option<&DepthImage>,
        opts: &PredictOptions,
        trace: &mut Trace,
        timer: &mut StageTimer,
    ) -> Result<Prediction> {
        let loaded = self.thresholds();
        let thresholds = RoiThresholds { score: opts.score_thresh.unwrap_or(loaded.score), nms: opts.nms_thresh.unwrap_or(loaded.nms) };
        for (name, v) in [("score threshold", thresholds.score), ("NMS threshold", thresholds.nms)] {
            if !(0.0..=1.0).contains(&v) {
                anyhow::bail!("the {name} must be within [0, 1], got {v}");
            }
        }
        let output_hw = opts.output_hw;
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
        let out = self.net.forward_with(&x, input.image_size(), thresholds, trace, timer)?;
        let instances = timer
            .time("post-process", || postprocess(&out.detections, output_hw.unwrap_or(input.image_size())))
            .context("post-processing failed")?;
        Ok(Prediction { instances, input, num_proposals: out.num_proposals })
    }
}
