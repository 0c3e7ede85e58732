//! detectron2 `paste_masks_in_image` on CPU (spec §9), float32 step for step so the thresholded
//! result matches the reference pixel for pixel given the same probabilities and boxes.
//!
//! Per box (the CPU path pastes one box per chunk with `skip_empty`): only the window
//! `[floor(x0)−1, ceil(x1)+1) × [floor(y0)−1, ceil(y1)+1)` clipped to the image is evaluated;
//! pixel centre c+0.5 → `g = (c+0.5 − x0)/(x1 − x0)·2 − 1` → torch's CPU grid_sample
//! (bilinear, zero padding, align_corners=False): `u = (g+1)·(M/2) − 0.5`, corner weights
//! `(1−fy)(1−fx), (1−fy)fx, fy(1−fx), fy·fx` summed in that order; foreground iff ≥ threshold.

use crate::structures::bitmask::BitMask;
use anyhow::{bail, Result};

/// Per-axis sampling data of one output coordinate: the lower source texel and the
/// distances to it (`frac`) and to the next one (`1 − frac`).
#[derive(Debug, Clone, Copy)]
struct Tap {
    low: i64,
    frac: f32,
    rest: f32,
}

/// The grid values along one axis of the window, then un-normalised as grid_sample does.
fn taps(start: i64, end: i64, lo: f32, hi: f32, mask_size: usize) -> Vec<Tap> {
    let extent = hi - lo;
    let scale = mask_size as f32 / 2.0;
    (start..end)
        .map(|p| {
            let g = ((p as f32 + 0.5) - lo) / extent * 2.0 - 1.0;
            let u = (g + 1.0) * scale - 0.5;
            if !u.is_finite() {
                // A degenerate box: torch's int conversion of NaN/inf lands outside every mask.
                return Tap { low: i64::MIN / 2, frac: 0.0, rest: 0.0 };
            }
            let low = u.floor();
            let frac = u - low;
            Tap { low: low as i64, frac, rest: 1.0 - frac }
        })
        .collect()
}

/// Pastes `D` square probability maps (`probs`: D×M×M row-major) into `image_hw` = (H, W)
/// images at `boxes` (x0, y0, x1, y1) and thresholds them (`>= threshold`).
pub fn paste_masks_in_image(
    probs: &[f32],
    mask_size: usize,
    boxes: &[[f32; 4]],
    image_hw: (usize, usize),
    threshold: f32,
) -> Result<Vec<BitMask>> {
    let m = mask_size;
    if probs.len() != boxes.len() * m * m {
        bail!("paste_masks_in_image: {} probabilities for {} boxes of {m}x{m} masks", probs.len(), boxes.len());
    }
    let (h, w) = image_hw;
    boxes
        .iter()
        .enumerate()
        .map(|(i, b)| Ok(paste_one(&probs[i * m * m..(i + 1) * m * m], m, *b, (h, w), threshold)))
        .collect()
}

fn paste_one(mask: &[f32], m: usize, b: [f32; 4], (h, w): (usize, usize), threshold: f32) -> BitMask {
    let [x0, y0, x1, y1] = b;
    // Window bounds as detectron2 computes them: float floor/ceil ±1, clamped, then int32.
    let x_start = (x0.floor() - 1.0).max(0.0) as i64;
    let y_start = (y0.floor() - 1.0).max(0.0) as i64;
    let x_end = (x1.ceil() + 1.0).min(w as f32) as i64;
    let y_end = (y1.ceil() + 1.0).min(h as f32) as i64;
    let mut out = BitMask::new(h, w);
    if x_end <= x_start || y_end <= y_start {
        return out;
    }
    let cols = taps(x_start, x_end, x0, x1, m);
    let rows = taps(y_start, y_end, y0, y1, m);
    let mi = m as i64;
    let texel = |y: i64, x: i64| -> f32 {
        if (0..mi).contains(&y) && (0..mi).contains(&x) {
            mask[(y * mi + x) as usize]
        } else {
            0.0
        }
    };
    for (ry, r) in rows.iter().enumerate() {
        for (cx, c) in cols.iter().enumerate() {
            let nw = r.rest * c.rest;
            let ne = r.rest * c.frac;
            let sw = r.frac * c.rest;
            let se = r.frac * c.frac;
            let v = texel(r.low, c.low) * nw
                + texel(r.low, c.low + 1) * ne
                + texel(r.low + 1, c.low) * sw
                + texel(r.low + 1, c.low + 1) * se;
            if v >= threshold {
                out.set(y_start as usize + ry, x_start as usize + cx, true);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_mask_fills_its_box_and_one_pixel_halo_at_most() {
        let m = 28;
        let probs = vec![1.0f32; m * m];
        let masks = paste_masks_in_image(&probs, m, &[[10.0, 20.0, 30.0, 25.0]], (40, 50), 0.5).unwrap();
        let mk = &masks[0];
        // Every pixel whose centre lies in the box is foreground, nothing far outside is.
        for y in 0..40 {
            for x in 0..50 {
                let inside = (10..30).contains(&x) && (20..25).contains(&y);
                let far = !(9..=30).contains(&x) || !(19..=25).contains(&y);
                if inside {
                    assert!(mk.get(y, x), "({y},{x}) should be set");
                }
                if far {
                    assert!(!mk.get(y, x), "({y},{x}) should be clear");
                }
            }
        }
    }

    #[test]
    fn boxes_outside_the_image_and_degenerate_boxes() {
        let m = 4;
        let probs = vec![0.9f32; 3 * m * m];
        let boxes = [[-10.0, -10.0, 3.0, 2.0], [5.0, 5.0, 5.0, 8.0], [100.0, 100.0, 120.0, 130.0]];
        let masks = paste_masks_in_image(&probs, m, &boxes, (10, 10), 0.5).unwrap();
        assert!(masks[0].get(0, 0) && masks[0].get(0, 1) && !masks[0].get(1, 2) && !masks[0].get(5, 5));
        assert_eq!(masks[1].count(), 0, "zero-width box pastes nothing");
        assert_eq!(masks[2].count(), 0, "box beyond the image pastes nothing");
        assert!(paste_masks_in_image(&probs[..5], m, &boxes, (10, 10), 0.5).is_err());
    }
}
