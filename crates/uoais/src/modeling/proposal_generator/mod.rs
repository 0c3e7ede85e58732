//! Region proposal network (detectron2 `RPN` + `StandardRPNHead`).

pub mod find_top_proposals;
pub mod layout;
pub mod proposals;
pub mod rpn;
pub mod rpn_head;

pub use find_top_proposals::find_top_rpn_proposals;
pub use proposals::Proposals;
