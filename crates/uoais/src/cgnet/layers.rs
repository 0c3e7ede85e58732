//! CG-Net building blocks (foreground_segmentation/model.py), eval mode, loaded at the PyTorch
//! module names: `conv`, `bn.{weight,bias,running_mean,running_var}`, `act.weight`, …

use crate::ops::conv::{Conv2d, ConvDims, ConvPolicy, ConvSpec};
use crate::ops::frozen_bn::FrozenBatchNorm;
use candle_core::{Module, Result, Tensor, D};
use candle_nn::VarBuilder;

const BN_EPS: f64 = 1e-3;

/// Bias-free k×k convolution (`nn.Conv2d(..., bias=False)`), optionally depth-wise / dilated,
/// padding (k − 1) / 2 · dilation; `conv` in `vb`, weight [out, in/groups, k, k].
#[allow(clippy::too_many_arguments)]
fn load_conv(vb: VarBuilder, c_in: usize, c_out: usize, k: usize, stride: usize, dilation: usize, groups: usize, policy: ConvPolicy) -> Result<Conv2d> {
    let spec = ConvSpec::new(stride, (k - 1) / 2 * dilation).with_dilation(dilation).with_groups(groups);
    Conv2d::load(&vb, ConvDims::new(c_in, c_out, k), spec, false, policy)
}

/// Eval-mode BatchNorm: the buffers never change, so it is a FrozenBN with PyTorch's
/// `BatchNorm2d` default eps as the model sets it (1e-3).
fn load_bn(vb: VarBuilder, c: usize) -> Result<FrozenBatchNorm> {
    FrozenBatchNorm::load_with_eps(vb, c, BN_EPS)
}

/// PReLU with one slope per channel: x if x > 0 else a·x.
#[derive(Debug, Clone)]
pub struct PRelu {
    slope: Tensor,
}

impl PRelu {
    pub fn load(vb: VarBuilder, c: usize) -> Result<Self> {
        Ok(PRelu { slope: vb.get(c, "weight")?.reshape((1, c, 1, 1))? })
    }
}

impl Module for PRelu {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let neg = x.minimum(0f32)?.broadcast_mul(&self.slope)?;
        x.relu()? + neg
    }
}

/// `BNPReLU`: bn → act.
#[derive(Debug, Clone)]
pub struct BnPRelu {
    bn: FrozenBatchNorm,
    act: PRelu,
}

impl BnPRelu {
    pub fn load(vb: VarBuilder, c: usize) -> Result<Self> {
        Ok(BnPRelu { bn: load_bn(vb.pp("bn"), c)?, act: PRelu::load(vb.pp("act"), c)? })
    }
}

impl Module for BnPRelu {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.act.forward(&self.bn.forward(x)?)
    }
}

/// `ConvBNPReLU(i, o, k, s)`: conv (pad (k−1)/2) → bn → act.
#[derive(Debug, Clone)]
pub struct ConvBnPRelu {
    conv: Conv2d,
    bn_act: BnPRelu,
}

impl ConvBnPRelu {
    pub fn load(vb: VarBuilder, c_in: usize, c_out: usize, k: usize, stride: usize, policy: ConvPolicy) -> Result<Self> {
        Ok(ConvBnPRelu {
            conv: load_conv(vb.pp("conv"), c_in, c_out, k, stride, 1, 1, policy)?,
            bn_act: BnPRelu { bn: load_bn(vb.pp("bn"), c_out)?, act: PRelu::load(vb.pp("act"), c_out)? },
        })
    }
}

impl Module for ConvBnPRelu {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.bn_act.forward(&self.conv.forward(x)?)
    }
}

/// `FGlo`: channel re-weighting by the global context (avg pool → fc → ReLU → fc → sigmoid).
#[derive(Debug, Clone)]
pub struct GlobalContext {
    fc1: candle_nn::Linear,
    fc2: candle_nn::Linear,
}

impl GlobalContext {
    pub fn load(vb: VarBuilder, c: usize, reduction: usize) -> Result<Self> {
        let r = c / reduction;
        let fc = vb.pp("fc");
        Ok(GlobalContext {
            fc1: candle_nn::linear(c, r, fc.pp("0"))?,
            fc2: candle_nn::linear(r, c, fc.pp("2"))?,
        })
    }
}

impl Module for GlobalContext {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, c, _, _) = x.dims4()?;
        let y = x.mean(D::Minus1)?.mean(D::Minus1)?;
        let y = self.fc1.forward(&y)?.relu()?;
        let y = candle_nn::ops::sigmoid(&self.fc2.forward(&y)?)?;
        x.broadcast_mul(&y.reshape((b, c, 1, 1))?)
    }
}

/// Local (3×3) and surrounding (dilated 3×3) depth-wise features, concatenated.
#[derive(Debug, Clone)]
struct JointFeatures {
    f_loc: Conv2d,
    f_sur: Conv2d,
}

impl JointFeatures {
    fn load(vb: &VarBuilder, c: usize, dilation: usize, policy: ConvPolicy) -> Result<Self> {
        Ok(JointFeatures {
            f_loc: load_conv(vb.pp("F_loc").pp("conv"), c, c, 3, 1, 1, c, policy)?,
            f_sur: load_conv(vb.pp("F_sur").pp("conv"), c, c, 3, 1, dilation, c, policy)?,
        })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Tensor::cat(&[self.f_loc.forward(x)?, self.f_sur.forward(x)?], 1)
    }
}

/// `ContextGuidedBlock_Down(i, o, dil, r)`: stride-2 3×3 ConvBNPReLU, joint features, BN+PReLU,
/// 1×1 reduce 2o→o, FGlo. No residual.
#[derive(Debug, Clone)]
pub struct CgDown {
    conv1x1: ConvBnPRelu,
    joint: JointFeatures,
    bn_act: BnPRelu,
    reduce: Conv2d,
    f_glo: GlobalContext,
}

impl CgDown {
    pub fn load(vb: VarBuilder, c_in: usize, c_out: usize, dilation: usize, reduction: usize, policy: ConvPolicy) -> Result<Self> {
        Ok(CgDown {
            conv1x1: ConvBnPRelu::load(vb.pp("conv1x1"), c_in, c_out, 3, 2, policy)?,
            joint: JointFeatures::load(&vb, c_out, dilation, policy)?,
            bn_act: BnPRelu { bn: load_bn(vb.pp("bn"), 2 * c_out)?, act: PRelu::load(vb.pp("act"), 2 * c_out)? },
            reduce: load_conv(vb.pp("reduce").pp("conv"), 2 * c_out, c_out, 1, 1, 1, 1, policy)?,
            f_glo: GlobalContext::load(vb.pp("F_glo"), c_out, reduction)?,
        })
    }
}

impl Module for CgDown {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let y = self.conv1x1.forward(x)?;
        let y = self.bn_act.forward(&self.joint.forward(&y)?)?;
        self.f_glo.forward(&self.reduce.forward(&y)?)
    }
}

/// `ContextGuidedBlock(c, c, dil, r)`: 1×1 ConvBNPReLU c→c/2, joint features, BNPReLU, FGlo,
/// plus the input (residual).
#[derive(Debug, Clone)]
pub struct CgBlock {
    conv1x1: ConvBnPRelu,
    joint: JointFeatures,
    bn_prelu: BnPRelu,
    f_glo: GlobalContext,
}

impl CgBlock {
    pub fn load(vb: VarBuilder, c: usize, dilation: usize, reduction: usize, policy: ConvPolicy) -> Result<Self> {
        let n = c / 2;
        Ok(CgBlock {
            conv1x1: ConvBnPRelu::load(vb.pp("conv1x1"), c, n, 1, 1, policy)?,
            joint: JointFeatures::load(&vb, n, dilation, policy)?,
            bn_prelu: BnPRelu::load(vb.pp("bn_prelu"), c)?,
            f_glo: GlobalContext::load(vb.pp("F_glo"), c, reduction)?,
        })
    }
}

impl Module for CgBlock {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let y = self.conv1x1.forward(x)?;
        let y = self.bn_prelu.forward(&self.joint.forward(&y)?)?;
        x + self.f_glo.forward(&y)?
    }
}

/// `InputInjection(k)`: k average pools 3×3 / stride 2 / pad 1 with count_include_pad (÷9).
pub fn input_injection(x: &Tensor, times: usize) -> Result<Tensor> {
    let mut y = x.clone();
    for _ in 0..times {
        y = y.pad_with_zeros(2, 1, 1)?.pad_with_zeros(3, 1, 1)?.avg_pool2d_with_stride((3, 3), (2, 2))?;
    }
    Ok(y)
}
