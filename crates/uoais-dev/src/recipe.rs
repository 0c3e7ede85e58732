//! Weights rebuilt from a portable recipe (the full-width golden fixtures `full_rgbd`,
//! `full_depth`): every tensor of rank ≥ 2 is generated from its name, the recipe's salt and its
//! scale; every rank-1 tensor is stored verbatim in `small_tensors.safetensors`.
//!
//! For a tensor `name` with `n` elements: `seed = fnv1a64(name) + salt`; element `i` is the
//! splitmix64 finaliser of `seed + (i + 1)·0x9E3779B97F4A7C15`, its top 24 bits mapped exactly to
//! `u ∈ [-1, 1)` in f32, times the f32 `scale` (one rounding).

use anyhow::{bail, ensure, Context, Result};
use candle_core::{Device, Tensor};
use rayon::prelude::*;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;
use uoais::StateDict;

/// FNV-1a, 64 bit.
pub fn fnv1a64(s: &str) -> u64 {
    s.bytes().fold(0xcbf29ce484222325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100000001b3))
}

/// The `i`-th uniform value in [-1, 1) of the stream `seed`.
pub fn uniform(seed: u64, i: u64) -> f32 {
    let mut z = seed.wrapping_add((i + 1).wrapping_mul(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
    z ^= z >> 31;
    ((z >> 40) as f32 / 16_777_216.0) * 2.0 - 1.0
}

/// The `n` values of tensor `name`.
pub fn values(name: &str, n: usize, salt: u64, scale: f32) -> Vec<f32> {
    let seed = fnv1a64(name).wrapping_add(salt);
    (0..n as u64).into_par_iter().map(|i| uniform(seed, i) * scale).collect()
}

#[derive(Deserialize)]
struct Recipe {
    salt: u64,
    tensors: BTreeMap<String, RecipeTensor>,
}

#[derive(Deserialize)]
struct RecipeTensor {
    shape: Vec<usize>,
    /// A decimal that parses back to exactly the f32 scale.
    scale: String,
}

/// Whether `dir` holds weights as a recipe (`recipe.json` + `small_tensors.safetensors`).
pub fn has_recipe(dir: &Path) -> bool {
    dir.join("recipe.json").is_file() && dir.join("small_tensors.safetensors").is_file()
}

/// The state dict of a recipe fixture folder.
pub fn load_recipe_state_dict(dir: &Path) -> Result<StateDict> {
    let path = dir.join("recipe.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let recipe: Recipe = serde_json::from_str(&text).with_context(|| format!("{} is not a weight recipe", path.display()))?;
    let small_path = dir.join("small_tensors.safetensors");
    let small = candle_core::safetensors::load(&small_path, &Device::Cpu).with_context(|| format!("cannot read {}", small_path.display()))?;
    let mut state = StateDict::new();
    for (name, t) in recipe.tensors {
        ensure!(t.shape.len() >= 2, "{}: recipe tensor {name} has rank {} (rank-1 tensors are stored)", path.display(), t.shape.len());
        let scale: f32 = t.scale.parse().with_context(|| format!("{}: {name}: scale {:?} is not a number", path.display(), t.scale))?;
        let n = t.shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).filter(|&n| n <= 1 << 31);
        let Some(n) = n else { bail!("{}: {name}: shape {:?} is implausibly large", path.display(), t.shape) };
        state.insert(name.clone(), Tensor::from_vec(values(&name, n, recipe.salt, scale), t.shape, &Device::Cpu)?);
    }
    for (name, t) in small {
        if state.insert(name.clone(), t).is_some() {
            bail!("{}: {name} is both in the recipe and stored", small_path.display());
        }
    }
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The check values of the full-width fixtures' README.
    #[test]
    fn recipe_reproduces_the_published_check_values() {
        let name = "backbone.fusion_layers.fusion_layer_2.weight";
        assert_eq!(fnv1a64(name), 0x59040d81050c971c);
        let seed = fnv1a64(name);
        let u: Vec<f32> = (0..3).map(|i| uniform(seed, i)).collect();
        assert_eq!(u, vec![0.8145256042480469, 0.9094643592834473, -0.7233617305755615]);
        let scale: f32 = "0.10825317353010178".parse().unwrap();
        assert_eq!(values(name, 3, 0, scale), vec![0.0881749838590622, 0.09845240414142609, -0.07830620557069778]);
    }
}
