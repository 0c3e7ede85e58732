//! CG-Net input (spec §12.1): colour and inpainted depth at 640×480 → 320×240 (OpenCV
//! INTER_LINEAR, i.e. the 2×2 area path), colour standardised with the ImageNet statistics in
//! BGR storage order, depth channel 0 / 255 → (1, 4, 240, 320).

use crate::preprocess::resize::resize_bilinear_u8;
use crate::preprocess::ImageU8;
use anyhow::{bail, Result};
use candle_core::{Device, Tensor};

/// The size the official scripts feed CG-Net, (width, height).
pub const CGNET_INPUT_SIZE: (usize, usize) = (320, 240);

/// `utils.standardize_image` statistics, applied to channels 0, 1, 2 of the BGR array as stored.
const MEAN: [f64; 3] = [0.485, 0.456, 0.406];
const STD: [f64; 3] = [0.229, 0.224, 0.225];

/// Builds the (1, 4, 240, 320) float input from the network-size BGR image and depth image.
pub fn cgnet_input(bgr: &ImageU8, depth3: &ImageU8, device: &Device) -> Result<Tensor> {
    if bgr.channels != 3 || depth3.channels != 3 {
        bail!("CG-Net input needs 3-channel colour and depth, got {} and {}", bgr.channels, depth3.channels);
    }
    let (w, h) = CGNET_INPUT_SIZE;
    let colour = resize_bilinear_u8(bgr, w, h)?;
    let depth = resize_bilinear_u8(depth3, w, h)?;
    let plane = w * h;
    let mut data = vec![0f32; 4 * plane];
    for px in 0..plane {
        for c in 0..3 {
            // NumPy: uint8 / 255. is float64; the result is stored into a float32 array.
            data[c * plane + px] = ((colour.data[px * 3 + c] as f64 / 255.0 - MEAN[c]) / STD[c]) as f32;
        }
        // torch: uint8 → float32, then / 255 in float32.
        data[3 * plane + px] = depth.data[px * 3] as f32 / 255.0f32;
    }
    Ok(Tensor::from_vec(data, (1, 4, h, w), device)?)
}
