//! Size limits shared by every reader, writer and the predictor.

/// The largest image (height · width) any input, output or saved prediction may have: 2^28
/// pixels (16384 × 16384). Above it a size in a file is taken as corrupt rather than allocated.
pub const MAX_IMAGE_PIXELS: usize = 1 << 28;
