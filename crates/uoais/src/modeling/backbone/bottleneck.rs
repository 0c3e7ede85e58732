//! detectron2 `BottleneckBlock` (MSRA, `STRIDE_IN_1X1`): 1×1 (stride s) → 3×3 → 1×1, each
//! conv with its FrozenBN folded in, plus a projection shortcut when the width changes.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use crate::ops::conv::{residual_relu, Conv2d, ConvDims, ConvPolicy, ConvSpec, TrainingSums};

#[derive(Debug, Clone)]
pub struct Bottleneck {
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    shortcut: Option<Conv2d>,
}

/// Channel widths and stride of one block.
#[derive(Debug, Clone, Copy)]
pub struct BlockSpec {
    pub in_channels: usize,
    pub bottleneck_channels: usize,
    pub out_channels: usize,
    pub stride: usize,
    pub stride_in_1x1: bool,
    pub dilation: usize,
}

/// One conv (+ FrozenBN) of the ResNet body: module name and geometry.
#[derive(Debug, Clone, Copy)]
pub struct BodyConv {
    pub name: &'static str,
    pub in_channels: usize,
    pub out_channels: usize,
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
    pub dilation: usize,
}

impl BlockSpec {
    /// conv1, conv2, conv3 and the projection shortcut (when the width changes).
    pub fn convs(&self) -> (BodyConv, BodyConv, BodyConv, Option<BodyConv>) {
        let (s1, s3) = if self.stride_in_1x1 { (self.stride, 1) } else { (1, self.stride) };
        let conv = |name, in_channels, out_channels, kernel, stride, padding, dilation| BodyConv {
            name,
            in_channels,
            out_channels,
            kernel,
            stride,
            padding,
            dilation,
        };
        let b = self.bottleneck_channels;
        (
            conv("conv1", self.in_channels, b, 1, s1, 0, 1),
            conv("conv2", b, b, 3, s3, self.dilation, self.dilation),
            conv("conv3", b, self.out_channels, 1, 1, 0, 1),
            (self.in_channels != self.out_channels).then(|| conv("shortcut", self.in_channels, self.out_channels, 1, self.stride, 0, 1)),
        )
    }
}

impl BodyConv {
    /// The conv `<vb>.<name>` with its FrozenBN folded in. Its training values are f64 sums
    /// (see `ops::conv::tracked`).
    pub fn load(&self, vb: &VarBuilder, policy: ConvPolicy) -> Result<Conv2d> {
        let dims = ConvDims::new(self.in_channels, self.out_channels, self.kernel);
        Conv2d::load_with_frozen_bn(&vb.pp(self.name), dims, self.spec(), policy)
    }

    pub fn spec(&self) -> ConvSpec {
        ConvSpec::new(self.stride, self.padding).with_dilation(self.dilation).with_training_sums(TrainingSums::F64)
    }
}

impl Bottleneck {
    pub fn load(vb: VarBuilder, s: BlockSpec, policy: ConvPolicy) -> Result<Self> {
        let (c1, c2, c3, sc) = s.convs();
        let shortcut = sc.map(|c| c.load(&vb, policy)).transpose()?;
        Ok(Bottleneck { conv1: c1.load(&vb, policy)?, conv2: c2.load(&vb, policy)?, conv3: c3.load(&vb, policy)?, shortcut })
    }
}

impl Module for Bottleneck {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let y = self.conv1.forward_relu(x)?;
        let y = self.conv2.forward_relu(&y)?;
        let y = self.conv3.forward(&y)?;
        match &self.shortcut {
            Some(c) => residual_relu(y, &c.forward(x)?),
            None => residual_relu(y, x),
        }
    }
}
