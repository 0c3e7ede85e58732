//! UOAIS-Net at inference (detectron2 `GeneralizedRCNN` with `ORCNNROIHeads`): backbone + FPN →
//! RPN → box branch → hierarchical occlusion heads. One image per call, as the official
//! predictor requires (spec §14: F_B rows and occlusion labels assume batch 1).

use crate::config::UoaisConfig;
use crate::modeling::backbone::Backbone;
use crate::modeling::poolers::RoiPooler;
use crate::modeling::proposal_generator::rpn::Rpn;
use crate::modeling::roi_heads::fast_rcnn::{BoxBranch, RoiThresholds};
use crate::modeling::roi_heads::hom::HomHead;
use crate::structures::RawDetections;
use crate::util::timing::StageTimer;
use crate::util::trace::Trace;
use anyhow::{bail, Result};
use candle_core::Tensor;
use candle_nn::VarBuilder;

/// Number of FPN levels the ROI heads pool from (p2..p5; p6 feeds only the RPN).
const ROI_LEVELS: usize = 4;

pub struct UoaisNet {
    cfg: UoaisConfig,
    pub backbone: Backbone,
    pub rpn: Rpn,
    pub box_branch: BoxBranch,
    pub mask_pooler: RoiPooler,
    pub hom: HomHead,
}

/// What one forward pass produced, before post-processing.
pub struct NetOutput {
    pub detections: RawDetections,
    pub num_proposals: usize,
}

impl UoaisNet {
    /// `vb` at the state-dict root (names `backbone.*`, `proposal_generator.*`, `roi_heads.*`).
    pub fn load(cfg: &UoaisConfig, vb: VarBuilder) -> candle_core::Result<UoaisNet> {
        if let Err(p) = crate::config::validate::validate(cfg) {
            candle_core::bail!("{p}");
        }
        Ok(UoaisNet {
            cfg: cfg.clone(),
            backbone: Backbone::load(cfg, vb.pp("backbone"))?,
            rpn: Rpn::load(cfg, vb.pp("proposal_generator"))?,
            box_branch: BoxBranch::load(cfg, vb.pp("roi_heads"))?,
            mask_pooler: RoiPooler::for_mask_head(&cfg.mask_head)?,
            hom: HomHead::load(cfg, &vb.pp("roi_heads"))?,
        })
    }

    pub fn config(&self) -> &UoaisConfig {
        &self.cfg
    }

    /// `x`: the normalised, padded input `(1, C, Hp, Wp)`; `image_size`: the unpadded (h, w)
    /// boxes are clipped to.
    pub fn forward(&self, x: &Tensor, image_size: (usize, usize), trace: &mut Trace) -> Result<NetOutput> {
        self.forward_timed(x, image_size, trace, &mut StageTimer::disabled())
    }

    /// [`forward`](Self::forward), with each stage's wall time added to `timer`.
    pub fn forward_timed(
        &self,
        x: &Tensor,
        image_size: (usize, usize),
        trace: &mut Trace,
        timer: &mut StageTimer,
    ) -> Result<NetOutput> {
        self.forward_with(x, image_size, self.box_branch.thresholds(), trace, timer)
    }

    /// [`forward_timed`](Self::forward_timed) with this call's ROI detection thresholds.
    pub fn forward_with(
        &self,
        x: &Tensor,
        image_size: (usize, usize),
        thresholds: RoiThresholds,
        trace: &mut Trace,
        timer: &mut StageTimer,
    ) -> Result<NetOutput> {
        if x.dims().len() != 4 || x.dim(0)? != 1 {
            bail!("UoaisNet runs one image at a time: input shape {:?}, expected (1, C, H, W)", x.dims());
        }
        let (h, w) = (x.dim(2)?, x.dim(3)?);
        if h == 0 || w == 0 || image_size.0 == 0 || image_size.1 == 0 || image_size.0 > h || image_size.1 > w {
            bail!("UoaisNet input {h}x{w} (padded) with image size {}x{}: both must be non-empty, the image inside the padding", image_size.0, image_size.1);
        }
        // A NaN / inf input runs through every stage without an error and yields garbage.
        let bad = crate::checkpoint::count_non_finite(x)?;
        if bad > 0 {
            bail!("UoaisNet input holds {bad} NaN or infinite values");
        }
        let fpn = timer.time("backbone+FPN", || self.backbone.forward(x, trace))?;
        let proposals = timer.time("RPN", || self.rpn.forward_test(&fpn.levels, image_size, trace))?;
        let roi_features = &fpn.levels[..ROI_LEVELS];
        let boxes = timer.time("box head", || self.box_branch.forward_with(roi_features, &proposals.boxes, image_size, thresholds, trace))?;
        let det = &boxes.detections;
        let hom = timer.time("mask heads", || -> Result<_> {
            let pooled = self.mask_pooler.forward_traced(roi_features, &det.boxes, trace, "mask")?;
            let f_b = if det.is_empty() { None } else { self.hom.box_features(&boxes.det_conv1, trace)? };
            Ok(self.hom.forward(&pooled, f_b.as_ref(), trace)?)
        })?;
        let device = x.device();
        let det_boxes = crate::modeling::box_regression::boxes_to_tensor(&det.boxes, device)?;
        let scores = Tensor::from_vec(det.scores.clone(), det.scores.len(), device)?;
        let classes = Tensor::from_vec(det.classes.clone(), det.classes.len(), device)?;
        let mut probs = hom.probs();
        // OCC_CLS_AT_BOX alone (ASN): the box-level classifier decides. With both classifiers
        // the mask-level one wins, as its prediction overwrites the box-level one officially.
        if probs.occlusion.is_none() {
            probs.occlusion = boxes.occlusion_probs.as_ref();
        }
        let detections = RawDetections::from_tensors(image_size, &det_boxes, &scores, &classes, probs)?;
        Ok(NetOutput { detections, num_proposals: proposals.boxes.len() })
    }
}
