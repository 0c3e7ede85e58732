//! The one 2-D convolution entry point of the model, [`conv2d`], and the [`Conv2d`] layer every
//! part of the model (backbone, FPN, RPN, ROI heads, CG-Net) is built from.
//!
//! How a convolution is lowered is a value, [`ConvPolicy`], chosen by whoever builds the model
//! (the predictor, the trainer, the benchmark) and stored in each layer; the library reads no
//! environment variable. Three paths:
//! * [`Lowering::Native`], inference (nothing tracks gradients, f32 on the CPU): [`native`]
//!   kernels on raw slices — Winograd F(2×2), F(4×4) or F(5×5) for 3×3 stride-1 convs with
//!   enough channels, blocked im2col + gemm for the rest, bias and ReLU fused into the output
//!   pass; a direct loop for CG-Net's depth-wise 3×3 convs;
//! * [`Lowering::Native`], training (inputs that track gradients): one custom op per conv with
//!   a gemm backward (`tracked.rs`), which also owns the f64-sum path ([`TrainingSums::F64`]) the
//!   backbone needs — on the CPU inside the op, elsewhere around candle's conv;
//! * [`Lowering::Candle`]: candle's own `conv2d`, the fallback and reference (and what other
//!   devices run where the native kernels do not apply).
//!
//! candle 0.11's own CPU conv2d only uses a single large gemm for stride-1 1×1 kernels;
//! everything else goes through a per-512-pixel tiled im2col whose gathering loop dominates,
//! hence the native kernels.

mod epilogue;
mod layer;
pub mod native;
mod trace;
mod tracked;
#[cfg(test)]
mod view_lowering;
mod windows;

pub use epilogue::residual_relu;
pub use layer::{Conv2d, ConvDims};
pub use native::Tile;
pub use windows::{out_size, pad_hw, subsample, Windows};

use candle_core::{DType, Result, Tensor};

/// Which implementation runs a convolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Lowering {
    /// Our kernels: native inference kernels, the training custom op; candle's conv where
    /// neither applies (other dtypes, other devices, groups other than 1 or depth-wise).
    #[default]
    Native,
    /// candle's `Tensor::conv2d` for every convolution.
    Candle,
}

/// How the model's convolutions run: a plain value, passed to every layer at construction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvPolicy {
    pub lowering: Lowering,
    /// The Winograd tile of the native 3×3 kernels; `None` lowers every conv by im2col + gemm.
    pub winograd: Option<Tile>,
    /// One stderr line per convolution (shapes, direct-convolution GFLOP, wall and CPU time).
    pub trace: bool,
    /// How the training convs that the reference step needs in f64 ([`TrainingSums::F64`]) sum.
    pub training_precision: TrainingPrecision,
}

/// Precision of the training path's convolutions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrainingPrecision {
    /// The backbone and FPN sum their values in f64, which reproduces the official step's ReLU
    /// decisions (the training-step parity tests); slower.
    #[default]
    Reference,
    /// Every training conv sums in f32, as at inference: faster; the gradients then spread from
    /// the reference's as an f32 PyTorch run's do between two machines.
    Fast,
}

impl Default for ConvPolicy {
    fn default() -> Self {
        ConvPolicy { lowering: Lowering::Native, winograd: Some(Tile::Best), trace: false, training_precision: TrainingPrecision::Reference }
    }
}

impl ConvPolicy {
    /// candle's conv everywhere: the reference the native kernels are checked against.
    pub fn candle() -> Self {
        ConvPolicy { lowering: Lowering::Candle, ..Self::default() }
    }

    /// Native kernels without Winograd (im2col + gemm for every conv).
    pub fn im2col() -> Self {
        ConvPolicy { winograd: None, ..Self::default() }
    }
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
    /// the backbone needs to take the official step's ReLU decisions, see `tracked.rs`.
    F64,
}

impl ConvSpec {
    pub fn new(stride: usize, padding: usize) -> Self {
        ConvSpec { stride, padding, dilation: 1, groups: 1, training_sums: TrainingSums::F32 }
    }

    /// Stride 1 and the "same" padding (k − 1) / 2 of a k×k kernel.
    pub fn same(kernel: usize) -> Self {
        Self::new(1, (kernel - 1) / 2)
    }

    pub fn with_training_sums(self, training_sums: TrainingSums) -> Self {
        ConvSpec { training_sums, ..self }
    }

    pub fn with_dilation(self, dilation: usize) -> Self {
        ConvSpec { dilation, ..self }
    }

    pub fn with_groups(self, groups: usize) -> Self {
        ConvSpec { groups, ..self }
    }
}

/// 2-D convolution of `x` (N,C,H,W) with `weight` (O, C/groups, kh, kw), like
/// `torch.nn.functional.conv2d`; `bias` (O) is added per output channel, then a ReLU if `relu`
/// (bias and ReLU are applied in one pass).
pub fn conv2d(policy: ConvPolicy, x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, spec: ConvSpec, relu: bool) -> Result<Tensor> {
    let ConvSpec { stride, padding, dilation, groups, .. } = spec;
    if stride == 0 || dilation == 0 || groups == 0 {
        candle_core::bail!("conv2d: stride {stride}, dilation {dilation}, groups {groups} must be positive");
    }
    let (n, _, h, w) = x.dims4()?;
    if n == 0 {
        // candle's conv kernels are not written for an empty batch (no detections).
        let (o, _, kh, kw) = weight.dims4()?;
        let (oh, ow) = (out_size(h, kh, stride, padding, dilation)?, out_size(w, kw, stride, padding, dilation)?);
        return Tensor::zeros((0, o, oh, ow), x.dtype(), x.device());
    }
    if policy.trace {
        return trace::timed(x, weight, spec, || dispatch(policy, x, weight, bias, spec, relu));
    }
    dispatch(policy, x, weight, bias, spec, relu)
}

/// `relu(conv2d(x, weight) + bias + residual)`: a bottleneck's last conv with its shortcut.
/// Where the native im2col kernel computes the conv (CPU, f32, nothing tracked, not a Winograd
/// shape) the residual is added as the output is written, with the same rounding as the
/// separate add; elsewhere it is [`residual_relu`] after the conv.
pub fn conv2d_residual_relu(
    policy: ConvPolicy,
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    spec: ConvSpec,
    residual: &Tensor,
) -> Result<Tensor> {
    let fused = x.dim(0)? > 0
        && matches!(native_kernel(policy, x, weight, bias, &spec)?, Some(NativeKernel::Im2col))
        && native::plain_cpu_f32(residual);
    if !fused {
        return residual_relu(conv2d(policy, x, weight, bias, spec, false)?, residual);
    }
    let run = || native::im2col_residual_relu(x, weight, bias, spec, residual);
    if policy.trace {
        return trace::timed(x, weight, spec, run);
    }
    run()
}

/// Which native kernel computes a conv, if one does.
enum NativeKernel {
    Winograd(Tile),
    Im2col,
}

/// The policy's native kernel for this conv: Winograd for 3×3 stride-1 convs wide enough (when
/// the policy has it), else im2col; `None` under the candle lowering or where the native kernels
/// do not apply (see [`native::applies`]).
fn native_kernel(policy: ConvPolicy, x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, spec: &ConvSpec) -> Result<Option<NativeKernel>> {
    if policy.lowering == Lowering::Candle || !native::applies(x, weight, bias, spec) {
        return Ok(None);
    }
    let (_, c, _, _) = x.dims4()?;
    let (o, _, kh, kw) = weight.dims4()?;
    let winograd_shape = (kh, kw, spec.stride, spec.dilation) == (3, 3, 1, 1) && c.min(o) >= WINOGRAD_MIN_CHANNELS;
    Ok(Some(match policy.winograd {
        Some(tile) if winograd_shape => NativeKernel::Winograd(tile),
        _ => NativeKernel::Im2col,
    }))
}

fn dispatch(policy: ConvPolicy, x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, spec: ConvSpec, relu: bool) -> Result<Tensor> {
    let ConvSpec { stride, padding, dilation, groups, training_sums } = spec;
    let candle = || -> Result<Tensor> { epilogue::bias_act(x.conv2d(weight, padding, stride, dilation, groups)?, bias, relu) };
    if policy.lowering == Lowering::Candle {
        return candle();
    }
    match native_kernel(policy, x, weight, bias, &spec)? {
        Some(NativeKernel::Winograd(tile)) => return native::winograd_3x3(x, weight, bias, padding, relu, tile),
        Some(NativeKernel::Im2col) => return native::im2col(x, weight, bias, spec, relu),
        None => {}
    }
    if native::depthwise_applies(x, weight, &spec) {
        return epilogue::bias_act(native::depthwise3x3(x, weight, dilation)?, bias, relu);
    }
    let tracks = x.track_op() || weight.track_op() || bias.is_some_and(|b| b.track_op());
    if groups == 1 && x.dtype() == weight.dtype() && tracks {
        // Autograd through a conv built from views costs a zero-filled copy per view; training
        // convs are one custom op with a gemm backward instead.
        let exact = training_sums == TrainingSums::F64 && policy.training_precision == TrainingPrecision::Reference;
        if x.device().is_cpu() && x.dtype() == DType::F32 {
            return epilogue::bias_act(tracked::conv2d_tracked(x, weight, bias, spec, exact)?, None, relu);
        }
        if exact {
            let y = tracked::accurate_value(x, weight, |x, w| x.conv2d(w, padding, stride, dilation, groups))?;
            return epilogue::bias_act(y, bias, relu);
        }
    }
    candle()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap()
    }

    #[test]
    fn residual_epilogue_is_the_separate_add_bit_for_bit() -> Result<()> {
        let dev = Device::Cpu;
        // (n, c, h, w, o, k, stride, pad): bottleneck conv3s (1×1, batch 2 too), a strided 1×1,
        // a 3×3 of Winograd size (not fused: the residual falls back to the separate pass).
        for (n, c, h, w, o, k, s, p) in [(1, 16, 9, 11, 64, 1, 1, 0), (2, 8, 5, 7, 24, 1, 1, 0), (1, 6, 9, 11, 7, 1, 2, 0), (1, 32, 8, 9, 32, 3, 1, 1)] {
            let x = Tensor::randn(0f32, 1., (n, c, h, w), &dev)?;
            let wt = Tensor::randn(0f32, 1., (o, c, k, k), &dev)?;
            let b = Tensor::randn(0f32, 1., o, &dev)?;
            let spec = ConvSpec::new(s, p);
            let (oh, ow) = (out_size(h, k, s, p, 1)?, out_size(w, k, s, p, 1)?);
            let r = Tensor::randn(0f32, 1., (n, o, oh, ow), &dev)?;
            for policy in [ConvPolicy::default(), ConvPolicy::im2col(), ConvPolicy::candle()] {
                let fused = conv2d_residual_relu(policy, &x, &wt, Some(&b), spec, &r)?.flatten_all()?.to_vec1::<f32>()?;
                let separate = residual_relu(conv2d(policy, &x, &wt, Some(&b), spec, false)?, &r)?.flatten_all()?.to_vec1::<f32>()?;
                assert!(fused.iter().any(|&v| v > 0.0) && fused.iter().any(|&v| v == 0.0), "ReLU both ways");
                let same = fused.iter().zip(&separate).all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "{policy:?} {:?}: fused residual differs from the separate add", (n, c, h, w, o, k, s, p));
            }
        }
        let x = Tensor::zeros((1, 4, 5, 5), DType::F32, &dev)?;
        let wt = Tensor::zeros((8, 4, 1, 1), DType::F32, &dev)?;
        let wrong = Tensor::zeros((1, 8, 4, 5), DType::F32, &dev)?;
        let err = conv2d_residual_relu(ConvPolicy::default(), &x, &wt, None, ConvSpec::new(1, 0), &wrong).unwrap_err();
        assert!(err.to_string().contains("residual"), "{err}");
        Ok(())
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
            let theirs = conv2d(ConvPolicy::candle(), &x, &wt, Some(&b), spec, false)?;
            let views = view_lowering::conv(&x, &wt, Some(&b), spec, false, true)?;
            for (l, ours) in [
                ("im2col", conv2d(ConvPolicy::im2col(), &x, &wt, Some(&b), spec, false)?),
                ("native", conv2d(ConvPolicy::default(), &x, &wt, Some(&b), spec, false)?),
                ("views", views),
            ] {
                assert_eq!(ours.dims(), theirs.dims(), "case {:?}", (n, c, h, w, o, k, s, p, d));
                let diff = max_diff(&ours, &theirs);
                let scale = theirs.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?.max(1.0);
                println!("{l} {:?}: max diff {diff:.2e} (max |y| {scale:.1})", (n, c, h, w, o, k, s, p, d));
                // The native policy may pick Winograd F(4×4) or F(5×5), whose transforms round
                // ~3–10× more than direct.
                let tol = if l == "native" { 1e-5 } else { 2e-6 };
                assert!(diff <= tol * scale, "{l} case {:?}: max diff {diff}", (n, c, h, w, o, k, s, p, d));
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

    /// Gradients of sum(conv(x, w)²) w.r.t. x and w under policy `l`.
    fn conv_grads(l: ConvPolicy, x: &candle_core::Var, w: &candle_core::Var, stride: usize) -> Result<(Tensor, Tensor)> {
        let y = conv2d(l, x.as_tensor(), w.as_tensor(), None, ConvSpec::new(stride, 1), false)?;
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
            [(ConvPolicy::im2col(), 4, 9, 2, 1.0, 1e-3), (ConvPolicy::default(), 32, 6, 1, 0.1, 1e-2)]
        {
            let x = candle_core::Var::randn(0f32, 1., (1, c, size, size), &dev)?;
            let w = candle_core::Var::randn(0f32, std, (c, c, 3, 3), &dev)?;
            let (gx, gw) = conv_grads(l, &x, &w, stride)?;
            let (cx, cw) = conv_grads(ConvPolicy::candle(), &x, &w, stride)?;
            let (dx, dw) = (max_diff(&gx, &cx), max_diff(&gw, &cw));
            assert!(dx < 1e-3 && dw < tol_w, "{l:?}: grads differ by {dx} (x), {dw} (w)");
        }
        Ok(())
    }

    /// Gradients of sum(relu(conv(x, w) + b) · r) w.r.t. x, w and b: through the model's
    /// conv (`views` false) or autograd of the view-built lowering (`views` true).
    fn weighted_grads(
        views: bool,
        x: &candle_core::Var,
        w: &candle_core::Var,
        b: &candle_core::Var,
        r: &Tensor,
        spec: ConvSpec,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        let (xt, wt, bt) = (x.as_tensor(), w.as_tensor(), Some(b.as_tensor()));
        let y = if views { view_lowering::conv(xt, wt, bt, spec, true, false)? } else { conv2d(ConvPolicy::default(), xt, wt, bt, spec, true)? };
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
            let y = conv2d(ConvPolicy::im2col(), x.as_tensor(), wt.as_tensor(), None, spec, false)?;
            let r = Tensor::randn(0f32, 1., y.dims(), &dev)?;
            let (gx, gw, gb) = weighted_grads(false, &x, &wt, &b, &r, spec)?;
            let (rx, rw, rb) = weighted_grads(true, &x, &wt, &b, &r, spec)?;
            let rel = |a: &Tensor, b: &Tensor| -> Result<f32> {
                Ok(max_diff(a, b) / b.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>()?.max(1e-6))
            };
            let (dx, dw, db) = (rel(&gx, &rx)?, rel(&gw, &rw)?, rel(&gb, &rb)?);
            println!("{:?}: grad x rel {dx:.1e}, w {dw:.1e}, b {db:.1e}", (n, c, h, w, o, k, s, p, d));
            assert!(dx < 1e-5 && dw < 1e-5 && db < 1e-5, "case {:?}: grads differ by {dx} (x), {dw} (w), {db} (b)", (n, c, h, w, o, k, s, p, d));
        }
        Ok(())
    }

    /// CG-Net's depth-wise convs: the direct loop equals candle's grouped conv.
    #[test]
    fn depthwise_kernel_matches_candle_grouped_conv() -> Result<()> {
        let dev = Device::Cpu;
        for (c, h, w, d) in [(4, 9, 11, 1), (6, 8, 5, 2), (3, 5, 7, 4)] {
            let x = Tensor::randn(0f32, 1., (2, c, h, w), &dev)?;
            let wt = Tensor::randn(0f32, 1., (c, 1, 3, 3), &dev)?;
            let spec = ConvSpec::new(1, d).with_dilation(d).with_groups(c);
            assert!(native::depthwise_applies(&x, &wt, &spec));
            let ours = conv2d(ConvPolicy::default(), &x, &wt, None, spec, false)?;
            let theirs = conv2d(ConvPolicy::candle(), &x, &wt, None, spec, false)?;
            let diff = max_diff(&ours, &theirs);
            assert!(diff < 1e-5, "depth-wise {:?}: max diff {diff}", (c, h, w, d));
        }
        Ok(())
    }

    /// An empty batch (no detections) gives an empty output of the right shape on every path.
    #[test]
    fn empty_batch_gives_an_empty_output() -> Result<()> {
        let x = Tensor::zeros((0, 8, 14, 14), DType::F32, &Device::Cpu)?;
        let w = Tensor::zeros((4, 8, 3, 3), DType::F32, &Device::Cpu)?;
        for p in [ConvPolicy::default(), ConvPolicy::candle()] {
            assert_eq!(conv2d(p, &x, &w, None, ConvSpec::same(3), true)?.dims(), &[0, 4, 14, 14]);
        }
        Ok(())
    }
}
