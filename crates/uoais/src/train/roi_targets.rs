//! ROI-head proposal labelling and sampling (detectron2 `add_ground_truth_to_proposals`,
//! `ROIHeads.label_and_sample_proposals`, TRAINING.md §6.1).

use super::matcher::{Matcher, Matches};
use super::sampling::{subsample_labels, Shuffle};
use crate::config::RoiHeadsConfig;
use crate::structures::boxes::pairwise_iou;
use crate::modeling::proposal_generator::Proposals;
use anyhow::Result;

/// The objectness logit given to appended GT boxes: log((1 − 1e-10) / (1 − (1 − 1e-10))) ≈ 23.03,
/// evaluated in double as Python does, then stored as f32.
pub fn gt_objectness_logit() -> f32 {
    let p = 1.0f64 - 1e-10;
    (p / (1.0 - p)).ln() as f32
}

/// Proposals followed by the GT boxes (`PROPOSAL_APPEND_GT`).
pub fn append_ground_truth(proposals: &Proposals, gt_boxes: &[[f32; 4]]) -> Proposals {
    let mut out = proposals.clone();
    out.boxes.extend_from_slice(gt_boxes);
    out.objectness_logits.extend(std::iter::repeat(gt_objectness_logit()).take(gt_boxes.len()));
    out
}

/// The sampled ROIs of one image, foreground first.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledRois {
    /// Index into the candidates, in sampled order.
    pub candidate_index: Vec<usize>,
    /// The proposal boxes the heads run on.
    pub boxes: Vec<[f32; 4]>,
    /// Class per ROI: a GT class, or `num_classes` for background.
    pub gt_classes: Vec<i64>,
    /// Matched GT per ROI; `None` in an image without GT.
    pub matched_gt: Vec<Option<usize>>,
    /// The matched GT box (zeros without GT).
    pub gt_boxes: Vec<[f32; 4]>,
    pub num_classes: i64,
}

impl SampledRois {
    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// detectron2 `select_foreground_proposals`: rows whose class is neither −1 nor background.
    pub fn foreground(&self) -> Vec<usize> {
        (0..self.len()).filter(|&i| self.gt_classes[i] != -1 && self.gt_classes[i] != self.num_classes).collect()
    }
}

/// Matcher and sampler of the ROI heads (`MODEL.ROI_HEADS.*`).
#[derive(Debug, Clone)]
pub struct RoiLabeler {
    matcher: Matcher,
    num_classes: i64,
    batch_size_per_image: usize,
    positive_fraction: f32,
    append_gt: bool,
}

impl RoiLabeler {
    pub fn new(cfg: &RoiHeadsConfig) -> Result<Self> {
        Ok(RoiLabeler {
            matcher: Matcher::new(&cfg.iou_thresholds, &cfg.iou_labels, false)?,
            num_classes: cfg.num_classes as i64,
            batch_size_per_image: cfg.batch_size_per_image,
            positive_fraction: cfg.positive_fraction,
            append_gt: cfg.proposal_append_gt,
        })
    }

    /// The candidates of one image: the proposals, plus the GT boxes when configured.
    pub fn candidates(&self, proposals: &Proposals, gt_boxes: &[[f32; 4]]) -> Proposals {
        if self.append_gt {
            append_ground_truth(proposals, gt_boxes)
        } else {
            proposals.clone()
        }
    }

    /// Matches the candidates to the GT, samples, and returns the matcher's verdict on every
    /// candidate with the sampled ROIs.
    pub fn label_and_sample(
        &self,
        candidates: &Proposals,
        gt_boxes: &[[f32; 4]],
        gt_classes: &[i64],
        shuffle: &mut Shuffle,
    ) -> (Matches, SampledRois) {
        let n = candidates.len();
        let iou = pairwise_iou(gt_boxes, &candidates.boxes);
        let m = self.matcher.match_quality(&iou, n);
        let has_gt = !gt_boxes.is_empty();
        let classes: Vec<i64> = (0..n)
            .map(|i| {
                if !has_gt {
                    self.num_classes
                } else {
                    match m.labels[i] {
                        0 => self.num_classes,
                        -1 => -1,
                        _ => gt_classes[m.matched_idx[i]],
                    }
                }
            })
            .collect();
        let (fg, bg) =
            subsample_labels(&classes, self.batch_size_per_image, self.positive_fraction, self.num_classes, shuffle);
        let order: Vec<usize> = fg.into_iter().chain(bg).collect();
        let sampled = SampledRois {
            boxes: order.iter().map(|&i| candidates.boxes[i]).collect(),
            gt_classes: order.iter().map(|&i| classes[i]).collect(),
            matched_gt: order.iter().map(|&i| has_gt.then_some(m.matched_idx[i])).collect(),
            gt_boxes: order.iter().map(|&i| if has_gt { gt_boxes[m.matched_idx[i]] } else { [0.0; 4] }).collect(),
            candidate_index: order,
            num_classes: self.num_classes,
        };
        (m, sampled)
    }
}
