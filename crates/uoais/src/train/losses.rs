//! The seven UOAIS-Net training losses (TRAINING.md §5, §6.2, §6.4), as candle graphs so they
//! backpropagate into the head outputs. Names are the official loss-dict keys.
//!
//! Long sums (≈76 k anchors, F·784 mask pixels) accumulate in f64 so the value does not depend
//! on the summation order (the reference sums in f32 with its own blocking).

use super::roi_targets::SampledRois;
use super::rpn_targets::AnchorTargets;
use crate::modeling::box_regression::Box2BoxTransform;
use crate::modeling::proposal_generator::layout::{flatten_anchor_deltas, flatten_objectness_logits};
use anyhow::{bail, ensure, Context, Result};
use candle_core::{DType, Device, Tensor, D};

/// The official loss dict order (`losses.json: sum_order`): ROI-head terms, then the RPN's.
pub const LOSS_ORDER: [&str; 7] = [
    "loss_cls",
    "loss_box_reg",
    "loss_visible_mask",
    "loss_amodal_mask",
    "loss_occ_cls",
    "loss_rpn_cls",
    "loss_rpn_loc",
];

/// Named scalar losses in insertion order.
#[derive(Debug, Clone, Default)]
pub struct LossDict {
    pub terms: Vec<(String, Tensor)>,
}

impl LossDict {
    pub fn insert(&mut self, name: &str, t: Tensor) {
        match self.terms.iter_mut().find(|(n, _)| n == name) {
            Some(slot) => slot.1 = t,
            None => self.terms.push((name.to_string(), t)),
        }
    }

    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.terms.iter().find(|(n, _)| n == name).map(|(_, t)| t)
    }

    /// Unweighted sum of every term (all loss weights are 1.0), in insertion order.
    pub fn total(&self) -> Result<Tensor> {
        let mut it = self.terms.iter();
        let (_, first) = it.next().context("empty loss dict")?;
        let mut acc = first.clone();
        for (_, t) in it {
            acc = (acc + t)?;
        }
        Ok(acc)
    }

    /// Host values of every term.
    pub fn values(&self) -> Result<Vec<(String, f32)>> {
        self.terms.iter().map(|(n, t)| Ok((n.clone(), t.to_dtype(DType::F32)?.to_scalar::<f32>()?))).collect()
    }
}

/// Sum of all elements, accumulated in f64, returned as a scalar of `t`'s dtype
/// (differentiable).
fn sum_f64(t: &Tensor) -> Result<Tensor> {
    Ok(t.to_dtype(DType::F64)?.sum_all()?.to_dtype(t.dtype())?)
}

/// Element-wise binary cross-entropy with logits, torch's stable form:
/// (1 − y)·x + m + log(e^(−m) + e^(−x−m)), m = max(−x, 0).
pub fn bce_with_logits(x: &Tensor, y: &Tensor) -> Result<Tensor> {
    let m = x.neg()?.relu()?;
    let log_term = (m.neg()?.exp()? + (x.neg()? - &m)?.exp()?)?.log()?;
    let one_minus_y = y.affine(-1.0, 1.0)?;
    Ok(((one_minus_y * x)? + m)?.add(&log_term)?)
}

fn index_tensor(idx: &[usize], device: &Device) -> Result<Tensor> {
    let v: Vec<u32> = idx.iter().map(|&i| u32::try_from(i).context("index beyond u32")).collect::<Result<_>>()?;
    Ok(Tensor::from_vec(v, idx.len(), device)?)
}

/// `loss_rpn_cls` and `loss_rpn_loc` over a batch.
///
/// `logits` / `deltas`: per level `(N, A, H, W)` / `(N, 4A, H, W)`; `anchors`: all levels
/// concatenated in the flattened order; `targets[i]` and `gt_boxes[i]` for image i. Both terms
/// are normalised by `batch_size_per_image · N`.
pub fn rpn_losses(
    logits: &[Tensor],
    deltas: &[Tensor],
    anchors: &[[f32; 4]],
    targets: &[AnchorTargets],
    gt_boxes: &[Vec<[f32; 4]>],
    transform: &Box2BoxTransform,
    batch_size_per_image: usize,
) -> Result<(Tensor, Tensor)> {
    ensure!(!logits.is_empty() && logits.len() == deltas.len(), "RPN losses: {} logit / {} delta levels", logits.len(), deltas.len());
    let flat_logits =
        Tensor::cat(&logits.iter().map(flatten_objectness_logits).collect::<candle_core::Result<Vec<_>>>()?, 1)?;
    let flat_deltas =
        Tensor::cat(&deltas.iter().map(|d| flatten_anchor_deltas(d, 4)).collect::<candle_core::Result<Vec<_>>>()?, 1)?;
    let (n, total) = flat_logits.dims2()?;
    ensure!(total == anchors.len(), "RPN losses: {total} predictions per image but {} anchors", anchors.len());
    ensure!(targets.len() == n && gt_boxes.len() == n, "RPN losses: {n} images but {} targets", targets.len());
    let device = flat_logits.device().clone();
    let mut valid = Vec::new();
    let mut y = Vec::new();
    let mut pos = Vec::new();
    let mut reg_targets = Vec::new();
    for (i, t) in targets.iter().enumerate() {
        ensure!(t.labels.len() == total, "RPN losses: image {i} has {} anchor labels for {total} anchors", t.labels.len());
        for (j, &l) in t.labels.iter().enumerate() {
            if l >= 0 {
                valid.push(i * total + j);
                y.push(l as f32);
            }
            if l == 1 {
                pos.push(i * total + j);
                let g = gt_boxes[i].get(t.matched_gt[j]).context("RPN losses: matched GT index out of range")?;
                reg_targets.extend(transform.get_deltas(anchors[j], *g));
            }
        }
    }
    let norm = (batch_size_per_image * n) as f64;
    let x = flat_logits.flatten_all()?.index_select(&index_tensor(&valid, &device)?, 0)?;
    // Targets take the predictions' dtype (f32 in training, f64 in the gradient check).
    let y = Tensor::from_vec(y, valid.len(), &device)?.to_dtype(x.dtype())?;
    let loss_cls = (sum_f64(&bce_with_logits(&x, &y)?)? / norm)?;
    let pred = flat_deltas.reshape((n * total, 4))?.index_select(&index_tensor(&pos, &device)?, 0)?;
    let target = Tensor::from_vec(reg_targets, (pos.len(), 4), &device)?.to_dtype(pred.dtype())?;
    let loss_loc = (sum_f64(&(pred - target)?.abs()?)? / norm)?;
    Ok((loss_cls, loss_loc))
}

/// `loss_cls` (mean softmax CE over every sampled ROI) and `loss_box_reg` (L1 of the
/// class-agnostic deltas over the foreground ROIs, divided by the number of *all* ROIs).
/// `class_logits` `(R, K+1)` and `deltas` `(R, 4)` hold the images' ROIs concatenated.
pub fn fast_rcnn_losses(
    class_logits: &Tensor,
    deltas: &Tensor,
    rois: &[SampledRois],
    transform: &Box2BoxTransform,
) -> Result<(Tensor, Tensor)> {
    let (r, _) = class_logits.dims2()?;
    let (rd, box_dim) = deltas.dims2()?;
    ensure!(box_dim == 4, "box losses: deltas have {box_dim} columns; only class-agnostic regression (4) is supported");
    let total: usize = rois.iter().map(|s| s.len()).sum();
    ensure!(r == total && rd == total, "box losses: {r} logit rows, {rd} delta rows, {total} sampled ROIs");
    let device = class_logits.device().clone();
    let mut classes = Vec::with_capacity(total);
    let mut fg_rows = Vec::new();
    let mut reg_targets = Vec::new();
    let mut offset = 0;
    for s in rois {
        for i in 0..s.len() {
            let c = s.gt_classes[i];
            ensure!(c >= 0, "box losses: ROI with ignore label -1 was sampled");
            classes.push(c as u32);
            if c < s.num_classes {
                fg_rows.push(offset + i);
                reg_targets.extend(transform.get_deltas(s.boxes[i], s.gt_boxes[i]));
            }
        }
        offset += s.len();
    }
    let target = Tensor::from_vec(classes, total, &device)?;
    let loss_cls = candle_nn::loss::cross_entropy(class_logits, &target)?;
    let pred = deltas.index_select(&index_tensor(&fg_rows, &device)?, 0)?;
    let t = Tensor::from_vec(reg_targets, (fg_rows.len(), 4), &device)?.to_dtype(pred.dtype())?;
    let loss_box_reg = (sum_f64(&(pred - t)?.abs()?)? / total as f64)?;
    Ok((loss_cls, loss_box_reg))
}

/// Mean BCE-with-logits of class-agnostic mask logits `(F, 1, S, S)` against binary targets
/// (`F·S·S` bytes); with no foreground ROI at all, 0·Σ logits.
pub fn mask_loss(logits: &Tensor, targets: &[u8]) -> Result<Tensor> {
    let (f, c, h, w) = logits.dims4()?;
    ensure!(c == 1, "mask loss: {c} mask channels; the UOAIS heads are class-agnostic (1)");
    if f == 0 {
        return Ok((logits.sum_all()? * 0.0)?);
    }
    ensure!(targets.len() == f * h * w, "mask loss: {} target pixels for {f}x{h}x{w} logits", targets.len());
    let y: Vec<f32> = targets.iter().map(|&v| v as f32).collect();
    let y = Tensor::from_vec(y, (f, 1, h, w), logits.device())?.to_dtype(logits.dtype())?;
    Ok((sum_f64(&bce_with_logits(logits, &y)?)? / (f * h * w) as f64)?)
}

/// `loss_occ_cls`: softmax CE over the foreground ROIs' occlusion logits `(F, 2)`, weighted
/// per class by w = [1, n_nonocc / n_occ] and normalised by Σ w\[y\] (torch `cross_entropy` with
/// `weight`, reduction mean). All-occluded → 0/0 = NaN, as in the reference.
pub fn occlusion_loss(logits: &Tensor, occluded: &[bool]) -> Result<Tensor> {
    let (f, k) = logits.dims2()?;
    if k != 2 {
        bail!("occlusion loss: {k} logits per ROI, expected 2");
    }
    ensure!(occluded.len() == f, "occlusion loss: {} targets for {f} ROIs", occluded.len());
    let n_occ = occluded.iter().filter(|&&o| o).count();
    let w1 = (f - n_occ) as f32 / n_occ as f32;
    let weights: Vec<f32> = occluded.iter().map(|&o| if o { w1 } else { 1.0 }).collect();
    let wsum: f32 = weights.iter().sum();
    let device = logits.device();
    let target = Tensor::from_vec(occluded.iter().map(|&o| o as u32).collect::<Vec<_>>(), (f, 1), device)?;
    let logp = candle_nn::ops::log_softmax(logits, D::Minus1)?.gather(&target, 1)?.squeeze(1)?;
    let w = Tensor::from_vec(weights, f, device)?.to_dtype(logits.dtype())?;
    Ok(((logp * w)?.sum_all()?.neg()? / wsum as f64)?)
}
