//! The model as the evaluation's predictor: one dataset image (colour + depth files) through
//! the whole inference pipeline into the saved-predictions format, at the image's evaluation
//! size. Shared by `uoais eval --weights` and the evaluation during training, so both score
//! exactly the same predictions.

use super::dataset::{DatasetKind, Sample};
use crate::cgnet::Foreground;
use crate::output::predictions::prediction_path;
use crate::output::predictions::ImagePredictions;
use crate::predictor::{Prediction, Predictor};
use crate::preprocess::{check_pair, read_depth_with, read_rgb, DepthImage, DepthOptions};
use crate::scene::{table_plane_filter, Intrinsics, PlaneOptions};
use crate::util::timing::StageTimer;
use crate::util::trace::Trace;
use anyhow::{bail, Result};
use std::path::PathBuf;

/// Predicts `s` with `predictor` (depth read with the default millimetre options, as the
/// official evaluation reads OSD / OCID). Returns the predictions to score and the raw
/// prediction (its network input, e.g. for a CG-Net foreground).
pub fn predict_sample(predictor: &Predictor, s: &Sample) -> Result<(ImagePredictions, Prediction)> {
    predict_sample_with(predictor, s, &DepthOptions::default())
}

/// [`predict_sample`] with the depth read with `depth_opts` (e.g. `accept_implausible`).
pub fn predict_sample_with(predictor: &Predictor, s: &Sample, depth_opts: &DepthOptions) -> Result<(ImagePredictions, Prediction)> {
    let (pred, _) = predict_frame(predictor, s, depth_opts)?;
    Ok((crate::output::from_instances(sample_name(s), &pred.instances), pred))
}

fn sample_name(s: &Sample) -> &str {
    s.rgb.file_name().and_then(|n| n.to_str()).unwrap_or(&s.key)
}

/// The prediction at the sample's evaluation size, and the depth it was made from.
fn predict_frame(predictor: &Predictor, s: &Sample, depth_opts: &DepthOptions) -> Result<(Prediction, DepthImage)> {
    // The input errors already quote the file and their I/O cause.
    let rgb = read_rgb(&s.rgb).map_err(|e| anyhow::anyhow!("{e}"))?;
    let depth = read_depth_with(&s.depth, depth_opts).map_err(|e| anyhow::anyhow!("{e}"))?;
    check_pair(&s.rgb, &rgb, &s.depth, &depth).map_err(|e| anyhow::anyhow!("{e}"))?;
    let hw = s.size.unwrap_or((rgb.height, rgb.width));
    let pred = predictor.predict_at(Some(&rgb), Some(&depth), Some(hw), &mut Trace::off(), &mut StageTimer::disabled())?;
    Ok((pred, depth))
}

/// The model as the evaluation's predictor (EVALUATION.md §1): the predictor's config carries
/// the evaluation's score threshold and NMS. With a CG-Net `foreground` the predictions stay
/// unfiltered and carry the foreground mask; the metrics apply the evaluation's filter rules
/// (visible mask for the visible metrics, amodal for the amodal ones). With `save` each image's
/// predictions are also written there, in the saved-predictions format.
pub struct ModelEvaluator {
    predictor: Predictor,
    foreground: Option<Foreground>,
    save: Option<PathBuf>,
    depth_opts: DepthOptions,
    plane: Option<(Intrinsics, PlaneOptions)>,
}

impl ModelEvaluator {
    pub fn new(kind: DatasetKind, predictor: Predictor, foreground: Option<Foreground>, save: Option<PathBuf>) -> Result<Self> {
        if kind == DatasetKind::Wisdom {
            bail!(
                "running the model on WISDOM needs the training-time test mapper (8-bit depth used as is, DATA.md §4), \
                 which this build does not have: score saved predictions with `--predictions DIR`"
            );
        }
        Ok(ModelEvaluator { predictor, foreground, save, depth_opts: DepthOptions::default(), plane: None })
    }

    /// Reads the depth files with `opts` instead of the default millimetre options.
    pub fn with_depth_options(mut self, opts: DepthOptions) -> Self {
        self.depth_opts = opts;
        self
    }

    /// The ROS node's table-plane filter (`uoais infer --plane-filter`) before scoring: with the
    /// camera intrinsics of the evaluation frame, instances lying mostly on the fitted table
    /// plane are dropped. Frames whose depth is not at the evaluation size are left unfiltered.
    pub fn with_plane_filter(mut self, intrinsics: Intrinsics, opts: PlaneOptions) -> Self {
        self.plane = Some((intrinsics, opts));
        self
    }

    pub fn predict(&self, s: &Sample) -> Result<ImagePredictions> {
        let (mut pred, depth) = predict_frame(&self.predictor, s, &self.depth_opts)?;
        if let Some((k, opts)) = &self.plane {
            table_plane_filter(&mut pred.instances, &depth.mm, k, opts);
        }
        let mut p = crate::output::from_instances(sample_name(s), &pred.instances);
        if let Some(fg) = &self.foreground {
            p.foreground = Some(fg.mask_bits(&pred.input, pred.instances.image_size)?.to_rle().to_json());
        }
        if let Some(dir) = &self.save {
            p.write(&prediction_path(dir, &s.key))?;
        }
        Ok(p)
    }
}
