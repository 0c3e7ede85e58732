//! Late fusion of the RGB-D backbone (adet `rgbdfpn.py`, FUSE_TYPE "conv"): per level,
//! F_k = Conv1×1_{2C_k→C_k, with bias}(cat[rgb_k, depth_k]), RGB first.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use crate::ops::conv::{Conv2d, ConvDims, ConvPolicy, ConvSpec, TrainingSums};
use crate::util::trace::Trace;

#[derive(Debug, Clone)]
pub struct FusionLayers {
    layers: Vec<Conv2d>,
}

impl FusionLayers {
    /// `vb` scoped at `backbone.fusion_layers`; `channels` = C_2..C_5.
    pub fn load(vb: VarBuilder, channels: &[usize], policy: ConvPolicy) -> Result<Self> {
        let spec = ConvSpec::new(1, 0).with_training_sums(TrainingSums::F64);
        let layers = channels
            .iter()
            .enumerate()
            .map(|(i, &c)| Conv2d::load(&vb.pp(format!("fusion_layer_{}", i + 2)), ConvDims::new(2 * c, c, 1), spec, true, policy))
            .collect::<Result<Vec<_>>>()?;
        Ok(FusionLayers { layers })
    }

    /// Fused res2..res5, recording `backbone.fused.res{k}`.
    pub fn forward(&self, rgb: &[Tensor], depth: &[Tensor], trace: &mut Trace) -> Result<Vec<Tensor>> {
        if rgb.len() != self.layers.len() || depth.len() != self.layers.len() {
            candle_core::bail!(
                "fusion: {} layers but {} RGB and {} depth feature maps",
                self.layers.len(),
                rgb.len(),
                depth.len()
            );
        }
        let mut out = Vec::with_capacity(self.layers.len());
        for (i, layer) in self.layers.iter().enumerate() {
            let f = layer.forward(&Tensor::cat(&[&rgb[i], &depth[i]], 1)?)?;
            trace.record(&format!("backbone.fused.res{}", i + 2), &f);
            out.push(f);
        }
        Ok(out)
    }
}
