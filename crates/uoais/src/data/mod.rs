//! Dataset readers: UOAIS-Sim (training), OSD / OSD-Amodal, OCID, WISDOM (evaluation), and the
//! file formats they share (single-channel label / mask PNGs, COCO ground truth and results).

pub mod coco;
pub mod ground_truth;
pub mod ocid;
pub mod osd;
pub mod png;
pub mod uoais_sim;
pub mod wisdom;
