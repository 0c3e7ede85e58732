//! The network input of spec §2: BGR colour resized bilinearly, depth normalised → resized
//! (nearest) → inpainted, stacked as [B, G, R, D, D, D] (RGB-D) or [D, D, D] (depth only), then
//! `(x − PIXEL_MEAN) / PIXEL_STD` in float32 and zero-padded bottom/right to a multiple of
//! `size_divisibility` (detectron2 `ImageList.from_tensors`).

use super::depth::normalize_depth_mm;
use super::image::{DepthImage, ImageU8, RgbImage};
use super::inpaint::inpaint_depth;
use super::resize::{resize_bilinear_u8, resize_nearest_u8};
use crate::config::{BackboneKind, UoaisConfig};
use anyhow::{bail, Context, Result};
use candle_core::{Device, Tensor};

/// The largest network input side accepted from a config (a typo such as 64000 would
/// otherwise allocate gigabytes before anything fails).
pub const MAX_SIDE: usize = 8192;

/// Which images the model consumes, in channel order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputLayout {
    /// [B, G, R, D, D, D] — RGB-D late fusion.
    RgbD,
    /// [D, D, D] — depth-only model.
    Depth,
    /// [B, G, R] — RGB-only (supported by the code paths; no official checkpoint).
    Rgb,
}

impl InputLayout {
    pub fn channels(self) -> usize {
        match self {
            InputLayout::RgbD => 6,
            InputLayout::Depth | InputLayout::Rgb => 3,
        }
    }
    pub fn needs_colour(self) -> bool {
        matches!(self, InputLayout::RgbD | InputLayout::Rgb)
    }
    pub fn needs_depth(self) -> bool {
        matches!(self, InputLayout::RgbD | InputLayout::Depth)
    }
}

/// The parts of the configuration preprocessing reads.
#[derive(Debug, Clone, PartialEq)]
pub struct InputSpec {
    pub layout: InputLayout,
    /// `INPUT.IMG_SIZE` as (width, height).
    pub img_size: (usize, usize),
    pub pixel_mean: Vec<f32>,
    pub pixel_std: Vec<f32>,
    pub size_divisibility: usize,
}

impl InputSpec {
    /// The settings of the official configs (spec §1): 640×480, BGR means of detectron2 and
    /// 127.5 for depth, std 1, padding to 32.
    pub fn official(layout: InputLayout) -> InputSpec {
        let bgr = [103.530, 116.280, 123.675];
        let pixel_mean: Vec<f32> = match layout {
            InputLayout::RgbD => bgr.iter().copied().chain([127.5; 3]).collect(),
            InputLayout::Depth => vec![127.5; 3],
            InputLayout::Rgb => bgr.to_vec(),
        };
        InputSpec { layout, img_size: (640, 480), pixel_std: vec![1.0; pixel_mean.len()], pixel_mean, size_divisibility: 32 }
    }

    pub fn from_config(cfg: &UoaisConfig) -> Result<InputSpec> {
        let layout = match cfg.backbone.kind {
            BackboneKind::RgbdLateFusion => InputLayout::RgbD,
            BackboneKind::Depth => InputLayout::Depth,
            BackboneKind::Rgb => InputLayout::Rgb,
        };
        if cfg.input.depth_only && layout != InputLayout::Depth {
            bail!("config: INPUT.DEPTH_ONLY is set but the backbone is {:?}", cfg.backbone.kind);
        }
        let spec = InputSpec {
            layout,
            img_size: cfg.input.img_size,
            pixel_mean: cfg.input.pixel_mean.clone(),
            pixel_std: cfg.input.pixel_std.clone(),
            size_divisibility: cfg.input.size_divisibility,
        };
        spec.validate()?;
        Ok(spec)
    }

    fn validate(&self) -> Result<()> {
        let c = self.layout.channels();
        if self.pixel_mean.len() != c || self.pixel_std.len() != c {
            bail!(
                "config: {:?} input has {c} channels but PIXEL_MEAN has {} and PIXEL_STD {} values",
                self.layout,
                self.pixel_mean.len(),
                self.pixel_std.len()
            );
        }
        if self.pixel_std.iter().any(|&s| s == 0.0 || !s.is_finite()) {
            bail!("config: PIXEL_STD must be finite and non-zero, got {:?}", self.pixel_std);
        }
        if self.pixel_mean.iter().any(|m| !m.is_finite()) {
            bail!("config: PIXEL_MEAN must be finite, got {:?}", self.pixel_mean);
        }
        // (x − mean) / std for every byte x must stay finite, or the network sees inf/NaN.
        let finite = |m: f32, s: f32| [0.0f32, 255.0].iter().all(|x| ((x - m) / s).is_finite());
        if !self.pixel_mean.iter().zip(&self.pixel_std).all(|(&m, &s)| finite(m, s)) {
            bail!("config: PIXEL_MEAN {:?} / PIXEL_STD {:?} overflow float32 on 8-bit pixels", self.pixel_mean, self.pixel_std);
        }
        if self.img_size.0 == 0 || self.img_size.1 == 0 {
            bail!("config: INPUT.IMG_SIZE {:?} is empty", self.img_size);
        }
        if self.img_size.0 > MAX_SIDE || self.img_size.1 > MAX_SIDE {
            bail!("config: INPUT.IMG_SIZE {:?} exceeds {MAX_SIDE} pixels a side", self.img_size);
        }
        Ok(())
    }
}

/// The preprocessed images at the network size (H×W), before float conversion.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInput {
    pub height: usize,
    pub width: usize,
    pub layout: InputLayout,
    /// BGR H×W×3 (what the reference calls `input.rgb_bgr_uint8`), when colour was given.
    pub bgr: Option<ImageU8>,
    /// Normalised, resized, inpainted depth H×W×3 (`input.depth_normalized_uint8`), when given.
    pub depth: Option<ImageU8>,
}

/// `prepare_with` with the configuration's input settings.
pub fn prepare(rgb: Option<&RgbImage>, depth_mm: Option<&DepthImage>, cfg: &UoaisConfig) -> Result<ModelInput> {
    prepare_with(rgb, depth_mm, &InputSpec::from_config(cfg)?)
}

/// Runs the official preprocessing on whichever images are given; fails if the layout needs one
/// that is missing. The two images are resized independently, as the scripts do (a size mismatch
/// is the caller's check, see `io::check_pair`).
pub fn prepare_with(rgb: Option<&RgbImage>, depth_mm: Option<&DepthImage>, spec: &InputSpec) -> Result<ModelInput> {
    spec.validate()?;
    if spec.layout.needs_colour() && rgb.is_none() {
        bail!("the {:?} model needs a colour image", spec.layout);
    }
    if spec.layout.needs_depth() && depth_mm.is_none() {
        bail!("the {:?} model needs a depth image", spec.layout);
    }
    let (w, h) = spec.img_size;
    let bgr = match rgb {
        Some(rgb) => Some(resize_bilinear_u8(&rgb.to_bgr(), w, h).context("resizing the colour image")?),
        None => None,
    };
    let depth = match depth_mm {
        Some(d) => {
            let normalized = normalize_depth_mm(d);
            let resized = resize_nearest_u8(&normalized, w, h).context("resizing the depth image")?;
            Some(inpaint_depth(&resized).context("inpainting the depth image")?)
        }
        None => None,
    };
    Ok(ModelInput { height: h, width: w, layout: spec.layout, bgr, depth })
}

impl ModelInput {
    /// Unpadded (height, width): the image size detections are clipped to.
    pub fn image_size(&self) -> (usize, usize) {
        (self.height, self.width)
    }

    /// (height, width) after padding to a multiple of `size_divisibility` (0 or 1 = none).
    pub fn padded_size(&self, size_divisibility: usize) -> (usize, usize) {
        let up = |v: usize| if size_divisibility > 1 { v.div_ceil(size_divisibility) * size_divisibility } else { v };
        (up(self.height), up(self.width))
    }

    /// The model input H×W×C uint8 (`input.model_input_hwc_uint8` of the reference).
    pub fn hwc_uint8(&self) -> Result<ImageU8> {
        let parts: Vec<&ImageU8> = match self.layout {
            InputLayout::RgbD => vec![self.bgr_image()?, self.depth_image()?],
            InputLayout::Depth => vec![self.depth_image()?],
            InputLayout::Rgb => vec![self.bgr_image()?],
        };
        let c: usize = parts.iter().map(|p| p.channels).sum();
        let mut data = Vec::with_capacity(self.height * self.width * c);
        for px in 0..self.height * self.width {
            for p in &parts {
                data.extend_from_slice(&p.data[px * p.channels..(px + 1) * p.channels]);
            }
        }
        Ok(ImageU8::new(self.height, self.width, c, data)?)
    }

    fn bgr_image(&self) -> Result<&ImageU8> {
        self.check(self.bgr.as_ref().context("model input has no colour image")?)
    }

    fn depth_image(&self) -> Result<&ImageU8> {
        self.check(self.depth.as_ref().context("model input has no depth image")?)
    }

    fn check<'a>(&self, img: &'a ImageU8) -> Result<&'a ImageU8> {
        if (img.height, img.width, img.channels) != (self.height, self.width, 3) {
            bail!("model input part is {}x{}x{}, expected {}x{}x3", img.height, img.width, img.channels, self.height, self.width);
        }
        Ok(img)
    }

    /// `to_tensor_with` using the configuration's mean, std and size divisibility.
    pub fn to_tensor(&self, cfg: &UoaisConfig, device: &Device) -> Result<Tensor> {
        self.to_tensor_with(&InputSpec::from_config(cfg)?, device)
    }

    /// (1, C, Hp, Wp) float32: (x − mean\[c\]) / std\[c\], then zero padding bottom/right.
    pub fn to_tensor_with(&self, spec: &InputSpec, device: &Device) -> Result<Tensor> {
        spec.validate()?;
        if spec.layout != self.layout {
            bail!("model input was prepared for {:?} but the model expects {:?}", self.layout, spec.layout);
        }
        let hwc = self.hwc_uint8()?;
        let c = hwc.channels;
        let (hp, wp) = self.padded_size(spec.size_divisibility);
        let mut data = vec![0f32; c * hp * wp];
        for ch in 0..c {
            let (mean, std) = (spec.pixel_mean[ch], spec.pixel_std[ch]);
            let plane = &mut data[ch * hp * wp..(ch + 1) * hp * wp];
            for y in 0..self.height {
                for x in 0..self.width {
                    let v = hwc.data[(y * self.width + x) * c + ch] as f32;
                    plane[y * wp + x] = (v - mean) / std;
                }
            }
        }
        Ok(Tensor::from_vec(data, (1, c, hp, wp), device)?)
    }
}
