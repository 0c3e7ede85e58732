//! The UOAIS-Net graph, shaped after detectron2's `modeling/`: backbone → FPN → proposal
//! generator → ROI heads (box branch, then the hierarchical occlusion heads)..

pub mod anchor_generator;
pub mod backbone;
pub mod box_regression;
pub mod fpn;
pub mod poolers;
pub mod proposal_generator;
pub mod roi_heads;
pub mod uoais_net;
