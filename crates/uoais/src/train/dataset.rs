//! The UOAIS-Sim reader (`data::uoais_sim`) as a training [`SampleSource`], with detectron2's
//! `FILTER_EMPTY_ANNOTATIONS` (images without a non-crowd annotation are dropped).

use super::loader::SampleSource;
use super::mapper::{SourceInstance, SourceSample};
use crate::data::uoais_sim::{Sample, UoaisSimDataset};
use anyhow::{bail, Result};
use std::path::Path;

pub struct UoaisSimSource {
    dataset: UoaisSimDataset,
    /// Indices into the dataset of the images kept.
    kept: Vec<usize>,
}

impl UoaisSimSource {
    /// `root` holds `annotations/coco_anns_uoais_sim_<split>.json` and `<split>/` (or a
    /// `UOAIS-Sim/` folder with them).
    pub fn open(root: &Path, split: &str) -> Result<Self> {
        let dataset = UoaisSimDataset::open(root, split)?;
        let kept: Vec<usize> =
            (0..dataset.len()).filter(|&i| dataset.images[i].annotations.iter().any(|a| !a.iscrowd)).collect();
        if kept.is_empty() {
            bail!("{}: no image with a non-crowd annotation in split `{split}`", root.display());
        }
        Ok(UoaisSimSource { dataset, kept })
    }

    /// Images dropped for having no usable annotation.
    pub fn dropped(&self) -> usize {
        self.dataset.len() - self.kept.len()
    }
}

/// Decoded reader sample → mapper input.
pub fn source_sample(s: Sample) -> SourceSample {
    SourceSample {
        height: s.height,
        width: s.width,
        colour_rgb: s.colour,
        depth: s.depth.into_iter().map(f32::from).collect(),
        instances: s
            .instances
            .into_iter()
            .map(|i| SourceInstance {
                amodal: i.amodal,
                visible: i.visible,
                occluded: i.occluded,
                occluded_rate: i.occluded_rate as f32,
                iscrowd: i.iscrowd,
            })
            .collect(),
    }
}

impl SampleSource for UoaisSimSource {
    fn len(&self) -> usize {
        self.kept.len()
    }

    fn load(&self, index: usize) -> Result<SourceSample> {
        let Some(&i) = self.kept.get(index) else { bail!("sample {index} out of range ({} images)", self.kept.len()) };
        Ok(source_sample(self.dataset.get(i)?))
    }
}
