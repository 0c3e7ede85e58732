//! `MLCFastRCNNConvFCHead` (adet `modeling/rcnn/box_head.py`, spec §7.1): NUM_CONV conv3×3+ReLU
//! layers on the box-pooled features, then NUM_FC fully-connected+ReLU layers (0 in UOAIS). It
//! returns the last features and the output of `conv1`, which the multi-level coding branch
//! (F_B, spec §8.1) consumes.

use crate::config::BoxHeadConfig;
use candle_core::{Module, Tensor};
use candle_nn::{Linear, VarBuilder};
use crate::ops::conv::{Conv2d, ConvDims, ConvPolicy, ConvSpec};

#[derive(Debug, Clone)]
pub struct MlcFastRcnnConvFcHead {
    convs: Vec<Conv2d>,
    fcs: Vec<Linear>,
    conv_dim: usize,
    resolution: usize,
}

impl MlcFastRcnnConvFcHead {
    /// `vb` at `roi_heads.box_head`; convs are `conv1..convN`, fully-connected layers `fc1..fcN`.
    pub fn load(cfg: &BoxHeadConfig, in_channels: usize, vb: VarBuilder, policy: ConvPolicy) -> candle_core::Result<Self> {
        if cfg.num_conv == 0 {
            candle_core::bail!("MLC box head needs at least one conv (conv1 feeds the MLC branch)");
        }
        let mut convs = Vec::with_capacity(cfg.num_conv);
        let mut c = in_channels;
        for k in 0..cfg.num_conv {
            convs.push(Conv2d::load(&vb.pp(format!("conv{}", k + 1)), ConvDims::new(c, cfg.conv_dim, 3), ConvSpec::same(3), true, policy)?.with_relu());
            c = cfg.conv_dim;
        }
        let mut fcs = Vec::with_capacity(cfg.num_fc);
        let mut d = c * cfg.pooler_resolution * cfg.pooler_resolution;
        for k in 0..cfg.num_fc {
            let v = vb.pp(format!("fc{}", k + 1));
            let w = v.get((cfg.fc_dim, d), "weight")?;
            let b = v.get(cfg.fc_dim, "bias")?;
            fcs.push(Linear::new(w, Some(b)));
            d = cfg.fc_dim;
        }
        Ok(MlcFastRcnnConvFcHead { convs, fcs, conv_dim: cfg.conv_dim, resolution: cfg.pooler_resolution })
    }

    /// `x`: (R, C, P, P) pooled features. Returns (last features, conv1 output G1): the first is
    /// (R, conv_dim, P, P) without FC layers, (R, fc_dim) with them.
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let r = x.dim(0)?;
        if r == 0 {
            let p = self.resolution;
            let g1 = Tensor::zeros((0, self.conv_dim, p, p), x.dtype(), x.device())?;
            let out = if self.fcs.is_empty() { g1.clone() } else { g1.flatten_from(1)? };
            return Ok((out, g1));
        }
        let g1 = self.convs[0].forward_relu(x)?;
        let mut y = g1.clone();
        for conv in &self.convs[1..] {
            y = conv.forward_relu(&y)?;
        }
        if !self.fcs.is_empty() {
            y = y.flatten_from(1)?;
            for fc in &self.fcs {
                y = fc.forward(&y)?.relu()?;
            }
        }
        Ok((y, g1))
    }

    /// Only conv1 (+ReLU): G1 for rows whose later head outputs are not needed.
    pub fn conv1(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.convs[0].forward_relu(x)
    }
}
