//! ROI heads (`ORCNNROIHeads`): the box branch and the hierarchical occlusion model (HOM).

pub mod amodal_mask_head;
pub mod box_head;
pub mod box_occlusion;
pub mod box_predictor;
pub mod fast_rcnn;
pub mod guidance;
pub mod head_layers;
pub mod head_output;
pub mod hom;
pub mod mask_head;
pub mod mlc;
pub mod occlusion_head;
pub mod trunk;
pub mod visible_mask_head;
