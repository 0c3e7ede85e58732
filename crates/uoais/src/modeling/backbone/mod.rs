//! The bottom-up networks feeding the FPN (spec ARCHITECTURE.md §3):
//! the RGB-D late-fusion backbone (two ResNet-50s fused per level by 1×1 convs) and the
//! single ResNet-50 of the depth-only (or RGB-only) model.

pub mod bottleneck;
pub mod resnet;
pub mod rgbd_fusion;
pub mod stem;

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

use crate::config::{BackboneKind, UoaisConfig};
use crate::modeling::fpn::{Fpn, FpnOutput};
use crate::util::trace::Trace;
use resnet::{ResNet, ResNetNames};
use rgbd_fusion::FusionLayers;

#[derive(Debug, Clone)]
enum BottomUp {
    /// `backbone.bottom_up_rgb` on channels 0..2, `backbone.bottom_up_depth` on 3..5, fused.
    RgbdLateFusion { rgb: ResNet, depth: ResNet, fusion: FusionLayers },
    /// `backbone.bottom_up` on the 3-channel input.
    Single(ResNet),
}

/// One ResNet body of the backbone: its module under `backbone`, its names, and the input
/// channels it reads.
pub struct Body {
    pub module: &'static str,
    pub names: ResNetNames,
    pub channels: std::ops::Range<usize>,
}

/// The ResNet bodies of a backbone kind, in forward order.
pub fn bodies(kind: BackboneKind) -> Vec<Body> {
    match kind {
        BackboneKind::RgbdLateFusion => vec![
            Body { module: "bottom_up_rgb", names: ResNetNames::detectron2("backbone.rgb"), channels: 0..3 },
            Body { module: "bottom_up_depth", names: ResNetNames::depth_branch("backbone.depth"), channels: 3..6 },
        ],
        BackboneKind::Depth | BackboneKind::Rgb => vec![Body { module: "bottom_up", names: ResNetNames::detectron2("backbone"), channels: 0..3 }],
    }
}

/// Backbone + FPN (detectron2's `backbone` module).
#[derive(Debug, Clone)]
pub struct Backbone {
    bottom_up: BottomUp,
    fpn: Fpn,
}

impl Backbone {
    /// `vb` is scoped at `backbone`.
    pub fn load(cfg: &UoaisConfig, vb: VarBuilder) -> Result<Self> {
        let rc = &cfg.backbone.resnet;
        let mut nets = bodies(cfg.backbone.kind)
            .into_iter()
            .map(|b| ResNet::load(rc, b.channels.len(), vb.pp(b.module), b.names, cfg.conv))
            .collect::<Result<Vec<_>>>()?;
        let bottom_up = match cfg.backbone.kind {
            BackboneKind::RgbdLateFusion => {
                if cfg.backbone.fuse_type != "conv" {
                    candle_core::bail!("MODEL.FUSE_TYPE {:?} is not supported (only \"conv\")", cfg.backbone.fuse_type);
                }
                let (depth, rgb) = (nets.pop().expect("two bodies"), nets.pop().expect("two bodies"));
                let fusion = FusionLayers::load(vb.pp("fusion_layers"), rgb.out_channels(), cfg.conv)?;
                BottomUp::RgbdLateFusion { rgb, depth, fusion }
            }
            BackboneKind::Depth | BackboneKind::Rgb => BottomUp::Single(nets.pop().expect("one body")),
        };
        let in_channels = match &bottom_up {
            BottomUp::RgbdLateFusion { rgb, .. } => rgb.out_channels().to_vec(),
            BottomUp::Single(r) => r.out_channels().to_vec(),
        };
        if cfg.backbone.fpn_fuse_type != "sum" {
            candle_core::bail!("MODEL.FPN.FUSE_TYPE {:?} is not supported (only \"sum\")", cfg.backbone.fpn_fuse_type);
        }
        let fpn = Fpn::load(cfg, vb, &in_channels)?;
        Ok(Backbone { bottom_up, fpn })
    }

    /// Input channels expected by [`Backbone::bottom_up`] (6 for RGB-D, 3 otherwise).
    pub fn in_channels(&self) -> usize {
        match self.bottom_up {
            BottomUp::RgbdLateFusion { .. } => 6,
            BottomUp::Single(_) => 3,
        }
    }

    /// The FPN inputs res2..res5 of `x` (1,C,H,W), normalised and padded to a multiple of 32.
    pub fn bottom_up(&self, x: &Tensor, trace: &mut Trace) -> Result<Vec<Tensor>> {
        let (_, c, h, w) = x.dims4()?;
        if c != self.in_channels() {
            candle_core::bail!("backbone expects {} input channels, got {c}", self.in_channels());
        }
        if h % 32 != 0 || w % 32 != 0 {
            candle_core::bail!("backbone input {h}×{w} must be padded to a multiple of 32 (size_divisibility)");
        }
        match &self.bottom_up {
            BottomUp::RgbdLateFusion { rgb, depth, fusion } => {
                let r = rgb.forward(&x.narrow(1, 0, 3)?, trace)?;
                let d = depth.forward(&x.narrow(1, 3, 3)?, trace)?;
                fusion.forward(&r, &d, trace)
            }
            BottomUp::Single(net) => net.forward(x, trace),
        }
    }

    /// The ResNet bodies: [RGB, depth] for RGB-D, [the one] otherwise.
    pub fn resnets(&self) -> Vec<&ResNet> {
        match &self.bottom_up {
            BottomUp::RgbdLateFusion { rgb, depth, .. } => vec![rgb, depth],
            BottomUp::Single(r) => vec![r],
        }
    }

    /// The per-level fusion convs of the RGB-D backbone.
    pub fn fusion(&self) -> Option<&FusionLayers> {
        match &self.bottom_up {
            BottomUp::RgbdLateFusion { fusion, .. } => Some(fusion),
            BottomUp::Single(_) => None,
        }
    }

    pub fn fpn(&self) -> &Fpn {
        &self.fpn
    }

    /// bottom_up + FPN: p2..p6.
    pub fn forward(&self, x: &Tensor, trace: &mut Trace) -> Result<FpnOutput> {
        let feats = self.bottom_up(x, trace)?;
        self.fpn.forward(&feats, trace)
    }
}
