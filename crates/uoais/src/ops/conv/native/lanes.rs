//! `V8`: eight f32 lanes with elementwise arithmetic, so the Winograd transforms can be written
//! as formulas and still compile to one AVX register per value.

use std::ops::{Add, Mul, Sub};

pub const LANES: usize = 8;

#[derive(Clone, Copy, Default)]
#[repr(align(32))]
pub struct V8(pub [f32; LANES]);

impl Add for V8 {
    type Output = V8;
    #[inline(always)]
    fn add(self, o: V8) -> V8 {
        V8(std::array::from_fn(|l| self.0[l] + o.0[l]))
    }
}

impl Sub for V8 {
    type Output = V8;
    #[inline(always)]
    fn sub(self, o: V8) -> V8 {
        V8(std::array::from_fn(|l| self.0[l] - o.0[l]))
    }
}

impl Mul<f32> for V8 {
    type Output = V8;
    #[inline(always)]
    fn mul(self, s: f32) -> V8 {
        V8(std::array::from_fn(|l| self.0[l] * s))
    }
}

impl V8 {
    /// The first `lanes` elements of `src`, zeros after.
    #[inline(always)]
    pub fn load(src: &[f32], lanes: usize) -> V8 {
        let mut v = V8::default();
        if lanes == LANES {
            v.0.copy_from_slice(&src[..LANES]);
        } else {
            v.0[..lanes].iter_mut().zip(src).for_each(|(d, s)| *d = *s);
        }
        v
    }

    /// Writes the first `lanes` lanes to `dst`.
    #[inline(always)]
    pub fn store(&self, dst: &mut [f32], lanes: usize) {
        if lanes == LANES {
            dst[..LANES].copy_from_slice(&self.0);
        } else {
            dst[..lanes].iter_mut().zip(&self.0).for_each(|(d, s)| *d = *s);
        }
    }
}

/// The 8×8 transpose, `out[j].0[i] == rows[i].0[j]`: eight tiles' rows of taps, each loaded as
/// one vector, become one vector per tap with the tiles as lanes (instead of a scalar load and
/// a stack store per lane, then a vector reload that store forwarding cannot serve).
///
/// # Safety
/// The CPU has AVX.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub unsafe fn transpose8(rows: [V8; LANES]) -> [V8; LANES] {
    use std::arch::x86_64::*;
    let r = std::mem::transmute::<[V8; LANES], [__m256; LANES]>(rows);
    let t0 = _mm256_unpacklo_ps(r[0], r[1]);
    let t1 = _mm256_unpackhi_ps(r[0], r[1]);
    let t2 = _mm256_unpacklo_ps(r[2], r[3]);
    let t3 = _mm256_unpackhi_ps(r[2], r[3]);
    let t4 = _mm256_unpacklo_ps(r[4], r[5]);
    let t5 = _mm256_unpackhi_ps(r[4], r[5]);
    let t6 = _mm256_unpacklo_ps(r[6], r[7]);
    let t7 = _mm256_unpackhi_ps(r[6], r[7]);
    let s0 = _mm256_shuffle_ps::<0x44>(t0, t2);
    let s1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
    let s2 = _mm256_shuffle_ps::<0x44>(t1, t3);
    let s3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
    let s4 = _mm256_shuffle_ps::<0x44>(t4, t6);
    let s5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
    let s6 = _mm256_shuffle_ps::<0x44>(t5, t7);
    let s7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
    let out = [
        _mm256_permute2f128_ps::<0x20>(s0, s4),
        _mm256_permute2f128_ps::<0x20>(s1, s5),
        _mm256_permute2f128_ps::<0x20>(s2, s6),
        _mm256_permute2f128_ps::<0x20>(s3, s7),
        _mm256_permute2f128_ps::<0x31>(s0, s4),
        _mm256_permute2f128_ps::<0x31>(s1, s5),
        _mm256_permute2f128_ps::<0x31>(s2, s6),
        _mm256_permute2f128_ps::<0x31>(s3, s7),
    ];
    std::mem::transmute::<[__m256; LANES], [V8; LANES]>(out)
}

/// Whether the CPU has AVX2 and FMA (checked once): the kernels then run copies of their hot
/// loops compiled for them (the crate itself targets baseline x86-64, i.e. 4-wide SSE).
pub fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static HAS: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *HAS.get_or_init(|| std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    #[test]
    fn transpose8_swaps_rows_and_lanes() {
        assert!(std::is_x86_feature_detected!("avx"), "x86-64 test machines have AVX");
        let rows: [V8; LANES] = std::array::from_fn(|i| V8(std::array::from_fn(|j| (10 * i + j) as f32)));
        // SAFETY: the CPU has AVX (asserted).
        let t = unsafe { transpose8(rows) };
        for i in 0..LANES {
            for j in 0..LANES {
                assert_eq!(t[j].0[i], rows[i].0[j], "element ({i}, {j})");
            }
        }
    }
}
