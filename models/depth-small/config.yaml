# uoais-rs's own default model: a depth-only UOAIS-Net (same heads, HOM order and outputs as the
# official R50_depth_mlc_occatmask_hom_concat config) at reduced widths and 320x240 input, sized
# so that two CPU cores can train it and run it in well under a second per frame.
# Everything not named here is the official depth-only config. Training data, seeds and results:
# docs/models/README.md.
INPUT:
  IMG_SIZE: [320, 240]
  DEPTH_ONLY: true
MODEL:
  BACKBONE:
    NAME: build_resnet_fpn_backbone
    # No ImageNet weights for depth: train everything, nothing frozen.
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
  # The official 0.02 for 16 images, scaled linearly to 2.
  BASE_LR: 0.0025
  WARMUP_ITERS: 200
  # Shortened from [15000, 18000] / 20000 (same proportions: 75 % and 90 %) at iteration 3500:
  # two CPU cores give a few thousand iterations per day, and a finished schedule at 9000 beats
  # an unfinished one at 20000. The LR is constant until the first step in both schedules, so
  # iterations before 6750 are the same either way (docs/models/README.md, stage 3).
  STEPS: [6750, 8100]
  MAX_ITER: 9000
  CHECKPOINT_PERIOD: 250
SEED: 14
