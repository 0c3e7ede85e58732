//! UOAIS-Net in training mode (TRAINING.md §5–§6) over the inference modules: backbone + FPN,
//! RPN head with training targets and training-time proposals, GT appended to the proposals,
//! ROI sampling, the box branch and its losses, F_B on every sampled ROI, and the hierarchical
//! occlusion heads on the foreground ROIs — with the official F_B indexing defect (§6.3).

use super::losses::{fast_rcnn_losses, mask_loss, occlusion_loss, rpn_losses, LossDict};
use super::mapper::TrainSample;
use super::mask_targets::crop_and_resize;
use super::roi_targets::{RoiLabeler, SampledRois};
use super::rng::TrainRng;
use super::rpn_targets::{AnchorLabeler, AnchorTargets};
use super::sampling::Shuffle;
use super::trainer::TrainModel;
use crate::config::{InputConfig, UoaisConfig};
use crate::modeling::box_regression::{boxes_to_tensor, Box2BoxTransform};
use crate::modeling::proposal_generator::rpn::ProposalSelection;
use crate::modeling::proposal_generator::Proposals;
use crate::modeling::roi_heads::box_occlusion::mlc_input;
use crate::modeling::roi_heads::fast_rcnn::select_rows;
use crate::modeling::uoais_net::UoaisNet;
use crate::util::trace::Trace;
use anyhow::{bail, ensure, Context, Result};
use candle_core::{DType, Device, Tensor};
use candle_nn::VarBuilder;

/// How anchors and ROIs are subsampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SamplingMode {
    /// Random subsets from the trainer's per-iteration stream (training).
    Random,
    /// First-k in index order: the golden step's deterministic sampling.
    Identity,
}

/// Inputs a parity check can substitute.
#[derive(Debug, Clone, Default)]
pub struct StepOverrides {
    /// Use these proposals (one per image) instead of the RPN's: removes proposal-box jitter
    /// from a comparison with the reference.
    pub proposals: Option<Vec<Proposals>>,
}

/// The inference model ([`UoaisNet`]) plus what training adds: target assignment, sampling and
/// the training-time proposal selection.
pub struct UoaisTrainModel {
    net: UoaisNet,
    anchor_labeler: AnchorLabeler,
    roi_labeler: RoiLabeler,
    box_transform: Box2BoxTransform,
    rpn_selection: ProposalSelection,
    roi_in_levels: usize,
    input: InputConfig,
    mask_size: usize,
    /// ORCNN's occlusion-mask loss (MODEL.CROSS_CHECK).
    cross_check: bool,
    pub sampling: SamplingMode,
    device: Device,
    /// The parameters' dtype: f32 in training; f64 when the gradient check runs the whole loss.
    dtype: DType,
}

/// The normalised batch `(N, C, H', W')`, zero-padded (after normalisation, as detectron2's
/// `ImageList`) to a common size divisible by SIZE_DIVISIBILITY.
pub fn normalised_batch(cfg: &InputConfig, batch: &[TrainSample], device: &Device) -> Result<Tensor> {
    let c = batch[0].channels;
    ensure!(c == cfg.pixel_mean.len() && c == cfg.pixel_std.len(), "input has {c} channels, PIXEL_MEAN {}", cfg.pixel_mean.len());
    let d = cfg.size_divisibility.max(1);
    let hmax = batch.iter().map(|s| s.height).max().unwrap_or(0).div_ceil(d) * d;
    let wmax = batch.iter().map(|s| s.width).max().unwrap_or(0).div_ceil(d) * d;
    let mut data = vec![0f32; batch.len() * c * hmax * wmax];
    for (n, s) in batch.iter().enumerate() {
        ensure!(s.channels == c, "a batch mixes {c}- and {}-channel images", s.channels);
        ensure!(s.image.len() == c * s.height * s.width, "image buffer size does not match {c}x{}x{}", s.height, s.width);
        for k in 0..c {
            let (m, sd) = (cfg.pixel_mean[k], cfg.pixel_std[k]);
            for y in 0..s.height {
                let src = &s.image[(k * s.height + y) * s.width..(k * s.height + y + 1) * s.width];
                let dst = ((n * c + k) * hmax + y) * wmax;
                for (o, &v) in data[dst..dst + s.width].iter_mut().zip(src) {
                    *o = (v as f32 - m) / sd;
                }
            }
        }
    }
    Ok(Tensor::from_vec(data, (batch.len(), c, hmax, wmax), device)?)
}

impl UoaisTrainModel {
    /// `vb` at the model root (names `backbone.*`, `proposal_generator.*`, `roi_heads.*`).
    pub fn load(cfg: &UoaisConfig, vb: VarBuilder) -> Result<Self> {
        if !cfg.box_head.cls_agnostic_bbox_reg {
            bail!("training supports class-agnostic box regression only (the official configs)");
        }
        let roi_in_levels = cfg.roi_heads.in_features.len();
        ensure!(
            cfg.roi_heads.in_features.iter().zip(["p2", "p3", "p4", "p5"]).all(|(a, b)| a == b) && roi_in_levels == 4,
            "ROI_HEADS.IN_FEATURES {:?}: training expects p2..p5",
            cfg.roi_heads.in_features
        );
        let bh = &cfg.box_head;
        Ok(UoaisTrainModel {
            net: UoaisNet::load(cfg, vb.clone())?,
            anchor_labeler: AnchorLabeler::new(&cfg.rpn)?,
            roi_labeler: RoiLabeler::new(&cfg.roi_heads)?,
            box_transform: Box2BoxTransform::new(bh.bbox_reg_weights),
            rpn_selection: ProposalSelection::train(&cfg.rpn),
            roi_in_levels,
            input: cfg.input.clone(),
            mask_size: 2 * cfg.mask_head.pooler_resolution,
            cross_check: cfg.hom.cross_check,
            sampling: SamplingMode::Random,
            device: vb.device().clone(),
            dtype: vb.dtype(),
        })
    }

    /// The loss dict of one batch, in the official order. `trace` records the fixture names of
    /// the training step (`rpn.*`, `roi.*`).
    pub fn forward_train(
        &self,
        batch: &[TrainSample],
        rng: &mut TrainRng,
        overrides: &StepOverrides,
        trace: &mut Trace,
    ) -> Result<LossDict> {
        ensure!(!batch.is_empty(), "empty batch");
        for s in batch {
            s.gt.validate()?;
        }
        let mut shuffle = match self.sampling {
            SamplingMode::Random => Shuffle::Random(rng),
            SamplingMode::Identity => Shuffle::Identity,
        };
        let x = normalised_batch(&self.input, batch, &self.device)?.to_dtype(self.dtype)?;
        let net = &self.net;
        let feats = net.backbone.forward(&x, &mut Trace::off())?;
        let levels = &feats.levels;
        let out = net.rpn.predict(levels)?;
        let anchors: Vec<[f32; 4]> = out.anchors.iter().flatten().copied().collect();
        // RPN targets and losses.
        let mut anchor_targets: Vec<AnchorTargets> = Vec::with_capacity(batch.len());
        for s in batch {
            anchor_targets.push(self.anchor_labeler.label_and_sample(&anchors, &s.gt.boxes, &mut shuffle));
        }
        let gt_boxes: Vec<Vec<[f32; 4]>> = batch.iter().map(|s| s.gt.boxes.clone()).collect();
        let (loss_rpn_cls, loss_rpn_loc) = rpn_losses(
            &out.objectness_logits,
            &out.anchor_deltas,
            &anchors,
            &anchor_targets,
            &gt_boxes,
            net.rpn.box_transform(),
            self.anchor_labeler.batch_size_per_image(),
        )?;
        if trace.enabled() {
            for (l, name) in net.rpn.in_features().iter().enumerate() {
                trace.record(&format!("rpn.objectness_logits.{name}"), &out.objectness_logits[l]);
                trace.record(&format!("rpn.anchor_deltas.{name}"), &out.anchor_deltas[l]);
            }
        }
        // Proposals (no gradient), candidates, sampling.
        let mut rois: Vec<SampledRois> = Vec::with_capacity(batch.len());
        for (i, s) in batch.iter().enumerate() {
            let proposals = match &overrides.proposals {
                Some(p) => p.get(i).cloned().context("proposal override: fewer proposal sets than images")?,
                None => net.rpn.proposals_for_image(&out, i, (s.height, s.width), &self.rpn_selection, &mut Trace::off())?,
            };
            if i == 0 && trace.enabled() {
                let (b, l) = proposals.to_tensors(&Device::Cpu)?;
                trace.record("rpn.proposals.boxes", &b);
                trace.record("rpn.proposals.objectness_logits", &l);
            }
            let cand = self.roi_labeler.candidates(&proposals, &s.gt.boxes);
            let (_, sampled) = self.roi_labeler.label_and_sample(&cand, &s.gt.boxes, &s.gt.classes, &mut shuffle);
            rois.push(sampled);
        }
        if trace.enabled() {
            trace.record("roi.sampled.boxes", &boxes_to_tensor(&rois[0].boxes, &Device::Cpu)?);
        }
        // Box branch.
        let roi_levels = &levels[..self.roi_in_levels];
        let box_lists: Vec<&[[f32; 4]]> = rois.iter().map(|r| r.boxes.as_slice()).collect();
        let boxes = &net.box_branch;
        let pooled = boxes.pooler.forward_batched(roi_levels, &box_lists)?;
        let (head_out, g1) = boxes.head.forward(&pooled)?;
        let (class_logits, deltas) = boxes.predictor.forward(&head_out)?;
        trace.record("roi.box.class_logits", &class_logits);
        trace.record("roi.box.deltas", &deltas);
        let (loss_cls, loss_box_reg) = fast_rcnn_losses(&class_logits, &deltas, &rois, &self.box_transform)?;
        let box_occlusion = boxes.occlusion.as_ref().map(|h| h.forward(&pooled)).transpose()?;
        // Mask branch on the foreground ROIs.
        let fg: Vec<Vec<usize>> = rois.iter().map(|r| r.foreground()).collect();
        let f_b = net.hom.box_features(&mlc_input(&g1, box_occlusion.as_ref())?, &mut Trace::off())?;
        // §6.3: per-image foreground indices applied to the batch-level F_B (image 2's rows come
        // from image 1's ROIs) — the official behaviour, reproduced on purpose.
        let f_b = match f_b {
            Some(t) => {
                let idx: Vec<usize> = fg.iter().flatten().copied().collect();
                Some(select_rows(&t, &idx)?)
            }
            None => None,
        };
        let fg_boxes: Vec<Vec<[f32; 4]>> = rois.iter().zip(&fg).map(|(r, f)| f.iter().map(|&i| r.boxes[i]).collect()).collect();
        let fg_lists: Vec<&[[f32; 4]]> = fg_boxes.iter().map(|b| b.as_slice()).collect();
        let mask_pooled = net.mask_pooler.forward_batched(roi_levels, &fg_lists)?;
        let hom = net.hom.forward(&mask_pooled, f_b.as_ref(), &mut Trace::off())?;
        let (mut vis_t, mut amo_t, mut occ_mask_t, mut occluded) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for ((s, r), f) in batch.iter().zip(&rois).zip(&fg) {
            let occ = s.gt.occluded();
            for &i in f {
                let g = r.matched_gt[i].context("foreground ROI without a matched GT")?;
                let (gv, ga) = (&s.gt.visible_masks[g], &s.gt.amodal_masks[g]);
                vis_t.extend(crop_and_resize(gv, s.gt.height, s.gt.width, r.boxes[i], self.mask_size));
                amo_t.extend(crop_and_resize(ga, s.gt.height, s.gt.width, r.boxes[i], self.mask_size));
                if self.cross_check {
                    // The GT occluded mask: amodal and not visible.
                    let hidden: Vec<u8> = ga.iter().zip(gv).map(|(&a, &v)| u8::from(a != 0 && v == 0)).collect();
                    occ_mask_t.extend(crop_and_resize(&hidden, s.gt.height, s.gt.width, r.boxes[i], self.mask_size));
                }
                occluded.push(occ[g]);
            }
        }
        trace.record("roi.visible.logits", &hom.visible_logits);
        trace.record("roi.amodal.logits", &hom.amodal_logits);
        let loss_visible = mask_loss(&hom.visible_logits, &vis_t)?;
        let loss_amodal = mask_loss(&hom.amodal_logits, &amo_t)?;
        let mut d = LossDict::default();
        d.insert("loss_cls", loss_cls);
        d.insert("loss_box_reg", loss_box_reg);
        if let Some(o) = &box_occlusion {
            // TRAINING.md §6.5: over every sampled ROI, background included, each labelled with
            // its best-matching GT's occlusion (not occluded in an image without GT). A
            // mask-level classifier's loss overwrites this one under the same key below.
            let labels: Vec<bool> = batch
                .iter()
                .zip(&rois)
                .flat_map(|(s, r)| {
                    let occ = s.gt.occluded();
                    r.matched_gt.iter().map(move |m| m.is_some_and(|g| occ[g])).collect::<Vec<_>>()
                })
                .collect();
            trace.record("roi.box_occlusion.logits", &o.logits);
            d.insert("loss_occ_cls", occlusion_loss(&o.logits, &labels)?);
        }
        d.insert("loss_visible_mask", loss_visible);
        d.insert("loss_amodal_mask", loss_amodal);
        if self.cross_check {
            let occ_mask_logits = (&hom.amodal_logits - hom.visible_logits.relu()?)?;
            d.insert("loss_occlusion_mask", mask_loss(&occ_mask_logits, &occ_mask_t)?);
        }
        // Without OCC_CLS_AT_MASK there is no mask-level occlusion loss: occlusion comes from the
        // box-level classifier (ASN) or, without one, from the visible/amodal area ratio.
        if let Some(occ_logits) = &hom.occlusion_logits {
            trace.record("roi.occlusion.logits", occ_logits);
            d.insert("loss_occ_cls", occlusion_loss(occ_logits, &occluded)?);
        }
        d.insert("loss_rpn_cls", loss_rpn_cls);
        d.insert("loss_rpn_loc", loss_rpn_loc);
        Ok(d)
    }
}

/// The model the trainer drives: rebuilds [`UoaisTrainModel`] (its `UoaisNet`) from the
/// parameter store at every iteration. The inference modules derive tensors from the parameters
/// when they are loaded (FrozenBN folded into conv weights, W·scale); after an SGD step those
/// would be stale and the forward would keep using the initial backbone weights, so they are
/// recomputed from the current `Var` values each time (a few element-wise products per conv).
pub struct RebuildingModel {
    cfg: UoaisConfig,
    vb: VarBuilder<'static>,
    pub sampling: SamplingMode,
}

impl RebuildingModel {
    /// Builds the model once to check the config and the weights.
    pub fn new(cfg: &UoaisConfig, vb: VarBuilder<'static>) -> Result<Self> {
        UoaisTrainModel::load(cfg, vb.clone())?;
        Ok(RebuildingModel { cfg: cfg.clone(), vb, sampling: SamplingMode::Random })
    }

    pub fn build(&self) -> Result<UoaisTrainModel> {
        let mut m = UoaisTrainModel::load(&self.cfg, self.vb.clone())?;
        m.sampling = self.sampling;
        Ok(m)
    }
}

impl TrainModel for RebuildingModel {
    fn losses(&self, batch: &[TrainSample], rng: &mut TrainRng) -> Result<LossDict> {
        self.build()?.forward_train(batch, rng, &StepOverrides::default(), &mut Trace::off())
    }
}
