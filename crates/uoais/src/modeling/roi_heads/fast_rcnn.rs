//! Test-time box inference (`fast_rcnn_inference_single_image`, spec §7.3) and the box branch
//! that chains pooler → box head → predictor → inference for one image.

use super::box_head::MlcFastRcnnConvFcHead;
use super::box_occlusion::{mlc_input, BoxOcclusionHead};
use super::box_predictor::FastRcnnOutputLayers;
use crate::config::UoaisConfig;
use crate::modeling::box_regression::{boxes_to_tensor, clip_box, Box2BoxTransform};
use crate::modeling::poolers::RoiPooler;
use crate::ops::nms::batched_nms;
use crate::util::trace::Trace;
use candle_core::{Device, Tensor};
use candle_nn::VarBuilder;

/// The detections of one image, in descending score order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Detections {
    pub boxes: Vec<[f32; 4]>,
    pub scores: Vec<f32>,
    pub classes: Vec<i64>,
    /// Row of each detection among the proposals it was regressed from.
    pub proposal_index: Vec<usize>,
}

impl Detections {
    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// Records `det.boxes`, `det.scores`, `det.classes`, `det.proposal_index`.
    pub fn record(&self, trace: &mut Trace) -> candle_core::Result<()> {
        if !trace.enabled() {
            return Ok(());
        }
        let n = self.len();
        trace.record("det.boxes", &boxes_to_tensor(&self.boxes, &Device::Cpu)?);
        trace.record("det.scores", &Tensor::from_vec(self.scores.clone(), n, &Device::Cpu)?);
        trace.record("det.classes", &Tensor::from_vec(self.classes.clone(), n, &Device::Cpu)?);
        let idx: Vec<i64> = self.proposal_index.iter().map(|&i| i as i64).collect();
        trace.record("det.proposal_index", &Tensor::from_vec(idx, n, &Device::Cpu)?);
        Ok(())
    }
}

/// Softmax over each row, in f32 as torch's CPU kernel: subtract the row max, exp, then multiply
/// by the reciprocal of the sum (`_vec_softmax_lastdim` multiplies by `1 / sum`).
pub fn softmax_rows(logits: &[Vec<f32>]) -> Vec<Vec<f32>> {
    logits
        .iter()
        .map(|row| {
            let m = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let e: Vec<f32> = row.iter().map(|&v| (v - m).exp()).collect();
            let inv = 1.0 / e.iter().sum::<f32>();
            e.into_iter().map(|v| v * inv).collect()
        })
        .collect()
}

/// Decodes every proposal with every regressed class: row r holds 4·(deltas per row / 4) values.
pub fn decode_rows(deltas: &[Vec<f32>], proposals: &[[f32; 4]], weights: [f32; 4]) -> Vec<Vec<f32>> {
    let t = Box2BoxTransform::new(weights);
    deltas
        .iter()
        .zip(proposals)
        .map(|(d, p)| {
            d.chunks_exact(4).flat_map(|c| t.apply([c[0], c[1], c[2], c[3]], *p)).collect()
        })
        .collect()
}

fn rows_of(t: &Tensor, what: &str, rows: usize) -> candle_core::Result<Vec<Vec<f32>>> {
    let (r, _) = t.dims2()?;
    if r != rows {
        candle_core::bail!("box inference: {what} has {r} rows for {rows} proposals");
    }
    t.to_device(&Device::Cpu)?.to_dtype(candle_core::DType::F32)?.to_vec2::<f32>()
}

/// spec §7.3 for one image. `class_logits` (R, K+1), `deltas` (R, 4) class-agnostic or (R, 4K).
///
/// `proposal_index` holds the true proposal row of each detection. (The reference returns the
/// position among the rows that survived the finiteness filter, which differs only when a row
/// had a non-finite box or score — never in practice; the true row is what F_B must use.)
#[allow(clippy::too_many_arguments)]
pub fn inference_single_image(
    class_logits: &Tensor,
    deltas: &Tensor,
    proposals: &[[f32; 4]],
    image_size: (usize, usize),
    score_thresh: f32,
    nms_thresh: f32,
    topk: usize,
    bbox_reg_weights: [f32; 4],
) -> candle_core::Result<Detections> {
    let r = proposals.len();
    let logits = rows_of(class_logits, "class_logits", r)?;
    let deltas = rows_of(deltas, "deltas", r)?;
    let probs = softmax_rows(&logits);
    let decoded = decode_rows(&deltas, proposals, bbox_reg_weights);
    select_detections(&decoded, &probs, image_size, score_thresh, nms_thresh, topk)
}

/// Steps 3–8 of §7.3 on decoded boxes (R, 4·reg) and probabilities (R, K+1).
pub fn select_detections(
    decoded: &[Vec<f32>],
    probs: &[Vec<f32>],
    (height, width): (usize, usize),
    score_thresh: f32,
    nms_thresh: f32,
    topk: usize,
) -> candle_core::Result<Detections> {
    let mut cand_boxes = Vec::new();
    let mut cand_scores = Vec::new();
    let mut cand_class = Vec::new();
    let mut cand_row = Vec::new();
    for (row, (b, p)) in decoded.iter().zip(probs).enumerate() {
        if !b.iter().chain(p).all(|v| v.is_finite()) {
            continue;
        }
        let k_classes = p.len().saturating_sub(1);
        let reg = b.len() / 4;
        if reg != 1 && reg != k_classes {
            candle_core::bail!("box inference: {reg} regressed boxes per row for {k_classes} classes");
        }
        // Row-major over (proposal, class), as `filter_mask.nonzero()`.
        for (k, &score) in p[..k_classes].iter().enumerate() {
            if score > score_thresh {
                let j = if reg == 1 { 0 } else { k };
                let bx = clip_box([b[4 * j], b[4 * j + 1], b[4 * j + 2], b[4 * j + 3]], height, width);
                cand_boxes.push(bx);
                cand_scores.push(score);
                cand_class.push(k);
                cand_row.push(row);
            }
        }
    }
    let mut keep = batched_nms(&cand_boxes, &cand_scores, &cand_class, nms_thresh);
    keep.truncate(topk);
    Ok(Detections {
        boxes: keep.iter().map(|&i| cand_boxes[i]).collect(),
        scores: keep.iter().map(|&i| cand_scores[i]).collect(),
        classes: keep.iter().map(|&i| cand_class[i] as i64).collect(),
        proposal_index: keep.iter().map(|&i| cand_row[i]).collect(),
    })
}

/// The ROI heads' test-time detection thresholds (`MODEL.ROI_HEADS.SCORE_THRESH_TEST`,
/// `NMS_THRESH_TEST`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoiThresholds {
    pub score: f32,
    pub nms: f32,
}

/// The box branch of `ORCNNROIHeads` at inference: pooler, MLC box head, predictor, inference.
#[derive(Debug, Clone)]
pub struct BoxBranch {
    pub pooler: RoiPooler,
    pub head: MlcFastRcnnConvFcHead,
    pub predictor: FastRcnnOutputLayers,
    /// ASN's box-level occlusion classifier (`MODEL.OCC_CLS_AT_BOX`).
    pub occlusion: Option<BoxOcclusionHead>,
    pub bbox_reg_weights: [f32; 4],
    pub score_thresh: f32,
    pub nms_thresh: f32,
    pub detections_per_image: usize,
}

/// What the box branch hands to the mask heads.
#[derive(Debug, Clone)]
pub struct BoxBranchOutput {
    pub detections: Detections,
    /// G1 (box-head conv1 output) of the detections' proposals (D, C, P, P): the F_B input
    /// (with OCC_CLS_AT_BOX concat[G1, G1_occ], 2C channels).
    pub det_conv1: Tensor,
    /// The same for all proposals (R, C or 2C, P, P).
    pub proposal_conv1: Tensor,
    /// With OCC_CLS_AT_BOX: softmax of the box-level occlusion logits (D, 2) of each detection's
    /// proposal. Taken at the detection's own proposal row: the official code indexes the
    /// unfiltered rows with positions among the score-filtered ones (ARCHITECTURE.md §10, a
    /// known defect), which misaligns them whenever a proposal is below the score threshold.
    pub occlusion_probs: Option<Tensor>,
    pub class_logits: Tensor,
    pub deltas: Tensor,
}

impl BoxBranch {
    /// `vb` at `roi_heads` (loads `box_head.*` and `box_predictor.*`).
    pub fn load(cfg: &UoaisConfig, vb: VarBuilder) -> candle_core::Result<BoxBranch> {
        let bh = &cfg.box_head;
        let head = MlcFastRcnnConvFcHead::load(bh, cfg.backbone.fpn_out_channels, vb.pp("box_head"), cfg.conv)?;
        let in_features = if bh.num_fc > 0 { bh.fc_dim } else { bh.conv_dim * bh.pooler_resolution * bh.pooler_resolution };
        let predictor = FastRcnnOutputLayers::load(
            vb.pp("box_predictor"),
            in_features,
            cfg.roi_heads.num_classes,
            bh.cls_agnostic_bbox_reg,
        )?;
        let occlusion = if cfg.hom.occ_cls_at_box { Some(BoxOcclusionHead::load(cfg, &vb)?) } else { None };
        Ok(BoxBranch {
            pooler: RoiPooler::for_box_head(bh)?,
            head,
            predictor,
            occlusion,
            bbox_reg_weights: bh.bbox_reg_weights,
            score_thresh: cfg.roi_heads.score_thresh_test,
            nms_thresh: cfg.roi_heads.nms_thresh_test,
            detections_per_image: cfg.roi_heads.detections_per_image,
        })
    }

    /// One image: `features` = p2..p5 (1, C, H, W), `proposals` XYXY, `image_size` (h, w).
    /// Records the `box.*` and `det.*` trace tensors.
    pub fn forward(
        &self,
        features: &[Tensor],
        proposals: &[[f32; 4]],
        image_size: (usize, usize),
        trace: &mut Trace,
    ) -> candle_core::Result<BoxBranchOutput> {
        self.forward_with(features, proposals, image_size, self.thresholds(), trace)
    }

    /// The (score, NMS IoU) thresholds the branch was loaded with (the config's test values).
    pub fn thresholds(&self) -> RoiThresholds {
        RoiThresholds { score: self.score_thresh, nms: self.nms_thresh }
    }

    /// [`forward`](Self::forward) with the detection thresholds of this call instead of the
    /// loaded ones (a server answering requests with their own thresholds from one model).
    pub fn forward_with(
        &self,
        features: &[Tensor],
        proposals: &[[f32; 4]],
        image_size: (usize, usize),
        thresholds: RoiThresholds,
        trace: &mut Trace,
    ) -> candle_core::Result<BoxBranchOutput> {
        let pooled = self.pooler.forward_traced(features, proposals, trace, "box")?;
        let (head_out, g1) = self.head.forward(&pooled)?;
        trace.record("box.head_out", &head_out);
        let (class_logits, deltas) = self.predictor.forward(&head_out)?;
        trace.record("box.class_logits", &class_logits);
        trace.record("box.deltas", &deltas);
        let occlusion = self.occlusion.as_ref().map(|h| h.forward(&pooled)).transpose()?;
        if let Some(o) = &occlusion {
            trace.record("box.occlusion_logits", &o.logits);
        }
        let r = proposals.len();
        let logits_v = rows_of(&class_logits, "class_logits", r)?;
        let deltas_v = rows_of(&deltas, "deltas", r)?;
        let probs = softmax_rows(&logits_v);
        let decoded = decode_rows(&deltas_v, proposals, self.bbox_reg_weights);
        if trace.enabled() {
            trace.record("box.decoded", &rows_to_tensor(&decoded, deltas_v.first().map_or(4, |d| d.len()))?);
            trace.record("box.probs", &rows_to_tensor(&probs, logits_v.first().map_or(2, |l| l.len()))?);
        }
        let detections = select_detections(
            &decoded,
            &probs,
            image_size,
            thresholds.score,
            thresholds.nms,
            self.detections_per_image,
        )?;
        detections.record(trace)?;
        let g1 = mlc_input(&g1, occlusion.as_ref())?;
        let det_conv1 = select_rows(&g1, &detections.proposal_index)?;
        trace.record("det.box_head_conv1", &det_conv1);
        let occlusion_probs = match &occlusion {
            Some(o) => Some(select_rows(&candle_nn::ops::softmax_last_dim(&o.logits)?, &detections.proposal_index)?),
            None => None,
        };
        Ok(BoxBranchOutput { detections, det_conv1, proposal_conv1: g1, occlusion_probs, class_logits, deltas })
    }
}

/// Convenience for the integration: runs a loaded [`BoxBranch`] on one image.
pub fn box_branch(
    branch: &BoxBranch,
    features: &[Tensor],
    proposals: &[[f32; 4]],
    image_size: (usize, usize),
    trace: &mut Trace,
) -> candle_core::Result<BoxBranchOutput> {
    branch.forward(features, proposals, image_size, trace)
}

/// Rows `idx` of `t` along dim 0 (an empty selection keeps the trailing shape).
pub fn select_rows(t: &Tensor, idx: &[usize]) -> candle_core::Result<Tensor> {
    let ids: Vec<u32> = idx.iter().map(|&i| i as u32).collect();
    let ids = Tensor::from_vec(ids, idx.len(), t.device())?;
    t.index_select(&ids, 0)
}

fn rows_to_tensor(rows: &[Vec<f32>], cols: usize) -> candle_core::Result<Tensor> {
    let flat: Vec<f32> = rows.iter().flatten().copied().collect();
    Tensor::from_vec(flat, (rows.len(), cols), &Device::Cpu)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softmax_is_normalised_and_stable() {
        let p = softmax_rows(&[vec![1000.0, 1000.0], vec![0.0, -1e30]]);
        assert_eq!(p[0], vec![0.5, 0.5]);
        assert_eq!(p[1], vec![1.0, 0.0]);
    }

    #[test]
    fn score_threshold_is_strict_and_nonfinite_rows_dropped() {
        let decoded = vec![vec![0.0, 0.0, 10.0, 10.0], vec![20.0, 20.0, 30.0, 30.0], vec![f32::NAN, 0.0, 1.0, 1.0]];
        let probs = vec![vec![0.5, 0.5], vec![0.6, 0.4], vec![0.9, 0.1]];
        let d = select_detections(&decoded, &probs, (100, 100), 0.5, 0.5, 10).unwrap();
        assert_eq!(d.proposal_index, vec![1]);
        assert_eq!(d.classes, vec![0]);
    }

    #[test]
    fn boxes_are_clipped_before_nms_and_topk_applies() {
        let decoded = vec![vec![-5.0, -5.0, 50.0, 50.0], vec![60.0, 60.0, 200.0, 90.0], vec![0.0, 0.0, 49.0, 49.0]];
        let probs = vec![vec![0.9, 0.1], vec![0.8, 0.2], vec![0.7, 0.3]];
        let d = select_detections(&decoded, &probs, (80, 100), 0.0, 0.5, 2).unwrap();
        assert_eq!(d.proposal_index, vec![0, 1]);
        assert_eq!(d.boxes[0], [0.0, 0.0, 50.0, 50.0]);
        assert_eq!(d.boxes[1], [60.0, 60.0, 100.0, 80.0]);
    }
}
