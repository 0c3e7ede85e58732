//! Which behaviour of the official evaluation code to reproduce.
//!
//! The default, [`Quirks::Official`], reproduces `eval/eval_utils.py` + `eval/compute_PRF.py` of
//! the UOAIS repository number for number, including the behaviours below that are bugs. The
//! command-line flag is `--quirks official|corrected` (default `official`).
//!
//! Behaviours kept in **both** modes (they are conventions of the published metric, not bugs):
//! * an image with no prediction scores Overlap/Boundary precision 1 (recall 0), an image with
//!   predictions but no GT scores recall 1, and an image with neither scores 1 everywhere,
//!   F@.75 included (EVALUATION.md §3.1);
//! * the Hungarian matching is a complete min(#GT, #pred) assignment that includes zero-F pairs,
//!   chosen by the port of the official `munkres.py` ([`crate::eval::munkres`]);
//! * F@.75 and the invisible-mask over-75 count use a strict `> 0.75`;
//! * the occlusion branch table of EVALUATION.md §6.3 (`num_pred` counts unmatched predictions);
//! * the occlusion-classification P/R are "correct / all predictions" and "correct / all GT".
//!
//! Behaviours that differ in [`Quirks::Corrected`] (each is a bug of the official code):
//! 1. **Amodal layer/label misalignment** (fixtures README §7.6, extra/e04): the official
//!    `multilabel_amodal_metrics` compares prediction layer j with the j-th *present* label, so
//!    one empty amodal mask turns every later prediction into an empty mask. Corrected: each
//!    label is compared with its own layer.
//! 2. **Empty layer → last instance** in the occlusion loop (`int(pred.max()) - 1 == -1`).
//!    Corrected: the layer's own instance.
//! 3. **Invisible region = amodal XOR visible** (case 020): visible pixels outside the amodal
//!    mask count as occluded. Corrected: amodal AND NOT visible.
//! 4. **Asymmetric occlusion mIoU** (README §7.8): the predicted occluded area of every matched
//!    pair enters the union, the GT area only for pairs that are GT- and predicted-occluded.
//!    Corrected: a pair contributes its predicted area if it is predicted occluded, its GT area
//!    if it is GT occluded, and its overlap if both.
//! 5. **NaN Boundary P/R** when every prediction (GT) covers the whole image, so no boundary
//!    pixel exists (extra/e02, e03). Corrected: a zero boundary denominator gives 0.
//! 6. **An image without GT amodal masks aborts** the official amodal evaluation
//!    (`np.stack([])`, extra/e00, e01). Corrected: the image is scored with the edge-case rules.
//! 7. **COCO (WISDOM) only over images with detections**, GT `area` multiplied by
//!    `occluded_rate` (the repository's modified COCO API, EVALUATION.md §8.3). Corrected: stock
//!    pycocotools (every image, stored areas). `uoais eval-coco` uses stock pycocotools unless
//!    `--uoais-api` is given, because that is what the golden COCO fixtures were produced with.

//!
//! Not reproduced in either mode (no effect on real data): the official prediction label map
//! has the GT image's dtype, so with an 8-bit annotation a 256th prediction would wrap to label
//! 0 (labels are `u32` here); and annotation files are matched to an image by exact
//! `<name>_<id>.png` stems rather than by the substring `<name>_` anywhere in the path.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Quirks {
    /// Reproduce the official numbers, bugs included (default).
    #[default]
    Official,
    /// Fix the behaviours that are bugs (see the module documentation).
    Corrected,
}

impl Quirks {
    pub const ALL: [Quirks; 2] = [Quirks::Official, Quirks::Corrected];

    pub fn name(self) -> &'static str {
        match self {
            Quirks::Official => "official",
            Quirks::Corrected => "corrected",
        }
    }

    pub fn official(self) -> bool {
        self == Quirks::Official
    }
}
