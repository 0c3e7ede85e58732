//! Sensor-like depth artefacts, applied to a copy of the exact depth after the ground truth is
//! taken: missing returns at depth edges, random holes, distance-dependent noise and the depth
//! quantisation of a stereo sensor (disparity steps).

use rand::Rng;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// Noise σ (m) = `sigma_base + sigma_quad · z²` (stereo error grows with z²).
    pub sigma_base: f64,
    pub sigma_quad: f64,
    /// A depth jump larger than this (m) to a neighbour marks an edge pixel.
    pub edge_jump: f64,
    /// Probability that an edge pixel has no measurement.
    pub edge_dropout: f64,
    /// Up to this many random elliptic holes (specular / dark spots) per image.
    pub max_holes: usize,
    /// Stereo baseline (m) and disparity resolution (pixels) for the quantisation.
    pub baseline: f64,
    pub disparity_step: f64,
    /// Beyond this range (m) nothing is measured.
    pub max_range: f64,
    /// Bands without depth along the image borders, as a depth camera registered to a wider
    /// colour camera leaves them (the OSD frames: up to ~10 % of the top and right). Off by
    /// default, so existing seeds keep their images.
    pub border_bands: bool,
}

impl Default for SensorModel {
    /// Roughly a RealSense D435 at 640×480.
    fn default() -> Self {
        SensorModel {
            sigma_base: 0.0004,
            sigma_quad: 0.0012,
            edge_jump: 0.015,
            edge_dropout: 0.5,
            max_holes: 5,
            baseline: 0.05,
            disparity_step: 1.0 / 16.0,
            max_range: 4.0,
            border_bands: false,
        }
    }
}

/// Approximately standard normal sample: the Irwin–Hall sum of four 16-bit uniforms from one
/// random u64 (mean 0, variance 1, tails cut at ±3.46σ). Sensor noise needs the shape, not exact
/// tails, and this is ~10× cheaper than Box–Muller per pixel.
pub fn gaussian(rng: &mut impl Rng) -> f64 {
    let r: u64 = rng.gen();
    let sum = (r & 0xFFFF) + ((r >> 16) & 0xFFFF) + ((r >> 32) & 0xFFFF) + (r >> 48);
    // Each term has mean 32767.5 and variance (65536² − 1) / 12.
    const MEAN: f64 = 4.0 * 32767.5;
    const INV_SD: f64 = 1.0 / 37837.22621; // sqrt(4 · (65536² − 1) / 12)
    (sum as f64 - MEAN) * INV_SD
}

impl SensorModel {
    /// Noisy copy of `depth` (m, 0 = no return) for an image of width `w` and focal length `fx`.
    pub fn apply(&self, depth: &[f32], w: usize, fx: f64, rng: &mut impl Rng) -> Vec<f32> {
        let h = depth.len() / w.max(1);
        let mut out = depth.to_vec();
        // Edge dropout, judged on the exact depth.
        for y in 0..h {
            for x in 0..w {
                let z = depth[y * w + x];
                if z <= 0.0 {
                    continue;
                }
                let mut edge = false;
                for (dx, dy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let n = depth[ny as usize * w + nx as usize];
                    // Only the far side of a jump loses its return (it is shadowed for one camera).
                    if n <= 0.0 || (z - n) as f64 > self.edge_jump {
                        edge = true;
                    }
                }
                if edge && rng.gen_bool(self.edge_dropout) {
                    out[y * w + x] = 0.0;
                    if rng.gen_bool(0.5) && x + 1 < w {
                        out[y * w + x + 1] = 0.0;
                    }
                }
            }
        }
        // Random holes.
        for _ in 0..rng.gen_range(0..=self.max_holes) {
            let (cx, cy) = (rng.gen_range(0.0..w as f64), rng.gen_range(0.0..h as f64));
            let (rx, ry) = (rng.gen_range(1.0..w as f64 / 40.0 + 2.0), rng.gen_range(1.0..h as f64 / 40.0 + 2.0));
            let (x0, x1) = ((cx - rx).max(0.0) as usize, ((cx + rx) as usize).min(w - 1));
            let (y0, y1) = ((cy - ry).max(0.0) as usize, ((cy + ry) as usize).min(h - 1));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let (u, v) = ((x as f64 - cx) / rx, (y as f64 - cy) / ry);
                    if u * u + v * v <= 1.0 {
                        out[y * w + x] = 0.0;
                    }
                }
            }
        }
        // Noise, then disparity quantisation, then range.
        let fb = fx * self.baseline;
        for z in out.iter_mut() {
            if *z <= 0.0 {
                continue;
            }
            let zf = *z as f64;
            let noisy = zf + (self.sigma_base + self.sigma_quad * zf * zf) * gaussian(rng);
            let d = (((fb / noisy.max(1e-3)) / self.disparity_step + 0.5) as u64) as f64 * self.disparity_step;
            let q = if d > 0.0 { fb / d } else { 0.0 };
            *z = if q > 0.0 && q <= self.max_range { q as f32 } else { 0.0 };
        }
        if self.border_bands {
            blank_border_bands(&mut out, w, h, rng);
        }
        out
    }
}

/// Registration borders: with probability 0.8 a band along the top and one along the right
/// (up to 10 % of the side), with probability 0.3 each a thinner one (up to 5 %) at the bottom and
/// the left, set to "no measurement".
fn blank_border_bands(depth: &mut [f32], w: usize, h: usize, rng: &mut impl Rng) {
    let mut band = |p: f64, max_frac: f64, side: usize| if rng.gen_bool(p) { rng.gen_range(0.0..max_frac * side as f64) as usize } else { 0 };
    let (top, right, bottom, left) = (band(0.8, 0.10, h), band(0.8, 0.10, w), band(0.3, 0.05, h), band(0.3, 0.05, w));
    for y in 0..h {
        for x in 0..w {
            if y < top || y + bottom >= h || x < left || x + right >= w {
                depth[y * w + x] = 0.0;
            }
        }
    }
}

/// Additive per-channel colour noise (σ in 8-bit levels).
pub fn colour_noise(rgb: &mut [u8], sigma: f64, rng: &mut impl Rng) {
    for v in rgb.iter_mut() {
        let n = (*v as f64 + sigma * gaussian(rng) + 0.5).clamp(0.0, 255.0);
        *v = n as u8; // truncation of x + 0.5 = rounding for x ≥ 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn border_bands_blank_only_the_borders() {
        let (w, h) = (64, 48);
        let depth = vec![0.8f32; w * h];
        let plain = SensorModel::default();
        let banded = SensorModel { border_bands: true, ..plain };
        let mut seen_top = false;
        for seed in 0..20 {
            let a = plain.apply(&depth, w, 60.0, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
            let b = banded.apply(&depth, w, 60.0, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
            // The same draws before the bands: every pixel is the plain value or blanked.
            assert!(a.iter().zip(&b).all(|(x, y)| *y == *x || *y == 0.0), "seed {seed}");
            // Blanked pixels that the plain model kept lie in 10 % bands at the borders.
            for (i, (x, y)) in a.iter().zip(&b).enumerate() {
                if *x > 0.0 && *y == 0.0 {
                    let (px, py) = (i % w, i / w);
                    assert!(py < h / 10 + 1 || px + w / 10 + 1 >= w || py + h / 20 + 1 >= h || px < w / 20 + 1, "({px}, {py})");
                    seen_top |= py == 0;
                }
            }
        }
        assert!(seen_top, "some seed blanks a top band");
    }

    #[test]
    fn fast_gaussian_has_unit_moments() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.01, "mean {mean} var {var}");
    }

    #[test]
    fn artefacts_only_remove_or_perturb_measurements() {
        let (w, h) = (64, 48);
        // A step: near plane on the left half, far plane on the right.
        let depth: Vec<f32> = (0..w * h).map(|i| if i % w < w / 2 { 0.6 } else { 1.2 }).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let out = SensorModel::default().apply(&depth, w, 61.5, &mut rng);
        let mut dropped_at_edge = 0;
        for (i, (&a, &b)) in depth.iter().zip(&out).enumerate() {
            if b == 0.0 {
                dropped_at_edge += (i % w == w / 2) as usize;
                continue;
            }
            assert!((a - b).abs() < 0.05 * a, "pixel {i}: {a} -> {b}");
        }
        assert!(dropped_at_edge > 0, "no dropout on the far side of the depth edge");
    }
}
