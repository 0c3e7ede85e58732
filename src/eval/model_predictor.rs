//! The model as the evaluation's predictor: one dataset image (colour + depth files) through
//! the whole inference pipeline into the saved-predictions format, at the image's evaluation
//! size. Shared by `uoais eval --weights` and the evaluation during training, so both score
//! exactly the same predictions.

use super::dataset::Sample;
use super::predictions::ImagePredictions;
use crate::predictor::{Prediction, Predictor};
use crate::preprocess::{check_pair, read_depth_with, read_rgb, DepthOptions};
use crate::util::timing::StageTimer;
use crate::util::trace::Trace;
use anyhow::Result;

/// Predicts `s` with `predictor` (depth read with the default millimetre options, as the
/// official evaluation reads OSD / OCID). Returns the predictions to score and the raw
/// prediction (its network input, e.g. for a CG-Net foreground).
pub fn predict_sample(predictor: &Predictor, s: &Sample) -> Result<(ImagePredictions, Prediction)> {
    // The input errors already quote the file and their I/O cause.
    let rgb = read_rgb(&s.rgb).map_err(|e| anyhow::anyhow!("{e}"))?;
    let depth = read_depth_with(&s.depth, &DepthOptions::default()).map_err(|e| anyhow::anyhow!("{e}"))?;
    check_pair(&s.rgb, &rgb, &s.depth, &depth).map_err(|e| anyhow::anyhow!("{e}"))?;
    let hw = s.size.unwrap_or((rgb.height, rgb.width));
    let pred = predictor.predict_at(Some(&rgb), Some(&depth), Some(hw), &mut Trace::off(), &mut StageTimer::disabled())?;
    let name = s.rgb.file_name().and_then(|n| n.to_str()).unwrap_or(&s.key);
    Ok((crate::output::from_instances(name, &pred.instances), pred))
}
