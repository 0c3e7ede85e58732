//! A `VarBuilder` that invents weights for any requested name and shape, so the full-size
//! presets can be built and timed without a checkpoint.
//!
//! Values are "sensible" so activations stay finite and away from denormals (which would
//! distort timings): conv/linear weights He-normal (std √(2/fan_in)), biases 0, FrozenBN
//! buffers the identity (weight 1, bias 0, mean 0, var 1). They depend only on the seed and
//! the tensor name, so a benchmark sees the same network (and detection count) every run.

use candle_core::{DType, Device, Result, Shape, Tensor};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder};

pub struct RandomWeights {
    seed: u64,
}

impl RandomWeights {
    /// Seed 0.
    pub fn var_builder(dtype: DType, device: &Device) -> VarBuilder<'static> {
        Self::seeded(0, dtype, device)
    }

    pub fn seeded(seed: u64, dtype: DType, device: &Device) -> VarBuilder<'static> {
        VarBuilder::from_backend(Box::new(RandomWeights { seed }), dtype, device.clone())
    }
}

/// FNV-1a of the name, mixed with the seed.
fn name_seed(seed: u64, name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325 ^ seed, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// `n` samples of unit variance, roughly normal: the sum of four 16-bit uniforms per SplitMix64
/// output (Irwin–Hall, tails cut at ±3.5σ). The full-size model draws ~10⁸ of them: building it
/// took 5.8 s with Box–Muller on ChaCha8, 1.3 s with this.
fn normals(n: usize, seed: u64) -> Vec<f32> {
    let mut state = seed;
    // Four uniforms on 0..65536: mean 4·32767.5, σ² = 4·65536²/12.
    let scale = 3f32.sqrt() / 65536.0;
    (0..n)
        .map(|_| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            let sum: u32 = (0..4).map(|i| ((z >> (16 * i)) & 0xFFFF) as u32).sum();
            (sum as f32 - 131070.0) * scale
        })
        .collect()
}

/// Extra factor on the He std of some weights, so a random network behaves like a trained
/// one where timing depends on it: residual branches' last conv (`conv3`) damped, as with
/// zero-init residuals, so activations do not grow 2× per block; box-regression outputs small,
/// so proposals and detections stay inside the image instead of being clipped away; class
/// logits O(1), so detection scores spread over (0, 1) instead of saturating at 0 or 1.
fn gain(name: &str) -> f32 {
    if name.ends_with(".conv3.weight") {
        0.2
    } else if name.contains("anchor_deltas") || name.contains("bbox_pred") || name.contains("cls_score") {
        0.01
    } else {
        1.0
    }
}

impl SimpleBackend for RandomWeights {
    fn get(&self, s: Shape, name: &str, _h: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        let leaf = name.rsplit('.').next().unwrap_or(name);
        let is_norm = name.contains(".norm.");
        let t = match leaf {
            "running_var" => Tensor::ones(&s, DType::F32, dev)?,
            "running_mean" | "bias" => Tensor::zeros(&s, DType::F32, dev)?,
            "weight" if is_norm || s.rank() == 1 => Tensor::ones(&s, DType::F32, dev)?,
            _ => {
                let fan_in: usize = s.dims().iter().skip(1).product::<usize>().max(1);
                let std = (2.0 / fan_in as f32).sqrt() * gain(name);
                let v: Vec<f32> =
                    normals(s.elem_count(), name_seed(self.seed, name)).into_iter().map(|x| x * std).collect();
                Tensor::from_vec(v, &s, dev)?
            }
        };
        t.to_dtype(dtype)
    }

    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> Result<Tensor> {
        candle_core::bail!("random weights need a shape for `{name}`")
    }

    fn contains_tensor(&self, _name: &str) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_depend_on_seed_and_name_only_and_have_he_scale() -> Result<()> {
        let dev = Device::Cpu;
        let get = |seed: u64, name: &str| RandomWeights::seeded(seed, DType::F32, &dev).get((64, 32, 3, 3), name);
        let a = get(1, "conv.weight")?;
        let diff = |x: &Tensor, y: &Tensor| -> Result<f32> { (x - y)?.abs()?.sum_all()?.to_scalar::<f32>() };
        assert_eq!(diff(&a, &get(1, "conv.weight")?)?, 0.0);
        assert!(diff(&a, &get(2, "conv.weight")?)? > 0.0);
        assert!(diff(&a, &get(1, "other.weight")?)? > 0.0);
        let var = a.sqr()?.mean_all()?.to_scalar::<f32>()?;
        let mean = a.mean_all()?.to_scalar::<f32>()?;
        let want = 2.0 / (32.0 * 9.0);
        assert!((var / want - 1.0).abs() < 0.05, "variance {var}, He {want}");
        assert!(mean.abs() < 0.05 * want.sqrt(), "mean {mean}");
        Ok(())
    }

    /// The fixture both implementations are checked against (the official model is timed with
    /// scripts/official-bench/random_weights.py, which must give these values bit for bit).
    #[test]
    fn weights_are_the_ones_the_official_bench_script_gives() -> Result<()> {
        let doc: serde_json::Value =
            serde_json::from_str(include_str!("../../../../tests/fixtures/random_weights.json")).expect("fixture JSON");
        let cases = doc["cases"].as_array().expect("cases");
        assert!(cases.len() >= 5, "fixture lists {} cases", cases.len());
        for case in cases {
            let name = case["name"].as_str().expect("name");
            let shape: Vec<usize> = case["shape"].as_array().expect("shape").iter().map(|d| d.as_u64().unwrap() as usize).collect();
            let seed = case["seed"].as_u64().expect("seed");
            let v = RandomWeights::seeded(seed, DType::F32, &Device::Cpu).get(shape.as_slice(), name)?.flatten_all()?.to_vec1::<f32>()?;
            for (i, bits) in case["at"].as_object().expect("at") {
                let i: usize = i.parse().expect("index");
                let want = f32::from_bits(bits.as_u64().expect("bits") as u32);
                assert_eq!(v[i].to_bits(), want.to_bits(), "{name} (seed {seed}) [{i}]: {} vs the script's {want}", v[i]);
            }
        }
        Ok(())
    }
}
