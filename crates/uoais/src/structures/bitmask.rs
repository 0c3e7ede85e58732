//! A binary image mask stored one bit per pixel (row-major), with the few set operations the
//! post-processing and the outputs need, and conversions to/from COCO RLE and numpy packbits.

use crate::structures::rle::{Rle, RleError};

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum MaskError {
    #[error("mask data has {got} entries, a {height}x{width} mask needs {need}")]
    SizeMismatch { height: usize, width: usize, got: usize, need: usize },
    #[error("masks of different sizes: {a:?} vs {b:?}")]
    DifferentSizes { a: (usize, usize), b: (usize, usize) },
    #[error(transparent)]
    Rle(#[from] RleError),
}

#[derive(Clone, PartialEq, Eq)]
pub struct BitMask {
    height: usize,
    width: usize,
    /// Bit `i % 64` of word `i / 64` is pixel `i = y·width + x`.
    words: Vec<u64>,
}

impl std::fmt::Debug for BitMask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "BitMask({}x{}, {} px)", self.height, self.width, self.count())
    }
}

impl BitMask {
    /// All-zero mask.
    pub fn new(height: usize, width: usize) -> BitMask {
        BitMask { height, width, words: vec![0; (height * width).div_ceil(64)] }
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn width(&self) -> usize {
        self.width
    }

    /// `(height, width)`.
    pub fn size(&self) -> (usize, usize) {
        (self.height, self.width)
    }

    /// Pixel (row `y`, column `x`); out-of-range coordinates read as background.
    pub fn get(&self, y: usize, x: usize) -> bool {
        if y >= self.height || x >= self.width {
            return false;
        }
        let i = y * self.width + x;
        self.words[i / 64] >> (i % 64) & 1 == 1
    }

    /// Sets pixel (`y`, `x`); panics only on an out-of-range coordinate (a caller bug).
    pub fn set(&mut self, y: usize, x: usize, v: bool) {
        assert!(y < self.height && x < self.width, "pixel ({y}, {x}) outside {}x{}", self.height, self.width);
        let i = y * self.width + x;
        if v {
            self.words[i / 64] |= 1 << (i % 64);
        } else {
            self.words[i / 64] &= !(1 << (i % 64));
        }
    }

    /// Number of foreground pixels.
    pub fn count(&self) -> u64 {
        self.words.iter().map(|w| w.count_ones() as u64).sum()
    }

    /// The foreground pixels as (y, x), row-major; skips empty 64-pixel words quickly.
    pub fn ones(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let w = self.width;
        self.words.iter().enumerate().filter(|(_, &word)| word != 0).flat_map(move |(k, &word)| {
            (0..64).filter(move |b| word >> b & 1 == 1).map(move |b| {
                let i = k * 64 + b;
                (i / w, i % w)
            })
        })
    }

    pub fn is_empty(&self) -> bool {
        self.words.iter().all(|&w| w == 0)
    }

    fn zip_with(&self, other: &BitMask, f: impl Fn(u64, u64) -> u64) -> Result<BitMask, MaskError> {
        if self.size() != other.size() {
            return Err(MaskError::DifferentSizes { a: self.size(), b: other.size() });
        }
        let words = self.words.iter().zip(&other.words).map(|(&a, &b)| f(a, b)).collect();
        Ok(BitMask { height: self.height, width: self.width, words })
    }

    pub fn xor(&self, other: &BitMask) -> Result<BitMask, MaskError> {
        self.zip_with(other, |a, b| a ^ b)
    }

    pub fn and(&self, other: &BitMask) -> Result<BitMask, MaskError> {
        self.zip_with(other, |a, b| a & b)
    }

    pub fn or(&self, other: &BitMask) -> Result<BitMask, MaskError> {
        self.zip_with(other, |a, b| a | b)
    }

    /// `self ∧ ¬other` (e.g. amodal − visible).
    pub fn and_not(&self, other: &BitMask) -> Result<BitMask, MaskError> {
        self.zip_with(other, |a, b| a & !b)
    }

    /// `|self ∧ other|` without building the intersection; 0 for masks of different sizes.
    pub fn and_count(&self, other: &BitMask) -> u64 {
        if self.size() != other.size() {
            return 0;
        }
        self.words.iter().zip(&other.words).map(|(&a, &b)| (a & b).count_ones() as u64).sum()
    }

    /// Intersection over union; two empty masks have IoU 1.
    pub fn iou(&self, other: &BitMask) -> Result<f64, MaskError> {
        let inter = self.and(other)?.count();
        let union = self.or(other)?.count();
        Ok(if union == 0 { 1.0 } else { inter as f64 / union as f64 })
    }

    /// From row-major bytes (non-zero = foreground).
    pub fn from_bytes(bytes: &[u8], height: usize, width: usize) -> Result<BitMask, MaskError> {
        let need = height * width;
        if bytes.len() != need {
            return Err(MaskError::SizeMismatch { height, width, got: bytes.len(), need });
        }
        let mut m = BitMask::new(height, width);
        for (i, _) in bytes.iter().enumerate().filter(|(_, &b)| b != 0) {
            m.words[i / 64] |= 1 << (i % 64);
        }
        Ok(m)
    }

    /// Row-major 0/1 bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        (0..self.height * self.width).map(|i| (self.words[i / 64] >> (i % 64) & 1) as u8).collect()
    }

    /// From `numpy.packbits(mask, axis=-1)` (bit order big): `height` rows of `ceil(width/8)` bytes,
    /// the first pixel of a row in the most significant bit.
    pub fn from_packbits(packed: &[u8], height: usize, width: usize) -> Result<BitMask, MaskError> {
        let row_bytes = width.div_ceil(8);
        let need = height * row_bytes;
        if packed.len() != need {
            return Err(MaskError::SizeMismatch { height, width, got: packed.len(), need });
        }
        let mut m = BitMask::new(height, width);
        for y in 0..height {
            for x in 0..width {
                if packed[y * row_bytes + x / 8] >> (7 - x % 8) & 1 == 1 {
                    m.set(y, x, true);
                }
            }
        }
        Ok(m)
    }

    /// COCO RLE (pycocotools-compatible). Panics only above 2^32 − 1 pixels, which COCO RLE
    /// cannot count; the pipeline never makes such masks (`Predictor::predict_at` refuses
    /// output sizes above [`super::MAX_IMAGE_PIXELS`], decoders cap input images).
    pub fn to_rle(&self) -> Rle {
        Rle::encode(&self.to_bytes(), self.height, self.width).expect("a mask of at most 2^32 - 1 pixels")
    }

    pub fn from_rle(rle: &Rle) -> Result<BitMask, MaskError> {
        BitMask::from_bytes(&rle.decode()?, rle.height, rle.width)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_get_count_and_ops() {
        let mut a = BitMask::new(3, 70);
        a.set(0, 0, true);
        a.set(2, 69, true);
        a.set(1, 5, true);
        assert!(a.get(2, 69) && !a.get(2, 68) && !a.get(5, 5));
        assert_eq!(a.ones().collect::<Vec<_>>(), vec![(0, 0), (1, 5), (2, 69)]);
        assert_eq!(a.count(), 3);
        let mut b = BitMask::new(3, 70);
        b.set(1, 5, true);
        b.set(1, 6, true);
        assert_eq!(a.xor(&b).unwrap().count(), 3);
        assert_eq!(a.and(&b).unwrap().count(), 1);
        assert!((a.iou(&b).unwrap() - 0.25).abs() < 1e-12);
        assert!(a.xor(&BitMask::new(2, 70)).is_err());
        a.set(1, 5, false);
        assert_eq!(a.count(), 2);
    }

    #[test]
    fn bytes_packbits_and_rle_round_trip() {
        let (h, w) = (5, 11);
        let bytes: Vec<u8> = (0..h * w).map(|i| ((i * 7 + i / 3) % 5 == 0) as u8).collect();
        let m = BitMask::from_bytes(&bytes, h, w).unwrap();
        assert_eq!(m.to_bytes(), bytes);
        let rle = m.to_rle();
        assert_eq!(rle, Rle::encode(&bytes, h, w).unwrap());
        assert_eq!(BitMask::from_rle(&rle).unwrap(), m);
        // numpy.packbits([[1,0,0,0,0,0,0,0, 0,1,1]], axis=-1) == [[128, 96]]
        let p = BitMask::from_packbits(&[128, 96], 1, 11).unwrap();
        assert_eq!(p.to_bytes(), vec![1, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1]);
        assert!(BitMask::from_packbits(&[0; 3], 1, 11).is_err());
        assert!(BitMask::from_bytes(&[0; 3], 2, 2).is_err());
    }
}
