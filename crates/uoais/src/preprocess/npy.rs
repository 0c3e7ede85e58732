//! Minimal reader for NumPy `.npy` files (format versions 1–3): one C-ordered array of a plain
//! numeric dtype, which is how depth maps are commonly dumped from Python.

use thiserror::Error;

pub const NPY_MAGIC: &[u8] = b"\x93NUMPY";

#[derive(Debug, Clone, PartialEq, Error)]
pub enum NpyError {
    #[error("not a .npy file (bad magic bytes)")]
    Magic,
    #[error("truncated .npy file: {0}")]
    Truncated(&'static str),
    #[error("unsupported .npy format version {0}")]
    Version(u8),
    #[error("malformed .npy header: {0}")]
    Header(String),
    #[error("unsupported .npy dtype '{0}' (supported: bool, u1, u2, i2, i4, i8, f4, f8)")]
    Dtype(String),
    #[error("Fortran-ordered .npy arrays are not supported; save with np.ascontiguousarray")]
    FortranOrder,
    #[error(".npy data has {got} bytes, shape {shape:?} of '{dtype}' needs {expected}")]
    Size { got: usize, expected: usize, shape: Vec<usize>, dtype: String },
}

/// The element values, converted to native order.
#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    U8(Vec<u8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    I32(Vec<i32>),
    I64(Vec<i64>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    /// The dtype string of the header, e.g. `<f4`.
    pub dtype: String,
    pub data: NpyData,
}

/// Parses a whole `.npy` file.
pub fn parse_npy(bytes: &[u8]) -> Result<NpyArray, NpyError> {
    if bytes.len() < 8 || &bytes[..6] != NPY_MAGIC {
        return Err(NpyError::Magic);
    }
    let major = bytes[6];
    let (header_len, start) = match major {
        1 => {
            let b = bytes.get(8..10).ok_or(NpyError::Truncated("header length"))?;
            (u16::from_le_bytes([b[0], b[1]]) as usize, 10)
        }
        2 | 3 => {
            let b = bytes.get(8..12).ok_or(NpyError::Truncated("header length"))?;
            (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize, 12)
        }
        v => return Err(NpyError::Version(v)),
    };
    let header = bytes.get(start..start + header_len).ok_or(NpyError::Truncated("header"))?;
    let header = String::from_utf8_lossy(header);
    let dtype = dict_value(&header, "descr")?.trim_matches(|c| c == '\'' || c == '"').to_string();
    let fortran = dict_value(&header, "fortran_order")?;
    if fortran.trim() == "True" {
        return Err(NpyError::FortranOrder);
    }
    let shape = parse_shape(&dict_value(&header, "shape")?)?;
    let payload = &bytes[start + header_len..];
    let data = decode(&dtype, payload, &shape)?;
    Ok(NpyArray { shape, dtype, data })
}

/// The text of `'key': value` in the header dict, up to the next top-level comma.
fn dict_value(header: &str, key: &str) -> Result<String, NpyError> {
    let pat_a = format!("'{key}'");
    let pat_b = format!("\"{key}\"");
    let pos = header.find(&pat_a).or_else(|| header.find(&pat_b)).ok_or_else(|| NpyError::Header(format!("no '{key}'")))?;
    let rest = &header[pos + pat_a.len()..];
    let rest = rest.trim_start().strip_prefix(':').ok_or_else(|| NpyError::Header(format!("no ':' after '{key}'")))?;
    let mut depth = 0i32;
    let mut end = rest.len();
    for (i, ch) in rest.char_indices() {
        match ch {
            '(' | '[' => depth += 1,
            ')' | ']' => depth -= 1,
            ',' | '}' if depth == 0 => {
                end = i;
                break;
            }
            _ => {}
        }
    }
    Ok(rest[..end].trim().to_string())
}

fn parse_shape(text: &str) -> Result<Vec<usize>, NpyError> {
    let inner = text.trim().strip_prefix('(').and_then(|t| t.strip_suffix(')'));
    let inner = inner.ok_or_else(|| NpyError::Header(format!("shape {text}")))?;
    inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.trim_end_matches('L').parse::<usize>().map_err(|_| NpyError::Header(format!("shape {text}"))))
        .collect()
}

fn decode(dtype: &str, payload: &[u8], shape: &[usize]) -> Result<NpyData, NpyError> {
    let (order, kind) = match dtype.chars().next() {
        Some(c @ ('<' | '>' | '|' | '=')) => (c, &dtype[1..]),
        _ => ('=', dtype),
    };
    let big = order == '>';
    let elem: usize = match kind {
        "b1" | "u1" | "i1" => 1,
        "u2" | "i2" => 2,
        "i4" | "f4" => 4,
        "i8" | "f8" => 8,
        _ => return Err(NpyError::Dtype(dtype.to_string())),
    };
    // The shape comes from the file: a product that overflows is a lie, not a huge array.
    let expected = shape.iter().try_fold(elem, |n, &d| n.checked_mul(d));
    let Some(expected) = expected else {
        return Err(NpyError::Header(format!("shape {shape:?} of '{dtype}' does not fit in memory")));
    };
    if payload.len() < expected {
        return Err(NpyError::Size { got: payload.len(), expected, shape: shape.to_vec(), dtype: dtype.to_string() });
    }
    let p = &payload[..expected];
    macro_rules! words {
        ($t:ty, $n:expr) => {
            p.chunks_exact($n)
                .map(|c| {
                    let mut a = [0u8; $n];
                    a.copy_from_slice(c);
                    if big {
                        <$t>::from_be_bytes(a)
                    } else {
                        <$t>::from_le_bytes(a)
                    }
                })
                .collect()
        };
    }
    Ok(match kind {
        "b1" | "u1" => NpyData::U8(p.to_vec()),
        "i1" => NpyData::I16(p.iter().map(|&b| b as i8 as i16).collect()),
        "u2" => NpyData::U16(words!(u16, 2)),
        "i2" => NpyData::I16(words!(i16, 2)),
        "i4" => NpyData::I32(words!(i32, 4)),
        "i8" => NpyData::I64(words!(i64, 8)),
        "f4" => NpyData::F32(words!(f32, 4)),
        "f8" => NpyData::F64(words!(f64, 8)),
        _ => return Err(NpyError::Dtype(dtype.to_string())),
    })
}

/// Serialises a C-ordered array as `.npy` version 1.0 (used to write test inputs and dumps).
pub fn write_npy_f32(shape: &[usize], values: &[f32]) -> Vec<u8> {
    encode(shape, "<f4", values.iter().flat_map(|v| v.to_le_bytes()).collect())
}

pub fn write_npy_u16(shape: &[usize], values: &[u16]) -> Vec<u8> {
    encode(shape, "<u2", values.iter().flat_map(|v| v.to_le_bytes()).collect())
}

fn encode(shape: &[usize], descr: &str, payload: Vec<u8>) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_text = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_text}, }}");
    // Pad so that the data starts on a 64-byte boundary, header ends with '\n'.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + payload.len());
    out.extend_from_slice(NPY_MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(&payload);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_f32_and_u16() {
        let a = parse_npy(&write_npy_f32(&[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, f32::NAN])).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        match a.data {
            NpyData::F32(v) => {
                assert_eq!(&v[..5], &[1.0, 2.0, 3.0, 4.0, 5.0]);
                assert!(v[5].is_nan());
            }
            other => panic!("{other:?}"),
        }
        let b = parse_npy(&write_npy_u16(&[1, 2], &[7, 65535])).unwrap();
        assert_eq!(b.data, NpyData::U16(vec![7, 65535]));
    }

    #[test]
    fn rejects_bad_input() {
        assert_eq!(parse_npy(b"hello world"), Err(NpyError::Magic));
        let mut f = write_npy_f32(&[4, 4], &[0.0; 16]);
        f.truncate(f.len() - 4);
        assert!(matches!(parse_npy(&f), Err(NpyError::Size { .. })));
        let mut c = write_npy_f32(&[1], &[0.0]);
        let at = c.windows(3).position(|w| w == b"<f4").unwrap();
        c[at + 1..at + 3].copy_from_slice(b"c8");
        assert!(matches!(parse_npy(&c), Err(NpyError::Dtype(_))));
    }
}
