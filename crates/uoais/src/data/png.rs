//! Reading the single-channel PNGs of the evaluation datasets (label images and binary masks).

use crate::structures::bin_mask::{BinMask, LabelMap};
use anyhow::{bail, Context, Result};
use image::DynamicImage;
use std::path::Path;

/// Reads an 8- or 16-bit single-channel label image (pixel value = object id).
pub fn read_label_png(path: &Path) -> Result<LabelMap> {
    let img = image::open(path).with_context(|| format!("cannot read label image {}", path.display()))?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    let labels: Vec<u32> = match img {
        DynamicImage::ImageLuma8(b) => b.into_raw().into_iter().map(u32::from).collect(),
        DynamicImage::ImageLuma16(b) => b.into_raw().into_iter().map(u32::from).collect(),
        // Palette PNGs are expanded to colour by the decoder; a grey palette (every pixel
        // R = G = B) reads as its grey values, as imageio reads it.
        DynamicImage::ImageRgb8(b) if b.pixels().all(|p| p[0] == p[1] && p[1] == p[2]) => b.pixels().map(|p| u32::from(p[0])).collect(),
        DynamicImage::ImageRgba8(b) if b.pixels().all(|p| p[0] == p[1] && p[1] == p[2]) => b.pixels().map(|p| u32::from(p[0])).collect(),
        other => bail!(
            "label image {} must be single-channel 8- or 16-bit, found {:?}",
            path.display(),
            other.color()
        ),
    };
    Ok(LabelMap { height, width, labels })
}

/// Reads a binary mask: any non-zero pixel is foreground. Grey, grey+alpha (the grey channel),
/// and colour images (any channel non-zero) are accepted.
pub fn read_mask_png(path: &Path) -> Result<BinMask> {
    let img = image::open(path).with_context(|| format!("cannot read mask image {}", path.display()))?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    let full: Vec<u8> = match img {
        DynamicImage::ImageLuma8(b) => b.into_raw(),
        DynamicImage::ImageLuma16(b) => b.into_raw().into_iter().map(|v| (v != 0) as u8).collect(),
        DynamicImage::ImageLumaA8(b) => b.into_raw().chunks(2).map(|c| c[0]).collect(),
        other => other.to_rgb8().into_raw().chunks(3).map(|c| (c[0] | c[1] | c[2] != 0) as u8).collect(),
    };
    Ok(BinMask::from_full(&full, height, width))
}

/// Reads a mask and checks that it is `height × width`.
pub fn read_mask_sized(path: &Path, height: usize, width: usize) -> Result<BinMask> {
    let m = read_mask_png(path)?;
    check_size(path, m.height, m.width, height, width)?;
    Ok(m)
}

/// Reads a label image and checks that it is `height × width`.
pub fn read_label_sized(path: &Path, height: usize, width: usize) -> Result<LabelMap> {
    let m = read_label_png(path)?;
    check_size(path, m.height, m.width, height, width)?;
    Ok(m)
}

pub fn check_size(path: &Path, h: usize, w: usize, height: usize, width: usize) -> Result<()> {
    if (h, w) != (height, width) {
        bail!("{} is {}x{} (WxH) but the image is {}x{}: annotation sizes must match", path.display(), w, h, width, height);
    }
    Ok(())
}
