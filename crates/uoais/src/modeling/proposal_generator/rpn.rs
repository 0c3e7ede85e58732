//! detectron2 `RPN` (spec §5): anchors + `StandardRPNHead` + proposal selection.

pub use super::find_top_proposals::find_top_rpn_proposals;
pub use super::find_top_proposals::ProposalSelection;
use super::find_top_proposals::{decode_proposals, select_top_proposals};
use super::layout::{deltas_of_image, flatten_anchor_deltas, flatten_objectness_logits, logits_of_image};
pub use super::proposals::Proposals;
use super::rpn_head::StandardRpnHead;
use crate::config::UoaisConfig;
use crate::modeling::anchor_generator::DefaultAnchorGenerator;
use crate::modeling::box_regression::{boxes_to_tensor, Box2BoxTransform};
use crate::util::trace::Trace;
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// The head's raw outputs for a batch, with the anchors they refer to.
#[derive(Debug, Clone)]
pub struct RpnOutputs {
    /// Per level `(N, A, H, W)`.
    pub objectness_logits: Vec<Tensor>,
    /// Per level `(N, A·4, H, W)`.
    pub anchor_deltas: Vec<Tensor>,
    /// Per level, `H·W·A` anchors in the flattened order (y, x, a).
    pub anchors: Vec<Vec<[f32; 4]>>,
}

#[derive(Debug, Clone)]
pub struct Rpn {
    in_features: Vec<String>,
    anchor_generator: DefaultAnchorGenerator,
    head: StandardRpnHead,
    transform: Box2BoxTransform,
    test_selection: ProposalSelection,
}

/// Stride of an FPN level named `pK` (2^K input pixels), the names `RPN.IN_FEATURES` uses.
fn fpn_stride(name: &str) -> Result<usize> {
    match name.strip_prefix('p').and_then(|k| k.parse::<u32>().ok()) {
        Some(k) if (1..=10).contains(&k) => Ok(1usize << k),
        _ => candle_core::bail!("RPN input feature `{name}` is not an FPN level name p1..p10"),
    }
}

impl Rpn {
    /// `vb` at `proposal_generator`.
    pub fn load(cfg: &UoaisConfig, vb: VarBuilder) -> Result<Self> {
        if cfg.rpn.in_features.is_empty() {
            candle_core::bail!("RPN: MODEL.RPN.IN_FEATURES is empty");
        }
        let strides = cfg.rpn.in_features.iter().map(|n| fpn_stride(n)).collect::<Result<Vec<_>>>()?;
        let anchor_generator = DefaultAnchorGenerator::new(&cfg.anchors, &strides)?;
        let per_level = anchor_generator.num_anchors_per_level();
        let num_anchors = per_level[0];
        if per_level.iter().any(|&a| a != num_anchors) {
            candle_core::bail!(
                "RPN: the shared head needs the same number of anchors on every level, got {per_level:?}"
            );
        }
        let head = StandardRpnHead::load(vb.pp("rpn_head"), cfg.backbone.fpn_out_channels, num_anchors, 4, cfg.conv)?;
        Ok(Rpn {
            in_features: cfg.rpn.in_features.clone(),
            anchor_generator,
            head,
            transform: Box2BoxTransform::new(cfg.rpn.bbox_reg_weights),
            test_selection: ProposalSelection::test(&cfg.rpn),
        })
    }

    /// Feature names the RPN consumes, in order (p2..p6).
    pub fn in_features(&self) -> &[String] {
        &self.in_features
    }

    pub fn anchor_generator(&self) -> &DefaultAnchorGenerator {
        &self.anchor_generator
    }

    pub fn head(&self) -> &StandardRpnHead {
        &self.head
    }

    pub fn box_transform(&self) -> &Box2BoxTransform {
        &self.transform
    }

    /// Head outputs and anchors for `features` (one tensor per `in_features` level).
    pub fn predict(&self, features: &[Tensor]) -> Result<RpnOutputs> {
        if features.len() != self.anchor_generator.num_levels() {
            candle_core::bail!(
                "RPN: {} feature maps given, {} levels configured",
                features.len(),
                self.anchor_generator.num_levels()
            );
        }
        let sizes = features.iter().map(|f| f.dims4().map(|(_, _, h, w)| (h, w))).collect::<Result<Vec<_>>>()?;
        let (objectness_logits, anchor_deltas) = self.head.forward(features)?;
        Ok(RpnOutputs { objectness_logits, anchor_deltas, anchors: self.anchor_generator.grid_anchors(&sizes) })
    }

    /// Test-time proposals for a batch of one image of unpadded size `(h, w)`.
    pub fn forward_test(
        &self,
        features: &[Tensor],
        image_size: (usize, usize),
        trace: &mut Trace,
    ) -> Result<Proposals> {
        self.forward_with(features, image_size, &self.test_selection, trace)
    }

    /// Proposals with explicit selection values (training: `ProposalSelection::train`).
    pub fn forward_with(
        &self,
        features: &[Tensor],
        image_size: (usize, usize),
        selection: &ProposalSelection,
        trace: &mut Trace,
    ) -> Result<Proposals> {
        if let Some(f) = features.iter().find(|f| f.dim(0).ok() != Some(1)) {
            candle_core::bail!(
                "RPN inference takes one image per batch (spec §14), got features of shape {:?}",
                f.dims()
            );
        }
        let out = self.predict(features)?;
        self.proposals_for_image(&out, 0, image_size, selection, trace)
    }

    /// Selects the proposals of image `image` of a batch from the head outputs.
    pub fn proposals_for_image(
        &self,
        out: &RpnOutputs,
        image: usize,
        image_size: (usize, usize),
        selection: &ProposalSelection,
        trace: &mut Trace,
    ) -> Result<Proposals> {
        let levels = out.anchors.len();
        if levels != self.in_features.len()
            || out.objectness_logits.len() != levels
            || out.anchor_deltas.len() != levels
        {
            candle_core::bail!(
                "RPN outputs: {} anchor levels, {} logit levels, {} delta levels for {} input features",
                levels,
                out.objectness_logits.len(),
                out.anchor_deltas.len(),
                self.in_features.len()
            );
        }
        let mut logits = Vec::with_capacity(out.anchors.len());
        let mut deltas = Vec::with_capacity(out.anchors.len());
        for (l, t) in out.objectness_logits.iter().enumerate() {
            let flat = logits_of_image(&flatten_objectness_logits(t)?, image)?;
            let d = deltas_of_image(&flatten_anchor_deltas(&out.anchor_deltas[l], self.head.box_dim())?, image)?;
            if flat.len() != out.anchors[l].len() || d.len() != out.anchors[l].len() {
                candle_core::bail!(
                    "RPN level {l}: {} anchors but {} logits and {} deltas",
                    out.anchors[l].len(),
                    flat.len(),
                    d.len()
                );
            }
            logits.push(flat);
            deltas.push(d);
        }
        let device = out.objectness_logits[0].device().clone();
        if trace.enabled() {
            let decoded = decode_proposals(&self.transform, &out.anchors, &deltas);
            for (l, name) in self.in_features.iter().enumerate() {
                trace.record(&format!("rpn.objectness_logits.{name}"), &out.objectness_logits[l]);
                trace.record(&format!("rpn.anchor_deltas.{name}"), &out.anchor_deltas[l]);
                trace.record(&format!("rpn.anchors.{name}"), &boxes_to_tensor(&out.anchors[l], &device)?);
                trace.record(&format!("rpn.decoded_boxes.{name}"), &boxes_to_tensor(&decoded[l], &device)?);
            }
        }
        let proposals = select_top_proposals(&self.transform, &out.anchors, &logits, &deltas, image_size, selection);
        if trace.enabled() {
            let (b, s) = proposals.to_tensors(&device)?;
            trace.record("rpn.proposals.boxes", &b);
            trace.record("rpn.proposals.objectness_logits", &s);
        }
        Ok(proposals)
    }
}
