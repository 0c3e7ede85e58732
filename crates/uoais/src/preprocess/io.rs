//! Reading the colour and depth inputs, with the checks that turn silently wrong inputs (wrong
//! bit depth, metres instead of millimetres, empty depth, NaN, mismatched pairs) into errors
//! that say what is wrong and what to do.
//!
//! Colour (`read_rgb`): any 8-bit image the `image` crate decodes (PNG, JPEG). RGBA drops alpha;
//! grey and grey+alpha are replicated to three channels (what `cv2.imread(path)` does, so the
//! official scripts accept them too); 16-bit colour keeps the high byte of each value (libpng's
//! strip-16, which `cv2.imread` uses for PNG). JPEG decoding is not bit-identical to libjpeg.
//!
//! A 16-bit single-channel image (a depth map, most likely) is refused as colour.
//!
//! Depth (`read_depth`): single-channel 16-bit PNG in millimetres (OSD/OCID), or a `.npy` array
//! (H×W or H×W×1) of uint16 / int / float. TIFF/EXR float depth is not read. After scaling, the
//! values must look like millimetre depth of a scene the model can see (statistics and limits in
//! [`super::plausibility`]); `DepthOptions::accept_implausible` skips these guesses.

use super::image::{DepthImage, RgbImage};
use super::npy::{parse_npy, NpyData, NPY_MAGIC};
use super::plausibility::DepthStats;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Valid depth values that all lie below this are taken for metres (or another wrong unit):
/// no real scene is within 2 cm of the camera everywhere.
pub const METRES_SUSPECT_BELOW: f32 = 20.0;

/// How raw depth values become millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum DepthScale {
    /// 16-bit integers are millimetres; 8-bit images and values that look like metres are
    /// rejected with an explanation.
    #[default]
    Auto,
    /// mm = raw · factor (e.g. 1000 for metres, 0.1 for UOAIS-Sim's 0.1 mm units); any bit depth
    /// is accepted and no unit guess is made.
    Factor(f32),
}

/// Unit names `--depth-scale` / `--depth-unit` accept, with their millimetres per raw unit.
pub const DEPTH_UNITS: [(&str, f32); 6] = [("mm", 1.0), ("cm", 10.0), ("m", 1000.0), ("metres", 1000.0), ("meters", 1000.0), ("0.1mm", 0.1)];

impl std::str::FromStr for DepthScale {
    type Err = String;
    /// `auto`, a unit (`mm`, `cm`, `m`, `0.1mm` — UOAIS-Sim's), or the factor that converts raw
    /// values to millimetres (`1000` for metres).
    fn from_str(s: &str) -> Result<Self, String> {
        let t = s.trim().to_ascii_lowercase();
        if t == "auto" {
            return Ok(DepthScale::Auto);
        }
        if let Some(&(_, f)) = DEPTH_UNITS.iter().find(|(name, _)| *name == t) {
            return Ok(DepthScale::Factor(f));
        }
        match t.parse::<f32>() {
            Ok(f) if f.is_finite() && f > 0.0 => Ok(DepthScale::Factor(f)),
            _ => Err(format!(
                "depth scale must be 'auto', a unit (mm, cm, m, 0.1mm) or a positive number (mm per raw unit), got '{s}'"
            )),
        }
    }
}

/// Options of `read_depth_with`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DepthOptions {
    pub scale: DepthScale,
    /// Treat NaN/±inf as "no measurement" (0) instead of failing.
    pub non_finite_as_invalid: bool,
    /// Skip the plausibility guesses (8-bit depth, metres, the statistics of
    /// `preprocess::plausibility`) and use the values as millimetres whatever they look like
    /// (`--accept-depth`). Unreadable files, NaN and all-zero depth are still refused.
    pub accept_implausible: bool,
}

#[derive(Debug, Error)]
pub enum InputError {
    // The OS error is in the message, not the `source`: a `{:#}` chain would repeat it.
    #[error("cannot read {}: {cause}", path.display())]
    Io { path: PathBuf, cause: std::io::Error },
    #[error("{}: not a readable image: {reason}", path.display())]
    Decode { path: PathBuf, reason: String },
    #[error("{}: unsupported {what}: {detail}", path.display())]
    Unsupported { path: PathBuf, what: &'static str, detail: String },
    #[error("{}: 8-bit depth image; expected 16-bit depth in millimetres (use --depth-scale to accept it)", path.display())]
    EightBitDepth { path: PathBuf },
    #[error(
        "{}: all valid depth values are below {limit} (max {max}); this looks like metres or another unit, \
         not millimetres (use --depth-scale 1000 for metres, or the factor that converts to mm)",
        path.display()
    )]
    LooksLikeMetres { path: PathBuf, max: f32, limit: f32 },
    #[error("{}: this cannot be depth in millimetres as the model expects: {problem}. Statistics: {stats}. Fix: {fix}", path.display())]
    ImplausibleDepth { path: PathBuf, problem: String, stats: DepthStats, fix: String },
    #[error(
        "{}: a 16-bit single-channel image (a depth map?) given as the colour image; \
         the colour image must be 8-bit RGB (or grey) PNG/JPEG, the depth goes to --depth",
        path.display()
    )]
    DepthAsColour { path: PathBuf },
    #[error("{}: depth has no valid pixel (all {count} values are zero or negative)", path.display())]
    AllInvalid { path: PathBuf, count: usize },
    #[error(
        "{}: {count} depth values are NaN or infinite; fix the input or treat them as missing (invalid = 0) explicitly",
        path.display()
    )]
    NonFinite { path: PathBuf, count: usize },
    #[error(
        "colour image {} is {rgb_w}x{rgb_h} but depth image {} is {depth_w}x{depth_h}; they must be the same size",
        rgb_path.display(),
        depth_path.display()
    )]
    SizeMismatch { rgb_path: PathBuf, rgb_w: usize, rgb_h: usize, depth_path: PathBuf, depth_w: usize, depth_h: usize },
}

fn read_bytes(path: &Path) -> Result<Vec<u8>, InputError> {
    std::fs::read(path).map_err(|cause| InputError::Io { path: path.to_path_buf(), cause })
}

fn decode_image(path: &Path, bytes: &[u8]) -> Result<image::DynamicImage, InputError> {
    let decode_err = |e: image::ImageError| InputError::Decode { path: path.to_path_buf(), reason: e.to_string() };
    image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format().map_err(|e| decode_err(e.into()))?.decode().map_err(decode_err)
}

/// Reads an 8-bit colour image as R, G, B (see the module notes for the conversions).
pub fn read_rgb(path: &Path) -> Result<RgbImage, InputError> {
    decode_rgb(path, &read_bytes(path)?)
}

/// [`read_rgb`] on a file's bytes already in memory (an upload); `path` names it in errors.
pub fn decode_rgb(path: &Path, bytes: &[u8]) -> Result<RgbImage, InputError> {
    use image::DynamicImage as D;
    let img = decode_image(path, bytes)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let rgb: Vec<u8> = match &img {
        D::ImageRgb8(b) => b.as_raw().clone(),
        D::ImageRgba8(b) => b.as_raw().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        D::ImageLuma8(b) => b.as_raw().iter().flat_map(|&v| [v, v, v]).collect(),
        D::ImageLumaA8(b) => b.as_raw().chunks_exact(2).flat_map(|p| [p[0], p[0], p[0]]).collect(),
        D::ImageRgb16(b) => b.as_raw().iter().map(|&v| (v >> 8) as u8).collect(),
        D::ImageRgba16(b) => b.as_raw().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).map(|v| (v >> 8) as u8).collect(),
        D::ImageLuma16(_) | D::ImageLumaA16(_) => return Err(InputError::DepthAsColour { path: path.to_path_buf() }),
        other => {
            return Err(InputError::Unsupported {
                path: path.to_path_buf(),
                what: "colour image format",
                detail: format!("{:?} (expected 8-bit RGB/RGBA/grey)", other.color()),
            })
        }
    };
    RgbImage::new(h, w, rgb).map_err(|e| InputError::Decode { path: path.to_path_buf(), reason: e.to_string() })
}

/// Reads a depth map in millimetres with the default options (NaN/inf are errors).
pub fn read_depth(path: &Path, scale: DepthScale) -> Result<DepthImage, InputError> {
    read_depth_with(path, &DepthOptions { scale, ..DepthOptions::default() })
}

/// Raw values as read, before scaling, and whether they were stored as 8-bit / floats.
struct RawDepth {
    height: usize,
    width: usize,
    values: Vec<f32>,
    eight_bit: bool,
}

pub fn read_depth_with(path: &Path, opts: &DepthOptions) -> Result<DepthImage, InputError> {
    decode_depth_with(path, &read_bytes(path)?, opts)
}

/// [`read_depth_with`] on a file's bytes already in memory (an upload); `path` names it in
/// errors.
pub fn decode_depth_with(path: &Path, bytes: &[u8], opts: &DepthOptions) -> Result<DepthImage, InputError> {
    let raw = if bytes.starts_with(NPY_MAGIC) { raw_from_npy(path, bytes)? } else { raw_from_image(path, bytes)? };
    to_millimetres(path, raw, opts)
}

/// Depth from raw values in memory (an array handed over by a caller), row-major `height` ×
/// `width`, with the same checks and scaling as a file: `eight_bit` marks values that were
/// stored as 8-bit (refused under [`DepthScale::Auto`]); `label` names the array in errors.
pub fn depth_from_values(
    label: &Path,
    height: usize,
    width: usize,
    values: Vec<f32>,
    eight_bit: bool,
    opts: &DepthOptions,
) -> Result<DepthImage, InputError> {
    if values.len() != height * width {
        return Err(InputError::Decode {
            path: label.to_path_buf(),
            reason: format!("{} values for a {width}x{height} depth map", values.len()),
        });
    }
    to_millimetres(label, RawDepth { height, width, values, eight_bit }, opts)
}

fn raw_from_image(path: &Path, bytes: &[u8]) -> Result<RawDepth, InputError> {
    use image::DynamicImage as D;
    let img = decode_image(path, bytes)?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    let (values, eight_bit) = match &img {
        D::ImageLuma16(b) => (b.as_raw().iter().map(|&v| v as f32).collect(), false),
        D::ImageLuma8(b) => (b.as_raw().iter().map(|&v| v as f32).collect(), true),
        other => {
            return Err(InputError::Unsupported {
                path: path.to_path_buf(),
                what: "depth image format",
                detail: format!(
                    "{:?}; expected a single-channel 16-bit image in millimetres (or a .npy array)",
                    other.color()
                ),
            })
        }
    };
    Ok(RawDepth { height, width, values, eight_bit })
}

fn raw_from_npy(path: &Path, bytes: &[u8]) -> Result<RawDepth, InputError> {
    let arr = parse_npy(bytes).map_err(|e| InputError::Decode { path: path.to_path_buf(), reason: e.to_string() })?;
    let (height, width) = match arr.shape.as_slice() {
        [h, w] | [h, w, 1] => (*h, *w),
        s => {
            return Err(InputError::Unsupported {
                path: path.to_path_buf(),
                what: "depth array shape",
                detail: format!("{s:?}; expected (H, W) or (H, W, 1)"),
            })
        }
    };
    let (values, eight_bit): (Vec<f32>, bool) = match arr.data {
        NpyData::U8(v) => (v.iter().map(|&x| x as f32).collect(), true),
        NpyData::U16(v) => (v.iter().map(|&x| x as f32).collect(), false),
        NpyData::I16(v) => (v.iter().map(|&x| x as f32).collect(), false),
        NpyData::I32(v) => (v.iter().map(|&x| x as f32).collect(), false),
        NpyData::I64(v) => (v.iter().map(|&x| x as f32).collect(), false),
        NpyData::F32(v) => (v, false),
        NpyData::F64(v) => (v.iter().map(|&x| x as f32).collect(), false),
    };
    Ok(RawDepth { height, width, values, eight_bit })
}

fn to_millimetres(path: &Path, raw: RawDepth, opts: &DepthOptions) -> Result<DepthImage, InputError> {
    let p = || path.to_path_buf();
    let RawDepth { height, width, mut values, eight_bit } = raw;
    let non_finite = values.iter().filter(|v| !v.is_finite()).count();
    if non_finite > 0 {
        if !opts.non_finite_as_invalid {
            return Err(InputError::NonFinite { path: p(), count: non_finite });
        }
        values.iter_mut().filter(|v| !v.is_finite()).for_each(|v| *v = 0.0);
    }
    let valid_max = values.iter().copied().filter(|&v| v > 0.0).fold(None, |m: Option<f32>, v| Some(m.map_or(v, |m| m.max(v))));
    let Some(valid_max) = valid_max else {
        return Err(InputError::AllInvalid { path: p(), count: values.len() });
    };
    let factor = match opts.scale {
        DepthScale::Auto => 1.0,
        DepthScale::Factor(f) => f,
    };
    match opts.scale {
        _ if opts.accept_implausible => {}
        DepthScale::Auto => {
            if eight_bit {
                return Err(InputError::EightBitDepth { path: p() });
            }
            if valid_max < METRES_SUSPECT_BELOW {
                return Err(InputError::LooksLikeMetres { path: p(), max: valid_max, limit: METRES_SUSPECT_BELOW });
            }
        }
        DepthScale::Factor(_) => {}
    }
    if factor != 1.0 {
        values.iter_mut().for_each(|v| *v *= factor);
    }
    if !opts.accept_implausible {
        let stats = DepthStats::of(&values, height, width);
        // Scaling can push every value to 0 or infinity: nothing valid is left to judge.
        let Some(stats) = stats else { return Err(InputError::AllInvalid { path: p(), count: values.len() }) };
        if let Some(problem) = stats.problem() {
            return Err(InputError::ImplausibleDepth {
                path: p(),
                problem: problem.describe(&stats, factor),
                fix: problem.fix(&stats, factor),
                stats,
            });
        }
    }
    DepthImage::new(height, width, values).map_err(|e| InputError::Decode { path: p(), reason: e.to_string() })
}

/// Fails when the colour and depth images of one frame differ in size.
pub fn check_pair(rgb_path: &Path, rgb: &RgbImage, depth_path: &Path, depth: &DepthImage) -> Result<(), InputError> {
    if (rgb.width, rgb.height) != (depth.width, depth.height) {
        return Err(InputError::SizeMismatch {
            rgb_path: rgb_path.to_path_buf(),
            rgb_w: rgb.width,
            rgb_h: rgb.height,
            depth_path: depth_path.to_path_buf(),
            depth_w: depth.width,
            depth_h: depth.height,
        });
    }
    Ok(())
}
