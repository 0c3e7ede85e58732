//! Synthetic amodal RGB-D scenes (`uoais synth`): a pure-Rust scene generator and software
//! rasteriser that writes UOAIS-Sim (and OSD-style) datasets with exact amodal ground truth.
//!
//! Flow: [`generate::random_scene`] drops primitives / user meshes onto a table or into a bin
//! ([`placement`]), [`generate::random_camera`] picks a viewpoint, [`render::render`] produces
//! exact depth, an id map and a shaded colour image, [`annotate`] derives visible masks from the
//! id map and amodal masks from each object rendered alone, [`sensor`] adds depth artefacts to a
//! copy, [`occlusion_order`] records who hides which pixels of whom, and [`writer_uoais`] / [`writer_osd`] write the files.

pub mod annotate;
pub mod camera;
pub mod dataset;
pub mod generate;
pub mod mask_rle;
pub mod material;
pub mod math;
pub mod mesh;
pub mod mesh_io;
pub mod occlusion_order;
pub mod placement;
pub mod png_out;
pub mod preview;
pub mod primitives;
pub mod raster;
pub mod render;
pub mod scene;
pub mod sensor;
pub mod shadow;
pub mod shapes;
pub mod writer_osd;
pub mod writer_uoais;

pub use dataset::{write_dataset, DatasetOptions, DatasetSummary, Layout};
pub use generate::{generate, image_seed, SceneChoice, SynthConfig, SynthSample};
