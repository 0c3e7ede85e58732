//! The geometric augmentations: detectron2 `RandomCrop("relative_range")` under `RandomApply`
//! (TRAINING.md §3.1) and the horizontal `RandomFlip`, on interleaved images and masks.

use crate::train::rng::TrainRng;
use rand::Rng;

/// A crop window `[y0, y0 + h) × [x0, x0 + w)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CropBox {
    pub y0: usize,
    pub x0: usize,
    pub h: usize,
    pub w: usize,
}

/// Draws the crop of an `h × w` image: with probability `p`, relative size
/// `ratio + U[0,1)·(1 − ratio)` per axis (independently), position uniform.
pub fn draw_crop(h: usize, w: usize, ratio: f32, p: f64, rng: &mut TrainRng) -> Option<CropBox> {
    if rng.gen::<f64>() >= p {
        return None;
    }
    let ratio = ratio as f64;
    let rh = ratio + rng.gen::<f64>() * (1.0 - ratio);
    let rw = ratio + rng.gen::<f64>() * (1.0 - ratio);
    let ch = ((h as f64 * rh + 0.5) as usize).clamp(1, h);
    let cw = ((w as f64 * rw + 0.5) as usize).clamp(1, w);
    let y0 = rng.gen_range(0..h - ch + 1);
    let x0 = rng.gen_range(0..w - cw + 1);
    Some(CropBox { y0, x0, h: ch, w: cw })
}

/// The crop of an interleaved `h × w × c` image.
pub fn crop(img: &[u8], w: usize, c: usize, b: &CropBox) -> Vec<u8> {
    let mut out = Vec::with_capacity(b.h * b.w * c);
    for y in b.y0..b.y0 + b.h {
        let row = (y * w + b.x0) * c;
        out.extend_from_slice(&img[row..row + b.w * c]);
    }
    out
}

/// Mirrors an interleaved `h × w × c` image left–right in place.
pub fn flip_horizontal(img: &mut [u8], w: usize, c: usize) {
    for row in img.chunks_exact_mut(w * c) {
        for x in 0..w / 2 {
            for ch in 0..c {
                row.swap(x * c + ch, (w - 1 - x) * c + ch);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_and_flip() {
        let img: Vec<u8> = (0..12).collect(); // 3 × 4, one channel
        let b = CropBox { y0: 1, x0: 1, h: 2, w: 2 };
        assert_eq!(crop(&img, 4, 1, &b), vec![5, 6, 9, 10]);
        let mut f = img.clone();
        flip_horizontal(&mut f, 4, 1);
        assert_eq!(&f[..4], &[3, 2, 1, 0]);
    }

    #[test]
    fn crops_keep_at_least_the_ratio() {
        let mut rng = crate::train::rng::seeded(0, 0);
        let mut n = 0;
        for _ in 0..200 {
            if let Some(b) = draw_crop(480, 640, 0.5, 0.5, &mut rng) {
                n += 1;
                assert!(b.h >= 240 && b.w >= 320 && b.y0 + b.h <= 480 && b.x0 + b.w <= 640);
            }
        }
        assert!((60..140).contains(&n), "{n} crops of 200");
    }
}
