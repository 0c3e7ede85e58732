//! The ResNet stem's `F.max_pool2d(x, kernel_size=3, stride=2, padding=1)` (−∞ padding).
//!
//! Two paths with the same values: a direct loop per channel plane for inference (f32 on the
//! CPU, nothing tracked), and the maximum of nine strided views otherwise — only `maximum` and
//! view ops, all of which candle can backpropagate (its `max_pool2d` has no backward when
//! kernel ≠ stride, and the depth stem is trained). The views cost nine passes over a
//! 64×240×320 map per stem, ~5 % of the backbone.

use candle_core::{Device, Result, Tensor};
use rayon::prelude::*;

use super::conv::native::{plain_cpu_f32, with_data};
use super::conv::{out_size, Windows};

/// Max-pool 3×3, stride 2, padding 1 of `x` (N,C,H,W).
pub fn max_pool_3x3_s2(x: &Tensor) -> Result<Tensor> {
    let (n, c, h, w) = x.dims4()?;
    let (oh, ow) = (out_size(h, 3, 2, 1, 1)?, out_size(w, 3, 2, 1, 1)?);
    if plain_cpu_f32(x) {
        let y = with_data(x, |src| {
            let mut y = vec![0f32; n * c * oh * ow];
            y.par_chunks_mut(oh * ow).zip(src.par_chunks(h * w)).for_each(|(dst, plane)| pool_plane(plane, w, dst, ow));
            y
        })?;
        return Tensor::from_vec(y, (n, c, oh, ow), &Device::Cpu);
    }
    let win = Windows::new(x, (1, 1), (2, 2), 2, (oh, ow), f64::NEG_INFINITY)?;
    let mut acc = win.tap(0, 0)?.contiguous()?;
    for dy in 0..3 {
        for dx in 0..3 {
            if (dy, dx) != (0, 0) {
                acc = acc.maximum(&win.tap(dy, dx)?)?;
            }
        }
    }
    Ok(acc)
}

/// One plane (`w` wide): per output row the maximum of its (up to) three input rows, then of
/// (up to) three columns of that.
fn pool_plane(src: &[f32], w: usize, dst: &mut [f32], ow: usize) {
    let h = src.len() / w;
    let mut rows = vec![0f32; w];
    for (i, out) in dst.chunks_exact_mut(ow).enumerate() {
        let (y0, y1) = ((2 * i).saturating_sub(1), (2 * i + 1).min(h - 1));
        rows.copy_from_slice(&src[y0 * w..][..w]);
        for y in y0 + 1..=y1 {
            rows.iter_mut().zip(&src[y * w..][..w]).for_each(|(m, &v)| *m = m.max(v));
        }
        // Window j is columns 2j − 1 ..= 2j + 1 clipped to the row; 2j < w for every j < ow.
        out[0] = if w > 1 { rows[0].max(rows[1]) } else { rows[0] };
        for (j, o) in out.iter_mut().enumerate().skip(1) {
            let m = rows[2 * j - 1].max(rows[2 * j]);
            *o = rows.get(2 * j + 1).map_or(m, |&v| m.max(v));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Var;

    fn direct_loop(xv: &[f32], c: usize, h: usize, w: usize) -> Vec<f32> {
        let (oh, ow) = ((h - 1) / 2 + 1, (w - 1) / 2 + 1);
        let mut out = Vec::with_capacity(c * oh * ow);
        for ch in 0..c {
            for i in 0..oh {
                for j in 0..ow {
                    let mut m = f32::NEG_INFINITY;
                    for yy in (2 * i).saturating_sub(1)..(2 * i + 2).min(h) {
                        for xx in (2 * j).saturating_sub(1)..(2 * j + 2).min(w) {
                            m = m.max(xv[(ch * h + yy) * w + xx]);
                        }
                    }
                    out.push(m);
                }
            }
        }
        out
    }

    #[test]
    fn both_paths_match_a_direct_loop() -> Result<()> {
        // Odd and even sizes, a single row / column, several images.
        for (n, c, h, w) in [(1, 2, 7, 10), (2, 3, 8, 9), (1, 1, 1, 5), (1, 2, 6, 1), (1, 4, 240, 320)] {
            let x = Tensor::randn(0f32, 1., (n, c, h, w), &Device::Cpu)?;
            let want = direct_loop(&x.flatten_all()?.to_vec1::<f32>()?, n * c, h, w);
            let (oh, ow) = ((h - 1) / 2 + 1, (w - 1) / 2 + 1);
            let direct = max_pool_3x3_s2(&x)?;
            assert_eq!(direct.dims(), &[n, c, oh, ow]);
            assert_eq!(direct.flatten_all()?.to_vec1::<f32>()?, want, "direct path {:?}", (n, c, h, w));
            // A tracked input takes the view path (and stays differentiable).
            let var = Var::from_tensor(&x)?;
            let views = max_pool_3x3_s2(var.as_tensor())?;
            assert!(views.track_op(), "the view path keeps the graph");
            assert_eq!(views.flatten_all()?.to_vec1::<f32>()?, want, "view path {:?}", (n, c, h, w));
        }
        Ok(())
    }
}
