//! Splitting a conv's output into blocks that threads compute independently, and the shared
//! output buffer they write their disjoint parts of.

use rayon::prelude::*;
use std::mem::MaybeUninit;

/// `n_items` split into contiguous ranges of about `target` items, the number of ranges a
/// multiple of the thread count (so no thread idles at the end) unless items run out.
pub fn split(n_items: usize, target: usize) -> Vec<std::ops::Range<usize>> {
    if n_items == 0 {
        return Vec::new();
    }
    let threads = rayon::current_num_threads().max(1);
    let mut blocks = n_items.div_ceil(target.max(1));
    blocks = blocks.div_ceil(threads) * threads;
    blocks = blocks.min(n_items);
    let size = n_items.div_ceil(blocks);
    (0..n_items.div_ceil(size)).map(|b| b * size..((b + 1) * size).min(n_items)).collect()
}

/// Runs `f` on every block, in parallel when there is more than one.
pub fn for_each_block(blocks: &[std::ops::Range<usize>], f: impl Fn(std::ops::Range<usize>) + Sync) {
    if blocks.len() == 1 {
        f(blocks[0].clone());
    } else {
        blocks.par_iter().for_each(|r| f(r.clone()));
    }
}

/// An output buffer that parallel blocks fill at disjoint positions.
pub struct SharedOut {
    ptr: *mut f32,
    len: usize,
}

// SAFETY: blocks only write through `slice`, and callers guarantee their ranges are disjoint.
unsafe impl Send for SharedOut {}
unsafe impl Sync for SharedOut {}

impl SharedOut {
    /// The first `len` elements of `v`'s spare capacity (uninitialised: the caller writes every
    /// element before `set_len(len)`; nothing reads them before).
    pub fn from_spare(v: &mut Vec<f32>, len: usize) -> Self {
        v.reserve(len.saturating_sub(v.len()));
        assert!(v.is_empty() && v.capacity() >= len, "SharedOut: needs an empty vector");
        SharedOut { ptr: v.as_mut_ptr(), len }
    }

    /// `buf[start..start + len]`, for writing (the memory may be uninitialised).
    ///
    /// # Safety
    /// No other thread may access these elements while the slice is alive, and the buffer must
    /// outlive it.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn slice(&self, start: usize, len: usize) -> &mut [MaybeUninit<f32>] {
        assert!(start + len <= self.len, "SharedOut: {start}+{len} out of {}", self.len);
        std::slice::from_raw_parts_mut(self.ptr.add(start).cast::<MaybeUninit<f32>>(), len)
    }
}

/// `dst[i] = act(src[i] + b)` (ReLU if `relu`), for `dst.len()` elements.
#[inline(always)]
pub fn write_act(dst: &mut [MaybeUninit<f32>], src: &[f32], b: f32, relu: bool) {
    let src = &src[..dst.len()];
    if relu {
        dst.iter_mut().zip(src).for_each(|(d, &v)| *d = MaybeUninit::new((v + b).max(0.0)));
    } else {
        dst.iter_mut().zip(src).for_each(|(d, &v)| *d = MaybeUninit::new(v + b));
    }
}

/// `dst[i] = relu(src[i] + b + res[i])`, summed in that order (the unfused conv, then the
/// residual add, round the same way).
#[inline(always)]
pub fn write_residual_relu(dst: &mut [MaybeUninit<f32>], src: &[f32], b: f32, res: &[f32]) {
    let (src, res) = (&src[..dst.len()], &res[..dst.len()]);
    dst.iter_mut().zip(src).zip(res).for_each(|((d, &v), &r)| *d = MaybeUninit::new((v + b + r).max(0.0)));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_covers_every_item_once() {
        for (n, t) in [(1, 8), (7, 3), (100, 7), (4900, 113), (5, 100)] {
            let b = split(n, t);
            assert_eq!(b.first().map(|r| r.start), Some(0));
            assert_eq!(b.last().map(|r| r.end), Some(n));
            assert!(b.windows(2).all(|w| w[0].end == w[1].start && !w[0].is_empty()));
        }
        assert!(split(0, 4).is_empty());
    }
}
