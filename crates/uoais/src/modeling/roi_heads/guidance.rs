//! Hierarchical fusion (spec §8.3, §10): what each head of the prediction order receives, and
//! how wide its own guidance convs are.

use super::head_layers::ConvStack3;
use crate::config::{HeadKind, UoaisConfig};
use crate::ops::conv::ConvPolicy;
use candle_core::{bail, Result, Tensor};
use candle_nn::VarBuilder;

/// `HIERARCHCIAL_OCCLUSION_MODELING` + `GUIDANCE_TYPE` + `NO_DENSE_GUIDANCE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Guidance {
    /// HOM off: every head gets only R_M and has no guidance convs.
    None,
    /// `concat[R_M, M[0..n]]` (dense) or `concat[R_M, M[n-1]]`, then 3 guidance convs.
    Concat { dense: bool },
    /// `R_M + Σ M[i]` (dense) or `R_M + M[n-1]`, no guidance convs.
    Add { dense: bool },
}

impl Guidance {
    pub fn from_config(cfg: &UoaisConfig) -> Result<Guidance> {
        let hom = &cfg.hom;
        if !hom.hierarchical {
            return Ok(Guidance::None);
        }
        let dense = !hom.no_dense_guidance;
        match hom.guidance_type.as_str() {
            "concat" => Ok(Guidance::Concat { dense }),
            // The reference fails on the first head here (nothing to add yet).
            "add" if !dense => bail!("GUIDANCE_TYPE \"add\" with NO_DENSE_GUIDANCE has no feature to add for the first head"),
            "add" => Ok(Guidance::Add { dense }),
            other => bail!("unknown MODEL.GUIDANCE_TYPE {other:?} (expected \"concat\" or \"add\")"),
        }
    }

    /// Input of the next head from the mask-pooled features and the features of the heads before it.
    pub fn head_input(&self, mask_pooled: &Tensor, previous: &[Tensor]) -> Result<Tensor> {
        let used: &[Tensor] = match self {
            Guidance::Concat { dense: false } | Guidance::Add { dense: false } => {
                &previous[previous.len().saturating_sub(1)..]
            }
            _ => previous,
        };
        match self {
            Guidance::None => Ok(mask_pooled.clone()),
            Guidance::Concat { .. } if used.is_empty() => Ok(mask_pooled.clone()),
            Guidance::Concat { .. } => {
                let mut parts = vec![mask_pooled.clone()];
                parts.extend(used.iter().cloned());
                Tensor::cat(&parts, 1)
            }
            Guidance::Add { .. } => used.iter().try_fold(mask_pooled.clone(), |acc, m| acc + m),
        }
    }

    /// The head's guidance convs `<prefix>0..2`: `n·C → n·C → n·C → C`, with n = position + 1
    /// (dense) or the reference's hard-coded 1 (V) / 2 (A, O) without dense guidance.
    pub fn load_convs(
        &self,
        vb: &VarBuilder,
        prefix: &str,
        kind: HeadKind,
        position: usize,
        conv_dim: usize,
        policy: ConvPolicy,
    ) -> Result<Option<ConvStack3>> {
        let dense = match self {
            Guidance::Concat { dense } => *dense,
            _ => return Ok(None),
        };
        let n = match (dense, kind) {
            (true, _) => position + 1,
            (false, HeadKind::Visible) => 1,
            (false, _) => 2,
        };
        let w = n * conv_dim;
        Ok(Some(ConvStack3::load(vb, prefix, [w, w, w, conv_dim], policy)?))
    }
}
