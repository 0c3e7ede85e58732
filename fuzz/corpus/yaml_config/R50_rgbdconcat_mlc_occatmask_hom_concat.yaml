# The official RGB-D UOAIS-Net settings (spec ARCHITECTURE.md §1, TRAINING.md), written
# official-style over the base above.
_BASE_: "Base-RCNN-FPN.yaml"
MODEL:
  WEIGHTS: "detectron2://ImageNetPretrained/MSRA/R-50.pkl"
  BACKBONE:
    NAME: "build_resnet_rgbd_latefusion_fpn_backbone"
  RGBD_FUSION: "late"
  FUSE_TYPE: "conv"
  PIXEL_MEAN: [103.530, 116.280, 123.675, 127.5, 127.5, 127.5]
  PIXEL_STD: [1, 1, 1, 1, 1, 1]
  RESNETS:
    DEPTH: 50
  ANCHOR_GENERATOR:
    SIZES: [[16], [32], [64], [128], [256]]
  ROI_HEADS:
    NAME: "ORCNNROIHeads"
    NUM_CLASSES: 1
  ROI_BOX_HEAD:
    NAME: "MLCFastRCNNConvFCHead"
    NUM_FC: 0
    NUM_CONV: 4
    CLS_AGNOSTIC_BBOX_REG: True
  ROI_MASK_HEAD:
    NAME: "AmodalMaskRCNNConvUpsampleHead"
  ROI_VISIBLE_MASK_HEAD:
    NAME: "VisibleMaskRCNNConvUpsampleHead"
    NUM_CONV: 4
    POOLER_RESOLUTION: 14
  MASK_ON: True
  OCC_CLS_AT_BOX: False
  MULTI_LEVEL_CODING: True
  OCC_CLS_AT_MASK: True
  HIERARCHCIAL_OCCLUSION_MODELING: True
  PREDICTION_ORDER: ["V", "A", "O"]
  GUIDANCE_TYPE: "concat"
SOLVER:
  IMS_PER_BATCH: 2
  BASE_LR: 0.00125
  WARMUP_ITERS: 5000
  CHECKPOINT_PERIOD: 50000
  CLIP_GRADIENTS:
    ENABLED: True
DATASETS:
  TRAIN: ("uoais_sim_train_amodal",)
  TEST: ("uoais_sim_val_amodal",)
TEST:
  EVAL_PERIOD: 90000
  EVAL_TARGET: ["amodal_visible"]
INPUT:
  MASK_FORMAT: "rle"
  IMG_SIZE: (640, 480)
  COLOR_AUGMENTATION: True
  PERLIN_DISTORTION: True
  CROP_RATIO: 0.5
  AMODAL: True
  DEPTH: True
  DEPTH_RANGE: [2500, 15000]
OUTPUT_DIR: "output/R50_rgbdconcat_mlc_occatmask_hom_concat"
SEED: 7
