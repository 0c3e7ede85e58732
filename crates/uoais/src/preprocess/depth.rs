//! `uoais/utils.py normalize_depth`: millimetres → 8-bit, replicated to 3 channels.

use super::image::{check_shape, DepthImage, ImageU8, ShapeError};

/// Clipping range of the inference scripts in mm (the function defaults; the config's
/// DEPTH_RANGE is not used at inference).
pub const DEPTH_MIN_MM: f64 = 250.0;
pub const DEPTH_MAX_MM: f64 = 1500.0;

/// One depth value to its byte: clip to [250, 1500] mm, (d − 250) / 1250 · 255 in float64,
/// truncated toward zero. NaN survives NumPy's clipping and its uint8 cast gives 0 on common
/// platforms, so it maps to 0 (callers reject NaN earlier unless asked not to).
#[inline]
pub fn normalize_depth_value(d: f64) -> u8 {
    if d.is_nan() {
        return 0;
    }
    let d = d.clamp(DEPTH_MIN_MM, DEPTH_MAX_MM);
    let v = (d - DEPTH_MIN_MM) / (DEPTH_MAX_MM - DEPTH_MIN_MM) * 255.0;
    v as u8
}

/// Normalises a depth map in mm to the H×W×3 uint8 image the model sees (before resizing).
pub fn normalize_depth_mm(depth: &DepthImage) -> ImageU8 {
    let mut data = Vec::with_capacity(depth.mm.len() * 3);
    for &d in &depth.mm {
        let v = normalize_depth_value(d as f64);
        data.extend_from_slice(&[v, v, v]);
    }
    ImageU8 { height: depth.height, width: depth.width, channels: 3, data }
}

/// Same for raw 16-bit millimetres (an OSD/OCID depth PNG as `imageio` reads it).
pub fn normalize_depth_u16(mm: &[u16], height: usize, width: usize) -> Result<ImageU8, ShapeError> {
    check_shape(height, width, 1, mm.len())?;
    let mut data = Vec::with_capacity(mm.len() * 3);
    for &d in mm {
        let v = normalize_depth_value(d as f64);
        data.extend_from_slice(&[v, v, v]);
    }
    Ok(ImageU8 { height, width, channels: 3, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_and_truncate() {
        assert_eq!(normalize_depth_value(0.0), 0);
        assert_eq!(normalize_depth_value(250.0), 0);
        // 250 + 1250/255 = 254.90…: the first value that reaches 1.
        assert_eq!(normalize_depth_value(254.0), 0);
        assert_eq!(normalize_depth_value(255.0), 1);
        assert_eq!(normalize_depth_value(1500.0), 255);
        assert_eq!(normalize_depth_value(3000.0), 255);
        assert_eq!(normalize_depth_value(f64::INFINITY), 255);
        assert_eq!(normalize_depth_value(f64::NAN), 0);
        // 875 mm: 625/1250*255 = 127.5 → 127 (truncation, not rounding).
        assert_eq!(normalize_depth_value(875.0), 127);
    }
}
