//! Values that have the right type but cannot be meant: they would not fail anywhere, the model
//! would just run and produce garbage (a NaN threshold suppresses nothing, a zero box-regression
//! weight divides by zero, a feature list the port ignores is silently not honoured).

use super::UoaisConfig;

/// The first offending key and what is wrong with its value.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigProblem {
    pub key: &'static str,
    pub msg: String,
}

impl std::fmt::Display for ConfigProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "config key {}: {}", self.key, self.msg)
    }
}

fn fail(key: &'static str, msg: String) -> Result<(), ConfigProblem> {
    Err(ConfigProblem { key, msg })
}

fn unit_interval(key: &'static str, v: f32) -> Result<(), ConfigProblem> {
    if !(0.0..=1.0).contains(&v) {
        return fail(key, format!("{v} is not within [0, 1]"));
    }
    Ok(())
}

fn positive(key: &'static str, v: usize) -> Result<(), ConfigProblem> {
    if v == 0 {
        return fail(key, "must be at least 1".into());
    }
    Ok(())
}

fn names(key: &'static str, got: &[String], want: &[&str]) -> Result<(), ConfigProblem> {
    if got.iter().map(String::as_str).ne(want.iter().copied()) {
        return fail(key, format!("{got:?} is not supported (this port implements {want:?})"));
    }
    Ok(())
}

fn positive_finite(key: &'static str, values: &[f32]) -> Result<(), ConfigProblem> {
    if let Some(v) = values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
        return fail(key, format!("{v} in {values:?} must be a positive finite number"));
    }
    Ok(())
}

/// Checks the model-relevant values (training-only settings are the trainer's to check).
pub fn validate(c: &UoaisConfig) -> Result<(), ConfigProblem> {
    let r = &c.backbone.resnet;
    names("MODEL.RESNETS.OUT_FEATURES", &r.out_features, &["res2", "res3", "res4", "res5"])?;
    names("MODEL.ROI_HEADS.IN_FEATURES", &c.roi_heads.in_features, &["p2", "p3", "p4", "p5"])?;
    positive("MODEL.RESNETS.WIDTH_PER_GROUP", r.width_per_group)?;
    positive("MODEL.RESNETS.STEM_OUT_CHANNELS", r.stem_out_channels)?;
    positive("MODEL.RESNETS.RES2_OUT_CHANNELS", r.res2_out_channels)?;
    if r.freeze_at > 5 {
        fail("MODEL.BACKBONE.FREEZE_AT", format!("{} is beyond the last stage (0..=5)", r.freeze_at))?;
    }
    positive("MODEL.FPN.OUT_CHANNELS", c.backbone.fpn_out_channels)?;
    positive("MODEL.ROI_BOX_HEAD.CONV_DIM", c.box_head.conv_dim)?;
    if c.box_head.num_fc > 0 {
        positive("MODEL.ROI_BOX_HEAD.FC_DIM", c.box_head.fc_dim)?;
    }
    positive("MODEL.ROI_MASK_HEAD.CONV_DIM", c.mask_head.conv_dim)?;
    positive("MODEL.ROI_BOX_HEAD.POOLER_RESOLUTION", c.box_head.pooler_resolution)?;
    positive("MODEL.ROI_MASK_HEAD.POOLER_RESOLUTION", c.mask_head.pooler_resolution)?;
    for (key, t) in [("MODEL.ROI_BOX_HEAD.POOLER_TYPE", &c.box_head.pooler_type), ("MODEL.ROI_MASK_HEAD.POOLER_TYPE", &c.mask_head.pooler_type)] {
        if t != "ROIAlignV2" && t != "ROIAlign" {
            fail(key, format!("{t:?} is not supported (ROIAlignV2 or ROIAlign)"))?;
        }
    }
    positive("MODEL.ROI_HEADS.NUM_CLASSES", c.roi_heads.num_classes)?;
    unit_interval("MODEL.RPN.NMS_THRESH", c.rpn.nms_thresh)?;
    unit_interval("MODEL.RPN.POSITIVE_FRACTION", c.rpn.positive_fraction)?;
    unit_interval("MODEL.ROI_HEADS.SCORE_THRESH_TEST", c.roi_heads.score_thresh_test)?;
    unit_interval("MODEL.ROI_HEADS.NMS_THRESH_TEST", c.roi_heads.nms_thresh_test)?;
    unit_interval("MODEL.ROI_HEADS.POSITIVE_FRACTION", c.roi_heads.positive_fraction)?;
    if !(c.rpn.min_size.is_finite() && c.rpn.min_size >= 0.0) {
        fail("MODEL.PROPOSAL_GENERATOR.MIN_SIZE", format!("{} must be a finite number >= 0", c.rpn.min_size))?;
    }
    positive_finite("MODEL.RPN.BBOX_REG_WEIGHTS", &c.rpn.bbox_reg_weights)?;
    positive_finite("MODEL.ROI_BOX_HEAD.BBOX_REG_WEIGHTS", &c.box_head.bbox_reg_weights)?;
    for s in &c.anchors.sizes {
        positive_finite("MODEL.ANCHOR_GENERATOR.SIZES", s)?;
    }
    for a in &c.anchors.aspect_ratios {
        positive_finite("MODEL.ANCHOR_GENERATOR.ASPECT_RATIOS", a)?;
    }
    if !(0.0..1.0).contains(&c.anchors.offset) {
        fail("MODEL.ANCHOR_GENERATOR.OFFSET", format!("{} is not within [0, 1)", c.anchors.offset))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::presets;

    #[test]
    fn presets_pass_and_garbage_is_named() {
        for c in [presets::rgbd(), presets::depth(), presets::tiny_rgbd(), presets::tiny_depth()] {
            assert_eq!(validate(&c), Ok(()));
        }
        let mut c = presets::rgbd();
        c.rpn.nms_thresh = f32::NAN;
        assert_eq!(validate(&c).unwrap_err().key, "MODEL.RPN.NMS_THRESH");
        let mut c = presets::rgbd();
        c.box_head.bbox_reg_weights[2] = 0.0;
        assert_eq!(validate(&c).unwrap_err().key, "MODEL.ROI_BOX_HEAD.BBOX_REG_WEIGHTS");
        let mut c = presets::rgbd();
        c.roi_heads.in_features.pop();
        assert!(validate(&c).unwrap_err().to_string().contains("MODEL.ROI_HEADS.IN_FEATURES"));
    }
}
