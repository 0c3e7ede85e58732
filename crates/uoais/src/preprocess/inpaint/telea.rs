//! The fill itself (`icvTeleaInpaintFMM`, OpenCV 4.8): pixels are taken from the narrow band in
//! arrival-time order and each newly reached unknown pixel gets the weighted average of the known
//! pixels within `range`, plus OpenCV's gradient term.
//!
//! Reproduced quirks (they change output bytes, so they stay):
//! * sample rows/columns are taken at `km = k-1+(k==1)`, `lm = l-1+(l==1)` (the first image
//!   row/column samples row/column 1 instead) and `kp`, `lp` likewise at the last one;
//! * the central image gradient is multiplied by 2 instead of halved;
//! * the result is `round_half_even(value + 0.5)` (an explicit +0.5 before `saturate_cast`);
//! * float/double promotions as the C++ expressions evaluate them. `fabs` and `sqrt` are the C
//!   double functions there (a float argument is promoted and the rest of the expression is
//!   double): with `1 + fabs(ΔT)` rounded to float instead, 42 bytes of the 1280×720 fixture
//!   differ.

use super::fmm::{arrival_time, neighbours4, Grid, Marching, BAND, INSIDE, KNOWN};

/// Fills `out` (h×w×channels, channels 1 or 3) in place.
pub(crate) fn fill(m: Marching, out: &mut [u8], w: usize, channels: usize, range: usize) {
    let Marching { mut state, mut t, mut queue } = m;
    let (rows, cols) = (state.rows, state.cols);
    let r = range as isize;
    while let Some((ii, jj)) = queue.pop() {
        state.set(ii, jj, KNOWN);
        for (i, j) in neighbours4(ii, jj) {
            if i == 0 || j == 0 || i >= rows - 1 || j >= cols - 1 || state.at(i, j) != INSIDE {
                continue;
            }
            let dist = arrival_time(&state, &t, i, j);
            t.set(i, j, dist);
            let grad_t = time_gradient(&state, &t, i, j);
            let mut acc = [Accum::default(); 3];
            for k in (i as isize - r)..=(i as isize + r) {
                if k <= 0 || k >= rows as isize - 1 {
                    continue;
                }
                let k = k as usize;
                let km = k - 1 + (k == 1) as usize;
                let kp = k - 1 - (k == rows - 2) as usize;
                for l in (j as isize - r)..=(j as isize + r) {
                    if l <= 0 || l >= cols as isize - 1 {
                        continue;
                    }
                    let l = l as usize;
                    let (dk, dl) = (k as isize - i as isize, l as isize - j as isize);
                    if state.at(k, l) == INSIDE || dk * dk + dl * dl > r * r {
                        continue;
                    }
                    let lm = l - 1 + (l == 1) as usize;
                    let lp = l - 1 - (l == cols - 2) as usize;
                    let ry = (i as isize - k as isize) as f32;
                    let rx = (j as isize - l as isize) as f32;
                    let len2 = rx * rx + ry * ry;
                    let dst = (1.0 / (len2 as f64 * (len2 as f64).sqrt())) as f32;
                    let lev = (1.0 / (1.0 + ((t.at(k, l) - t.at(i, j)).abs() as f64))) as f32;
                    let mut dir = rx * grad_t.0 + ry * grad_t.1;
                    if (dir.abs() as f64) <= 0.01 {
                        dir = 0.000001f32;
                    }
                    let wgt = (dst * lev * dir).abs();
                    let px = |y: usize, x: usize, c: usize| out[(y * w + x) * channels + c] as i32;
                    let known = |y: usize, x: usize| state.at(y, x) != INSIDE;
                    for (c, a) in acc.iter_mut().enumerate().take(channels) {
                        let gx = match (known(k, l + 1), known(k, l - 1)) {
                            (true, true) => (px(km, lp + 1, c) - px(km, lm - 1, c)) as f32 * 2.0,
                            (true, false) => (px(km, lp + 1, c) - px(km, lm, c)) as f32,
                            (false, true) => (px(km, lp, c) - px(km, lm - 1, c)) as f32,
                            (false, false) => 0.0,
                        };
                        let gy = match (known(k + 1, l), known(k - 1, l)) {
                            (true, true) => (px(kp + 1, lm, c) - px(km - 1, lm, c)) as f32 * 2.0,
                            (true, false) => (px(kp + 1, lm, c) - px(km, lm, c)) as f32,
                            (false, true) => (px(kp, lm, c) - px(km - 1, lm, c)) as f32,
                            (false, false) => 0.0,
                        };
                        a.ia += wgt * px(km, lm, c) as f32;
                        a.jx -= wgt * (gx * rx);
                        a.jy -= wgt * (gy * ry);
                        a.s += wgt;
                    }
                }
            }
            for (c, a) in acc.iter().enumerate().take(channels) {
                out[((i - 1) * w + (j - 1)) * channels + c] = a.value();
            }
            state.set(i, j, BAND);
            queue.push(i, j, dist);
        }
    }
}

/// Per-channel sums of one fill: weighted intensity, gradient term and total weight.
#[derive(Debug, Clone, Copy)]
struct Accum {
    ia: f32,
    jx: f32,
    jy: f32,
    s: f32,
}

impl Default for Accum {
    fn default() -> Self {
        Accum { ia: 0.0, jx: 0.0, jy: 0.0, s: 1.0e-20 }
    }
}

impl Accum {
    /// `saturate_cast<uchar>((float)(Ia/s + (Jx+Jy)/(sqrt(Jx²+Jy²)+1e-20f) + 0.5f))`, the part
    /// right of `Ia/s` in double.
    fn value(&self) -> u8 {
        let norm = ((self.jx * self.jx + self.jy * self.jy) as f64).sqrt() + 1.0e-20f32 as f64;
        let sat = ((self.ia / self.s) as f64 + (self.jx + self.jy) as f64 / norm + 0.5f32 as f64) as f32;
        saturate_u8(sat)
    }
}

/// OpenCV's `saturate_cast<uchar>(float)`: round half to even, then clamp.
fn saturate_u8(v: f32) -> u8 {
    let r = v.round_ties_even();
    if r.is_nan() {
        0
    } else {
        r.clamp(0.0, 255.0) as u8
    }
}

/// One-sided or central difference of the arrival time at (i, j), using only known neighbours.
fn time_gradient(state: &Grid<u8>, t: &Grid<f32>, i: usize, j: usize) -> (f32, f32) {
    let known = |y: usize, x: usize| state.at(y, x) != INSIDE;
    let gx = match (known(i, j + 1), known(i, j - 1)) {
        (true, true) => (t.at(i, j + 1) - t.at(i, j - 1)) * 0.5,
        (true, false) => t.at(i, j + 1) - t.at(i, j),
        (false, true) => t.at(i, j) - t.at(i, j - 1),
        (false, false) => 0.0,
    };
    let gy = match (known(i + 1, j), known(i - 1, j)) {
        (true, true) => (t.at(i + 1, j) - t.at(i - 1, j)) * 0.5,
        (true, false) => t.at(i + 1, j) - t.at(i, j),
        (false, true) => t.at(i, j) - t.at(i - 1, j),
        (false, false) => 0.0,
    };
    (gx, gy)
}
