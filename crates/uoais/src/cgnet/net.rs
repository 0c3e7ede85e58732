//! `Context_Guided_Network(classes=2, in_channel=4)` with M = 3, N = 21 (spec §12.2).

use super::layers::{input_injection, BnPRelu, CgBlock, CgDown, ConvBnPRelu};
use crate::ops::conv::{Conv2d, ConvDims, ConvPolicy, ConvSpec};
use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

pub const CGNET_IN_CHANNELS: usize = 4;
pub const CGNET_CLASSES: usize = 2;
const M: usize = 3;
const N: usize = 21;

#[derive(Debug, Clone)]
pub struct CgNet {
    level1: [ConvBnPRelu; 3],
    b1: BnPRelu,
    level2_0: CgDown,
    level2: Vec<CgBlock>,
    bn_prelu_2: BnPRelu,
    level3_0: CgDown,
    level3: Vec<CgBlock>,
    bn_prelu_3: BnPRelu,
    classifier: Conv2d,
}

impl CgNet {
    /// Builds the network from a VarBuilder at the state-dict root (`level1_0.conv.weight`, …),
    /// with the default conv policy.
    pub fn load(vb: VarBuilder) -> Result<Self> {
        Self::load_with(vb, ConvPolicy::default())
    }

    pub fn load_with(vb: VarBuilder, policy: ConvPolicy) -> Result<Self> {
        let c = CGNET_IN_CHANNELS;
        Ok(CgNet {
            level1: [
                ConvBnPRelu::load(vb.pp("level1_0"), c, 32, 3, 2, policy)?,
                ConvBnPRelu::load(vb.pp("level1_1"), 32, 32, 3, 1, policy)?,
                ConvBnPRelu::load(vb.pp("level1_2"), 32, 32, 3, 1, policy)?,
            ],
            b1: BnPRelu::load(vb.pp("b1"), 32 + c)?,
            level2_0: CgDown::load(vb.pp("level2_0"), 32 + c, 64, 2, 8, policy)?,
            level2: (0..M - 1).map(|i| CgBlock::load(vb.pp("level2").pp(i), 64, 2, 8, policy)).collect::<Result<_>>()?,
            bn_prelu_2: BnPRelu::load(vb.pp("bn_prelu_2"), 128 + c)?,
            level3_0: CgDown::load(vb.pp("level3_0"), 128 + c, 128, 4, 16, policy)?,
            level3: (0..N - 1).map(|i| CgBlock::load(vb.pp("level3").pp(i), 128, 4, 16, policy)).collect::<Result<_>>()?,
            bn_prelu_3: BnPRelu::load(vb.pp("bn_prelu_3"), 256)?,
            classifier: Conv2d::load(&vb.pp("classifier").pp("0").pp("conv"), ConvDims::new(256, CGNET_CLASSES, 1), ConvSpec::new(1, 0), false, policy)?,
        })
    }
}

impl Module for CgNet {
    /// (B, 4, H, W) → logits (B, 2, H, W), bilinearly upsampled (align_corners = False).
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (_, _, h, w) = x.dims4()?;
        let mut o0 = x.clone();
        for layer in &self.level1 {
            o0 = layer.forward(&o0)?;
        }
        let inp1 = input_injection(x, 1)?;
        let inp2 = input_injection(x, 2)?;
        let o0_cat = self.b1.forward(&Tensor::cat(&[&o0, &inp1], 1)?)?;
        let o1_0 = self.level2_0.forward(&o0_cat)?;
        let mut o1 = o1_0.clone();
        for block in &self.level2 {
            o1 = block.forward(&o1)?;
        }
        let o1_cat = self.bn_prelu_2.forward(&Tensor::cat(&[&o1, &o1_0, &inp2], 1)?)?;
        let o2_0 = self.level3_0.forward(&o1_cat)?;
        let mut o2 = o2_0.clone();
        for block in &self.level3 {
            o2 = block.forward(&o2)?;
        }
        let o2_cat = self.bn_prelu_3.forward(&Tensor::cat(&[&o2_0, &o2], 1)?)?;
        self.classifier.forward(&o2_cat)?.upsample_bilinear2d(h, w, false)
    }
}
