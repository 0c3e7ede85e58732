//! The training mapper (`DatasetMapperWithBasis`, is_train = True; TRAINING.md §2): decoded
//! sample → augmented uint8 CHW input + ground-truth `Instances`. With `augment = false` it is
//! the test mapper (no Perlin, crop, colour or flip; only the resize).

use super::augment::colour::ssd_colour_jitter;
use super::augment::geometry::{crop, draw_crop, flip_horizontal};
use super::augment::perlin::perlin_distortion;
use super::augment::resize::{pil_bilinear, pil_nearest};
use crate::preprocess::resize::resize_bilinear_u8;
use crate::preprocess::ImageU8;
use super::gt::GtInstances;
use super::rng::TrainRng;
use crate::config::InputConfig;
use anyhow::{bail, ensure, Result};
use rand::Rng;

/// One annotated instance as read from disk (full-resolution 0/1 masks).
#[derive(Debug, Clone, PartialEq)]
pub struct SourceInstance {
    pub amodal: Vec<u8>,
    pub visible: Vec<u8>,
    pub occluded: Vec<u8>,
    pub occluded_rate: f32,
    pub iscrowd: bool,
}

/// One decoded image pair with its annotations.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceSample {
    pub height: usize,
    pub width: usize,
    /// RGB, row-major H×W×3.
    pub colour_rgb: Vec<u8>,
    /// Raw depth values (file units), H×W.
    pub depth: Vec<f32>,
    pub instances: Vec<SourceInstance>,
}

/// A mapped sample: what one image of a batch feeds the model.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSample {
    /// uint8 C×H×W, channels as the config composes them (B,G,R,D,D,D / D,D,D / B,G,R).
    pub image: Vec<u8>,
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    pub gt: GtInstances,
}

/// Probability of the random crop (`RandomApply(..., 0.5)`) and of the horizontal flip.
const CROP_PROBABILITY: f64 = 0.5;
const FLIP_PROBABILITY: f64 = 0.5;

#[derive(Debug, Clone)]
pub struct Mapper {
    cfg: InputConfig,
    augment: bool,
}

impl Mapper {
    pub fn new(cfg: &InputConfig, augment: bool) -> Result<Self> {
        ensure!(cfg.recompute_boxes, "INPUT.RECOMPUTE_BOXES False is not supported (boxes come from the amodal masks)");
        ensure!(cfg.depth_range.1 > cfg.depth_range.0, "INPUT.DEPTH_RANGE {:?} is empty", cfg.depth_range);
        Ok(Mapper { cfg: cfg.clone(), augment })
    }

    /// Channels of the composed input.
    pub fn channels(&self) -> usize {
        if self.cfg.depth && !self.cfg.depth_only {
            6
        } else {
            3
        }
    }

    /// Depth → uint8 (§2.2): optional Perlin distortion, clip to DEPTH_RANGE, scale to 0..255,
    /// truncate.
    fn depth_u8(&self, s: &SourceSample, rng: &mut TrainRng) -> Vec<u8> {
        let mut d = s.depth.clone();
        if self.augment && self.cfg.perlin_distortion {
            perlin_distortion(&mut d, s.height, s.width, rng);
        }
        let (lo, hi) = self.cfg.depth_range;
        d.iter().map(|&v| ((v.clamp(lo, hi) - lo) / (hi - lo) * 255.0) as u8).collect()
    }

    pub fn map(&self, s: &SourceSample, rng: &mut TrainRng) -> Result<TrainSample> {
        let (h, w) = (s.height, s.width);
        ensure!(h > 0 && w > 0, "sample of size {w}x{h}");
        ensure!(s.colour_rgb.len() == h * w * 3, "colour has {} bytes for {w}x{h}x3", s.colour_rgb.len());
        ensure!(s.depth.len() == h * w, "depth has {} values for {w}x{h}", s.depth.len());
        let c = self.channels();
        let depth = if self.cfg.depth { Some(self.depth_u8(s, rng)) } else { None };
        let mut img = Vec::with_capacity(h * w * c);
        for p in 0..h * w {
            if !self.cfg.depth_only {
                let rgb = &s.colour_rgb[p * 3..p * 3 + 3];
                img.extend_from_slice(&[rgb[2], rgb[1], rgb[0]]);
            }
            if let Some(d) = &depth {
                img.extend_from_slice(&[d[p]; 3]);
            }
        }
        let instances: Vec<&SourceInstance> = s.instances.iter().filter(|i| !i.iscrowd).collect();
        for (k, inst) in instances.iter().enumerate() {
            for (what, m) in [("amodal", &inst.amodal), ("visible", &inst.visible), ("occluded", &inst.occluded)] {
                if m.len() != h * w {
                    bail!("instance {k}: {what} mask has {} pixels for {w}x{h}", m.len());
                }
            }
        }
        let mut masks: Vec<[Vec<u8>; 3]> =
            instances.iter().map(|i| [i.amodal.clone(), i.visible.clone(), i.occluded.clone()]).collect();
        let (mut ch, mut cw) = (h, w);
        if self.augment {
            if let Some(b) = draw_crop(h, w, self.cfg.crop_ratio, CROP_PROBABILITY, rng) {
                img = crop(&img, w, c, &b);
                for m in masks.iter_mut().flatten() {
                    *m = crop(m, w, 1, &b);
                }
                (ch, cw) = (b.h, b.w);
            }
            if self.cfg.color_augmentation {
                ssd_colour_jitter(&mut img, c, rng);
            }
            if rng.gen::<f64>() < FLIP_PROBABILITY {
                flip_horizontal(&mut img, cw, c);
                for m in masks.iter_mut().flatten() {
                    flip_horizontal(m, cw, 1);
                }
            }
        }
        let (ow, oh) = self.cfg.img_size;
        let img = resize_input(&img, ch, cw, c, oh, ow)?;
        let mut gt = GtInstances { height: oh, width: ow, ..Default::default() };
        for (inst, [a, v, o]) in instances.iter().zip(masks) {
            gt.amodal_masks.push(pil_nearest(&a, ch, cw, oh, ow));
            gt.visible_masks.push(pil_nearest(&v, ch, cw, oh, ow));
            gt.occluded_masks.push(pil_nearest(&o, ch, cw, oh, ow));
            gt.occluded_rate.push(inst.occluded_rate);
            gt.classes.push(0);
        }
        gt.recompute_boxes_from_amodal();
        gt.remove_empty();
        let mut chw = vec![0u8; img.len()];
        let plane = oh * ow;
        for p in 0..plane {
            for k in 0..c {
                chw[k * plane + p] = img[p * c + k];
            }
        }
        Ok(TrainSample { image: chw, channels: c, height: oh, width: ow, gt })
    }
}

/// The repository `ResizeTransform` on the composed input: PIL bilinear on the colour
/// channels, OpenCV bilinear on the depth channels of a 6-channel input — the same
/// OpenCV-exact resize as inference ([`resize_bilinear_u8`]).
fn resize_input(img: &[u8], h: usize, w: usize, c: usize, oh: usize, ow: usize) -> Result<Vec<u8>> {
    if c != 6 {
        return Ok(pil_bilinear(img, h, w, c, oh, ow));
    }
    let split = |range: std::ops::Range<usize>| -> Vec<u8> {
        img.chunks_exact(6).flat_map(|px| px[range.clone()].to_vec()).collect()
    };
    let colour = pil_bilinear(&split(0..3), h, w, 3, oh, ow);
    let depth = resize_bilinear_u8(&ImageU8::new(h, w, 3, split(3..6))?, ow, oh)?;
    Ok(colour.chunks_exact(3).zip(depth.data.chunks_exact(3)).flat_map(|(a, b)| a.iter().chain(b).copied()).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::presets;

    fn sample() -> SourceSample {
        let (h, w) = (48, 64);
        let mut amodal = vec![0u8; h * w];
        for y in 10..30 {
            for x in 20..40 {
                amodal[y * w + x] = 1;
            }
        }
        let inst = SourceInstance {
            visible: amodal.clone(),
            occluded: vec![0; h * w],
            amodal,
            occluded_rate: 0.0,
            iscrowd: false,
        };
        let crowd = SourceInstance { iscrowd: true, ..inst.clone() };
        SourceSample {
            height: h,
            width: w,
            colour_rgb: (0..h * w * 3).map(|i| (i % 251) as u8).collect(),
            depth: vec![5000.0; h * w],
            instances: vec![inst, crowd],
        }
    }

    #[test]
    fn test_mapper_composes_bgr_and_depth_and_recomputes_boxes() {
        let mut cfg = presets::rgbd().input;
        cfg.img_size = (64, 48);
        let m = Mapper::new(&cfg, false).unwrap();
        let s = sample();
        let out = m.map(&s, &mut crate::train::rng::seeded(0, 0)).unwrap();
        assert_eq!(out.channels, 6);
        let plane = 48 * 64;
        assert_eq!(out.image[0], s.colour_rgb[2]); // B first
        assert_eq!(out.image[2 * plane], s.colour_rgb[0]);
        assert_eq!(out.image[3 * plane], ((5000.0f32 - 2500.0) / 12500.0 * 255.0) as u8);
        assert_eq!(out.gt.len(), 1, "crowd instance dropped");
        assert_eq!(out.gt.boxes[0], [20.0, 10.0, 40.0, 30.0]);
    }

    #[test]
    fn train_mapper_is_seeded_and_keeps_masks_aligned() {
        let mut cfg = presets::rgbd().input;
        cfg.img_size = (64, 48);
        let m = Mapper::new(&cfg, true).unwrap();
        let s = sample();
        let a = m.map(&s, &mut crate::train::rng::seeded(9, 1)).unwrap();
        let b = m.map(&s, &mut crate::train::rng::seeded(9, 1)).unwrap();
        assert_eq!(a, b);
        for seed in 0..20 {
            let o = m.map(&s, &mut crate::train::rng::seeded(seed, 0)).unwrap();
            assert_eq!((o.height, o.width), (48, 64));
            for g in 0..o.gt.len() {
                let bx = o.gt.boxes[g];
                assert!(bx[2] > bx[0] && bx[3] > bx[1]);
            }
        }
    }

    /// Training resizes the depth channels exactly as inference does (OpenCV INTER_LINEAR,
    /// including its 2× area shortcut), and the colour channels with PIL's filter.
    #[test]
    fn training_depth_resize_is_the_inference_resize() {
        for ((h, w), (oh, ow)) in [((96, 128), (48, 64)), ((30, 40), (48, 64)), ((37, 53), (48, 64)), ((50, 70), (32, 41))] {
            let img: Vec<u8> = (0..h * w * 6).map(|i| ((i * 37 + i / 7) % 251) as u8).collect();
            let out = resize_input(&img, h, w, 6, oh, ow).unwrap();
            let depth: Vec<u8> = img.chunks_exact(6).flat_map(|p| p[3..6].to_vec()).collect();
            let want = resize_bilinear_u8(&ImageU8::new(h, w, 3, depth).unwrap(), ow, oh).unwrap();
            let got: Vec<u8> = out.chunks_exact(6).flat_map(|p| p[3..6].to_vec()).collect();
            assert_eq!(got, want.data, "depth {h}x{w} -> {oh}x{ow}");
            let colour: Vec<u8> = img.chunks_exact(6).flat_map(|p| p[0..3].to_vec()).collect();
            let got: Vec<u8> = out.chunks_exact(6).flat_map(|p| p[0..3].to_vec()).collect();
            assert_eq!(got, pil_bilinear(&colour, h, w, 3, oh, ow), "colour {h}x{w} -> {oh}x{ow}");
        }
    }
}
