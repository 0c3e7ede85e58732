# Reduced-width UOAIS-Net (the golden fixtures' widths) at 320x240, sized so a CPU can train it
# in about an hour. Everything not named here is the official RGB-D config.
INPUT:
  IMG_SIZE: [320, 240]
MODEL:
  BACKBONE:
    NAME: build_resnet_rgbd_latefusion_fpn_backbone
    # No ImageNet weights: train the RGB stem and res2 too.
    FREEZE_AT: 0
  RESNETS:
    WIDTH_PER_GROUP: 8
    RES2_OUT_CHANNELS: 32
    STEM_OUT_CHANNELS: 16
  FPN:
    OUT_CHANNELS: 32
  ROI_BOX_HEAD:
    CONV_DIM: 32
    FC_DIM: 64
  ROI_MASK_HEAD:
    CONV_DIM: 32
  RPN:
    POST_NMS_TOPK_TRAIN: 500
  ROI_HEADS:
    BATCH_SIZE_PER_IMAGE: 128
SOLVER:
  IMS_PER_BATCH: 2
  BASE_LR: 0.0025
  WARMUP_ITERS: 100
  STEPS: [650]
  MAX_ITER: 1150
  CHECKPOINT_PERIOD: 100
