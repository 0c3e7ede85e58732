//! The one 2-D convolution entry point of the model, and the `Conv2d` layer built on it.
//!
//! Every convolution of UOAIS-Net goes through [`conv2d`], so its lowering can be swapped in one
//! place. candle 0.11's own CPU conv2d only uses a single large gemm for stride-1 1×1 kernels;
//! everything else goes through a per-512-pixel tiled im2col whose gathering loop dominates.
//!
//! Two implementations of the same lowerings:
//! * inference (nothing tracks gradients, f32 on the CPU): [`native`] kernels on raw slices —
//!   Winograd F(2×2), F(4×4) or F(5×5) for 3×3 stride-1 convs with enough channels, blocked
//!   im2col + gemm for the rest, bias and ReLU fused into the output pass;
//! * training: the same lowerings built from candle ops only (views, cat, add, matmul → `gemm`),
//!   so gradients flow through them (Winograd F(2×2) and whole-image im2col); the backbone's
//!   and FPN's convs take their values from f64 sums rounded once to f32 ([`accurate`]: the
//!   depth branch's gradients hinge on the signs of ReLU inputs that f32 sums get wrong).
//!
//! `UOAIS_CONV=im2col` disables Winograd, `UOAIS_CONV=candle` uses candle's conv2d,
//! `UOAIS_CONV=ops` forces the candle-op implementation (comparisons);
//! `UOAIS_WINOGRAD=2|4|5|best` picks the native Winograd tile (default best, see
//! [`native::Tile::Best`]); `UOAIS_CONV_TRACE=1` prints every conv's shape and time to stderr.

mod accurate;
mod epilogue;
mod im2col;
pub mod native;
mod trace;
mod tracked;
mod windows;
mod winograd;

pub use epilogue::residual_relu;
pub use windows::{out_size, pad_hw, subsample, Windows};

use candle_core::{DType, Module, Result, Tensor};
use candle_nn::VarBuilder;
use std::sync::OnceLock;

use super::frozen_bn::FrozenBatchNorm;

/// How [`conv2d`] lowers a convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lowering {
    /// Winograd where it pays off, im2col + matmul elsewhere (default).
    Auto,
    /// Whole-image im2col from strided views + one matmul, for every conv.
    Im2colMatmul,
    /// candle's `Tensor::conv2d`.
    Candle,
    /// [`Lowering::Auto`] built from candle ops even where the native kernels apply.
    AutoOps,
}

/// The lowering selected by `UOAIS_CONV` (`auto`, `im2col`, `candle`, `ops`; default auto),
/// read once.
pub fn lowering() -> Lowering {
    static L: OnceLock<Lowering> = OnceLock::new();
    *L.get_or_init(|| match std::env::var("UOAIS_CONV").as_deref() {
        Ok("candle") => Lowering::Candle,
        Ok("im2col") => Lowering::Im2colMatmul,
        Ok("ops") => Lowering::AutoOps,
        _ => Lowering::Auto,
    })
}

/// The native Winograd tile selected by `UOAIS_WINOGRAD` (`2`, `4`, `5`, `best`; default best).
pub fn winograd_tile() -> native::Tile {
    static T: OnceLock<native::Tile> = OnceLock::new();
    *T.get_or_init(|| match std::env::var("UOAIS_WINOGRAD").as_deref() {
        Ok("2") => native::Tile::F2x2,
        Ok("4") => native::Tile::F4x4,
        Ok("5") => native::Tile::F5x5,
        _ => native::Tile::Best,
    })
}

/// Winograd's transforms are memory-bound passes; below this many input and output channels
/// they cost more than the multiplies they save.
const WINOGRAD_MIN_CHANNELS: usize = 32;

/// Stride, padding, dilation and groups of a convolution (the same along both axes), and how
/// it sums when it tracks gradients.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvSpec {
    pub stride: usize,
    pub padding: usize,
    pub dilation: usize,
    pub groups: usize,
    pub training_sums: TrainingSums,
}

/// Precision of a convolution's values on the training path (inputs that track gradients);
/// the inference path always sums in f32 with the native kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrainingSums {
    /// f32 accumulation, as at inference.
    F32,
    /// Values summed in f64 and rounded once (gradients still through the f32 evaluation): what
    /// the backbone needs to take the official step's ReLU decisions, see [`accurate`].
    F64,
}

impl ConvSpec {
    pub fn new(stride: usize, padding: usize) -> Self {
        ConvSpec { stride, padding, dilation: 1, groups: 1, training_sums: TrainingSums::F32 }
    }

    pub fn with_training_sums(self, training_sums: TrainingSums) -> Self {
        ConvSpec { training_sums, ..self }
    }
}

/// 2-D convolution of `x` (N,C,H,W) with `weight` (O, C/groups, kh, kw), like
/// `torch.nn.functional.conv2d`; `bias` (O) is added per output channel.
pub fn conv2d(
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    stride: usize,
    padding: usize,
    dilation: usize,
    groups: usize,
) -> Result<Tensor> {
    let spec = ConvSpec { stride, padding, dilation, groups, training_sums: TrainingSums::F32 };
    conv2d_lowered(lowering(), x, weight, bias, spec, false)
}

/// [`conv2d`] with an explicit lowering, followed by a ReLU if `relu` (bias and ReLU are
/// applied in one pass).
pub fn conv2d_lowered(
    lowering: Lowering,
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    spec: ConvSpec,
    relu: bool,
) -> Result<Tensor> {
    let ConvSpec { stride, dilation, groups, .. } = spec;
    if stride == 0 || dilation == 0 || groups == 0 {
        candle_core::bail!("conv2d: stride {stride}, dilation {dilation}, groups {groups} must be positive");
    }
    if trace::enabled() {
        return trace::timed(x, weight, spec, || dispatch(lowering, x, weight, bias, spec, relu));
    }
    dispatch(lowering, x, weight, bias, spec, relu)
}

fn dispatch(
    lowering: Lowering,
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    spec: ConvSpec,
    relu: bool,
) -> Result<Tensor> {
    let ConvSpec { stride, padding, dilation, groups, training_sums } = spec;
    let (_, c, _, _) = x.dims4()?;
    let (o, _, kh, kw) = weight.dims4()?;
    // Our paths handle groups == 1, the only case in UOAIS-Net.
    let ours = groups == 1 && x.dtype() == weight.dtype();
    let winograd = (kh, kw, stride, dilation) == (3, 3, 1, 1) && c.min(o) >= WINOGRAD_MIN_CHANNELS;
    let native = ours && native::applies(x, weight, bias, &spec);
    // Autograd through a conv built from views costs a zero-filled copy per view; training
    // convs are one custom op with a gemm backward instead.
    let tracked = ours && !native && x.device().is_cpu() && x.dtype() == DType::F32;
    let ops = |x: &Tensor, weight: &Tensor| -> Result<Tensor> {
        match lowering {
            Lowering::Auto | Lowering::AutoOps if winograd => winograd::winograd_3x3(x, weight, padding),
            _ => im2col::im2col_matmul(x, weight, stride, padding, dilation),
        }
    };
    let y = match lowering {
        Lowering::Auto if native && winograd => {
            return native::winograd_3x3(x, weight, bias, padding, relu, winograd_tile());
        }
        Lowering::Auto | Lowering::Im2colMatmul if native => return native::im2col(x, weight, bias, spec, relu),
        Lowering::Auto | Lowering::Im2colMatmul if tracked => {
            let exact = training_sums == TrainingSums::F64;
            return epilogue::bias_act(tracked::conv2d_tracked(x, weight, bias, spec, exact)?, None, relu);
        }
        Lowering::AutoOps | Lowering::Im2colMatmul
            if ours && training_sums == TrainingSums::F64 && tracks_gradients(x, weight, bias) =>
        {
            accurate::accurate_value(x, weight, ops)?
        }
        Lowering::Auto | Lowering::AutoOps | Lowering::Im2colMatmul if ours => ops(x, weight)?,
        _ => x.conv2d(weight, padding, stride, dilation, groups)?,
    };
    epilogue::bias_act(y, bias, relu)
}

fn tracks_gradients(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>) -> bool {
    x.track_op() || weight.track_op() || bias.is_some_and(|b| b.track_op())
}

/// A convolution layer with detectron2's parameter names (`weight`, optional `bias`): the
/// backbone's, fusion's and FPN's convs, which train with [`TrainingSums::F64`]. (The ROI heads
/// call [`conv2d_lowered`] with f32 sums: their gradients agree with the reference either way,
/// and f64 values for 1000 ROIs would double the forward time.)
#[derive(Debug, Clone)]
pub struct Conv2d {
    weight: Tensor,
    bias: Option<Tensor>,
    spec: ConvSpec,
}

impl Conv2d {
    pub fn new(weight: Tensor, bias: Option<Tensor>, stride: usize, padding: usize) -> Self {
        Conv2d { weight, bias, spec: ConvSpec::new(stride, padding).with_training_sums(TrainingSums::F64) }
    }

    /// Reads `weight` (out, in, k, k) and, if `bias`, `bias` (out) with exactly these shapes.
    pub fn load(
        vb: VarBuilder,
        in_channels: usize,
        out_channels: usize,
        kernel: usize,
        stride: usize,
        padding: usize,
        bias: bool,
    ) -> Result<Self> {
        let weight = vb.get((out_channels, in_channels, kernel, kernel), "weight")?;
        let bias = if bias { Some(vb.get(out_channels, "bias")?) } else { None };
        Ok(Conv2d::new(weight, bias, stride, padding))
    }

    /// A bias-free conv followed by detectron2's `FrozenBatchNorm2d` (module `<vb>.norm`),
    /// with the normalisation folded into the conv's weight and bias.
    pub fn load_with_frozen_bn(
        vb: VarBuilder,
        in_channels: usize,
        out_channels: usize,
        kernel: usize,
        stride: usize,
        padding: usize,
    ) -> Result<Self> {
        let conv = Conv2d::load(vb.clone(), in_channels, out_channels, kernel, stride, padding, false)?;
        let bn = FrozenBatchNorm::load(vb.pp("norm"), out_channels)?;
        conv.fold(&bn)
    }

    pub fn with_dilation(mut self, dilation: usize) -> Self {
        self.spec.dilation = dilation;
        self
    }

    /// The conv followed by `bn`, as one conv: W' = W·scale[o], b' = b·scale + shift.
    pub fn fold(self, bn: &FrozenBatchNorm) -> Result<Self> {
        let o = self.weight.dim(0)?;
        if bn.channels() != o {
            candle_core::bail!("cannot fold a FrozenBN of {} channels into a conv of {o} outputs", bn.channels());
        }
        let scale = bn.scale().to_dtype(self.weight.dtype())?;
        let weight = self.weight.broadcast_mul(&scale.reshape((o, 1, 1, 1))?)?;
        let shift = bn.shift().to_dtype(self.weight.dtype())?;
        let bias = match &self.bias {
            None => shift,
            Some(b) => (b * &scale)?.add(&shift)?,
        };
        Ok(Conv2d { weight, bias: Some(bias), ..self })
    }

    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    pub fn bias(&self) -> Option<&Tensor> {
        self.bias.as_ref()
    }

    pub fn out_channels(&self) -> usize {
        self.weight.dims()[0]
    }

    pub fn dtype(&self) -> DType {
        self.weight.dtype()
    }
}

impl Conv2d {
    /// `relu(self.forward(x))` in one pass over the output.
    pub fn forward_relu(&self, x: &Tensor) -> Result<Tensor> {
        conv2d_lowered(lowering(), x, &self.weight, self.bias.as_ref(), self.spec, true)
    }
}

impl Module for Conv2d {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        conv2d_lowered(lowering(), x, &self.weight, self.bias.as_ref(), self.spec, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap()
    }

    #[test]
    fn our_lowerings_match_candle_conv() -> Result<()> {
        let dev = Device::Cpu;
        // (n, c, h, w, o, k, stride, pad, dilation)
        let cases = [
            (1, 3, 17, 22, 8, 7, 2, 3, 1),
            // Winograd-sized (odd and even sizes, batch 2, padding 0).
            (1, 32, 9, 10, 40, 3, 1, 1, 1),
            (1, 40, 8, 12, 32, 3, 1, 1, 1),
            (2, 32, 7, 9, 32, 3, 1, 1, 1),
            (1, 32, 7, 9, 32, 3, 1, 0, 1),
            (1, 5, 9, 10, 4, 3, 1, 1, 1),
            (1, 5, 9, 10, 4, 3, 2, 1, 1),
            (2, 5, 9, 11, 4, 3, 1, 1, 1),
            (1, 6, 9, 11, 4, 3, 1, 2, 2),
            (1, 6, 9, 11, 7, 1, 1, 0, 1),
            (1, 6, 9, 11, 7, 1, 2, 0, 1),
            (2, 6, 8, 12, 7, 1, 2, 0, 1),
        ];
        for (n, c, h, w, o, k, s, p, d) in cases {
            let x = Tensor::randn(0f32, 1., (n, c, h, w), &dev)?;
            let wt = Tensor::randn(0f32, 1., (o, c, k, k), &dev)?;
            let b = Tensor::randn(0f32, 1., o, &dev)?;
            let spec = ConvSpec { dilation: d, ..ConvSpec::new(s, p) };
            let theirs = conv2d_lowered(Lowering::Candle, &x, &wt, Some(&b), spec, false)?;
            for l in [Lowering::Im2colMatmul, Lowering::Auto, Lowering::AutoOps] {
                let ours = conv2d_lowered(l, &x, &wt, Some(&b), spec, false)?;
                assert_eq!(ours.dims(), theirs.dims(), "case {:?}", (n, c, h, w, o, k, s, p, d));
                let diff = max_diff(&ours, &theirs);
                let scale = theirs.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?.max(1.0);
                println!("{l:?} {:?}: max diff {diff:.2e} (max |y| {scale:.1})", (n, c, h, w, o, k, s, p, d));
                // Auto may pick Winograd F(4×4), whose transforms round ~10× more than direct.
                let tol = if l == Lowering::Auto { 1e-5 } else { 2e-6 };
                assert!(diff <= tol * scale, "{l:?} case {:?}: max diff {diff}", (n, c, h, w, o, k, s, p, d));
            }
        }
        Ok(())
    }

    #[test]
    fn subsample_takes_every_second_element() -> Result<()> {
        let x = Tensor::arange(0f32, 15., &Device::Cpu)?.reshape((1, 1, 3, 5))?;
        let y = subsample(&x, 2)?;
        assert_eq!(y.dims(), &[1, 1, 2, 3]);
        assert_eq!(y.flatten_all()?.to_vec1::<f32>()?, vec![0., 2., 4., 10., 12., 14.]);
        Ok(())
    }

    /// Gradients of sum(conv(x, w)²) w.r.t. x and w under lowering `l`.
    fn conv_grads(l: Lowering, x: &candle_core::Var, w: &candle_core::Var, stride: usize) -> Result<(Tensor, Tensor)> {
        let y = conv2d_lowered(l, x.as_tensor(), w.as_tensor(), None, ConvSpec::new(stride, 1), false)?;
        let g = y.sqr()?.sum_all()?.backward()?;
        let get = |t: &Tensor| g.get(t).cloned().ok_or_else(|| candle_core::Error::Msg("no gradient".into()));
        Ok((get(x.as_tensor())?, get(w.as_tensor())?))
    }

    #[test]
    fn our_lowerings_backpropagate_like_candle_conv() -> Result<()> {
        let dev = Device::Cpu;
        // Square inputs: candle's own conv2d backward applies the height's output padding to
        // the width too, so it breaks on odd non-square inputs (ours does not).
        // (lowering, channels, size, stride, weight std, weight-grad tolerance); Winograd
        // needs stride 1 and ≥ 32 channels.
        for (l, c, size, stride, std, tol_w) in
            [(Lowering::Im2colMatmul, 4, 9, 2, 1.0, 1e-3), (Lowering::Auto, 32, 6, 1, 0.1, 1e-2)]
        {
            let x = candle_core::Var::randn(0f32, 1., (1, c, size, size), &dev)?;
            let w = candle_core::Var::randn(0f32, std, (c, c, 3, 3), &dev)?;
            let (gx, gw) = conv_grads(l, &x, &w, stride)?;
            let (cx, cw) = conv_grads(Lowering::Candle, &x, &w, stride)?;
            let (dx, dw) = (max_diff(&gx, &cx), max_diff(&gw, &cw));
            assert!(dx < 1e-3 && dw < tol_w, "{l:?}: grads differ by {dx} (x), {dw} (w)");
        }
        Ok(())
    }

    /// Gradients of sum(relu(conv(x, w) + b) · r) w.r.t. x, w and b under lowering `l`.
    fn weighted_grads(
        l: Lowering,
        x: &candle_core::Var,
        w: &candle_core::Var,
        b: &candle_core::Var,
        r: &Tensor,
        spec: ConvSpec,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        let y = conv2d_lowered(l, x.as_tensor(), w.as_tensor(), Some(b.as_tensor()), spec, true)?;
        let g = (y * r)?.sum_all()?.backward()?;
        let get = |t: &Tensor| g.get(t).cloned().ok_or_else(|| candle_core::Error::Msg("no gradient".into()));
        Ok((get(x.as_tensor())?, get(w.as_tensor())?, get(b.as_tensor())?))
    }

    /// The training conv (one custom op, gemm backward) against autograd through the view-built
    /// im2col, on every conv geometry of the model at odd, non-square sizes.
    #[test]
    fn tracked_conv_backward_matches_autograd_of_the_view_lowering() -> Result<()> {
        let dev = Device::Cpu;
        // (n, c, h, w, o, k, stride, pad, dilation)
        let cases = [
            (2, 3, 19, 26, 8, 7, 2, 3, 1),  // stem
            (2, 8, 11, 14, 16, 1, 2, 0, 1), // stride-2 1×1 (stride_in_1x1, shortcut)
            (1, 6, 9, 13, 5, 1, 1, 0, 1),
            (3, 5, 7, 10, 6, 3, 1, 1, 1),   // 3×3 heads / FPN
            (1, 5, 9, 12, 4, 3, 2, 1, 1),   // RPN-free stride 2 3×3
            (1, 4, 10, 9, 3, 3, 1, 2, 2),   // dilated res5
            (40, 4, 7, 7, 3, 3, 1, 1, 1),   // many ROIs
            (3, 64, 90, 90, 4, 3, 1, 1, 1), // columns over 4 M values: one image per block
        ];
        for (n, c, h, w, o, k, s, p, d) in cases {
            let x = candle_core::Var::randn(0f32, 1., (n, c, h, w), &dev)?;
            let wt = candle_core::Var::randn(0f32, 1., (o, c, k, k), &dev)?;
            let b = candle_core::Var::randn(0f32, 1., o, &dev)?;
            let spec = ConvSpec { dilation: d, ..ConvSpec::new(s, p) };
            let y = conv2d_lowered(Lowering::Im2colMatmul, x.as_tensor(), wt.as_tensor(), None, spec, false)?;
            let r = Tensor::randn(0f32, 1., y.dims(), &dev)?;
            let (gx, gw, gb) = weighted_grads(Lowering::Auto, &x, &wt, &b, &r, spec)?;
            let (rx, rw, rb) = weighted_grads(Lowering::AutoOps, &x, &wt, &b, &r, spec)?;
            let rel = |a: &Tensor, b: &Tensor| -> Result<f32> {
                Ok(max_diff(a, b) / b.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?.max(1e-6))
            };
            let (dx, dw, db) = (rel(&gx, &rx)?, rel(&gw, &rw)?, rel(&gb, &rb)?);
            println!("{:?}: grad x rel {dx:.1e}, w {dw:.1e}, b {db:.1e}", (n, c, h, w, o, k, s, p, d));
            assert!(dx < 1e-5 && dw < 1e-5 && db < 1e-5, "case {:?}: grads differ by {dx} (x), {dw} (w), {db} (b)", (n, c, h, w, o, k, s, p, d));
        }
        Ok(())
    }
}
