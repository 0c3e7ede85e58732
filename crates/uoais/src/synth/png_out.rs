//! PNG writing for generated images: fast deflate (generation speed matters more than size).

use anyhow::{Context, Result};
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};
use std::path::Path;

/// Encodes in memory, then writes atomically: an interrupted run never leaves a truncated PNG
/// that a later reader would take for data.
fn write(path: &Path, data: &[u8], w: usize, h: usize, ct: ExtendedColorType, small: bool) -> Result<()> {
    let (c, filt) = if small { (CompressionType::Best, FilterType::Adaptive) } else { (CompressionType::Fast, FilterType::Sub) };
    let (w32, h32) = match (u32::try_from(w), u32::try_from(h)) {
        (Ok(w), Ok(h)) => (w, h),
        _ => anyhow::bail!("cannot write PNG {}: {w}x{h} is too large", path.display()),
    };
    let mut bytes = Vec::new();
    PngEncoder::new_with_quality(&mut bytes, c, filt)
        .write_image(data, w32, h32, ct)
        .with_context(|| format!("cannot write PNG {}", path.display()))?;
    replace_file(path, &bytes)
}

/// Temporary file + rename, like `util::atomic::write_atomic` but without its fsync: generated
/// data only needs to survive an interrupted run, not a power cut, and one fsync per mask PNG
/// would cost several milliseconds each.
fn replace_file(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create folder {}", dir.display()))?;
    let mut tmp = tempfile::NamedTempFile::new_in(dir).with_context(|| format!("cannot create a temporary file in {}", dir.display()))?;
    tmp.write_all(bytes).with_context(|| format!("cannot write {}", path.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o644));
    }
    tmp.persist(path).with_context(|| format!("cannot rename temporary file to {}", path.display()))?;
    Ok(())
}

pub fn write_rgb8(path: &Path, rgb: &[u8], w: usize, h: usize) -> Result<()> {
    write(path, rgb, w, h, ExtendedColorType::Rgb8, false)
}

/// Like [`write_rgb8`] with the best compression (documentation images).
pub fn write_rgb8_small(path: &Path, rgb: &[u8], w: usize, h: usize) -> Result<()> {
    write(path, rgb, w, h, ExtendedColorType::Rgb8, true)
}

pub fn write_gray8(path: &Path, v: &[u8], w: usize, h: usize) -> Result<()> {
    write(path, v, w, h, ExtendedColorType::L8, false)
}

pub fn write_gray16(path: &Path, v: &[u16], w: usize, h: usize) -> Result<()> {
    // The encoder takes native-endian samples and writes PNG's big-endian itself.
    let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_ne_bytes()).collect();
    write(path, &bytes, w, h, ExtendedColorType::L16, false)
}

/// Depth in metres → integer units of `unit` metres (0.0001 for UOAIS-Sim, 0.001 for OSD);
/// values that do not fit 16 bits become 0 (no measurement).
pub fn quantise_depth(depth_m: &[f32], unit: f64) -> Vec<u16> {
    depth_m
        .iter()
        .map(|&z| {
            let v = z as f64 / unit + 0.5; // positive: truncation rounds
            if z > 0.0 && v < u16::MAX as f64 + 1.0 {
                v as u16
            } else {
                0
            }
        })
        .collect()
}
