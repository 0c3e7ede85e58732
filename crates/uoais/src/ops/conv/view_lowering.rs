//! The convolution built from candle ops only (strided views, `cat`, `matmul`), so candle's
//! autograd differentiates it: the reference the training custom op's backward is tested
//! against. Not used by the model.

mod im2col;
mod winograd;

use super::{epilogue, ConvSpec};
use candle_core::{Result, Tensor};

/// Winograd F(2×2) for 3×3 stride-1 convs, whole-image im2col + one matmul otherwise; then
/// bias and ReLU.
pub(super) fn conv(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, spec: ConvSpec, relu: bool, winograd: bool) -> Result<Tensor> {
    let (_, _, kh, kw) = weight.dims4()?;
    let y = if winograd && (kh, kw, spec.stride, spec.dilation) == (3, 3, 1, 1) {
        winograd::winograd_3x3(x, weight, spec.padding)?
    } else {
        im2col::im2col_matmul(x, weight, spec.stride, spec.padding, spec.dilation)?
    };
    epilogue::bias_act(y, bias, relu)
}
