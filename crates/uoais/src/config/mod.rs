//! Typed UOAIS-Net configuration.
//!
//! Field names follow the detectron2/adet YAML keys they are read from (lower-cased), so the
//! spec's §1 table maps one to one. Presets for the two official configs and the YAML loader
//! live beside this file (`presets.rs`, `yaml.rs`).

pub mod known_keys;
pub mod presets;
mod py_literal;
pub mod validate;
pub mod yaml;
mod yaml_tree;

/// Which backbone `MODEL.BACKBONE.NAME` / `INPUT.DEPTH_ONLY` select.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackboneKind {
    /// `build_resnet_rgbd_latefusion_fpn_backbone`: RGB and depth ResNets fused per level.
    RgbdLateFusion,
    /// `build_resnet_fpn_backbone` on the 3-channel depth image (INPUT.DEPTH_ONLY).
    Depth,
    /// `build_resnet_fpn_backbone` on BGR only (INPUT.DEPTH false).
    Rgb,
}

/// One head of the hierarchical occlusion model, in `MODEL.PREDICTION_ORDER` letters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadKind {
    Visible,
    Amodal,
    Occlusion,
}

#[derive(Debug, Clone, PartialEq)]
pub struct InputConfig {
    /// `INPUT.IMG_SIZE` as (width, height).
    pub img_size: (usize, usize),
    pub depth: bool,
    pub depth_only: bool,
    /// `INPUT.DEPTH_RANGE` in the training data's units (UOAIS-Sim: 0.1 mm).
    pub depth_range: (f32, f32),
    pub color_augmentation: bool,
    pub perlin_distortion: bool,
    pub crop_ratio: f32,
    pub recompute_boxes: bool,
    pub pixel_mean: Vec<f32>,
    pub pixel_std: Vec<f32>,
    /// Pad to a multiple of this (stride of res5).
    pub size_divisibility: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ResNetConfig {
    pub depth: usize,
    pub num_groups: usize,
    pub width_per_group: usize,
    pub stem_out_channels: usize,
    pub res2_out_channels: usize,
    pub stride_in_1x1: bool,
    pub res5_dilation: usize,
    /// `MODEL.BACKBONE.FREEZE_AT` (RGB branch only in the RGB-D model).
    pub freeze_at: usize,
    /// Stage names fed to the FPN, e.g. res2..res5.
    pub out_features: Vec<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct BackboneConfig {
    pub kind: BackboneKind,
    pub resnet: ResNetConfig,
    /// `MODEL.FUSE_TYPE` for the RGB-D late fusion ("conv").
    pub fuse_type: String,
    pub fpn_out_channels: usize,
    /// `MODEL.FPN.FUSE_TYPE` ("sum").
    pub fpn_fuse_type: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct AnchorConfig {
    pub sizes: Vec<Vec<f32>>,
    pub aspect_ratios: Vec<Vec<f32>>,
    pub offset: f32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RpnConfig {
    pub in_features: Vec<String>,
    pub pre_nms_topk_train: usize,
    pub post_nms_topk_train: usize,
    pub pre_nms_topk_test: usize,
    pub post_nms_topk_test: usize,
    pub nms_thresh: f32,
    pub min_size: f32,
    pub bbox_reg_weights: [f32; 4],
    pub batch_size_per_image: usize,
    pub positive_fraction: f32,
    pub iou_thresholds: Vec<f32>,
    pub iou_labels: Vec<i32>,
    pub smooth_l1_beta: f32,
    pub loss_weight: f32,
    pub boundary_thresh: i32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RoiHeadsConfig {
    pub in_features: Vec<String>,
    pub num_classes: usize,
    pub score_thresh_test: f32,
    pub nms_thresh_test: f32,
    /// `TEST.DETECTIONS_PER_IMAGE`.
    pub detections_per_image: usize,
    pub batch_size_per_image: usize,
    pub positive_fraction: f32,
    pub iou_thresholds: Vec<f32>,
    pub iou_labels: Vec<i32>,
    pub proposal_append_gt: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct BoxHeadConfig {
    pub num_conv: usize,
    pub conv_dim: usize,
    pub num_fc: usize,
    pub fc_dim: usize,
    pub pooler_resolution: usize,
    pub sampling_ratio: usize,
    /// "ROIAlignV2" (aligned) or "ROIAlign".
    pub pooler_type: String,
    pub cls_agnostic_bbox_reg: bool,
    pub bbox_reg_weights: [f32; 4],
    pub smooth_l1_beta: f32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MaskHeadConfig {
    pub num_conv: usize,
    pub conv_dim: usize,
    pub pooler_resolution: usize,
    pub sampling_ratio: usize,
    pub pooler_type: String,
}

/// The hierarchical occlusion modelling switches (spec §10).
#[derive(Debug, Clone, PartialEq)]
pub struct HomConfig {
    pub multi_level_coding: bool,
    pub occ_cls_at_box: bool,
    pub occ_cls_at_mask: bool,
    pub hierarchical: bool,
    pub prediction_order: Vec<HeadKind>,
    /// "concat" (or "add").
    pub guidance_type: String,
    pub no_dense_guidance: bool,
    /// ORCNN's CROSS_CHECK (spec §10): an occlusion-mask loss on amodal − ReLU(visible) logits
    /// in training; inference is unchanged (the occluded mask stays amodal ∧ ¬visible).
    pub cross_check: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SolverConfig {
    pub ims_per_batch: usize,
    pub base_lr: f64,
    pub momentum: f64,
    pub nesterov: bool,
    pub weight_decay: f64,
    pub weight_decay_norm: f64,
    pub bias_lr_factor: f64,
    pub gamma: f64,
    pub steps: Vec<usize>,
    pub max_iter: usize,
    pub warmup_factor: f64,
    pub warmup_iters: usize,
    pub warmup_method: String,
    pub checkpoint_period: usize,
    pub clip_gradients: bool,
    /// "value" or "norm".
    pub clip_type: String,
    pub clip_value: f64,
    pub norm_type: f64,
}

/// Everything the model, the data pipeline and the trainer read.
#[derive(Debug, Clone, PartialEq)]
pub struct UoaisConfig {
    pub input: InputConfig,
    pub backbone: BackboneConfig,
    pub anchors: AnchorConfig,
    pub rpn: RpnConfig,
    pub roi_heads: RoiHeadsConfig,
    pub box_head: BoxHeadConfig,
    pub mask_head: MaskHeadConfig,
    pub hom: HomConfig,
    pub solver: SolverConfig,
    /// `SEED` (-1 = random).
    pub seed: i64,
    /// `MODEL.WEIGHTS` as written in the file (may be empty).
    pub weights: String,
    /// Not a detectron2 key and never read from a file: how the convolutions run, chosen by
    /// whoever builds the model (default: the native kernels) and handed to every layer.
    pub conv: crate::ops::conv::ConvPolicy,
}
