//! Presets equal to the two official configs (spec ARCHITECTURE.md §1, TRAINING.md §8), the
//! RGB-only network and the Amodal Mask R-CNN baseline the official switches express, and the
//! reduced-width configs of the golden fixtures.

use super::*;

fn s(names: &[&str]) -> Vec<String> {
    names.iter().map(|n| n.to_string()).collect()
}

/// `configs/R50_rgbdconcat_mlc_occatmask_hom_concat.yaml` merged over the detectron2/adet defaults.
pub fn rgbd() -> UoaisConfig {
    UoaisConfig {
        input: InputConfig {
            img_size: (640, 480),
            depth: true,
            depth_only: false,
            depth_range: (2500.0, 15000.0),
            color_augmentation: true,
            perlin_distortion: true,
            crop_ratio: 0.5,
            recompute_boxes: true,
            pixel_mean: vec![103.530, 116.280, 123.675, 127.5, 127.5, 127.5],
            pixel_std: vec![1.0; 6],
            size_divisibility: 32,
        },
        backbone: BackboneConfig {
            kind: BackboneKind::RgbdLateFusion,
            resnet: ResNetConfig {
                depth: 50,
                num_groups: 1,
                width_per_group: 64,
                stem_out_channels: 64,
                res2_out_channels: 256,
                stride_in_1x1: true,
                res5_dilation: 1,
                freeze_at: 2,
                out_features: s(&["res2", "res3", "res4", "res5"]),
            },
            fuse_type: "conv".into(),
            fpn_out_channels: 256,
            fpn_fuse_type: "sum".into(),
        },
        anchors: AnchorConfig {
            sizes: vec![vec![16.0], vec![32.0], vec![64.0], vec![128.0], vec![256.0]],
            aspect_ratios: vec![vec![0.5, 1.0, 2.0]],
            offset: 0.0,
        },
        rpn: RpnConfig {
            in_features: s(&["p2", "p3", "p4", "p5", "p6"]),
            pre_nms_topk_train: 2000,
            post_nms_topk_train: 1000,
            pre_nms_topk_test: 1000,
            post_nms_topk_test: 1000,
            nms_thresh: 0.7,
            min_size: 0.0,
            bbox_reg_weights: [1.0, 1.0, 1.0, 1.0],
            batch_size_per_image: 256,
            positive_fraction: 0.5,
            iou_thresholds: vec![0.3, 0.7],
            iou_labels: vec![0, -1, 1],
            smooth_l1_beta: 0.0,
            loss_weight: 1.0,
            boundary_thresh: -1,
        },
        roi_heads: RoiHeadsConfig {
            in_features: s(&["p2", "p3", "p4", "p5"]),
            num_classes: 1,
            score_thresh_test: 0.05,
            nms_thresh_test: 0.5,
            detections_per_image: 100,
            batch_size_per_image: 512,
            positive_fraction: 0.25,
            iou_thresholds: vec![0.5],
            iou_labels: vec![0, 1],
            proposal_append_gt: true,
        },
        box_head: BoxHeadConfig {
            num_conv: 4,
            conv_dim: 256,
            num_fc: 0,
            fc_dim: 1024,
            pooler_resolution: 7,
            sampling_ratio: 0,
            pooler_type: "ROIAlignV2".into(),
            cls_agnostic_bbox_reg: true,
            bbox_reg_weights: [10.0, 10.0, 5.0, 5.0],
            smooth_l1_beta: 0.0,
        },
        mask_head: MaskHeadConfig {
            num_conv: 4,
            conv_dim: 256,
            pooler_resolution: 14,
            sampling_ratio: 0,
            pooler_type: "ROIAlignV2".into(),
        },
        hom: HomConfig {
            multi_level_coding: true,
            occ_cls_at_box: false,
            occ_cls_at_mask: true,
            hierarchical: true,
            prediction_order: vec![HeadKind::Visible, HeadKind::Amodal, HeadKind::Occlusion],
            guidance_type: "concat".into(),
            no_dense_guidance: false,
            cross_check: false,
        },
        solver: SolverConfig {
            ims_per_batch: 2,
            base_lr: 0.00125,
            momentum: 0.9,
            nesterov: false,
            weight_decay: 1e-4,
            weight_decay_norm: 0.0,
            bias_lr_factor: 1.0,
            gamma: 0.1,
            steps: vec![60000, 80000],
            max_iter: 90000,
            warmup_factor: 0.001,
            warmup_iters: 5000,
            warmup_method: "linear".into(),
            checkpoint_period: 50000,
            clip_gradients: true,
            clip_type: "value".into(),
            clip_value: 1.0,
            norm_type: 2.0,
        },
        seed: 7,
        weights: String::new(),
        conv: Default::default(),
    }
}

/// `configs/R50_depth_mlc_occatmask_hom_concat.yaml`: one ResNet-50 on the replicated depth.
pub fn depth() -> UoaisConfig {
    let mut c = rgbd();
    c.input.depth_only = true;
    c.input.color_augmentation = false;
    c.input.pixel_mean = vec![127.5; 3];
    c.input.pixel_std = vec![1.0; 3];
    c.backbone.kind = BackboneKind::Depth;
    c.backbone.fuse_type = "none".into();
    c
}

/// RGB only (ARCHITECTURE.md §11): the depth-only network's `build_resnet_fpn_backbone` on the
/// BGR image with detectron2's BGR mean, INPUT.DEPTH False. The authors distribute weights for it
/// but no config; this is what their code builds for INPUT.DEPTH False.
pub fn rgb() -> UoaisConfig {
    let mut c = depth();
    c.backbone.kind = BackboneKind::Rgb;
    c.input.depth = false;
    c.input.depth_only = false;
    c.input.pixel_mean = vec![103.530, 116.280, 123.675];
    c.input.pixel_std = vec![1.0; 3];
    c
}

/// The paper's Amodal Mask R-CNN baseline as the official switches express it (ARCHITECTURE.md
/// §10): independent visible and amodal mask heads on RGB-D (no hierarchical guidance, no
/// multi-level coding, no occlusion head); an instance is occluded when its visible mask covers
/// at most 95 % of its amodal mask (§9).
pub fn amodal_mrcnn() -> UoaisConfig {
    let mut c = rgbd();
    c.hom.hierarchical = false;
    c.hom.multi_level_coding = false;
    c.hom.occ_cls_at_mask = false;
    c.hom.prediction_order = vec![HeadKind::Visible, HeadKind::Amodal];
    c
}

/// The paper's ORCNN baseline (spec §10): [`amodal_mrcnn`] trained with CROSS_CHECK's
/// occlusion-mask loss on amodal − ReLU(visible) logits; occlusion by the area ratio.
pub fn orcnn() -> UoaisConfig {
    let mut c = amodal_mrcnn();
    c.hom.cross_check = true;
    c
}

/// The paper's ASN-like baseline (spec §10: OCC_CLS_AT_BOX + MULTI_LEVEL_CODING, no HOM):
/// independent visible and amodal mask heads fed F_B, whose deconv reads concat[G1, G1_occ] of
/// the box head and a second, occlusion box head; occlusion is classified per proposal at box
/// level (`roi_heads.occ_cls_box_head`, `roi_heads.occ_cls_box_predictor`).
pub fn asn() -> UoaisConfig {
    let mut c = amodal_mrcnn();
    c.hom.multi_level_coding = true;
    c.hom.occ_cls_at_box = true;
    c
}

/// The reduced widths of the golden fixtures (golden/README.md "The reduced-width config").
fn narrow(mut c: UoaisConfig) -> UoaisConfig {
    c.backbone.resnet.width_per_group = 8;
    c.backbone.resnet.res2_out_channels = 32;
    c.backbone.resnet.stem_out_channels = 16;
    c.backbone.fpn_out_channels = 32;
    c.box_head.conv_dim = 32;
    c.box_head.fc_dim = 64;
    c.mask_head.conv_dim = 32;
    c.roi_heads.score_thresh_test = 0.0;
    c.roi_heads.detections_per_image = 20;
    c.solver.max_iter = 2;
    c
}

/// `tests/fixtures/tiny_rgbd/config.yaml` (model-relevant keys).
pub fn tiny_rgbd() -> UoaisConfig {
    narrow(rgbd())
}

/// `tests/fixtures/tiny_depth/config.yaml` (model-relevant keys).
pub fn tiny_depth() -> UoaisConfig {
    narrow(depth())
}

/// Preset names [`by_name`] knows; each also as `tiny_<name>` at the fixtures' reduced widths.
pub const PRESETS: [&str; 6] = ["rgbd", "depth", "rgb", "amodal_mrcnn", "orcnn", "asn"];

/// A preset by name: one of [`PRESETS`], or `tiny_` + one of them.
pub fn by_name(name: &str) -> Option<UoaisConfig> {
    let full = |n: &str| match n {
        "rgbd" => Some(rgbd()),
        "depth" => Some(depth()),
        "rgb" => Some(rgb()),
        "amodal_mrcnn" => Some(amodal_mrcnn()),
        "orcnn" => Some(orcnn()),
        "asn" => Some(asn()),
        _ => None,
    };
    match name.strip_prefix("tiny_") {
        Some(base) => full(base).map(narrow),
        None => full(name),
    }
}
