//! detectron2 `find_top_rpn_proposals` for one image (spec §5.4): per-level top-k by logit,
//! decode, drop non-finite, clip, drop empty, NMS per level, keep the best `post_nms_topk`.
//!
//! Only the per-level top-k candidates are decoded: decoding is element-wise, so this equals
//! detectron2's "decode every anchor, then select" at a fraction of the work.

use super::proposals::Proposals;
use crate::config::RpnConfig;
use crate::modeling::box_regression::{clip_box, is_nonempty, Box2BoxTransform};
use crate::ops::nms::batched_nms;
use std::cmp::Ordering;

/// Descending score order as torch compares floats: NaN above everything (torch.topk/sort put
/// NaN first), −0.0 equal to +0.0; equal scores by ascending index.
fn desc_then_index(scores: &[f32], a: usize, b: usize) -> Ordering {
    let (sa, sb) = (scores[a], scores[b]);
    let by_score = match (sa.is_nan(), sb.is_nan()) {
        (true, true) => Ordering::Equal,
        (true, false) => Ordering::Less,
        (false, true) => Ordering::Greater,
        (false, false) => sb.partial_cmp(&sa).unwrap_or(Ordering::Equal),
    };
    by_score.then(a.cmp(&b))
}

/// Indices of the `k` largest scores, best first.
///
/// Tie rule: equal scores are ordered by ascending index, i.e. the result equals the first `k`
/// of a *stable* descending sort. torch.topk on CPU (partial sort) and on GPU does not promise
/// any order among exact ties; the golden fixtures contain near-ties only (plus one exact tie in
/// tiny_rgbd), so parity tests compare proposals order-insensitively among near-tied logits.
/// O(n + k log k) (select, then sort the selected).
pub fn topk_desc(scores: &[f32], k: usize) -> Vec<usize> {
    let cmp = |a: &usize, b: &usize| desc_then_index(scores, *a, *b);
    let mut idx: Vec<usize> = (0..scores.len()).collect();
    let k = k.min(idx.len());
    if k == 0 {
        return Vec::new();
    }
    if k < idx.len() {
        idx.select_nth_unstable_by(k - 1, cmp);
        idx.truncate(k);
    }
    idx.sort_unstable_by(cmp);
    idx
}

/// Decodes every anchor of every level (what detectron2's `RPN._decode_proposals` returns;
/// the `rpn.decoded_boxes.pK` fixture tensors).
pub fn decode_proposals(
    transform: &Box2BoxTransform,
    anchors_per_level: &[Vec<[f32; 4]>],
    deltas_per_level: &[Vec<[f32; 4]>],
) -> Vec<Vec<[f32; 4]>> {
    anchors_per_level.iter().zip(deltas_per_level).map(|(a, d)| transform.apply_deltas(d, a)).collect()
}

/// The knobs of proposal selection: `pre_nms_topk` per level, `post_nms_topk` per image, the
/// NMS IoU threshold and the minimum box side (`MODEL.RPN.*`, `MODEL.PROPOSAL_GENERATOR.MIN_SIZE`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProposalSelection {
    pub pre_nms_topk: usize,
    pub post_nms_topk: usize,
    pub nms_thresh: f32,
    pub min_size: f32,
}

impl ProposalSelection {
    /// Inference: PRE/POST_NMS_TOPK_TEST (1000 / 1000).
    pub fn test(cfg: &RpnConfig) -> Self {
        ProposalSelection {
            pre_nms_topk: cfg.pre_nms_topk_test,
            post_nms_topk: cfg.post_nms_topk_test,
            nms_thresh: cfg.nms_thresh,
            min_size: cfg.min_size,
        }
    }

    /// Training: PRE/POST_NMS_TOPK_TRAIN (2000 / 1000).
    pub fn train(cfg: &RpnConfig) -> Self {
        ProposalSelection {
            pre_nms_topk: cfg.pre_nms_topk_train,
            post_nms_topk: cfg.post_nms_topk_train,
            nms_thresh: cfg.nms_thresh,
            min_size: cfg.min_size,
        }
    }
}

/// `find_top_rpn_proposals` with the RPN's default box weights (1, 1, 1, 1); see
/// [`select_top_proposals`].
#[allow(clippy::too_many_arguments)]
pub fn find_top_rpn_proposals(
    anchors_per_level: &[Vec<[f32; 4]>],
    logits_per_level: &[Vec<f32>],
    deltas_per_level: &[Vec<[f32; 4]>],
    image_size: (usize, usize),
    pre_nms_topk: usize,
    post_nms_topk: usize,
    nms_thresh: f32,
    min_size: f32,
) -> Proposals {
    let selection = ProposalSelection { pre_nms_topk, post_nms_topk, nms_thresh, min_size };
    let transform = Box2BoxTransform::new([1.0; 4]);
    select_top_proposals(&transform, anchors_per_level, logits_per_level, deltas_per_level, image_size, &selection)
}

/// Proposals of one image from the flattened head outputs, decoding with `transform`
/// (`MODEL.RPN.BBOX_REG_WEIGHTS`).
///
/// `image_size` is the unpadded `(height, width)`. Proposals with a non-finite box or logit are
/// dropped (detectron2 raises instead in training; a trainer should check its inputs itself).
/// Panics if the per-level lengths disagree (a programming error: `Rpn` checks them).
pub fn select_top_proposals(
    transform: &Box2BoxTransform,
    anchors_per_level: &[Vec<[f32; 4]>],
    logits_per_level: &[Vec<f32>],
    deltas_per_level: &[Vec<[f32; 4]>],
    image_size: (usize, usize),
    selection: &ProposalSelection,
) -> Proposals {
    let ProposalSelection { pre_nms_topk, post_nms_topk, nms_thresh, min_size } = *selection;
    let levels = logits_per_level.len();
    assert!(
        anchors_per_level.len() == levels && deltas_per_level.len() == levels,
        "find_top_rpn_proposals: {} anchor levels, {levels} logit levels, {} delta levels",
        anchors_per_level.len(),
        deltas_per_level.len()
    );
    let (height, width) = image_size;
    let mut boxes = Vec::new();
    let mut scores = Vec::new();
    let mut level_ids = Vec::new();
    for (level, ((anchors, logits), deltas)) in
        anchors_per_level.iter().zip(logits_per_level).zip(deltas_per_level).enumerate()
    {
        assert!(
            anchors.len() == logits.len() && deltas.len() == logits.len(),
            "find_top_rpn_proposals: level {level} has {} anchors, {} logits, {} deltas",
            anchors.len(),
            logits.len(),
            deltas.len()
        );
        for i in topk_desc(logits, pre_nms_topk) {
            let b = transform.apply(deltas[i], anchors[i]);
            let s = logits[i];
            if !(s.is_finite() && b.iter().all(|v| v.is_finite())) {
                continue;
            }
            let b = clip_box(b, height, width);
            if !is_nonempty(b, min_size) {
                continue;
            }
            boxes.push(b);
            scores.push(s);
            level_ids.push(level);
        }
    }
    let mut keep = batched_nms(&boxes, &scores, &level_ids, nms_thresh);
    keep.truncate(post_nms_topk);
    Proposals {
        boxes: keep.iter().map(|&k| boxes[k]).collect(),
        objectness_logits: keep.iter().map(|&k| scores[k]).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topk_is_a_stable_descending_prefix() {
        let s = [1.0, 3.0, 2.0, 3.0, f32::NAN, -0.0, 0.0];
        assert_eq!(topk_desc(&s, 4), vec![4, 1, 3, 2]);
        assert_eq!(topk_desc(&s, 100), vec![4, 1, 3, 2, 0, 5, 6]);
        assert!(topk_desc(&s, 0).is_empty());
    }

    #[test]
    fn selection_clips_filters_and_suppresses_per_level() {
        // Level 0: two overlapping boxes (the weaker is suppressed) and one that is empty after
        // clipping; level 1: a copy of the best box, which survives (other NMS group), and a
        // non-finite logit.
        let a0 = vec![[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 10.0, 9.5], [-20.0, 0.0, -10.0, 5.0]];
        let a1 = vec![[0.0, 0.0, 10.0, 10.0], [50.0, 50.0, 60.0, 60.0]];
        let z = [0.0f32; 4];
        let p = find_top_rpn_proposals(
            &[a0, a1],
            &[vec![5.0, 4.0, 9.0], vec![1.0, f32::INFINITY]],
            &[vec![z; 3], vec![z; 2]],
            (100, 100),
            1000,
            1000,
            0.7,
            0.0,
        );
        assert_eq!(p.objectness_logits, vec![5.0, 1.0]);
        assert_eq!(p.boxes, vec![[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 10.0, 10.0]]);
        // pre-NMS top-1 per level, post-NMS top-1 overall.
        let p = find_top_rpn_proposals(
            &[vec![[0.0, 0.0, 4.0, 4.0], [20.0, 20.0, 24.0, 24.0]]],
            &[vec![1.0, 2.0]],
            &[vec![z; 2]],
            (100, 100),
            1,
            1000,
            0.7,
            0.0,
        );
        assert_eq!(p.boxes, vec![[20.0, 20.0, 24.0, 24.0]]);
    }
}
