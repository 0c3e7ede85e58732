//! `cv2.resize` for 8-bit interleaved images, bit-exact with OpenCV 4.8 on x86-64:
//! INTER_LINEAR (11-bit fixed-point coefficients, the SSE vertical pass and its scalar tail, the
//! 2× area shortcut) and INTER_NEAREST.

use super::image::{check_shape, checked_len, ImageU8, ShapeError};

/// INTER_RESIZE_COEF_BITS = 11: coefficients are scaled by 2048.
const COEF_BITS: u32 = 11;
const COEF_SCALE: f32 = (1 << COEF_BITS) as f32;
/// Lanes of the 128-bit universal intrinsics the opencv-python wheels use for this loop.
const SIMD_U8_LANES: usize = 16;
const SIMD_I16_LANES: usize = 8;

/// `cv2.resize(src, (dst_width, dst_height))` (default INTER_LINEAR).
pub fn resize_bilinear_u8(src: &ImageU8, dst_width: usize, dst_height: usize) -> Result<ImageU8, ShapeError> {
    check_shape(src.height, src.width, src.channels, src.data.len())?;
    checked_len(dst_height, dst_width, src.channels)?;
    if (dst_width, dst_height) == (src.width, src.height) {
        return Ok(src.clone());
    }
    let inv_scale_x = dst_width as f64 / src.width as f64;
    let inv_scale_y = dst_height as f64 / src.height as f64;
    let scale_x = 1.0 / inv_scale_x;
    let scale_y = 1.0 / inv_scale_y;
    let iscale_x = scale_x.round_ties_even();
    let iscale_y = scale_y.round_ties_even();
    let area_fast = (scale_x - iscale_x).abs() < f64::EPSILON && (scale_y - iscale_y).abs() < f64::EPSILON;
    if area_fast && iscale_x == 2.0 && iscale_y == 2.0 {
        return Ok(half_by_area(src, dst_width, dst_height));
    }
    Ok(linear(src, dst_width, dst_height, scale_x, scale_y))
}

/// `cv2.resize(src, (dst_width, dst_height), interpolation=cv2.INTER_NEAREST)`: source index
/// floor(x · src/dst) in double precision, clamped to the last pixel.
pub fn resize_nearest_u8(src: &ImageU8, dst_width: usize, dst_height: usize) -> Result<ImageU8, ShapeError> {
    check_shape(src.height, src.width, src.channels, src.data.len())?;
    checked_len(dst_height, dst_width, src.channels)?;
    if (dst_width, dst_height) == (src.width, src.height) {
        return Ok(src.clone());
    }
    let ifx = 1.0 / (dst_width as f64 / src.width as f64);
    let ify = 1.0 / (dst_height as f64 / src.height as f64);
    let c = src.channels;
    let xs: Vec<usize> = (0..dst_width).map(|x| nearest_index(x, ifx, src.width)).collect();
    let mut data = Vec::with_capacity(dst_width * dst_height * c);
    for y in 0..dst_height {
        let sy = nearest_index(y, ify, src.height);
        let row = &src.data[sy * src.width * c..(sy + 1) * src.width * c];
        for &sx in &xs {
            data.extend_from_slice(&row[sx * c..(sx + 1) * c]);
        }
    }
    Ok(ImageU8 { height: dst_height, width: dst_width, channels: c, data })
}

fn nearest_index(dst: usize, inv_scale: f64, src_len: usize) -> usize {
    let s = (dst as f64 * inv_scale).floor();
    (s.max(0.0) as usize).min(src_len - 1)
}

/// Source offset and the two fixed-point weights of one output coordinate.
#[derive(Debug, Clone, Copy)]
struct Tap {
    index: usize,
    w0: i32,
    w1: i32,
}

/// `saturate_cast<short>(float)`: round half to even, clamp to i16.
fn saturate_i16(v: f32) -> i32 {
    v.round_ties_even().clamp(i16::MIN as f32, i16::MAX as f32) as i32
}

/// Horizontal taps: the source pixel left of the sample point, clamped at both borders with the
/// fractional part dropped there (so the border pixel gets the full weight).
fn horizontal_taps(dst_len: usize, src_len: usize, scale: f64) -> Vec<Tap> {
    (0..dst_len)
        .map(|d| {
            let mut f = ((d as f64 + 0.5) * scale - 0.5) as f32;
            let mut s = f.floor() as i64;
            f -= s as f32;
            if s < 0 {
                f = 0.0;
                s = 0;
            }
            if s >= src_len as i64 - 1 {
                f = 0.0;
                s = src_len as i64 - 1;
            }
            Tap { index: s as usize, w0: saturate_i16((1.0 - f) * COEF_SCALE), w1: saturate_i16(f * COEF_SCALE) }
        })
        .collect()
}

/// Vertical taps: unlike x, the fraction is kept at the borders; only the rows are clamped.
fn vertical_taps(dst_len: usize, scale: f64) -> Vec<(i64, i32, i32)> {
    (0..dst_len)
        .map(|d| {
            let mut f = ((d as f64 + 0.5) * scale - 0.5) as f32;
            let s = f.floor() as i64;
            f -= s as f32;
            (s, saturate_i16((1.0 - f) * COEF_SCALE), saturate_i16(f * COEF_SCALE))
        })
        .collect()
}

fn linear(src: &ImageU8, dst_w: usize, dst_h: usize, scale_x: f64, scale_y: f64) -> ImageU8 {
    let c = src.channels;
    let xt = horizontal_taps(dst_w, src.width, scale_x);
    let yt = vertical_taps(dst_h, scale_y);
    let row_len = dst_w * c;
    let clamp_row = |s: i64| s.clamp(0, src.height as i64 - 1) as usize;

    let hresize = |sy: usize| -> Vec<i32> {
        let row = &src.data[sy * src.width * c..(sy + 1) * src.width * c];
        let mut out = vec![0i32; row_len];
        for (dx, tap) in xt.iter().enumerate() {
            for k in 0..c {
                let a = row[tap.index * c + k] as i32;
                // At the right border OpenCV multiplies by the unit weight instead of reading
                // the (absent) next pixel; with w1 = 0 the product is the same.
                let b = if tap.index + 1 < src.width { row[(tap.index + 1) * c + k] as i32 } else { 0 };
                out[dx * c + k] = a * tap.w0 + b * tap.w1;
            }
        }
        out
    };

    let mut data = vec![0u8; dst_h * row_len];
    let mut cache: Option<(usize, Vec<i32>)> = None;
    for (dy, &(sy, b0, b1)) in yt.iter().enumerate() {
        let (r0, r1) = (clamp_row(sy), clamp_row(sy + 1));
        let s0 = match cache.take() {
            Some((r, v)) if r == r0 => v,
            _ => hresize(r0),
        };
        let s1 = if r1 == r0 { s0.clone() } else { hresize(r1) };
        vertical_pass(&s0, &s1, b0, b1, &mut data[dy * row_len..(dy + 1) * row_len]);
        cache = Some((r1, s1));
    }
    ImageU8 { height: dst_h, width: dst_w, channels: c, data }
}

/// `VResizeLinear<uchar, int, short>` with `VResizeLinearVec_32s8u`: the SIMD part works on
/// (value >> 4) with 16-bit high multiplies and a rounding shift by 2; the elements it leaves
/// (fewer than 8 at the end of the row) use the exact (·+2²¹) >> 22 formula.
fn vertical_pass(s0: &[i32], s1: &[i32], b0: i32, b1: i32, dst: &mut [u8]) {
    let width = dst.len();
    let mut simd_end = 0;
    while simd_end + SIMD_U8_LANES <= width {
        simd_end += SIMD_U8_LANES;
    }
    while simd_end + SIMD_I16_LANES < width {
        simd_end += SIMD_I16_LANES;
    }
    for x in 0..simd_end {
        let a = sat_i16(s0[x] >> 4);
        let b = sat_i16(s1[x] >> 4);
        let sum = sat_i16(((a * b0) >> 16) + ((b * b1) >> 16));
        dst[x] = (sat_i16(sum + 2) >> 2).clamp(0, 255) as u8;
    }
    for x in simd_end..width {
        let v = (s0[x] * b0 + s1[x] * b1 + (1 << (2 * COEF_BITS - 1))) >> (2 * COEF_BITS);
        dst[x] = v.clamp(0, 255) as u8;
    }
}

fn sat_i16(v: i32) -> i32 {
    v.clamp(i16::MIN as i32, i16::MAX as i32)
}

/// Exact 2× reduction: OpenCV switches INTER_LINEAR to its area fast path. Its SIMD kernel
/// (128-bit: 8 elements per step for 1 channel, 48 for 3, 16 for 4) rounds the 2×2 mean half up,
/// (sum + 2) >> 2; the scalar loop for the rest of the row computes `saturate_cast(sum · 0.25f)`,
/// i.e. rounds half to even.
fn half_by_area(src: &ImageU8, dst_w: usize, dst_h: usize) -> ImageU8 {
    let c = src.channels;
    let row_len = dst_w * c;
    let step = match c {
        1 => 8,
        3 => 48,
        4 => 16,
        _ => 0,
    };
    let simd_end = row_len.checked_div(step).map_or(0, |q| q * step);
    let mut data = Vec::with_capacity(dst_h * row_len);
    let at = |y: usize, x: usize, k: usize| src.data[(y * src.width + x) * c + k] as u32;
    for y in 0..dst_h {
        for e in 0..row_len {
            let (x, k) = (e / c, e % c);
            let (sy, sx) = (2 * y, 2 * x);
            let sum = at(sy, sx, k) + at(sy, sx + 1, k) + at(sy + 1, sx, k) + at(sy + 1, sx + 1, k);
            let v = if e < simd_end { (sum + 2) >> 2 } else { (sum as f32 * 0.25).round_ties_even() as u32 };
            data.push(v as u8);
        }
    }
    ImageU8 { height: dst_h, width: dst_w, channels: c, data }
}
