//! Training-path convolution values from f64 sums, rounded once to f32.
//!
//! Why: the depth ResNet branch's weight gradients are sums with heavy cancellation
//! (Σ|g| / |Σg| ≈ 100 per stem channel; the normalised depth input is ≈ −42 nearly everywhere,
//! so the stem's gradient is ≈ −42 · Σg per channel). A few ReLU inputs in res_4 / res_5
//! sit within f32 accumulation noise of zero (|x| ≈ 3e-5 among activations of ≈ 30) and carry
//! large gradients: whichever side of zero a summation order puts them on moves the depth
//! gradients by up to 3e-2 (measured on tests/fixtures/train_rgbd). The official step decides
//! them as exact arithmetic does: with f32 sums our depth-branch gradient norms were 3.3e-2
//! (stem) and up to 9e-3 (res_2..res_4) off the reference, with f64 sums ≤ 6e-4.
//!
//! Only the forward values matter (an f64 backward under an f32 forward changes nothing), so
//! the gradient keeps flowing through the f32 evaluation: a full f64 graph makes the backward
//! ~1.7× slower.

use candle_core::{DType, Result, Tensor};

/// `conv(x, weight)` whose value is the f64 evaluation rounded to the input dtype and whose
/// gradient is that of the evaluation in the input dtype.
pub(super) fn accurate_value(
    x: &Tensor,
    weight: &Tensor,
    conv: impl Fn(&Tensor, &Tensor) -> Result<Tensor>,
) -> Result<Tensor> {
    let dtype = x.dtype();
    let y = conv(x, weight)?;
    if dtype == DType::F64 {
        return Ok(y);
    }
    let exact = conv(&x.detach().to_dtype(DType::F64)?, &weight.detach().to_dtype(DType::F64)?)?.to_dtype(dtype)?;
    // y + (exact − y): the value of `exact` (the difference of two nearby floats is exact, or
    // within an ulp of it near zero), the gradient of `y`.
    let correction = (exact - y.detach())?;
    y + correction
}
