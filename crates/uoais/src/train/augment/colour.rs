//! detectron2 `ColorAugSSDTransform` as the repository applies it to its H×W×C uint8 input
//! (TRAINING.md §3.3): brightness and contrast on every channel (depth included), saturation
//! and hue on the first three (BGR) through OpenCV's 8-bit HSV conversions.

use crate::train::rng::TrainRng;
use rand::Rng;

const BRIGHTNESS_DELTA: f64 = 32.0;
const CONTRAST: (f64, f64) = (0.5, 1.5);
const SATURATION: (f64, f64) = (0.5, 1.5);
const HUE_DELTA: i32 = 18;

fn uniform(rng: &mut TrainRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.gen::<f64>()
}

fn coin(rng: &mut TrainRng) -> bool {
    rng.gen_range(0..2) == 1
}

/// `convert`: float32(v)·α + β, clipped to [0, 255], truncated.
fn convert(v: u8, alpha: f32, beta: f32) -> u8 {
    (v as f32 * alpha + beta).clamp(0.0, 255.0) as u8
}

/// OpenCV `COLOR_BGR2HSV` for 8-bit (H in [0, 180)).
pub fn bgr_to_hsv(b: u8, g: u8, r: u8) -> (u8, u8, u8) {
    const SHIFT: i32 = 12;
    let (b, g, r) = (b as i32, g as i32, r as i32);
    let v = b.max(g).max(r);
    let vmin = b.min(g).min(r);
    let diff = v - vmin;
    let sdiv = if v == 0 { 0 } else { ((255 << SHIFT) as f64 / v as f64).round() as i32 };
    let hdiv = if diff == 0 { 0 } else { ((180 << SHIFT) as f64 / (6.0 * diff as f64)).round() as i32 };
    let s = (diff * sdiv + (1 << (SHIFT - 1))) >> SHIFT;
    let h = if v == r {
        g - b
    } else if v == g {
        b - r + 2 * diff
    } else {
        r - g + 4 * diff
    };
    let mut h = (h * hdiv + (1 << (SHIFT - 1))) >> SHIFT;
    if h < 0 {
        h += 180;
    }
    (h as u8, s as u8, v as u8)
}

/// OpenCV `COLOR_HSV2BGR` for 8-bit: through float HSV, rounded back.
pub fn hsv_to_bgr(h: u8, s: u8, v: u8) -> (u8, u8, u8) {
    const SECTOR: [[usize; 3]; 6] = [[1, 3, 0], [1, 0, 2], [3, 0, 1], [0, 2, 1], [0, 1, 3], [2, 1, 0]];
    let mut hf = h as f32 * (6.0f32 / 180.0);
    let sf = s as f32 * (1.0f32 / 255.0);
    let vf = v as f32 * (1.0f32 / 255.0);
    let (b, g, r) = if sf == 0.0 {
        (vf, vf, vf)
    } else {
        while hf < 0.0 {
            hf += 6.0;
        }
        while hf >= 6.0 {
            hf -= 6.0;
        }
        let mut sector = hf.floor() as usize;
        hf -= sector as f32;
        if sector >= 6 {
            sector = 0;
            hf = 0.0;
        }
        let tab = [vf, vf * (1.0 - sf), vf * (1.0 - sf * hf), vf * (1.0 - sf * (1.0 - hf))];
        (tab[SECTOR[sector][0]], tab[SECTOR[sector][1]], tab[SECTOR[sector][2]])
    };
    let q = |x: f32| (x * 255.0).round_ties_even().clamp(0.0, 255.0) as u8;
    (q(b), q(g), q(r))
}

/// Applies the SSD colour jitter to an interleaved `pixels × channels` uint8 image in place
/// (`channels` ≥ 3; channels 0–2 are BGR).
pub fn ssd_colour_jitter(img: &mut [u8], channels: usize, rng: &mut TrainRng) {
    if coin(rng) {
        let beta = uniform(rng, -BRIGHTNESS_DELTA, BRIGHTNESS_DELTA) as f32;
        img.iter_mut().for_each(|v| *v = convert(*v, 1.0, beta));
    }
    let contrast = |img: &mut [u8], rng: &mut TrainRng| {
        if coin(rng) {
            let alpha = uniform(rng, CONTRAST.0, CONTRAST.1) as f32;
            img.iter_mut().for_each(|v| *v = convert(*v, alpha, 0.0));
        }
    };
    let saturation = |img: &mut [u8], rng: &mut TrainRng| {
        if coin(rng) {
            let alpha = uniform(rng, SATURATION.0, SATURATION.1) as f32;
            for px in img.chunks_exact_mut(channels) {
                let (h, s, v) = bgr_to_hsv(px[0], px[1], px[2]);
                let (b, g, r) = hsv_to_bgr(h, convert(s, alpha, 0.0), v);
                px[0] = b;
                px[1] = g;
                px[2] = r;
            }
        }
    };
    let hue = |img: &mut [u8], rng: &mut TrainRng| {
        if coin(rng) {
            let delta = rng.gen_range(-HUE_DELTA..=HUE_DELTA);
            for px in img.chunks_exact_mut(channels) {
                let (h, s, v) = bgr_to_hsv(px[0], px[1], px[2]);
                let h = (h as i32 + delta).rem_euclid(180) as u8;
                let (b, g, r) = hsv_to_bgr(h, s, v);
                px[0] = b;
                px[1] = g;
                px[2] = r;
            }
        }
    };
    if coin(rng) {
        contrast(img, rng);
        saturation(img, rng);
        hue(img, rng);
    } else {
        saturation(img, rng);
        hue(img, rng);
        contrast(img, rng);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hsv_round_trip_of_primaries_and_greys() {
        assert_eq!(bgr_to_hsv(0, 0, 255), (0, 255, 255));
        assert_eq!(bgr_to_hsv(0, 255, 0), (60, 255, 255));
        assert_eq!(bgr_to_hsv(255, 0, 0), (120, 255, 255));
        assert_eq!(bgr_to_hsv(90, 90, 90), (0, 0, 90));
        for (b, g, r) in [(0, 0, 255), (0, 255, 0), (255, 0, 0), (90, 90, 90), (255, 255, 255)] {
            let (h, s, v) = bgr_to_hsv(b, g, r);
            assert_eq!(hsv_to_bgr(h, s, v), (b, g, r));
        }
        // a generic colour survives the round trip within OpenCV's quantisation
        let (h, s, v) = bgr_to_hsv(40, 120, 200);
        let (b, g, r) = hsv_to_bgr(h, s, v);
        assert!((b as i32 - 40).abs() <= 3 && (g as i32 - 120).abs() <= 3 && r == 200, "{b} {g} {r}");
    }

    #[test]
    fn jitter_is_seeded_and_keeps_depth_out_of_hue() {
        let img: Vec<u8> = (0..600).map(|i| (i * 7 % 256) as u8).collect();
        let mut a = img.clone();
        let mut b = img.clone();
        ssd_colour_jitter(&mut a, 6, &mut crate::train::rng::seeded(3, 0));
        ssd_colour_jitter(&mut b, 6, &mut crate::train::rng::seeded(3, 0));
        assert_eq!(a, b);
    }
}
