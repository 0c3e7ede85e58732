//! Element types of checkpoint storages and their conversion to candle tensors.
//!
//! Floats become f32 (the model runs in f32); integers keep their type where candle has it.

use candle_core::{DType, Device, Tensor};
use std::borrow::Cow;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementType {
    F64,
    F32,
    F16,
    BF16,
    I64,
    I32,
    I16,
    I8,
    U8,
    Bool,
}

impl ElementType {
    pub fn size(self) -> usize {
        match self {
            ElementType::F64 | ElementType::I64 => 8,
            ElementType::F32 | ElementType::I32 => 4,
            ElementType::F16 | ElementType::BF16 | ElementType::I16 => 2,
            ElementType::I8 | ElementType::U8 | ElementType::Bool => 1,
        }
    }

    /// `torch.<Name>Storage` class names.
    pub fn from_torch_storage(name: &str) -> Option<ElementType> {
        Some(match name {
            "DoubleStorage" => ElementType::F64,
            "FloatStorage" => ElementType::F32,
            "HalfStorage" => ElementType::F16,
            "BFloat16Storage" => ElementType::BF16,
            "LongStorage" => ElementType::I64,
            "IntStorage" => ElementType::I32,
            "ShortStorage" => ElementType::I16,
            "CharStorage" => ElementType::I8,
            "ByteStorage" => ElementType::U8,
            "BoolStorage" => ElementType::Bool,
            _ => return None,
        })
    }

    /// numpy dtype descriptors without byte order (`f4`, `i8`, ...).
    pub fn from_numpy(descr: &str) -> Option<ElementType> {
        Some(match descr {
            "f8" => ElementType::F64,
            "f4" => ElementType::F32,
            "f2" => ElementType::F16,
            "i8" => ElementType::I64,
            "i4" => ElementType::I32,
            "i2" => ElementType::I16,
            "i1" => ElementType::I8,
            "u1" => ElementType::U8,
            "b1" => ElementType::Bool,
            _ => return None,
        })
    }

    /// safetensors dtypes this loader reads.
    pub fn from_safetensors(d: safetensors::Dtype) -> Option<ElementType> {
        use safetensors::Dtype as D;
        Some(match d {
            D::F64 => ElementType::F64,
            D::F32 => ElementType::F32,
            D::F16 => ElementType::F16,
            D::BF16 => ElementType::BF16,
            D::I64 => ElementType::I64,
            D::I32 => ElementType::I32,
            D::I16 => ElementType::I16,
            D::I8 => ElementType::I8,
            D::U8 => ElementType::U8,
            D::BOOL => ElementType::Bool,
            _ => return None,
        })
    }

    /// Builds a CPU tensor from little-endian, C-contiguous `bytes`, converting floats to f32,
    /// i8 to i16 and bool to u8 (candle has neither i8 nor bool).
    pub fn tensor(self, bytes: &[u8], shape: &[usize]) -> candle_core::Result<Tensor> {
        let cpu = &Device::Cpu;
        let raw = |dtype| Tensor::from_raw_buffer(bytes, dtype, shape, cpu);
        match self {
            ElementType::F32 => raw(DType::F32),
            ElementType::F64 => raw(DType::F64)?.to_dtype(DType::F32),
            ElementType::F16 => raw(DType::F16)?.to_dtype(DType::F32),
            ElementType::BF16 => raw(DType::BF16)?.to_dtype(DType::F32),
            ElementType::I64 => raw(DType::I64),
            ElementType::I32 => raw(DType::I32),
            ElementType::I16 => raw(DType::I16),
            ElementType::U8 => raw(DType::U8),
            ElementType::Bool => Tensor::from_vec(bytes.iter().map(|&b| (b != 0) as u8).collect::<Vec<u8>>(), shape, cpu),
            ElementType::I8 => {
                let wide: Vec<u8> = bytes.iter().flat_map(|&b| (b as i8 as i16).to_le_bytes()).collect();
                Tensor::from_raw_buffer(&wide, DType::I16, shape, cpu)
            }
        }
    }
}

/// Copies the elements of a strided view out of `storage` into C order.
/// The caller has checked that every index stays inside `storage`.
/// An empty view may carry any offset (nothing is read); `numel · elem` must fit in memory
/// (see [`view_bytes`]).
pub fn gather_strided<'s>(storage: &'s [u8], elem: usize, offset: usize, size: &[usize], stride: &[usize]) -> Cow<'s, [u8]> {
    let numel: usize = size.iter().product();
    if numel == 0 {
        return Cow::Owned(Vec::new());
    }
    if is_contiguous(size, stride) {
        return Cow::Borrowed(&storage[offset * elem..(offset + numel) * elem]);
    }
    let mut out = Vec::with_capacity(numel * elem);
    let mut index = vec![0usize; size.len()];
    let mut pos = offset;
    loop {
        out.extend_from_slice(&storage[pos * elem..(pos + 1) * elem]);
        // Odometer increment over the last dimension first.
        let mut d = size.len();
        loop {
            if d == 0 {
                return Cow::Owned(out);
            }
            d -= 1;
            index[d] += 1;
            pos += stride[d];
            if index[d] < size[d] {
                break;
            }
            pos -= stride[d] * size[d];
            index[d] = 0;
        }
    }
}

fn is_contiguous(size: &[usize], stride: &[usize]) -> bool {
    let mut expected = 1usize;
    for (&n, &s) in size.iter().zip(stride).rev() {
        if n != 1 && s != expected {
            return false;
        }
        expected *= n;
    }
    true
}

/// Bytes of a C-contiguous copy of a view of `size`, if that fits in memory. A view with
/// zero strides may touch few storage elements yet claim an astronomical size.
pub fn view_bytes(elem: usize, size: &[usize]) -> Option<usize> {
    size.iter().try_fold(elem, |n, &d| n.checked_mul(d)).filter(|&n| n <= isize::MAX as usize)
}

/// One past the largest element index a strided view touches (0 for an empty view).
pub fn extent(offset: usize, size: &[usize], stride: &[usize]) -> Option<usize> {
    if size.contains(&0) {
        return Some(0);
    }
    let mut last = offset;
    for (&n, &s) in size.iter().zip(stride) {
        last = last.checked_add((n - 1).checked_mul(s)?)?;
    }
    last.checked_add(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gathers_a_transposed_view() {
        // storage 0..6 as 2x3, viewed transposed (3x2, stride (1, 3)).
        let storage: Vec<u8> = (0u8..6).collect();
        let out = gather_strided(&storage, 1, 0, &[3, 2], &[1, 3]);
        assert_eq!(out.as_ref(), &[0, 3, 1, 4, 2, 5]);
        assert_eq!(extent(0, &[3, 2], &[1, 3]), Some(6));
    }

    #[test]
    fn gathers_with_offset_and_multibyte_elements() {
        let storage: Vec<u8> = (0u8..16).collect();
        // 2 elements of 4 bytes starting at element 1, stride 2 -> elements 1 and 3.
        let out = gather_strided(&storage, 4, 1, &[2], &[2]);
        assert_eq!(out.as_ref(), &[4, 5, 6, 7, 12, 13, 14, 15]);
        assert_eq!(extent(1, &[2], &[2]), Some(4));
        assert_eq!(extent(5, &[0, 3], &[3, 1]), Some(0));
        // An empty view far past the end of its storage reads nothing.
        assert!(gather_strided(&storage, 4, 1 << 40, &[0], &[1]).is_empty());
        assert_eq!(view_bytes(4, &[1 << 40, 1 << 40]), None);
        assert_eq!(view_bytes(4, &[2, 3]), Some(24));
    }
}
