//! `PerlinDistortion` of the raw depth (TRAINING.md §3.2): three fractal-noise fields displace
//! each pixel's source row and column (and add a negligible offset).
//!
//! The official code ends up with FastNoiseSIMD's default SimplexFractal (FBM, 3 octaves,
//! lacunarity 2, gain 0.5) because of a misspelt attribute. This is FastNoise's scalar simplex
//! algorithm with those settings — the same noise family, range and spectrum; values are not
//! bit-identical to the SIMD library (neither are the reference's RNG streams reproducible).

use crate::train::rng::TrainRng;
use rand::Rng;
use rayon::prelude::*;

const X_PRIME: i32 = 1619;
const Y_PRIME: i32 = 31337;
const Z_PRIME: i32 = 6971;
const GRAD3: [[f32; 3]; 16] = [
    [1.0, 1.0, 0.0],
    [-1.0, 1.0, 0.0],
    [1.0, -1.0, 0.0],
    [-1.0, -1.0, 0.0],
    [1.0, 0.0, 1.0],
    [-1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
    [-1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0],
    [0.0, -1.0, 1.0],
    [0.0, 1.0, -1.0],
    [0.0, -1.0, -1.0],
    [1.0, 1.0, 0.0],
    [0.0, -1.0, 1.0],
    [-1.0, 1.0, 0.0],
    [0.0, -1.0, -1.0],
];

fn grad_coord(seed: i32, x: i32, y: i32, z: i32, xd: f32, yd: f32, zd: f32) -> f32 {
    let mut hash = seed ^ X_PRIME.wrapping_mul(x) ^ Y_PRIME.wrapping_mul(y) ^ Z_PRIME.wrapping_mul(z);
    hash = hash.wrapping_mul(hash).wrapping_mul(hash).wrapping_mul(60493);
    hash = (hash >> 13) ^ hash;
    let g = GRAD3[(hash & 15) as usize];
    xd * g[0] + yd * g[1] + zd * g[2]
}

/// 3-D simplex noise in ≈ [−1, 1].
pub fn simplex3(seed: i32, x: f32, y: f32, z: f32) -> f32 {
    const F3: f32 = 1.0 / 3.0;
    const G3: f32 = 1.0 / 6.0;
    let t = (x + y + z) * F3;
    let i = (x + t).floor() as i32;
    let j = (y + t).floor() as i32;
    let k = (z + t).floor() as i32;
    let t = (i + j + k) as f32 * G3;
    let x0 = x - (i as f32 - t);
    let y0 = y - (j as f32 - t);
    let z0 = z - (k as f32 - t);
    let (i1, j1, k1, i2, j2, k2) = if x0 >= y0 {
        if y0 >= z0 {
            (1, 0, 0, 1, 1, 0)
        } else if x0 >= z0 {
            (1, 0, 0, 1, 0, 1)
        } else {
            (0, 0, 1, 1, 0, 1)
        }
    } else if y0 < z0 {
        (0, 0, 1, 0, 1, 1)
    } else if x0 < z0 {
        (0, 1, 0, 0, 1, 1)
    } else {
        (0, 1, 0, 1, 1, 0)
    };
    let corners = [
        (0, 0, 0, x0, y0, z0),
        (i1, j1, k1, x0 - i1 as f32 + G3, y0 - j1 as f32 + G3, z0 - k1 as f32 + G3),
        (i2, j2, k2, x0 - i2 as f32 + 2.0 * G3, y0 - j2 as f32 + 2.0 * G3, z0 - k2 as f32 + 2.0 * G3),
        (1, 1, 1, x0 - 1.0 + 3.0 * G3, y0 - 1.0 + 3.0 * G3, z0 - 1.0 + 3.0 * G3),
    ];
    let mut n = 0.0;
    for (di, dj, dk, xd, yd, zd) in corners {
        let t = 0.6 - xd * xd - yd * yd - zd * zd;
        if t > 0.0 {
            let t2 = t * t;
            n += t2 * t2 * grad_coord(seed, i + di, j + dj, k + dk, xd, yd, zd);
        }
    }
    32.0 * n
}

/// FBM over 3 octaves (lacunarity 2, gain 0.5), normalised to the simplex range.
pub fn simplex_fractal3(seed: i32, mut x: f32, mut y: f32, mut z: f32) -> f32 {
    let mut sum = simplex3(seed, x, y, z);
    let mut amp = 1.0;
    for o in 1..3 {
        x *= 2.0;
        y *= 2.0;
        z *= 2.0;
        amp *= 0.5;
        sum += simplex3(seed.wrapping_add(o), x, y, z) * amp;
    }
    sum / 1.75
}

/// A `height × width` field: value (i, j) = noise(i·f, j·f, 1·f).
pub fn noise_field(seed: i32, frequency: f32, height: usize, width: usize) -> Vec<f32> {
    let mut out = vec![0f32; height * width];
    out.par_chunks_mut(width).enumerate().for_each(|(i, row)| {
        for (j, v) in row.iter_mut().enumerate() {
            *v = simplex_fractal3(seed, i as f32 * frequency, j as f32 * frequency, frequency);
        }
    });
    out
}

/// Distorts the raw float depth in place with parameters drawn from `rng` in the official
/// order (fx, fy, fz, wxy, wz, then the three noise seeds).
pub fn perlin_distortion(depth: &mut [f32], height: usize, width: usize, rng: &mut TrainRng) {
    let fx = rng.gen_range(0.0001f64..0.1) as f32;
    let fy = rng.gen_range(0.0001f64..0.1) as f32;
    let fz = rng.gen_range(0.01f64..0.1) as f32;
    let wxy = rng.gen_range(0.0f64..10.0) as f32;
    let wz = rng.gen_range(0.0f64..0.005) as f32;
    let seeds: [i32; 3] = [rng.gen(), rng.gen(), rng.gen()];
    let nx = noise_field(seeds[0], fx, height, width);
    let ny = noise_field(seeds[1], fy, height, width);
    let nz = noise_field(seeds[2], fz, height, width);
    let src = depth.to_vec();
    depth.par_chunks_mut(width).enumerate().for_each(|(i, row)| {
        for (j, d) in row.iter_mut().enumerate() {
            let k = i * width + j;
            // int16 conversion truncates toward zero, then the index is clipped.
            let r = ((i as f32 + wxy * nx[k]) as i16).clamp(0, height as i16 - 1) as usize;
            let c = ((j as f32 + wxy * ny[k]) as i16).clamp(0, width as i16 - 1) as usize;
            *d = src[r * width + c] + wz * nz[k];
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_bounded_smooth_and_seed_dependent() {
        let a = noise_field(1, 0.05, 60, 80);
        let b = noise_field(2, 0.05, 60, 80);
        assert!(a.iter().all(|v| v.abs() <= 1.2));
        assert!(a.iter().map(|v| v.abs()).fold(0.0, f32::max) > 0.2);
        assert_ne!(a, b);
        // neighbouring samples at low frequency are close
        let max_step = a.windows(2).take(79).map(|w| (w[1] - w[0]).abs()).fold(0.0, f32::max);
        assert!(max_step < 0.3, "{max_step}");
    }

    #[test]
    fn distortion_moves_pixels_by_at_most_ten() {
        let (h, w) = (48, 64);
        let mut d: Vec<f32> = (0..h * w).map(|k| (k % w) as f32 * 100.0).collect();
        perlin_distortion(&mut d, h, w, &mut crate::train::rng::seeded(5, 0));
        for (k, v) in d.iter().enumerate() {
            let col = (v / 100.0).round() as i64;
            assert!((col - (k % w) as i64).abs() <= 10);
        }
    }
}
