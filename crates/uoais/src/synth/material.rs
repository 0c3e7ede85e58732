//! Surface colours: a base colour with an optional procedural pattern evaluated at the world
//! position of the shaded point (so no texture coordinates are needed on any mesh).

use super::math::Vec3;
use rand::Rng;

pub type Rgb = [f64; 3];

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pattern {
    Solid,
    /// Parallel bands across `dir` with the given period (m).
    Stripes { dir: Vec3, period: f64 },
    Checker { size: f64 },
    /// Smooth value noise blending the two colours, feature size `scale` (m).
    Noise { scale: f64 },
    /// Wood-like rings: noise-perturbed bands around the z axis through `centre`.
    Grain { centre: Vec3, period: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    pub base: Rgb,
    pub second: Rgb,
    pub pattern: Pattern,
    pub seed: u32,
}

impl Material {
    pub fn solid(c: Rgb) -> Material {
        Material { base: c, second: c, pattern: Pattern::Solid, seed: 0 }
    }

    /// Diffuse reflectance (0..1 per channel) at world point `p`.
    pub fn albedo(&self, p: Vec3) -> Rgb {
        let t = match self.pattern {
            Pattern::Solid => 0.0,
            Pattern::Stripes { dir, period } => ((p.dot(dir) / period).rem_euclid(1.0) < 0.5) as u8 as f64,
            Pattern::Checker { size } => {
                let k = (p.x / size).floor() as i64 + (p.y / size).floor() as i64 + (p.z / size).floor() as i64;
                (k.rem_euclid(2)) as f64
            }
            Pattern::Noise { scale } => {
                let n = 0.65 * value_noise(p * (1.0 / scale), self.seed) + 0.35 * value_noise(p * (2.3 / scale), self.seed ^ 0x9e37);
                smooth(0.3, 0.7, n)
            }
            Pattern::Grain { centre, period } => {
                let d = p - centre;
                let r = (d.x * d.x + d.y * d.y).sqrt() + 0.4 * period * value_noise(p * (8.0 / period), self.seed);
                let s = (r / period).rem_euclid(1.0);
                smooth(0.55, 0.8, s)
            }
        };
        let mix = |a: f64, b: f64| a + (b - a) * t;
        [mix(self.base[0], self.second[0]), mix(self.base[1], self.second[1]), mix(self.base[2], self.second[2])]
    }

    /// A random object material: saturated colour, half of them patterned.
    pub fn random_object(rng: &mut impl Rng) -> Material {
        let base = random_colour(rng, 0.35..0.95, 0.25..0.95);
        let second = if rng.gen_bool(0.5) { random_colour(rng, 0.2..0.9, 0.2..0.95) } else { scale(base, rng.gen_range(0.4..0.75)) };
        let pattern = match rng.gen_range(0..10) {
            0..=4 => Pattern::Solid,
            5 | 6 => Pattern::Stripes { dir: random_dir(rng), period: rng.gen_range(0.008..0.04) },
            7 => Pattern::Checker { size: rng.gen_range(0.006..0.025) },
            _ => Pattern::Noise { scale: rng.gen_range(0.005..0.03) },
        };
        Material { base, second, pattern, seed: rng.gen() }
    }

    /// A random support (table top / bin) material: duller colours, larger patterns.
    pub fn random_support(rng: &mut impl Rng) -> Material {
        let base = random_colour(rng, 0.05..0.5, 0.25..0.85);
        let second = scale(base, rng.gen_range(0.6..0.9));
        let pattern = match rng.gen_range(0..4) {
            0 => Pattern::Solid,
            1 => Pattern::Grain { centre: Vec3 { x: rng.gen_range(-2.0..2.0), y: -3.0, z: 0.0 }, period: rng.gen_range(0.01..0.03) },
            2 => Pattern::Checker { size: rng.gen_range(0.03..0.1) },
            _ => Pattern::Noise { scale: rng.gen_range(0.02..0.1) },
        };
        Material { base, second, pattern, seed: rng.gen() }
    }
}

fn scale(c: Rgb, s: f64) -> Rgb {
    [c[0] * s, c[1] * s, c[2] * s]
}

fn random_dir(rng: &mut impl Rng) -> Vec3 {
    Vec3 { x: rng.gen_range(-1.0..1.0), y: rng.gen_range(-1.0..1.0), z: rng.gen_range(-1.0..1.0) }.normalized()
}

fn random_colour(rng: &mut impl Rng, sat: std::ops::Range<f64>, val: std::ops::Range<f64>) -> Rgb {
    hsv(rng.gen_range(0.0..1.0), rng.gen_range(sat), rng.gen_range(val))
}

pub fn hsv(h: f64, s: f64, v: f64) -> Rgb {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - f * s), v * (1.0 - (1.0 - f) * s));
    match (i as i64).rem_euclid(6) {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

fn smooth(a: f64, b: f64, x: f64) -> f64 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn hash(x: i64, y: i64, z: i64, seed: u32) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9)
        ^ (seed as u64).wrapping_mul(0x27D4_EB2F_1656_67C5);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Trilinear value noise in [0, 1] with smoothstep interpolation.
pub fn value_noise(p: Vec3, seed: u32) -> f64 {
    let (fx, fy, fz) = (p.x.floor(), p.y.floor(), p.z.floor());
    let (ix, iy, iz) = (fx as i64, fy as i64, fz as i64);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (tx, ty, tz) = (s(p.x - fx), s(p.y - fy), s(p.z - fz));
    let l = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let c = |dx, dy, dz| hash(ix + dx, iy + dy, iz + dz, seed);
    let x00 = l(c(0, 0, 0), c(1, 0, 0), tx);
    let x10 = l(c(0, 1, 0), c(1, 1, 0), tx);
    let x01 = l(c(0, 0, 1), c(1, 0, 1), tx);
    let x11 = l(c(0, 1, 1), c(1, 1, 1), tx);
    l(l(x00, x10, ty), l(x01, x11, ty), tz)
}
