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
