//! `uoais convert IN OUT`: re-save a checkpoint's state dict. `OUT.safetensors` (from an
//! official `.pth`, a model-zoo `.pkl`, or safetensors) or `OUT.pth` / `OUT.pt`: the official
//! detectron2 layout (`{"model": OrderedDict, "iteration": N}` torch zip), e.g. to hand
//! weights trained here to the official code.

use anyhow::{bail, Context, Result};
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use uoais::checkpoint;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Checkpoint to read (`.pth` torch zip, detectron2 `.pkl`, or `.safetensors`).
    pub input: PathBuf,
    /// File to write (atomically): `.safetensors`, or `.pth` / `.pt` for the detectron2
    /// torch.save layout.
    pub output: PathBuf,
    /// Top-level entry holding the state dict (a bare state dict is accepted too).
    #[arg(long, default_value = checkpoint::MODEL_KEY)]
    pub key: String,
    /// `iteration` stored in a `.pth` (detectron2: 0-based index of the last iteration).
    /// Default: the input's (a `.pth`'s `iteration`; for checkpoints written by `uoais train`,
    /// their iteration count − 1); left out when unknown.
    #[arg(long, allow_negative_numbers = true)]
    pub iteration: Option<i64>,
}

fn is_torch_output(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("pth") || e.eq_ignore_ascii_case("pt"))
}

/// The detectron2 `iteration` of a safetensors file from its metadata (header only):
/// `uoais train` checkpoints count the iterations done (→ count − 1), files written by
/// `uoais convert` from a `.pth` keep the `.pth`'s value; `None` for anything else.
fn safetensors_iteration(path: &Path) -> Option<i64> {
    let mut f = std::fs::File::open(path).ok()?;
    let mut len = [0u8; 8];
    f.read_exact(&mut len).ok()?;
    let n = u64::from_le_bytes(len);
    if n > 100_000_000 {
        return None;
    }
    let mut header = vec![0u8; n as usize];
    f.read_exact(&mut header).ok()?;
    let v: serde_json::Value = serde_json::from_slice(&header).ok()?;
    let meta = v.get("__metadata__")?;
    let it: i64 = meta.get("iteration")?.as_str()?.parse().ok()?;
    match meta.get("format")?.as_str()? {
        "uoais-rs" => Some(it - 1),
        "pt" => Some(it),
        _ => None,
    }
}

/// Output formats by extension.
const OUTPUT_EXTENSIONS: [&str; 3] = ["safetensors", "pth", "pt"];

pub fn run(a: Args) -> Result<()> {
    let ext = a.output.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if !ext.as_deref().is_some_and(|e| OUTPUT_EXTENSIONS.contains(&e)) {
        let what = ext.map(|e| format!("extension .{e}")).unwrap_or_else(|| "no extension".into());
        bail!(
            "{}: {what} names no output format; use .safetensors, or .pth / .pt for the detectron2 torch layout",
            a.output.display()
        );
    }
    let ckpt = checkpoint::load_checkpoint(&a.input, &a.key)?;
    let iteration = a.iteration.or(ckpt.iteration).or_else(|| safetensors_iteration(&a.input));
    if is_torch_output(&a.output) {
        checkpoint::save_torch(&a.output, &ckpt.model, iteration).with_context(|| format!("exporting {}", a.input.display()))?;
    } else {
        let mut meta = HashMap::new();
        meta.insert("format".to_string(), "pt".to_string());
        meta.insert("source".to_string(), a.input.display().to_string());
        if let Some(it) = iteration {
            meta.insert("iteration".to_string(), it.to_string());
        }
        checkpoint::save_safetensors(&a.output, &ckpt.model, meta).with_context(|| format!("converting {}", a.input.display()))?;
    }
    println!(
        "wrote {}: {} tensors, {} elements (from {}, key `{}`{})",
        a.output.display(),
        ckpt.model.len(),
        checkpoint::element_count(&ckpt.model),
        a.input.display(),
        a.key,
        iteration.map(|i| format!(", iteration {i}")).unwrap_or_default()
    );
    Ok(())
}
