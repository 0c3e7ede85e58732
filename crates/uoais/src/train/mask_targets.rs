//! 28×28 mask targets: detectron2 `BitMasks.crop_and_resize` = torchvision ROIAlign
//! (aligned, spatial scale 1, adaptive sampling) on the full-resolution mask as float,
//! thresholded at 0.5 (TRAINING.md §6.4).
//!
//! One channel and a handful of boxes per image: a direct scalar port of torchvision's CPU
//! kernel in its own f32 operation order, so targets are bit-identical (a value of exactly 0.5
//! must land on the same side of the threshold).

/// ROIAlign (aligned = True, spatial_scale = 1, sampling_ratio = 0) of one `height × width`
/// binary mask over `roi`, `size × size` output.
pub fn roi_align_mask(mask: &[u8], height: usize, width: usize, roi: [f32; 4], size: usize) -> Vec<f32> {
    let start_w = roi[0] - 0.5;
    let start_h = roi[1] - 0.5;
    let end_w = roi[2] - 0.5;
    let end_h = roi[3] - 0.5;
    let roi_w = end_w - start_w;
    let roi_h = end_h - start_h;
    let bin_h = roi_h / size as f32;
    let bin_w = roi_w / size as f32;
    let grid_h = (roi_h / size as f32).ceil().max(0.0) as usize;
    let grid_w = (roi_w / size as f32).ceil().max(0.0) as usize;
    let count = ((grid_h * grid_w) as f32).max(1.0);
    let (hf, wf) = (height as f32, width as f32);
    let at = |y: usize, x: usize| mask[y * width + x] as f32;
    let mut out = vec![0f32; size * size];
    for ph in 0..size {
        for pw in 0..size {
            let mut acc = 0f32;
            for iy in 0..grid_h {
                let yy = start_h + ph as f32 * bin_h + (iy as f32 + 0.5) * bin_h / grid_h as f32;
                for ix in 0..grid_w {
                    let xx = start_w + pw as f32 * bin_w + (ix as f32 + 0.5) * bin_w / grid_w as f32;
                    let (mut y, mut x) = (yy, xx);
                    if y < -1.0 || y > hf || x < -1.0 || x > wf {
                        continue;
                    }
                    if y <= 0.0 {
                        y = 0.0;
                    }
                    if x <= 0.0 {
                        x = 0.0;
                    }
                    let mut y_low = y as usize;
                    let mut x_low = x as usize;
                    let y_high;
                    let x_high;
                    if y_low >= height - 1 {
                        y_low = height - 1;
                        y_high = y_low;
                        y = y_low as f32;
                    } else {
                        y_high = y_low + 1;
                    }
                    if x_low >= width - 1 {
                        x_low = width - 1;
                        x_high = x_low;
                        x = x_low as f32;
                    } else {
                        x_high = x_low + 1;
                    }
                    let ly = y - y_low as f32;
                    let lx = x - x_low as f32;
                    let hy = 1.0 - ly;
                    let hx = 1.0 - lx;
                    let (w1, w2, w3, w4) = (hy * hx, hy * lx, ly * hx, ly * lx);
                    acc += w1 * at(y_low, x_low) + w2 * at(y_low, x_high) + w3 * at(y_high, x_low) + w4 * at(y_high, x_high);
                }
            }
            out[ph * size + pw] = acc / count;
        }
    }
    out
}

/// The binary `size × size` target of `mask` over `roi` (1 where the resampled value ≥ 0.5).
pub fn crop_and_resize(mask: &[u8], height: usize, width: usize, roi: [f32; 4], size: usize) -> Vec<u8> {
    if height == 0 || width == 0 {
        return vec![0; size * size];
    }
    roi_align_mask(mask, height, width, roi, size).into_iter().map(|v| (v >= 0.5) as u8).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_box_of_a_filled_mask_is_all_ones() {
        let (h, w) = (40, 50);
        let mut m = vec![0u8; h * w];
        for y in 10..30 {
            for x in 5..45 {
                m[y * w + x] = 1;
            }
        }
        let t = crop_and_resize(&m, h, w, [5.0, 10.0, 45.0, 30.0], 28);
        assert!(t.iter().all(|&v| v == 1));
        // the left half of a box straddling the mask's left edge is empty
        let t = crop_and_resize(&m, h, w, [-15.0, 10.0, 25.0, 30.0], 28);
        assert!(t[..13].iter().all(|&v| v == 0) && t[15..28].iter().all(|&v| v == 1), "{:?}", &t[..28]);
    }
}
