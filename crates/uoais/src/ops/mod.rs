//! Tensor operations candle lacks or that need a specific numerical behaviour.

pub mod conv;
pub mod conv_transpose;
pub mod frozen_bn;
pub mod max_pool;
pub mod nms;
pub mod roi_align;

/// The `len` values of a contiguous custom-op input; `op` names it in errors.
pub(crate) fn contiguous_slice<'a, T>(data: &'a [T], layout: &candle_core::Layout, len: usize, op: &str) -> candle_core::Result<&'a [T]> {
    match layout.contiguous_offsets() {
        Some((a, b)) if b - a == len => Ok(&data[a..b]),
        Some((a, b)) => candle_core::bail!("{op}: input has {} values, expected {len}", b - a),
        None => candle_core::bail!("{op}: input must be contiguous"),
    }
}
