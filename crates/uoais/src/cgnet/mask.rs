//! Foreground mask and the instance filter of spec §12.3.

use super::input::cgnet_input;
use super::net::CgNet;
use crate::preprocess::resize::resize_nearest_u8;
use crate::preprocess::{ImageU8, ModelInput};
use anyhow::{bail, Context, Result};
use candle_core::{DType, Device, Module, Tensor};

/// Per-pixel argmax over the 2 logit channels of (1, 2, H, W): 1 = foreground; ties give 0 (the
/// first maximum, as NumPy's argmax).
pub fn argmax_mask(logits: &Tensor) -> Result<ImageU8> {
    let (b, c, h, w) = logits.dims4()?;
    if b != 1 || c != 2 {
        bail!("CG-Net logits must be (1, 2, H, W), got {:?}", logits.dims());
    }
    let v = logits.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
    let (bg, fg) = v.split_at(h * w);
    let data = bg.iter().zip(fg).map(|(b, f)| (f > b) as u8).collect();
    Ok(ImageU8::new(h, w, 1, data)?)
}

/// The foreground mask (model-input size, 0/1) the official scripts compute: CG-Net on the
/// 320×240 input, argmax, nearest resize back to the network input size.
pub fn foreground_mask(net: &CgNet, input: &ModelInput, device: &Device) -> Result<ImageU8> {
    let bgr = input.bgr.as_ref().context("CG-Net needs the colour image")?;
    let depth = input.depth.as_ref().context("CG-Net needs the depth image")?;
    let x = cgnet_input(bgr, depth, device)?;
    let logits = net.forward(&x)?;
    let small = argmax_mask(&logits)?;
    Ok(resize_nearest_u8(&small, input.width, input.height)?)
}

/// Which script's rule decides (spec §12.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverlapRule {
    /// Demo scripts and ROS node (visible masks): remove if overlap < 0.5; an empty mask
    /// (0/0 = NaN) is kept.
    RemoveBelowHalf,
    /// Evaluation (visible masks for OSD/OCID, amodal for the OSD amodal metric): keep if
    /// overlap ≥ 0.5; an empty mask is dropped.
    KeepAtLeastHalf,
}

/// Whether an instance survives: overlap = Σ(mask ∧ fg) / Σ(mask), non-zero = set. Computed in
/// integers (overlap < 0.5 ⇔ 2·Σ(mask ∧ fg) < Σ(mask)), which is exact.
pub fn keep_instance(mask: &[u8], fg: &[u8], rule: OverlapRule) -> bool {
    let (mut inter, mut area) = (0u64, 0u64);
    for (&m, &f) in mask.iter().zip(fg) {
        if m != 0 {
            area += 1;
            inter += (f != 0) as u64;
        }
    }
    match rule {
        OverlapRule::RemoveBelowHalf => area == 0 || 2 * inter >= area,
        OverlapRule::KeepAtLeastHalf => area > 0 && 2 * inter >= area,
    }
}

/// Indices of the instances kept, in order. Every mask must have the foreground's size.
pub fn filter_instances<M: AsRef<[u8]>>(masks: &[M], fg: &[u8], rule: OverlapRule) -> Result<Vec<usize>> {
    let mut kept = Vec::with_capacity(masks.len());
    for (i, m) in masks.iter().enumerate() {
        let m = m.as_ref();
        if m.len() != fg.len() {
            bail!("instance mask {i} has {} pixels, the foreground mask {}", m.len(), fg.len());
        }
        if keep_instance(m, fg, rule) {
            kept.push(i);
        }
    }
    Ok(kept)
}
