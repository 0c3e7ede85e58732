//! The 2×2 / stride-2 / padding-0 transposed convolution of the mask heads and of F_B (spec §8.1):
//!
//! ```text
//! out[n, o, 2i+a, 2j+b] = bias[o] + Σ_c x[n, c, i, j] · W[c, o, a, b]
//! ```
//!
//! With stride = kernel size the output windows never overlap, so the whole op is one matmul
//! `(N·H·W, Cin) × (Cin, Cout·2·2)` followed by a re-interleave of the 2×2 blocks. candle's CPU
//! `conv_transpose2d` is a direct loop far from gemm speed. Only permute, reshape, matmul and
//! broadcast-add are used, all of which have a backward pass, so training can backprop through it.
//! At inference (nothing tracks gradients) the native kernel does the same gemm on the input in
//! place and writes the interleaved output with bias (and ReLU) in one pass.

use candle_core::{bail, Result, Tensor};

/// Transposed conv, kernel 2, stride 2, padding 0: `x` `(N, Cin, H, W)`, `weight` `(Cin, Cout, 2, 2)`
/// (PyTorch layout), optional `bias` `(Cout)` → `(N, Cout, 2H, 2W)`.
pub fn conv_transpose2x2(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>) -> Result<Tensor> {
    conv_transpose2x2_act(x, weight, bias, false)
}

/// [`conv_transpose2x2`] followed by a ReLU if `relu`.
pub fn conv_transpose2x2_act(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>, relu: bool) -> Result<Tensor> {
    let (n, cin, h, w) = x.dims4()?;
    let (cin_w, cout, kh, kw) = weight.dims4()?;
    if cin_w != cin || kh != 2 || kw != 2 {
        bail!("conv_transpose2x2: input has {cin} channels, weight is {:?} (expected [{cin}, Cout, 2, 2])", weight.dims());
    }
    if let Some(b) = bias {
        if b.dims() != [cout] {
            bail!("conv_transpose2x2: bias is {:?}, expected [{cout}]", b.dims());
        }
    }
    if n * h * w == 0 || cout == 0 {
        return Tensor::zeros((n, cout, 2 * h, 2 * w), x.dtype(), x.device());
    }
    if crate::ops::conv::native::applies_transposed(x, weight, bias) {
        return crate::ops::conv::native::conv_transpose2x2(x, weight, bias, relu);
    }
    let rows = x.permute((0, 2, 3, 1))?.reshape((n * h * w, cin))?;
    // Columns ordered (o, a, b): exactly the row-major flattening of W[c, :, :, :].
    let mut y = rows.matmul(&weight.reshape((cin, cout * 4))?)?;
    if let Some(b) = bias {
        let b4 = b.reshape((cout, 1))?.broadcast_as((cout, 4))?.reshape((1, cout * 4))?;
        y = y.broadcast_add(&b4)?;
    }
    // (n, i, j, o, a, b) → (n, o, i, a, j, b) = (n, o, 2i+a, 2j+b).
    let y = y.reshape((n, h, w, cout, 2, 2))?.permute((0, 3, 1, 4, 2, 5))?.reshape((n, cout, 2 * h, 2 * w))?;
    if relu {
        y.relu()
    } else {
        Ok(y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};

    fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
        (a - b).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap()
    }

    #[test]
    fn matches_candle_conv_transpose2d() -> Result<()> {
        let dev = Device::Cpu;
        for &(n, cin, cout, h, w) in &[(3, 5, 7, 4, 6), (1, 16, 8, 7, 7), (2, 3, 3, 1, 1)] {
            let x = Tensor::randn(0f32, 1.0, (n, cin, h, w), &dev)?;
            let k = Tensor::randn(0f32, 1.0, (cin, cout, 2, 2), &dev)?;
            let b = Tensor::randn(0f32, 1.0, cout, &dev)?;
            let ours = conv_transpose2x2(&x, &k, Some(&b))?;
            let theirs = x.conv_transpose2d(&k, 0, 0, 2, 1)?.broadcast_add(&b.reshape((1, cout, 1, 1))?)?;
            assert_eq!(ours.dims(), [n, cout, 2 * h, 2 * w]);
            let d = max_abs_diff(&ours, &theirs);
            assert!(d < 1e-5, "max diff {d}");
            let d = max_abs_diff(&conv_transpose2x2(&x, &k, None)?, &x.conv_transpose2d(&k, 0, 0, 2, 1)?);
            assert!(d < 1e-5, "max diff without bias {d}");
        }
        Ok(())
    }

    #[test]
    fn gradients_match_candle_and_finite_differences() -> Result<()> {
        let dev = Device::Cpu;
        let (n, cin, cout, h, w) = (2, 3, 4, 3, 2);
        let x = Var::from_tensor(&Tensor::randn(0f64, 1.0, (n, cin, h, w), &dev)?)?;
        let k = Var::from_tensor(&Tensor::randn(0f64, 1.0, (cin, cout, 2, 2), &dev)?)?;
        let b = Var::from_tensor(&Tensor::randn(0f64, 1.0, cout, &dev)?)?;
        // A non-uniform upstream gradient so every output position matters.
        let g = Tensor::randn(0f64, 1.0, (n, cout, 2 * h, 2 * w), &dev)?;
        let loss = |x: &Tensor, k: &Tensor, b: &Tensor| -> Result<Tensor> {
            (conv_transpose2x2(x, k, Some(b))? * &g)?.sum_all()
        };
        let grads = loss(x.as_tensor(), k.as_tensor(), b.as_tensor())?.backward()?;
        let gx = grads.get(x.as_tensor()).expect("grad x");
        let gk = grads.get(k.as_tensor()).expect("grad k");
        let gb = grads.get(b.as_tensor()).expect("grad b");

        let reference = (x.as_tensor().conv_transpose2d(k.as_tensor(), 0, 0, 2, 1)?
            .broadcast_add(&b.as_tensor().reshape((1, cout, 1, 1))?)?
            * &g)?
            .sum_all()?
            .backward()?;
        let diff = |a: &Tensor, r: &Tensor| -> f64 {
            (a - r).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f64>().unwrap()
        };
        assert!(diff(gx, reference.get(x.as_tensor()).expect("ref grad x")) < 1e-10);
        assert!(diff(gk, reference.get(k.as_tensor()).expect("ref grad k")) < 1e-10);

        // Central differences on a few coordinates of each input (the loss is linear in each).
        let eps = 1e-3;
        let check = |var: &Var, grad: &Tensor, which: usize| -> Result<()> {
            let flat = var.as_tensor().flatten_all()?.to_vec1::<f64>()?;
            let gflat = grad.flatten_all()?.to_vec1::<f64>()?;
            for idx in [0, flat.len() / 2, flat.len() - 1] {
                let eval = |delta: f64| -> Result<f64> {
                    let mut v = flat.clone();
                    v[idx] += delta;
                    let t = Tensor::from_vec(v, var.as_tensor().shape(), &dev)?;
                    let l = match which {
                        0 => loss(&t, k.as_tensor(), b.as_tensor())?,
                        1 => loss(x.as_tensor(), &t, b.as_tensor())?,
                        _ => loss(x.as_tensor(), k.as_tensor(), &t)?,
                    };
                    l.to_scalar::<f64>()
                };
                let fd = (eval(eps)? - eval(-eps)?) / (2.0 * eps);
                assert!((fd - gflat[idx]).abs() < 1e-6, "input {which} idx {idx}: fd {fd} vs grad {}", gflat[idx]);
            }
            Ok(())
        };
        check(&x, gx, 0)?;
        check(&k, gk, 1)?;
        check(&b, gb, 2)?;
        Ok(())
    }

    #[test]
    fn native_kernel_matches_candle_with_bias_and_relu() -> Result<()> {
        let dev = Device::Cpu;
        // Several images per block and blocks of one image (larger planes).
        for &(n, cin, cout, h, w) in &[(30, 16, 8, 7, 7), (3, 5, 7, 14, 14), (1, 32, 64, 40, 30)] {
            let x = Tensor::randn(0f32, 1.0, (n, cin, h, w), &dev)?;
            let k = Tensor::randn(0f32, 1.0, (cin, cout, 2, 2), &dev)?;
            let b = Tensor::randn(0f32, 1.0, cout, &dev)?;
            assert!(crate::ops::conv::native::applies_transposed(&x, &k, Some(&b)));
            let theirs = x.conv_transpose2d(&k, 0, 0, 2, 1)?.broadcast_add(&b.reshape((1, cout, 1, 1))?)?;
            let ours = conv_transpose2x2_act(&x, &k, Some(&b), false)?;
            assert!(max_abs_diff(&ours, &theirs) < 1e-5, "({n},{cin},{cout},{h},{w})");
            let ours = conv_transpose2x2_act(&x, &k, Some(&b), true)?;
            assert!(max_abs_diff(&ours, &theirs.relu()?) < 1e-5, "relu ({n},{cin},{cout},{h},{w})");
            let ours = conv_transpose2x2_act(&x, &k, None, false)?;
            assert!(max_abs_diff(&ours, &x.conv_transpose2d(&k, 0, 0, 2, 1)?) < 1e-5);
        }
        Ok(())
    }

    #[test]
    fn empty_batch_and_bad_shapes() -> Result<()> {
        let dev = Device::Cpu;
        let x = Tensor::zeros((0, 4, 14, 14), DType::F32, &dev)?;
        let k = Tensor::zeros((4, 6, 2, 2), DType::F32, &dev)?;
        assert_eq!(conv_transpose2x2(&x, &k, None)?.dims(), [0, 6, 28, 28]);
        let bad = Tensor::zeros((5, 6, 2, 2), DType::F32, &dev)?;
        assert!(conv_transpose2x2(&x, &bad, None).is_err());
        let bad_k = Tensor::zeros((4, 6, 3, 3), DType::F32, &dev)?;
        assert!(conv_transpose2x2(&x, &bad_k, None).is_err());
        Ok(())
    }
}
