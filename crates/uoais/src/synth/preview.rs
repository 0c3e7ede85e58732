//! Preview panels for looking at generated data: RGB | depth (colour-mapped) on top, visible
//! masks | amodal masks (outlines, occluded parts hatched) below.

use super::generate::SynthSample;
use super::material::hsv;

/// Turbo colour map (polynomial fit by A. Mikhailov), t in [0, 1].
pub fn turbo(t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let r = 0.13572138 + t * (4.6153926 + t * (-42.66032258 + t * (132.13108234 + t * (-152.94239396 + t * 59.28637943))));
    let g = 0.09140261 + t * (2.19418839 + t * (4.84296658 + t * (-14.18503333 + t * (4.27729857 + t * 2.82956604))));
    let b = 0.1066733 + t * (12.64194608 + t * (-60.58204836 + t * (110.36276771 + t * (-89.90310912 + t * 27.34824973))));
    [r, g, b].map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// Depth (m, 0 = none → black) coloured between its 1st and 99th percentile.
pub fn depth_colour(depth: &[f32]) -> Vec<u8> {
    let mut valid: Vec<f32> = depth.iter().copied().filter(|&z| z > 0.0).collect();
    valid.sort_by(f32::total_cmp);
    let (lo, hi) = if valid.is_empty() { (0.0, 1.0) } else { (valid[valid.len() / 100], valid[valid.len() * 99 / 100]) };
    let span = (hi - lo).max(1e-6) as f64;
    depth.iter().flat_map(|&z| if z > 0.0 { turbo((z - lo) as f64 / span) } else { [0, 0, 0] }).collect()
}

fn palette(k: usize) -> [f64; 3] {
    hsv((k as f64 * 0.618_034).fract(), 0.85, 1.0).map(|v| v * 255.0)
}

fn boundary(mask: &[u8], w: usize, h: usize, x: usize, y: usize) -> bool {
    if mask[y * w + x] == 0 {
        return false;
    }
    x == 0 || y == 0 || x + 1 == w || y + 1 == h || mask[y * w + x - 1] == 0 || mask[y * w + x + 1] == 0 || mask[(y - 1) * w + x] == 0 || mask[(y + 1) * w + x] == 0
}

/// Visible masks filled over the image.
pub fn visible_overlay(s: &SynthSample) -> Vec<u8> {
    let (w, h) = (s.render.width, s.render.height);
    let mut out: Vec<u8> = s.colour.iter().map(|&v| (v as f64 * 0.5) as u8).collect();
    for (k, inst) in s.instances.iter().enumerate() {
        let c = palette(k);
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                if inst.visible[p] != 0 {
                    let a = if boundary(&inst.visible, w, h, x, y) { 1.0 } else { 0.55 };
                    for i in 0..3 {
                        out[p * 3 + i] = (out[p * 3 + i] as f64 * (1.0 - a) + c[i] * a) as u8;
                    }
                }
            }
        }
    }
    out
}

/// Amodal outlines with the occluded parts hatched.
pub fn amodal_overlay(s: &SynthSample) -> Vec<u8> {
    let (w, h) = (s.render.width, s.render.height);
    let mut out: Vec<u8> = s.colour.iter().map(|&v| (v as f64 * 0.6) as u8).collect();
    for (k, inst) in s.instances.iter().enumerate() {
        let c = palette(k);
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                let occluded = inst.amodal[p] != 0 && inst.visible[p] == 0;
                if boundary(&inst.amodal, w, h, x, y) || (occluded && (x + y) % 6 < 2) {
                    for i in 0..3 {
                        out[p * 3 + i] = c[i] as u8;
                    }
                }
            }
        }
    }
    out
}

/// The 2×2 panel (2W × 2H RGB8).
pub fn panel(s: &SynthSample) -> (Vec<u8>, usize, usize) {
    let (w, h) = (s.render.width, s.render.height);
    let tiles = [s.colour.clone(), depth_colour(&s.depth), visible_overlay(s), amodal_overlay(s)];
    let (pw, ph) = (2 * w, 2 * h);
    let mut out = vec![0u8; pw * ph * 3];
    for (t, tile) in tiles.iter().enumerate() {
        let (ox, oy) = ((t % 2) * w, (t / 2) * h);
        for y in 0..h {
            let src = &tile[y * w * 3..(y + 1) * w * 3];
            let dst = ((oy + y) * pw + ox) * 3;
            out[dst..dst + w * 3].copy_from_slice(src);
        }
    }
    (out, pw, ph)
}
