//! In-memory image types the preprocessing works on: interleaved 8-bit images (H×W×C, row
//! major, the layout NumPy/OpenCV use) and depth maps in millimetres.

use thiserror::Error;

/// A buffer whose length does not match the stated image shape, or an unusable shape.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ShapeError {
    #[error("image buffer has {len} values, expected {height}x{width}x{channels} = {expected}")]
    Length { height: usize, width: usize, channels: usize, len: usize, expected: usize },
    #[error("image of {height}x{width}x{channels} values is too large to address")]
    TooLarge { height: usize, width: usize, channels: usize },
    #[error("image of {height}x{width} pixels is empty")]
    Empty { height: usize, width: usize },
    #[error("{what}: expected {expected} channels, got {got}")]
    Channels { what: &'static str, expected: String, got: usize },
    #[error("{what}: size {a_height}x{a_width} differs from {b_height}x{b_width}")]
    Mismatch { what: &'static str, a_height: usize, a_width: usize, b_height: usize, b_width: usize },
}

/// Interleaved 8-bit image, H×W×C row major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageU8 {
    pub height: usize,
    pub width: usize,
    pub channels: usize,
    pub data: Vec<u8>,
}

impl ImageU8 {
    pub fn new(height: usize, width: usize, channels: usize, data: Vec<u8>) -> Result<Self, ShapeError> {
        check_shape(height, width, channels, data.len())?;
        Ok(ImageU8 { height, width, channels, data })
    }

    pub fn zeros(height: usize, width: usize, channels: usize) -> Self {
        ImageU8 { height, width, channels, data: vec![0; height * width * channels] }
    }

    /// Reverses the channel order of every pixel (RGB ↔ BGR).
    pub fn reversed_channels(&self) -> ImageU8 {
        let mut data = self.data.clone();
        for px in data.chunks_exact_mut(self.channels.max(1)) {
            px.reverse();
        }
        ImageU8 { data, ..*self }
    }
}

/// 8-bit colour image, H×W×3 in R, G, B order (as stored in the file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub height: usize,
    pub width: usize,
    pub rgb: Vec<u8>,
}

impl RgbImage {
    pub fn new(height: usize, width: usize, rgb: Vec<u8>) -> Result<Self, ShapeError> {
        check_shape(height, width, 3, rgb.len())?;
        Ok(RgbImage { height, width, rgb })
    }

    /// The same pixels in OpenCV's B, G, R order (what `cv2.imread` returns).
    pub fn to_bgr(&self) -> ImageU8 {
        ImageU8 { height: self.height, width: self.width, channels: 3, data: self.rgb.clone() }.reversed_channels()
    }
}

/// Depth map in millimetres, H×W; 0 means "no measurement".
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    pub height: usize,
    pub width: usize,
    pub mm: Vec<f32>,
}

impl DepthImage {
    pub fn new(height: usize, width: usize, mm: Vec<f32>) -> Result<Self, ShapeError> {
        check_shape(height, width, 1, mm.len())?;
        Ok(DepthImage { height, width, mm })
    }

    pub fn from_u16(height: usize, width: usize, mm: &[u16]) -> Result<Self, ShapeError> {
        Self::new(height, width, mm.iter().map(|&v| v as f32).collect())
    }
}

/// The number of values of a non-empty height×width×channels image (sizes from a config or a
/// file may be anything, so the product is checked).
pub(crate) fn checked_len(height: usize, width: usize, channels: usize) -> Result<usize, ShapeError> {
    if height == 0 || width == 0 {
        return Err(ShapeError::Empty { height, width });
    }
    height.checked_mul(width).and_then(|n| n.checked_mul(channels)).ok_or(ShapeError::TooLarge { height, width, channels })
}

/// Checks that `len` values make a non-empty height×width×channels image.
pub(crate) fn check_shape(height: usize, width: usize, channels: usize, len: usize) -> Result<(), ShapeError> {
    let expected = checked_len(height, width, channels)?;
    if len != expected {
        return Err(ShapeError::Length { height, width, channels, len, expected });
    }
    Ok(())
}
