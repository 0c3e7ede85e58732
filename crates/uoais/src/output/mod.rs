//! Writing results: the saved-predictions format (per-image JSON with COCO RLE masks, read back
//! by the evaluation), and the visualisation PNG.

pub mod json;
pub mod legend;
pub mod predictions;
pub mod visualize;

pub use json::{from_instances, read_json, to_instances, write_json};
pub use visualize::{draw_occlusion_graph, draw_plan, encode_png, original_panels, overlay_occlusion_graph, render, write_png, write_png_image, write_png_with_graph};
