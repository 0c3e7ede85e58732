//! Input preprocessing exactly as the official inference scripts do it (spec §2): image and depth
//! reading with input validation, depth normalisation, OpenCV-exact resizing and Telea hole
//! filling, and the normalised, padded network input tensor.

pub mod depth;
pub mod image;
pub mod inpaint;
pub mod input;
pub mod io;
pub mod npy;
pub mod plausibility;
pub mod resize;

pub use image::{DepthImage, ImageU8, RgbImage, ShapeError};
pub use input::{prepare, prepare_with, InputLayout, InputSpec, ModelInput};
pub use io::{check_pair, decode_depth_with, decode_rgb, depth_from_values, read_depth, read_depth_with, read_rgb, DepthOptions, DepthScale, InputError};
pub use plausibility::{DepthProblem, DepthStats};
