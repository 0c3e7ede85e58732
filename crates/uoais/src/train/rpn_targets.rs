//! RPN anchor labels and regression targets (detectron2 `RPN.label_and_sample_anchors`,
//! TRAINING.md §5).

use super::matcher::Matcher;
use super::sampling::{subsample_labels, Shuffle};
use crate::config::RpnConfig;
use crate::structures::boxes::pairwise_iou;
use anyhow::Result;

/// Per anchor of one image (all levels concatenated, p2 first): label 1 / 0 / −1 after
/// sampling, and the matcher's best GT index (meaningful where the label is 1).
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorTargets {
    pub labels: Vec<i8>,
    pub matched_gt: Vec<usize>,
}

impl AnchorTargets {
    pub fn positives(&self) -> impl Iterator<Item = usize> + '_ {
        self.labels.iter().enumerate().filter(|(_, &l)| l == 1).map(|(i, _)| i)
    }
}

/// Matcher and sampler settings of the RPN (`MODEL.RPN.*`).
#[derive(Debug, Clone)]
pub struct AnchorLabeler {
    matcher: Matcher,
    batch_size_per_image: usize,
    positive_fraction: f32,
}

impl AnchorLabeler {
    pub fn new(cfg: &RpnConfig) -> Result<Self> {
        if cfg.boundary_thresh >= 0 {
            anyhow::bail!("RPN.BOUNDARY_THRESH {} >= 0 (anchor pruning) is not supported", cfg.boundary_thresh);
        }
        Ok(AnchorLabeler {
            matcher: Matcher::new(&cfg.iou_thresholds, &cfg.iou_labels, true)?,
            batch_size_per_image: cfg.batch_size_per_image,
            positive_fraction: cfg.positive_fraction,
        })
    }

    pub fn batch_size_per_image(&self) -> usize {
        self.batch_size_per_image
    }

    /// Labels of `anchors` for one image with `gt_boxes`, after subsampling.
    pub fn label_and_sample(&self, anchors: &[[f32; 4]], gt_boxes: &[[f32; 4]], shuffle: &mut Shuffle) -> AnchorTargets {
        let iou = pairwise_iou(gt_boxes, anchors);
        let m = self.matcher.match_quality(&iou, anchors.len());
        let labels64: Vec<i64> = m.labels.iter().map(|&l| l as i64).collect();
        let (pos, neg) = subsample_labels(&labels64, self.batch_size_per_image, self.positive_fraction, 0, shuffle);
        let mut labels = vec![-1i8; anchors.len()];
        for i in pos {
            labels[i] = 1;
        }
        for i in neg {
            labels[i] = 0;
        }
        AnchorTargets { labels, matched_gt: m.matched_idx }
    }
}
