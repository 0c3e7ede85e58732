//! The model's raw per-detection output, before post-processing: what the network hands to
//! `postprocess` (detectron2's `Instances` with `pred_masks` still at 28×28).

use anyhow::{bail, Context, Result};
use candle_core::{DType, Tensor};

/// The HOM head's probability tensors a [`RawDetections`] is read from.
#[derive(Clone, Copy)]
pub struct MaskProbs<'a> {
    /// `(D, 1, M, M)` sigmoid probabilities.
    pub visible: &'a Tensor,
    pub amodal: &'a Tensor,
    /// `(D, 2)` softmax; `None` without an occlusion head.
    pub occlusion: Option<&'a Tensor>,
}

/// The model's per-detection output in network-input coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct RawDetections {
    /// (height, width) of the network input the boxes refer to.
    pub image_size: (usize, usize),
    pub boxes: Vec<[f32; 4]>,
    pub scores: Vec<f32>,
    pub classes: Vec<i64>,
    /// Side of the square probability maps (28).
    pub mask_size: usize,
    /// D × M × M sigmoid probabilities.
    pub visible_probs: Vec<f32>,
    pub amodal_probs: Vec<f32>,
    /// Softmax of the occlusion logits; `None` without an occlusion head.
    pub occlusion_probs: Option<Vec<[f32; 2]>>,
}

fn tensor_rows<const N: usize>(t: &Tensor, what: &str) -> Result<Vec<[f32; N]>> {
    let rows = t.to_dtype(DType::F32)?.to_vec2::<f32>().with_context(|| format!("{what} must be (D, {N})"))?;
    rows.into_iter()
        .map(|r| r.try_into().map_err(|r: Vec<f32>| anyhow::anyhow!("{what}: row of {} values, expected {N}", r.len())))
        .collect()
}

impl RawDetections {
    /// From the box branch's detections (`boxes` (D,4), `scores` (D), `classes` (D) integer)
    /// and the HOM head's probabilities.
    pub fn from_tensors(
        image_size: (usize, usize),
        boxes: &Tensor,
        scores: &Tensor,
        classes: &Tensor,
        probs: MaskProbs<'_>,
    ) -> Result<RawDetections> {
        let mask_size = probs.visible.dim(candle_core::D::Minus1)?;
        let flat = |t: &Tensor| -> Result<Vec<f32>> { Ok(t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?) };
        let raw = RawDetections {
            image_size,
            boxes: tensor_rows::<4>(boxes, "boxes")?,
            scores: flat(scores)?,
            classes: classes.to_dtype(DType::I64)?.flatten_all()?.to_vec1::<i64>()?,
            mask_size,
            visible_probs: flat(probs.visible)?,
            amodal_probs: flat(probs.amodal)?,
            occlusion_probs: probs.occlusion.map(|p| tensor_rows::<2>(p, "occlusion probs")).transpose()?,
        };
        raw.validate()?;
        Ok(raw)
    }

    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    pub(crate) fn validate(&self) -> Result<()> {
        let (d, mm) = (self.len(), self.mask_size * self.mask_size);
        if self.scores.len() != d || self.classes.len() != d {
            bail!("{d} boxes but {} scores and {} classes", self.scores.len(), self.classes.len());
        }
        if self.visible_probs.len() != d * mm || self.amodal_probs.len() != d * mm {
            bail!("mask probabilities do not hold {d} maps of {}x{}", self.mask_size, self.mask_size);
        }
        if let Some(o) = &self.occlusion_probs {
            if o.len() != d {
                bail!("{d} boxes but {} occlusion predictions", o.len());
            }
        }
        Ok(())
    }
}

