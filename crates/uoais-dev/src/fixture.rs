//! Access to golden fixture folders (the layout of `tests/fixtures/tiny_rgbd`) and the
//! comparison rule every parity check uses.

use anyhow::{bail, Context, Result};
use candle_core::{DType, Device, Tensor};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The relative float tolerance of the parity contract: max |ours − ref| ≤ REL_TOL · max(1, max |ref|).
/// The reference itself differs by up to ~1e-5 relative between thread counts (golden/README.md).
pub const REL_TOL: f64 = 2e-4;

/// A golden fixture folder: `activations.safetensors`, `model_final.pth`, `config.yaml`, inputs.
pub struct Fixture {
    pub dir: PathBuf,
    pub tensors: HashMap<String, Tensor>,
}

impl Fixture {
    pub fn open(dir: &Path) -> Result<Fixture> {
        Fixture::open_on(dir, &Device::Cpu)
    }

    /// The reference tensors on `device`, so stages can feed them to a model that runs there.
    pub fn open_on(dir: &Path, device: &Device) -> Result<Fixture> {
        let path = dir.join("activations.safetensors");
        let tensors = candle_core::safetensors::load(&path, device)
            .with_context(|| format!("cannot read fixture tensors {}", path.display()))?;
        Ok(Fixture { dir: dir.to_path_buf(), tensors })
    }

    pub fn get(&self, name: &str) -> Result<&Tensor> {
        self.tensors
            .get(name)
            .with_context(|| format!("fixture {} has no tensor `{name}`", self.dir.display()))
    }

    pub fn has(&self, name: &str) -> bool {
        self.tensors.contains_key(name)
    }

    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }
}

/// Fixture folder for tests: `$UOAIS_FIXTURE_<NAME>` (e.g. `UOAIS_FIXTURE_TINY_RGBD`) if set,
/// else `tests/fixtures/<name>` of the repository.
pub fn test_fixture_dir(name: &str) -> PathBuf {
    let var = format!("UOAIS_FIXTURE_{}", name.to_uppercase());
    match std::env::var_os(&var) {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures").join(name),
    }
}

/// The golden metric cases (`tests/fixtures/metrics` layout): `$UOAIS_METRICS_DIR` if set, else
/// the repository's copy.
pub fn metrics_dir() -> PathBuf {
    std::env::var_os("UOAIS_METRICS_DIR").map(PathBuf::from).unwrap_or_else(|| test_fixture_dir("metrics"))
}

/// Result of comparing one tensor with its reference.
#[derive(Debug, Clone)]
pub struct Comparison {
    pub name: String,
    pub shape: Vec<usize>,
    pub max_abs_diff: f64,
    pub max_abs_ref: f64,
    pub tolerance: f64,
}

impl Comparison {
    pub fn ok(&self) -> bool {
        self.max_abs_diff <= self.tolerance
    }
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:<36} {:<18} max|Δ| {:>10.3e}  tol {:>9.2e}  {}",
            self.name,
            format!("{:?}", self.shape),
            self.max_abs_diff,
            self.tolerance,
            if self.ok() { "ok" } else { "FAIL" }
        )
    }
}

/// Compares two float tensors of the same shape under the parity rule (`rel_tol · max(1, max|ref|)`).
pub fn compare(name: &str, ours: &Tensor, reference: &Tensor, rel_tol: f64) -> Result<Comparison> {
    if ours.dims() != reference.dims() {
        bail!("{name}: shape {:?} differs from the reference {:?}", ours.dims(), reference.dims());
    }
    // On the host: ours may come from a GPU while the reference is on the CPU, or the other way.
    let a = ours.to_device(&Device::Cpu)?.to_dtype(DType::F64)?.flatten_all()?;
    let b = reference.to_device(&Device::Cpu)?.to_dtype(DType::F64)?.flatten_all()?;
    let max_abs_diff = if a.elem_count() == 0 { 0.0 } else { (&a - &b)?.abs()?.max(0)?.to_scalar::<f64>()? };
    let max_abs_ref = if b.elem_count() == 0 { 0.0 } else { b.abs()?.max(0)?.to_scalar::<f64>()? };
    let max_abs_diff = if max_abs_diff.is_nan() { f64::INFINITY } else { max_abs_diff };
    Ok(Comparison {
        name: name.to_string(),
        shape: ours.dims().to_vec(),
        max_abs_diff,
        max_abs_ref,
        tolerance: rel_tol * max_abs_ref.max(1.0),
    })
}
