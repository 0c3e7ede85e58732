//! The PIL resamplers of the training `ResizeTransform` (TRAINING.md §3.4): bilinear (colour)
//! and nearest (masks), on interleaved uint8 images; each returns an unchanged copy when the
//! size already matches. The depth channels use OpenCV's bilinear, the inference's own
//! (`preprocess::resize`).

/// PIL's fixed-point precision for 8-bit resampling (`PRECISION_BITS = 32 − 8 − 2`).
const PIL_PRECISION_BITS: u32 = 22;

/// PIL `precompute_coeffs` with the bilinear (triangle) filter, support 1: per output pixel the
/// first input index and the fixed-point weights (antialiased when downscaling).
fn pil_coeffs(in_size: usize, out_size: usize) -> Vec<(usize, Vec<i32>)> {
    let scale = in_size as f64 / out_size as f64;
    let filterscale = scale.max(1.0);
    let support = filterscale;
    let ss = 1.0 / filterscale;
    (0..out_size)
        .map(|xx| {
            let center = (xx as f64 + 0.5) * scale;
            let xmin = ((center - support + 0.5) as i64).max(0) as usize;
            let xmax = ((center + support + 0.5) as i64).min(in_size as i64) as usize;
            let mut w: Vec<f64> = (xmin..xmax)
                .map(|x| {
                    let t = ((x as f64 - center + 0.5) * ss).abs();
                    if t < 1.0 {
                        1.0 - t
                    } else {
                        0.0
                    }
                })
                .collect();
            let sum: f64 = w.iter().sum();
            if sum != 0.0 {
                w.iter_mut().for_each(|v| *v /= sum);
            }
            let one = (1i64 << PIL_PRECISION_BITS) as f64;
            let k = w.iter().map(|&v| if v < 0.0 { (-0.5 + v * one) as i32 } else { (0.5 + v * one) as i32 }).collect();
            (xmin, k)
        })
        .collect()
}

fn pil_clip8(acc: i64) -> u8 {
    (acc >> PIL_PRECISION_BITS).clamp(0, 255) as u8
}

/// PIL `Image.resize(..., BILINEAR)` of an interleaved `h × w × c` uint8 image: horizontal
/// pass (rounded to uint8), then vertical.
pub fn pil_bilinear(src: &[u8], h: usize, w: usize, c: usize, out_h: usize, out_w: usize) -> Vec<u8> {
    if (h, w) == (out_h, out_w) {
        return src.to_vec();
    }
    let half = 1i64 << (PIL_PRECISION_BITS - 1);
    let tmp = if w != out_w {
        let kx = pil_coeffs(w, out_w);
        let mut tmp = vec![0u8; h * out_w * c];
        for y in 0..h {
            for (x, (x0, k)) in kx.iter().enumerate() {
                for ch in 0..c {
                    let mut acc = half;
                    for (i, &kv) in k.iter().enumerate() {
                        acc += src[(y * w + x0 + i) * c + ch] as i64 * kv as i64;
                    }
                    tmp[(y * out_w + x) * c + ch] = pil_clip8(acc);
                }
            }
        }
        tmp
    } else {
        src.to_vec()
    };
    if h == out_h {
        return tmp;
    }
    let ky = pil_coeffs(h, out_h);
    let mut out = vec![0u8; out_h * out_w * c];
    for (y, (y0, k)) in ky.iter().enumerate() {
        for x in 0..out_w {
            for ch in 0..c {
                let mut acc = half;
                for (i, &kv) in k.iter().enumerate() {
                    acc += tmp[((y0 + i) * out_w + x) * c + ch] as i64 * kv as i64;
                }
                out[(y * out_w + x) * c + ch] = pil_clip8(acc);
            }
        }
    }
    out
}

/// PIL `resize(..., NEAREST)` of a single-channel image: source index ⌊(d + 0.5)·in/out⌋.
pub fn pil_nearest(src: &[u8], h: usize, w: usize, out_h: usize, out_w: usize) -> Vec<u8> {
    if (h, w) == (out_h, out_w) {
        return src.to_vec();
    }
    let sx: Vec<usize> =
        (0..out_w).map(|x| (((x as f64 + 0.5) * w as f64 / out_w as f64) as usize).min(w - 1)).collect();
    let mut out = Vec::with_capacity(out_h * out_w);
    for y in 0..out_h {
        let yy = (((y as f64 + 0.5) * h as f64 / out_h as f64) as usize).min(h - 1);
        out.extend(sx.iter().map(|&xx| src[yy * w + xx]));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_images_stay_constant_and_identity_is_a_copy() {
        let src = vec![77u8; 30 * 40 * 3];
        for (oh, ow) in [(48, 64), (20, 25), (30, 40)] {
            assert!(pil_bilinear(&src, 30, 40, 3, oh, ow).iter().all(|&v| v == 77));
        }
        let m: Vec<u8> = (0..12).map(|i| (i % 2) as u8).collect();
        assert_eq!(pil_nearest(&m, 3, 4, 3, 4), m);
    }

    #[test]
    fn two_x_upscale_interpolates_between_neighbours() {
        // a 1×2 ramp 0, 200 → 1×4: PIL centres (0.25, 0.75, 1.25, 1.75) → 0, 50, 150, 200
        let out = pil_bilinear(&[0, 200], 1, 2, 1, 1, 4);
        assert_eq!(out, vec![0, 50, 150, 200]);
        assert_eq!(pil_nearest(&[1, 2], 1, 2, 1, 4), vec![1, 1, 2, 2]);
    }
}
