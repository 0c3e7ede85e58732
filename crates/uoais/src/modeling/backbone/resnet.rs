//! detectron2 `ResNet` (build_resnet_backbone): stem + res2..res5 of bottleneck blocks.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::bottleneck::{BlockSpec, Bottleneck, NormMode, NormObserver};
use super::stem::Stem;
use crate::config::ResNetConfig;
use crate::ops::conv::ConvPolicy;
use crate::util::trace::Trace;

/// Module and trace names of one ResNet body. detectron2 names its modules `stem.conv1`,
/// `res2`..`res5`; the depth branch of the RGB-D model uses `stem.conv_1`, `res_2`..`res_5`.
#[derive(Debug, Clone)]
pub struct ResNetNames {
    pub stem_conv: &'static str,
    /// Stage module name for stage index k = 2..5.
    pub stage: fn(usize) -> String,
    /// Prefix of the recorded tensors (`backbone.rgb`, `backbone.depth`, `backbone`).
    pub trace_prefix: &'static str,
}

impl ResNetNames {
    pub fn detectron2(trace_prefix: &'static str) -> Self {
        ResNetNames { stem_conv: "conv1", stage: |k| format!("res{k}"), trace_prefix }
    }

    pub fn depth_branch(trace_prefix: &'static str) -> Self {
        ResNetNames { stem_conv: "conv_1", stage: |k| format!("res_{k}"), trace_prefix }
    }
}

#[derive(Debug, Clone)]
pub struct ResNet {
    stem: Stem,
    /// Blocks of res2..res5.
    stages: Vec<Vec<Bottleneck>>,
    out_channels: Vec<usize>,
    names: ResNetNames,
}

/// Blocks per stage res2..res5 of the bottleneck ResNets.
fn blocks_per_stage(depth: usize) -> Result<[usize; 4]> {
    match depth {
        50 => Ok([3, 4, 6, 3]),
        101 => Ok([3, 4, 23, 3]),
        152 => Ok([3, 8, 36, 3]),
        d => candle_core::bail!("ResNet depth {d} is not supported (bottleneck ResNets: 50, 101, 152)"),
    }
}

/// One bottleneck block's place in the body: stage k = 2..5, index within the stage.
#[derive(Debug, Clone, Copy)]
pub struct BlockPlace {
    pub stage: usize,
    pub index: usize,
    pub spec: BlockSpec,
}

/// Every bottleneck of res2..res5 in forward order (detectron2 `ResNet.make_default_stages`).
pub fn block_specs(cfg: &ResNetConfig) -> Result<Vec<BlockPlace>> {
    if cfg.num_groups != 1 {
        candle_core::bail!("ResNet NUM_GROUPS {} is not supported (only 1)", cfg.num_groups);
    }
    if ![1, 2].contains(&cfg.res5_dilation) {
        candle_core::bail!("ResNet RES5_DILATION must be 1 or 2, got {}", cfg.res5_dilation);
    }
    let mut in_ch = cfg.stem_out_channels;
    let mut out_ch = cfg.res2_out_channels;
    let mut bottleneck = cfg.num_groups * cfg.width_per_group;
    let mut places = Vec::new();
    for (i, n_blocks) in blocks_per_stage(cfg.depth)?.into_iter().enumerate() {
        let stage = i + 2;
        let dilation = if stage == 5 { cfg.res5_dilation } else { 1 };
        let first_stride = if stage == 2 || dilation == 2 { 1 } else { 2 };
        for index in 0..n_blocks {
            let spec = BlockSpec {
                in_channels: in_ch,
                bottleneck_channels: bottleneck,
                out_channels: out_ch,
                stride: if index == 0 { first_stride } else { 1 },
                stride_in_1x1: cfg.stride_in_1x1,
                dilation,
            };
            places.push(BlockPlace { stage, index, spec });
            in_ch = out_ch;
        }
        out_ch *= 2;
        bottleneck *= 2;
    }
    Ok(places)
}

impl ResNet {
    /// `vb` is scoped at the ResNet module (e.g. `backbone.bottom_up_rgb`).
    pub fn load(cfg: &ResNetConfig, in_channels: usize, vb: VarBuilder, names: ResNetNames, policy: ConvPolicy) -> Result<Self> {
        Self::load_with_norms(cfg, in_channels, vb, names, policy, NormMode::Folded)
    }

    /// [`load`](Self::load) with the FrozenBNs folded or left to an observer
    /// ([`forward_observed`](Self::forward_observed)).
    pub fn load_with_norms(cfg: &ResNetConfig, in_channels: usize, vb: VarBuilder, names: ResNetNames, policy: ConvPolicy, norm: NormMode) -> Result<Self> {
        let stem = Stem::load(vb.pp("stem"), names.stem_conv, in_channels, cfg.stem_out_channels, policy, norm)?;
        let mut stages: Vec<Vec<Bottleneck>> = Vec::with_capacity(4);
        let mut out_channels = Vec::with_capacity(4);
        for b in block_specs(cfg)? {
            if b.index == 0 {
                stages.push(Vec::new());
                out_channels.push(b.spec.out_channels);
            }
            let block = Bottleneck::load(vb.pp((names.stage)(b.stage)).pp(b.index), b.spec, policy, norm)?;
            stages.last_mut().expect("block 0 opens a stage").push(block);
        }
        Ok(ResNet { stem, stages, out_channels, names })
    }

    /// Channels of res2..res5.
    pub fn out_channels(&self) -> &[usize] {
        &self.out_channels
    }

    /// Trace name of the stem output (`<prefix>.stem`).
    pub fn stem_trace_name(&self) -> String {
        format!("{}.stem", self.names.trace_prefix)
    }

    /// Trace name of stage k = 2..5 (`<prefix>.res2` or `<prefix>.res_2`).
    pub fn stage_trace_name(&self, k: usize) -> String {
        format!("{}.{}", self.names.trace_prefix, (self.names.stage)(k))
    }

    /// The stem alone.
    pub fn stem(&self, x: &Tensor) -> Result<Tensor> {
        self.stem.forward(x)
    }

    /// Stage k = 2..5 alone, from the previous stage's output (the stem's for k = 2).
    pub fn stage(&self, k: usize, x: &Tensor) -> Result<Tensor> {
        let blocks = k
            .checked_sub(2)
            .and_then(|i| self.stages.get(i))
            .ok_or_else(|| candle_core::Error::Msg(format!("ResNet has no stage res{k}")))?;
        blocks.iter().try_fold(x.clone(), |y, b| b.forward(&y))
    }

    /// The forward of a body loaded with [`NormMode::Observed`]: every conv's raw output goes
    /// through `obs`, in forward order; returns res5.
    pub fn forward_observed(&self, x: &Tensor, obs: &mut dyn NormObserver) -> Result<Tensor> {
        let y = self.stem.forward_observed(x, obs)?;
        self.stages.iter().flatten().try_fold(y, |y, b| b.forward_observed(&y, obs))
    }

    /// res2..res5 of `x` (N,3,H,W), recording the stem and every stage output.
    pub fn forward(&self, x: &Tensor, trace: &mut Trace) -> Result<Vec<Tensor>> {
        let mut y = self.stem(x)?;
        trace.record(&self.stem_trace_name(), &y);
        let mut outs = Vec::with_capacity(self.stages.len());
        for k in 2..2 + self.stages.len() {
            y = self.stage(k, &y)?;
            trace.record(&self.stage_trace_name(k), &y);
            outs.push(y.clone());
        }
        Ok(outs)
    }
}
