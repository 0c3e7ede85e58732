//! OpenCV 4.8 `cv2.inpaint(img, mask, radius, cv2.INPAINT_TELEA)` for 8-bit images, bit for bit,
//! and the depth hole filling of the official scripts built on it (`utils.inpaint_depth`).

mod fmm;
mod queue;
mod telea;

use super::image::{check_shape, ImageU8, ShapeError};

/// `cv2.inpaint(img, mask, radius, cv2.INPAINT_TELEA)` for an 8-bit image with 1 or 3 channels;
/// `mask` is H×W, non-zero = fill. Pixels outside the mask are returned unchanged. (The
/// 3-channel path is the one verified against OpenCV; the 1-channel one follows the same source.)
pub fn inpaint_telea(img: &ImageU8, mask: &[u8], radius: f64) -> Result<ImageU8, ShapeError> {
    let (h, w, c) = (img.height, img.width, img.channels);
    if c != 1 && c != 3 {
        return Err(ShapeError::Channels { what: "Telea inpainting", expected: "1 or 3".into(), got: c });
    }
    check_shape(h, w, c, img.data.len())?;
    if mask.len() != h * w {
        return Err(ShapeError::Length { height: h, width: w, channels: 1, len: mask.len(), expected: h * w });
    }
    // cvRound, clamped to [1, 100] as icvInpaint does.
    let range = if radius.is_nan() { 1 } else { radius.round_ties_even().clamp(1.0, 100.0) as usize };
    let mut out = img.clone();
    // The sampling pattern of OpenCV reads one row/column beyond the neighbour it means on the
    // image border; below 2×2 that would leave the image, and OpenCV reads foreign memory.
    if h < 2 || w < 2 {
        return Ok(out);
    }
    if let Some(marching) = fmm::prepare(mask, h, w, range) {
        telea::fill(marching, &mut out.data, w, c, range);
    }
    Ok(out)
}

/// `uoais/utils.py inpaint_depth` with factor 1: Telea (radius 3) over the pixels whose three
/// channels are all 0, then only the zero entries are replaced (`np.where(depth == 0, inpainted,
/// depth)` element-wise), so non-zero bytes stay bit-exact.
pub fn inpaint_depth(depth3: &ImageU8) -> Result<ImageU8, ShapeError> {
    if depth3.channels != 3 {
        return Err(ShapeError::Channels { what: "depth inpainting", expected: "3".into(), got: depth3.channels });
    }
    check_shape(depth3.height, depth3.width, 3, depth3.data.len())?;
    let mask: Vec<u8> = depth3.data.chunks_exact(3).map(|px| (px == [0, 0, 0]) as u8).collect();
    let inpainted = inpaint_telea(depth3, &mask, 3.0)?;
    let data = depth3.data.iter().zip(&inpainted.data).map(|(&d, &p)| if d == 0 { p } else { d }).collect();
    Ok(ImageU8 { data, ..*depth3 })
}
