//! detectron2 `BottleneckBlock` (MSRA, `STRIDE_IN_1X1`): 1×1 (stride s) → 3×3 → 1×1, each
//! conv with its FrozenBN folded in, plus a projection shortcut when the width changes.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use crate::ops::conv::{Conv2d, ConvDims, ConvPolicy, ConvSpec, TrainingSums};

#[derive(Debug, Clone)]
pub struct Bottleneck {
    conv1: Conv2d,
    conv2: Conv2d,
    conv3: Conv2d,
    shortcut: Option<Conv2d>,
    /// Module paths of conv1, conv2, conv3 (and the shortcut), for [`NormObserver`]s.
    paths: Vec<String>,
}

/// Where a body conv's FrozenBN goes. `Folded`: into the conv at load time (inference and
/// training). `Observed`: nowhere — the convs stay bare and the forward hands each conv's raw
/// output to a [`NormObserver`], which normalises it (the calibration of from-scratch
/// statistics watches the model's own forward this way).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NormMode {
    Folded,
    Observed,
}

/// Sees every body conv's raw output (`conv` = its module path, e.g.
/// `backbone.bottom_up_depth.res_3.0.conv2`) and returns it normalised.
pub trait NormObserver {
    fn normalise(&mut self, conv: &str, raw: Tensor) -> Result<Tensor>;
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
    pub fn load(&self, vb: &VarBuilder, policy: ConvPolicy, norm: NormMode) -> Result<Conv2d> {
        let dims = ConvDims::new(self.in_channels, self.out_channels, self.kernel);
        match norm {
            NormMode::Folded => Conv2d::load_with_frozen_bn(&vb.pp(self.name), dims, self.spec(), policy),
            NormMode::Observed => Conv2d::load(&vb.pp(self.name), dims, self.spec(), false, policy),
        }
    }

    /// The module path of this conv below `vb`.
    pub fn path(&self, vb: &VarBuilder) -> String {
        vb.pp(self.name).prefix()
    }

    pub fn spec(&self) -> ConvSpec {
        ConvSpec::new(self.stride, self.padding).with_dilation(self.dilation).with_training_sums(TrainingSums::F64)
    }
}

impl Bottleneck {
    pub fn load(vb: VarBuilder, s: BlockSpec, policy: ConvPolicy, norm: NormMode) -> Result<Self> {
        let (c1, c2, c3, sc) = s.convs();
        let shortcut = sc.map(|c| c.load(&vb, policy, norm)).transpose()?;
        let paths = [Some(c1), Some(c2), Some(c3), sc].iter().flatten().map(|c| c.path(&vb)).collect();
        Ok(Bottleneck {
            conv1: c1.load(&vb, policy, norm)?,
            conv2: c2.load(&vb, policy, norm)?,
            conv3: c3.load(&vb, policy, norm)?,
            shortcut,
            paths,
        })
    }

    /// The block of a [`NormMode::Observed`] body: each conv's raw output goes through `obs`.
    pub fn forward_observed(&self, x: &Tensor, obs: &mut dyn NormObserver) -> Result<Tensor> {
        let y = obs.normalise(&self.paths[0], self.conv1.forward(x)?)?.relu()?;
        let y = obs.normalise(&self.paths[1], self.conv2.forward(&y)?)?.relu()?;
        let y = obs.normalise(&self.paths[2], self.conv3.forward(&y)?)?;
        let shortcut = match &self.shortcut {
            Some(c) => obs.normalise(&self.paths[3], c.forward(x)?)?,
            None => x.clone(),
        };
        (y + shortcut)?.relu()
    }
}

impl Module for Bottleneck {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let y = self.conv1.forward_relu(x)?;
        let y = self.conv2.forward_relu(&y)?;
        match &self.shortcut {
            Some(c) => self.conv3.forward_residual_relu(&y, &c.forward(x)?),
            None => self.conv3.forward_residual_relu(&y, x),
        }
    }
}
