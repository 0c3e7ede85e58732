//! Reading official / detectron2 YAML configs (complete `cfg.dump()` files or short official
//! configs with `_BASE_`) into [`UoaisConfig`]. Keys a file does not set keep the preset's
//! value (the official config merged over the detectron2+adet defaults); keys of the official
//! config this port does not read are accepted and ignored; keys outside it (typos, made-up keys)
//! are refused with the nearest valid key, as yacs refuses them; a key it reads with a value of
//! the wrong type is an error; an empty file is an error.

use super::yaml_tree::{load_flat, load_flat_text, FlatConfig, Node};
use super::{known_keys, presets, HeadKind, UoaisConfig};
use anyhow::{bail, Result};
use std::path::Path;

/// A config by preset name (`rgbd`, `depth`, `tiny_rgbd`, `tiny_depth`) or YAML path.
pub fn resolve_config(spec: &str) -> Result<UoaisConfig> {
    if let Some(c) = presets::by_name(spec) {
        return Ok(c);
    }
    let path = Path::new(spec);
    if !path.is_file() {
        let names = presets::PRESETS.join(", ");
        bail!("config {spec:?} is neither a preset ({names}, or tiny_ + one of them) nor a YAML file");
    }
    load_yaml(path)
}

pub fn load_yaml(path: &Path) -> Result<UoaisConfig> {
    from_flat(&load_flat(path)?)
}

/// A YAML config held in memory; `label` stands for its file name in messages.
pub fn load_yaml_text(text: &str, label: &Path) -> Result<UoaisConfig> {
    from_flat(&load_flat_text(text, label)?)
}

fn from_flat(flat: &FlatConfig) -> Result<UoaisConfig> {
    check_keys(flat)?;
    let r = Reader::new(flat);
    // Every error of `apply` already names the key and the file that set it.
    apply(&r)
}

/// Refuses keys outside the official config ([`known_keys`]), each with the file that set it
/// and the nearest valid key.
fn check_keys(flat: &FlatConfig) -> Result<()> {
    let unknown: Vec<(&String, &std::path::PathBuf)> = flat.values.iter().filter(|(k, _)| !known_keys::is_known(k)).map(|(k, (_, file))| (k, file)).collect();
    // The nearest-key search is an edit distance against every valid key: explain a few, count
    // the rest (a file of thousands of stray keys is not a typo; fuzzing found it slow).
    let explained: Vec<String> =
        unknown.iter().take(MAX_EXPLAINED_KEYS).map(|(k, file)| format!("{}: {}", file.display(), known_keys::explain_unknown(k))).collect();
    let more = if unknown.len() > MAX_EXPLAINED_KEYS { format!("\n  … and {} more", unknown.len() - MAX_EXPLAINED_KEYS) } else { String::new() };
    match unknown.len() {
        0 => Ok(()),
        1 => bail!("{}", explained[0]),
        n => bail!("{n} config keys are not valid:\n  {}{more}", explained.join("\n  ")),
    }
}

/// Unknown keys explained one by one (with the nearest valid key) before the rest are counted.
const MAX_EXPLAINED_KEYS: usize = 20;

/// Typed access to the merged keys; errors name the key and the file that set it.
struct Reader<'a> {
    flat: &'a FlatConfig,
    /// Every key asked for (the known-key list must hold them all).
    asked: std::cell::RefCell<std::collections::BTreeSet<String>>,
}

impl<'a> Reader<'a> {
    fn new(flat: &'a FlatConfig) -> Self {
        Reader { flat, asked: Default::default() }
    }
}

impl Reader<'_> {
    fn get<T: FromNode>(&self, key: &str) -> Result<Option<T>> {
        self.asked.borrow_mut().insert(key.to_string());
        match self.flat.get(key) {
            None => Ok(None),
            Some((node, file)) => T::from_node(node)
                .map(Some)
                .map_err(|want| anyhow::anyhow!("{}: key {key}: expected {want}, found {}", file.display(), node.describe())),
        }
    }

    /// Overwrites `slot` when the key is present.
    fn set<T: FromNode>(&self, key: &str, slot: &mut T) -> Result<()> {
        if let Some(v) = self.get(key)? {
            *slot = v;
        }
        Ok(())
    }

    /// Keys whose only value this port implements: any other value is refused, not ignored.
    fn require(&self, key: &str, supported: &[&str]) -> Result<()> {
        if let Some(v) = self.get::<String>(key)? {
            if !supported.contains(&v.as_str()) {
                let file = self.flat.get(key).map(|(_, f)| f.display().to_string()).unwrap_or_default();
                bail!("{file}: key {key}: {v:?} is not supported (this port implements {supported:?})");
            }
        }
        Ok(())
    }

    fn fail(&self, key: &str, msg: String) -> anyhow::Error {
        let file = self.flat.get(key).map(|(_, f)| f.display().to_string()).unwrap_or_else(|| self.flat.path.display().to_string());
        anyhow::anyhow!("{file}: key {key}: {msg}")
    }
}

/// Which preset the file starts from, and the backbone it selects.
fn base_preset(r: &Reader) -> Result<UoaisConfig> {
    let name: Option<String> = r.get("MODEL.BACKBONE.NAME")?;
    let depth_only = r.get::<bool>("INPUT.DEPTH_ONLY")?.unwrap_or(false);
    match name.as_deref() {
        Some("build_resnet_rgbd_latefusion_fpn_backbone") if depth_only => Err(r.fail(
            "INPUT.DEPTH_ONLY",
            "True contradicts MODEL.BACKBONE.NAME build_resnet_rgbd_latefusion_fpn_backbone".into(),
        )),
        Some("build_resnet_rgbd_latefusion_fpn_backbone") => Ok(presets::rgbd()),
        None if !depth_only => Ok(presets::rgbd()),
        Some("build_resnet_fpn_backbone") | None => {
            // Without INPUT.DEPTH_ONLY: RGB only (INPUT.DEPTH False), detectron2's BGR defaults.
            Ok(if depth_only { presets::depth() } else { presets::rgb() })
        }
        Some(other) => Err(r.fail(
            "MODEL.BACKBONE.NAME",
            format!("{other:?} is not supported (build_resnet_rgbd_latefusion_fpn_backbone or build_resnet_fpn_backbone)"),
        )),
    }
}

fn apply(r: &Reader) -> Result<UoaisConfig> {
    let mut c = base_preset(r)?;
    r.require("MODEL.META_ARCHITECTURE", &["GeneralizedRCNN"])?;
    r.require("MODEL.PROPOSAL_GENERATOR.NAME", &["RPN"])?;
    r.require("MODEL.RPN.HEAD_NAME", &["StandardRPNHead"])?;
    r.require("MODEL.ROI_HEADS.NAME", &["ORCNNROIHeads"])?;
    r.require("MODEL.ROI_BOX_HEAD.NAME", &["MLCFastRCNNConvFCHead"])?;
    r.require("MODEL.ROI_MASK_HEAD.NAME", &["AmodalMaskRCNNConvUpsampleHead"])?;
    r.require("MODEL.RESNETS.NORM", &["FrozenBN"])?;
    r.require("MODEL.FPN.NORM", &[""])?;
    r.require("MODEL.ROI_BOX_HEAD.NORM", &[""])?;
    r.require("MODEL.ROI_MASK_HEAD.NORM", &[""])?;
    if r.get::<bool>("MODEL.MASK_ON")? == Some(false) {
        return Err(r.fail("MODEL.MASK_ON", "False is not supported (UOAIS-Net always predicts masks)".into()));
    }

    let i = &mut c.input;
    if let Some([w, h]) = r.get::<[usize; 2]>("INPUT.IMG_SIZE")? {
        i.img_size = (w, h);
    }
    r.set("INPUT.DEPTH", &mut i.depth)?;
    r.set("INPUT.DEPTH_ONLY", &mut i.depth_only)?;
    if let Some([lo, hi]) = r.get::<[f32; 2]>("INPUT.DEPTH_RANGE")? {
        i.depth_range = (lo, hi);
    }
    r.set("INPUT.COLOR_AUGMENTATION", &mut i.color_augmentation)?;
    r.set("INPUT.PERLIN_DISTORTION", &mut i.perlin_distortion)?;
    r.set("INPUT.CROP_RATIO", &mut i.crop_ratio)?;
    r.set("INPUT.RECOMPUTE_BOXES", &mut i.recompute_boxes)?;
    r.set("MODEL.PIXEL_MEAN", &mut i.pixel_mean)?;
    r.set("MODEL.PIXEL_STD", &mut i.pixel_std)?;

    let b = &mut c.backbone;
    let n = &mut b.resnet;
    r.set("MODEL.RESNETS.DEPTH", &mut n.depth)?;
    r.set("MODEL.RESNETS.NUM_GROUPS", &mut n.num_groups)?;
    r.set("MODEL.RESNETS.WIDTH_PER_GROUP", &mut n.width_per_group)?;
    r.set("MODEL.RESNETS.STEM_OUT_CHANNELS", &mut n.stem_out_channels)?;
    r.set("MODEL.RESNETS.RES2_OUT_CHANNELS", &mut n.res2_out_channels)?;
    r.set("MODEL.RESNETS.STRIDE_IN_1X1", &mut n.stride_in_1x1)?;
    r.set("MODEL.RESNETS.RES5_DILATION", &mut n.res5_dilation)?;
    r.set("MODEL.BACKBONE.FREEZE_AT", &mut n.freeze_at)?;
    r.set("MODEL.RESNETS.OUT_FEATURES", &mut n.out_features)?;
    r.set("MODEL.FUSE_TYPE", &mut b.fuse_type)?;
    r.set("MODEL.FPN.OUT_CHANNELS", &mut b.fpn_out_channels)?;
    r.set("MODEL.FPN.FUSE_TYPE", &mut b.fpn_fuse_type)?;

    let a = &mut c.anchors;
    r.set("MODEL.ANCHOR_GENERATOR.SIZES", &mut a.sizes)?;
    r.set("MODEL.ANCHOR_GENERATOR.ASPECT_RATIOS", &mut a.aspect_ratios)?;
    r.set("MODEL.ANCHOR_GENERATOR.OFFSET", &mut a.offset)?;

    let p = &mut c.rpn;
    r.set("MODEL.RPN.IN_FEATURES", &mut p.in_features)?;
    r.set("MODEL.RPN.PRE_NMS_TOPK_TRAIN", &mut p.pre_nms_topk_train)?;
    r.set("MODEL.RPN.POST_NMS_TOPK_TRAIN", &mut p.post_nms_topk_train)?;
    r.set("MODEL.RPN.PRE_NMS_TOPK_TEST", &mut p.pre_nms_topk_test)?;
    r.set("MODEL.RPN.POST_NMS_TOPK_TEST", &mut p.post_nms_topk_test)?;
    r.set("MODEL.RPN.NMS_THRESH", &mut p.nms_thresh)?;
    r.set("MODEL.PROPOSAL_GENERATOR.MIN_SIZE", &mut p.min_size)?;
    r.set("MODEL.RPN.BBOX_REG_WEIGHTS", &mut p.bbox_reg_weights)?;
    r.set("MODEL.RPN.BATCH_SIZE_PER_IMAGE", &mut p.batch_size_per_image)?;
    r.set("MODEL.RPN.POSITIVE_FRACTION", &mut p.positive_fraction)?;
    r.set("MODEL.RPN.IOU_THRESHOLDS", &mut p.iou_thresholds)?;
    r.set("MODEL.RPN.IOU_LABELS", &mut p.iou_labels)?;
    r.set("MODEL.RPN.SMOOTH_L1_BETA", &mut p.smooth_l1_beta)?;
    r.set("MODEL.RPN.LOSS_WEIGHT", &mut p.loss_weight)?;
    r.set("MODEL.RPN.BOUNDARY_THRESH", &mut p.boundary_thresh)?;

    let h = &mut c.roi_heads;
    r.set("MODEL.ROI_HEADS.IN_FEATURES", &mut h.in_features)?;
    r.set("MODEL.ROI_HEADS.NUM_CLASSES", &mut h.num_classes)?;
    r.set("MODEL.ROI_HEADS.SCORE_THRESH_TEST", &mut h.score_thresh_test)?;
    r.set("MODEL.ROI_HEADS.NMS_THRESH_TEST", &mut h.nms_thresh_test)?;
    r.set("TEST.DETECTIONS_PER_IMAGE", &mut h.detections_per_image)?;
    r.set("MODEL.ROI_HEADS.BATCH_SIZE_PER_IMAGE", &mut h.batch_size_per_image)?;
    r.set("MODEL.ROI_HEADS.POSITIVE_FRACTION", &mut h.positive_fraction)?;
    r.set("MODEL.ROI_HEADS.IOU_THRESHOLDS", &mut h.iou_thresholds)?;
    r.set("MODEL.ROI_HEADS.IOU_LABELS", &mut h.iou_labels)?;
    r.set("MODEL.ROI_HEADS.PROPOSAL_APPEND_GT", &mut h.proposal_append_gt)?;

    let x = &mut c.box_head;
    r.set("MODEL.ROI_BOX_HEAD.NUM_CONV", &mut x.num_conv)?;
    r.set("MODEL.ROI_BOX_HEAD.CONV_DIM", &mut x.conv_dim)?;
    r.set("MODEL.ROI_BOX_HEAD.NUM_FC", &mut x.num_fc)?;
    r.set("MODEL.ROI_BOX_HEAD.FC_DIM", &mut x.fc_dim)?;
    r.set("MODEL.ROI_BOX_HEAD.POOLER_RESOLUTION", &mut x.pooler_resolution)?;
    r.set("MODEL.ROI_BOX_HEAD.POOLER_SAMPLING_RATIO", &mut x.sampling_ratio)?;
    r.set("MODEL.ROI_BOX_HEAD.POOLER_TYPE", &mut x.pooler_type)?;
    r.set("MODEL.ROI_BOX_HEAD.CLS_AGNOSTIC_BBOX_REG", &mut x.cls_agnostic_bbox_reg)?;
    r.set("MODEL.ROI_BOX_HEAD.BBOX_REG_WEIGHTS", &mut x.bbox_reg_weights)?;
    r.set("MODEL.ROI_BOX_HEAD.SMOOTH_L1_BETA", &mut x.smooth_l1_beta)?;

    let m = &mut c.mask_head;
    r.set("MODEL.ROI_MASK_HEAD.NUM_CONV", &mut m.num_conv)?;
    r.set("MODEL.ROI_MASK_HEAD.CONV_DIM", &mut m.conv_dim)?;
    r.set("MODEL.ROI_MASK_HEAD.POOLER_RESOLUTION", &mut m.pooler_resolution)?;
    r.set("MODEL.ROI_MASK_HEAD.POOLER_SAMPLING_RATIO", &mut m.sampling_ratio)?;
    r.set("MODEL.ROI_MASK_HEAD.POOLER_TYPE", &mut m.pooler_type)?;

    let o = &mut c.hom;
    r.set("MODEL.MULTI_LEVEL_CODING", &mut o.multi_level_coding)?;
    r.set("MODEL.OCC_CLS_AT_BOX", &mut o.occ_cls_at_box)?;
    r.set("MODEL.OCC_CLS_AT_MASK", &mut o.occ_cls_at_mask)?;
    r.set("MODEL.HIERARCHCIAL_OCCLUSION_MODELING", &mut o.hierarchical)?;
    if let Some(order) = r.get::<Vec<String>>("MODEL.PREDICTION_ORDER")? {
        o.prediction_order = order
            .iter()
            .map(|l| match l.as_str() {
                "V" => Ok(HeadKind::Visible),
                "A" => Ok(HeadKind::Amodal),
                "O" => Ok(HeadKind::Occlusion),
                other => Err(r.fail("MODEL.PREDICTION_ORDER", format!("{other:?} is not one of V, A, O"))),
            })
            .collect::<Result<_>>()?;
    }
    r.set("MODEL.GUIDANCE_TYPE", &mut o.guidance_type)?;
    r.set("MODEL.NO_DENSE_GUIDANCE", &mut o.no_dense_guidance)?;
    r.set("MODEL.CROSS_CHECK", &mut o.cross_check)?;

    let s = &mut c.solver;
    r.set("SOLVER.IMS_PER_BATCH", &mut s.ims_per_batch)?;
    r.set("SOLVER.BASE_LR", &mut s.base_lr)?;
    r.set("SOLVER.MOMENTUM", &mut s.momentum)?;
    r.set("SOLVER.NESTEROV", &mut s.nesterov)?;
    r.set("SOLVER.WEIGHT_DECAY", &mut s.weight_decay)?;
    r.set("SOLVER.WEIGHT_DECAY_NORM", &mut s.weight_decay_norm)?;
    r.set("SOLVER.BIAS_LR_FACTOR", &mut s.bias_lr_factor)?;
    r.set("SOLVER.GAMMA", &mut s.gamma)?;
    r.set("SOLVER.STEPS", &mut s.steps)?;
    r.set("SOLVER.MAX_ITER", &mut s.max_iter)?;
    r.set("SOLVER.WARMUP_FACTOR", &mut s.warmup_factor)?;
    r.set("SOLVER.WARMUP_ITERS", &mut s.warmup_iters)?;
    r.set("SOLVER.WARMUP_METHOD", &mut s.warmup_method)?;
    r.set("SOLVER.CHECKPOINT_PERIOD", &mut s.checkpoint_period)?;
    r.set("SOLVER.CLIP_GRADIENTS.ENABLED", &mut s.clip_gradients)?;
    r.set("SOLVER.CLIP_GRADIENTS.CLIP_TYPE", &mut s.clip_type)?;
    r.set("SOLVER.CLIP_GRADIENTS.CLIP_VALUE", &mut s.clip_value)?;
    r.set("SOLVER.CLIP_GRADIENTS.NORM_TYPE", &mut s.norm_type)?;

    r.set("SEED", &mut c.seed)?;
    r.set("MODEL.WEIGHTS", &mut c.weights)?;
    check_consistency(r, &c)?;
    Ok(c)
}

/// Cross-key constraints of the official code (golden/README.md: the MLC and guidance
/// concatenations assume equal widths).
fn check_consistency(r: &Reader, c: &UoaisConfig) -> Result<()> {
    if let Err(p) = super::validate::validate(c) {
        return Err(r.fail(p.key, p.msg));
    }
    let (fpn, boxd, mask) = (c.backbone.fpn_out_channels, c.box_head.conv_dim, c.mask_head.conv_dim);
    if fpn != boxd || fpn != mask {
        return Err(r.fail(
            "MODEL.FPN.OUT_CHANNELS",
            format!("{fpn} must equal MODEL.ROI_BOX_HEAD.CONV_DIM ({boxd}) and MODEL.ROI_MASK_HEAD.CONV_DIM ({mask})"),
        ));
    }
    let channels = if c.input.depth && !c.input.depth_only { 6 } else { 3 };
    if c.input.pixel_mean.len() != channels || c.input.pixel_std.len() != channels {
        return Err(r.fail(
            "MODEL.PIXEL_MEAN",
            format!(
                "{} means / {} stds given, the {:?} backbone takes {channels} channels",
                c.input.pixel_mean.len(),
                c.input.pixel_std.len(),
                c.backbone.kind
            ),
        ));
    }
    Ok(())
}

/// Conversion of one YAML value; `Err` carries what was expected.
trait FromNode: Sized {
    fn from_node(n: &Node) -> Result<Self, String>;
}

impl FromNode for bool {
    fn from_node(n: &Node) -> Result<Self, String> {
        match n {
            Node::Bool(b) => Ok(*b),
            _ => Err("a bool".into()),
        }
    }
}

impl FromNode for i64 {
    fn from_node(n: &Node) -> Result<Self, String> {
        match n {
            Node::Int(i) => Ok(*i),
            _ => Err("an integer".into()),
        }
    }
}

impl FromNode for i32 {
    fn from_node(n: &Node) -> Result<Self, String> {
        match n {
            Node::Int(i) => i32::try_from(*i).map_err(|_| "a 32-bit integer".into()),
            _ => Err("an integer".into()),
        }
    }
}

impl FromNode for usize {
    fn from_node(n: &Node) -> Result<Self, String> {
        match n {
            Node::Int(i) if *i >= 0 => Ok(*i as usize),
            _ => Err("a non-negative integer".into()),
        }
    }
}

impl FromNode for f64 {
    fn from_node(n: &Node) -> Result<Self, String> {
        match n {
            Node::Float(f) => Ok(*f),
            // `PIXEL_STD: [1, 1, 1]`: integers are fine where floats are read.
            Node::Int(i) => Ok(*i as f64),
            _ => Err("a number".into()),
        }
    }
}

impl FromNode for f32 {
    fn from_node(n: &Node) -> Result<Self, String> {
        f64::from_node(n).map(|f| f as f32)
    }
}

impl FromNode for String {
    fn from_node(n: &Node) -> Result<Self, String> {
        match n {
            Node::Str(s) => Ok(s.clone()),
            _ => Err("a string".into()),
        }
    }
}

impl<T: FromNode> FromNode for Vec<T> {
    fn from_node(n: &Node) -> Result<Self, String> {
        match n {
            Node::Seq(items) => items.iter().map(T::from_node).collect::<Result<_, _>>().map_err(|e| format!("a list whose items are each {e}")),
            _ => Err("a list".into()),
        }
    }
}

impl<T: FromNode, const N: usize> FromNode for [T; N] {
    fn from_node(n: &Node) -> Result<Self, String> {
        let v: Vec<T> = Vec::from_node(n).map_err(|e| format!("{e} of length {N}"))?;
        v.try_into().map_err(|_| format!("a list of length {N}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every key the loader reads is a valid key (else a file could not set it).
    #[test]
    fn the_keys_read_are_known() {
        let flat = FlatConfig::default();
        let r = Reader::new(&flat);
        apply(&r).unwrap();
        let asked = r.asked.borrow();
        assert!(asked.len() > 90, "{}", asked.len());
        let unknown: Vec<&String> = asked.iter().filter(|k| !known_keys::is_known(k)).collect();
        assert!(unknown.is_empty(), "read but not in known_keys.txt: {unknown:?}");
    }
}
