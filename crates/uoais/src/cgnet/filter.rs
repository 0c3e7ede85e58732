//! The foreground filter the official scripts apply with `--use-cgnet`: CG-Net loaded once,
//! its mask at the results' size, and the demo scripts' instance filter.

use super::mask::{foreground_mask, keep_instance, OverlapRule};
use super::net::CgNet;
use crate::checkpoint::{self, StrictLoader};
use crate::preprocess::resize::resize_nearest_u8;
use crate::preprocess::{ImageU8, ModelInput};
use crate::structures::{AmodalInstances, BitMask};
use anyhow::{Context, Result};
use candle_core::Device;
use std::path::Path;

/// CG-Net foreground segmentation, loaded once.
pub struct Foreground {
    net: CgNet,
    device: Device,
}

impl Foreground {
    pub fn load(path: &Path, device: &Device) -> Result<Foreground> {
        let what = || format!("cannot load CG-Net weights from {}", path.display());
        let state = checkpoint::load_state_dict(path).with_context(what)?;
        let net = StrictLoader::new(&state)
            .checkpoint(path.display().to_string())
            .ignore_unexpected(|k| k.ends_with("num_batches_tracked"))
            .build(device, CgNet::load)
            .with_context(what)?;
        Ok(Foreground { net, device: device.clone() })
    }

    /// The 0/1 foreground of `input` (computed at the network size, spec §12.3), resized
    /// nearest-neighbour to `hw` = (H, W) when the results live at another size.
    pub fn mask(&self, input: &ModelInput, hw: (usize, usize)) -> Result<ImageU8> {
        let fg = foreground_mask(&self.net, input, &self.device).context("CG-Net foreground segmentation failed")?;
        Ok(resize_nearest_u8(&fg, hw.1, hw.0)?)
    }

    pub fn mask_bits(&self, input: &ModelInput, hw: (usize, usize)) -> Result<BitMask> {
        let m = self.mask(input, hw)?;
        Ok(BitMask::from_bytes(&m.data, m.height, m.width)?)
    }

    /// The demo scripts' filter (`run_on_OSD.py --use-cgnet`): removes the instances whose
    /// visible mask lies less than half on the foreground. Returns how many were removed.
    pub fn filter_demo(&self, inst: &mut AmodalInstances, input: &ModelInput) -> Result<usize> {
        let fg = self.mask(input, inst.image_size)?;
        let keep: Vec<bool> =
            inst.visible_masks.iter().map(|m| keep_instance(&m.to_bytes(), &fg.data, OverlapRule::RemoveBelowHalf)).collect();
        let before = inst.len();
        inst.retain(|i| keep[i]);
        Ok(before - inst.len())
    }
}
