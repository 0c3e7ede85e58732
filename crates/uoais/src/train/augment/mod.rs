//! The official training augmentations (TRAINING.md §2.5, §3).

pub mod colour;
pub mod geometry;
pub mod perlin;
pub mod resize;
