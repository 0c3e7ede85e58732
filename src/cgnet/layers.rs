//! CG-Net building blocks (foreground_segmentation/model.py), eval mode, loaded at the PyTorch
//! module names: `conv`, `bn.{weight,bias,running_mean,running_var}`, `act.weight`, …

use candle_core::{Module, Result, Tensor, D};
use candle_nn::VarBuilder;

const BN_EPS: f64 = 1e-3;

/// Bias-free k×k convolution (`nn.Conv2d(..., bias=False)`), optionally depth-wise / dilated.
#[derive(Debug, Clone)]
pub struct Conv {
    weight: Tensor,
    padding: usize,
    stride: usize,
    dilation: usize,
    groups: usize,
}

impl Conv {
    /// `conv` in `vb`, weight [out, in/groups, k, k].
    pub fn load(vb: VarBuilder, c_in: usize, c_out: usize, k: usize, stride: usize, dilation: usize, groups: usize) -> Result<Self> {
        let weight = vb.get((c_out, c_in / groups, k, k), "weight")?;
        Ok(Conv { weight, padding: (k - 1) / 2 * dilation, stride, dilation, groups })
    }
}

impl Module for Conv {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (_, c, _, _) = x.dims4()?;
        // candle runs grouped convolutions one group at a time; a direct loop is much faster
        // for the 3×3 depth-wise layers on the CPU.
        if self.groups == c && self.groups > 1 && self.stride == 1 && self.weight.dims4()? == (c, 1, 3, 3) && x.device().is_cpu() {
            return depthwise3x3_cpu(x, &self.weight, self.dilation);
        }
        x.conv2d(&self.weight, self.padding, self.stride, self.dilation, self.groups)
    }
}

/// Depth-wise 3×3 convolution, stride 1, zero padding = dilation (same output size).
fn depthwise3x3_cpu(x: &Tensor, weight: &Tensor, dilation: usize) -> Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    let xs = x.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
    let ws = weight.to_dtype(candle_core::DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
    let d = dilation as isize;
    let mut out = vec![0f32; xs.len()];
    for (plane_idx, (src, dst)) in xs.chunks_exact(h * w).zip(out.chunks_exact_mut(h * w)).enumerate() {
        let k = &ws[(plane_idx % c) * 9..(plane_idx % c) * 9 + 9];
        for y in 0..h as isize {
            for ky in 0..3isize {
                let sy = y + (ky - 1) * d;
                if sy < 0 || sy >= h as isize {
                    continue;
                }
                let srow = &src[sy as usize * w..(sy as usize + 1) * w];
                let drow = &mut dst[y as usize * w..(y as usize + 1) * w];
                for kx in 0..3isize {
                    let wk = k[(ky * 3 + kx) as usize];
                    let off = (kx - 1) * d;
                    let x0 = (-off).max(0) as usize;
                    let x1 = (w as isize - off.max(0)).max(0) as usize;
                    for xx in x0..x1 {
                        drow[xx] += wk * srow[(xx as isize + off) as usize];
                    }
                }
            }
        }
    }
    Tensor::from_vec(out, (b, c, h, w), x.device())
}

/// Eval-mode BatchNorm folded to x·a + b with a = w/√(var+eps), b = bias − mean·a (what
/// PyTorch's CPU inference kernel computes).
#[derive(Debug, Clone)]
pub struct BatchNorm {
    scale: Tensor,
    shift: Tensor,
}

impl BatchNorm {
    pub fn load(vb: VarBuilder, c: usize) -> Result<Self> {
        let w = vb.get(c, "weight")?;
        let b = vb.get(c, "bias")?;
        let mean = vb.get(c, "running_mean")?;
        let var = vb.get(c, "running_var")?;
        let scale = w.div(&(var + BN_EPS)?.sqrt()?)?;
        let shift = b.sub(&mean.mul(&scale)?)?;
        Ok(BatchNorm { scale: scale.reshape((1, c, 1, 1))?, shift: shift.reshape((1, c, 1, 1))? })
    }
}

impl Module for BatchNorm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        x.broadcast_mul(&self.scale)?.broadcast_add(&self.shift)
    }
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
    bn: BatchNorm,
    act: PRelu,
}

impl BnPRelu {
    pub fn load(vb: VarBuilder, c: usize) -> Result<Self> {
        Ok(BnPRelu { bn: BatchNorm::load(vb.pp("bn"), c)?, act: PRelu::load(vb.pp("act"), c)? })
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
    conv: Conv,
    bn_act: BnPRelu,
}

impl ConvBnPRelu {
    pub fn load(vb: VarBuilder, c_in: usize, c_out: usize, k: usize, stride: usize) -> Result<Self> {
        Ok(ConvBnPRelu {
            conv: Conv::load(vb.pp("conv"), c_in, c_out, k, stride, 1, 1)?,
            bn_act: BnPRelu { bn: BatchNorm::load(vb.pp("bn"), c_out)?, act: PRelu::load(vb.pp("act"), c_out)? },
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
    f_loc: Conv,
    f_sur: Conv,
}

impl JointFeatures {
    fn load(vb: &VarBuilder, c: usize, dilation: usize) -> Result<Self> {
        Ok(JointFeatures {
            f_loc: Conv::load(vb.pp("F_loc").pp("conv"), c, c, 3, 1, 1, c)?,
            f_sur: Conv::load(vb.pp("F_sur").pp("conv"), c, c, 3, 1, dilation, c)?,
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
    reduce: Conv,
    f_glo: GlobalContext,
}

impl CgDown {
    pub fn load(vb: VarBuilder, c_in: usize, c_out: usize, dilation: usize, reduction: usize) -> Result<Self> {
        Ok(CgDown {
            conv1x1: ConvBnPRelu::load(vb.pp("conv1x1"), c_in, c_out, 3, 2)?,
            joint: JointFeatures::load(&vb, c_out, dilation)?,
            bn_act: BnPRelu { bn: BatchNorm::load(vb.pp("bn"), 2 * c_out)?, act: PRelu::load(vb.pp("act"), 2 * c_out)? },
            reduce: Conv::load(vb.pp("reduce").pp("conv"), 2 * c_out, c_out, 1, 1, 1, 1)?,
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
    pub fn load(vb: VarBuilder, c: usize, dilation: usize, reduction: usize) -> Result<Self> {
        let n = c / 2;
        Ok(CgBlock {
            conv1x1: ConvBnPRelu::load(vb.pp("conv1x1"), c, n, 1, 1)?,
            joint: JointFeatures::load(&vb, n, dilation)?,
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
