//! One image's predictions, in the form every evaluator consumes (the ground truth is
//! [`crate::data::ground_truth::ImageGt`]).

use crate::output::predictions::{decode_mask, ImagePredictions};
use crate::structures::bin_mask::BinMask;
use anyhow::Result;

/// One predicted instance (in the model's descending-score order).
#[derive(Debug, Clone)]
pub struct PredInstance {
    pub amodal: BinMask,
    pub visible: BinMask,
    /// The model's occlusion class (`pred_occlusions`); `None` makes the evaluation use the
    /// official fallback `|amodal ⊕ visible| / |amodal| ≥ 0.05`.
    pub occluded: Option<bool>,
}

/// The predictions for one image.
#[derive(Debug, Clone)]
pub struct ImagePred {
    pub height: usize,
    pub width: usize,
    pub instances: Vec<PredInstance>,
    /// Optional CG-Net foreground mask (EVALUATION.md §1.5): when present, an instance takes part
    /// in the visible evaluation iff ≥ 50 % of its visible mask is foreground, and in the
    /// amodal/occlusion evaluation iff ≥ 50 % of its amodal mask is.
    pub foreground: Option<BinMask>,
}

impl ImagePred {
    /// Decoded masks for the OSD / OCID metrics; `what` names the predictions in errors.
    pub fn from_predictions(p: &ImagePredictions, score_thresh: Option<f64>, what: &str) -> Result<ImagePred> {
        let (h, w) = (p.height, p.width);
        let mut instances = Vec::new();
        for (i, inst) in p.sorted_instances(score_thresh).into_iter().enumerate() {
            instances.push(PredInstance {
                amodal: decode_mask(&inst.amodal_mask, h, w, &format!("{what}: instance {i} amodal_mask"))?,
                visible: decode_mask(&inst.visible_mask, h, w, &format!("{what}: instance {i} visible_mask"))?,
                occluded: Some(inst.occluded),
            });
        }
        let foreground = p.foreground.as_ref().map(|j| decode_mask(j, h, w, &format!("{what}: foreground"))).transpose()?;
        Ok(ImagePred { height: h, width: w, instances, foreground })
    }

    /// Which instances the CG-Net filter keeps, judged on `mask_of(instance)`. An empty mask
    /// gives 0/0 = NaN, which the official `>= 0.5` rejects.
    pub fn kept(&self, mask_of: impl Fn(&PredInstance) -> &BinMask) -> Vec<bool> {
        match &self.foreground {
            None => vec![true; self.instances.len()],
            Some(fg) => self
                .instances
                .iter()
                .map(|p| {
                    let m = mask_of(p);
                    m.and_count(fg) as f64 / m.count() as f64 >= 0.5
                })
                .collect(),
        }
    }
}
