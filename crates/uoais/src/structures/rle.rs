//! COCO run-length encoding, byte-compatible with pycocotools (`maskApi.c`).
//!
//! Masks are run-length encoded in column-major (Fortran) order, starting with a run of zeros.
//! The compressed `counts` string is pycocotools' variant of LEB128: 5 data bits per character
//! offset by 48, with runs after the third stored as deltas to the run two places earlier.

use serde::{Deserialize, Serialize};

/// An uncompressed COCO RLE: image size and alternating zero/one run lengths.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rle {
    pub height: usize,
    pub width: usize,
    pub counts: Vec<u32>,
}

/// The JSON form `{"size": [h, w], "counts": "..."}` that pycocotools reads and writes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RleJson {
    pub size: [usize; 2],
    pub counts: String,
}

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum RleError {
    #[error("mask has {got} pixels but size {height}x{width} needs {need}")]
    SizeMismatch { height: usize, width: usize, got: usize, need: usize },
    #[error("RLE counts sum to {sum} but size {height}x{width} has {need} pixels")]
    CountsSum { height: usize, width: usize, sum: u64, need: usize },
    #[error("RLE counts string has an invalid character {0:?} at byte {1}")]
    BadChar(char, usize),
    #[error("RLE counts string ends inside a number")]
    Truncated,
    #[error("RLE counts string decodes to a negative run length at run {0}")]
    NegativeRun(usize),
    #[error("mask size {height}x{width} is too large (COCO RLE holds at most 2^32 - 1 pixels)")]
    TooLarge { height: usize, width: usize },
}

/// Pixels of a `height × width` mask. pycocotools counts pixels in 32 bits, so larger sizes
/// (and products that would overflow) come only from damaged or hostile files.
pub fn pixel_count(height: usize, width: usize) -> Result<usize, RleError> {
    height.checked_mul(width).filter(|&n| n <= u32::MAX as usize).ok_or(RleError::TooLarge { height, width })
}

impl Rle {
    /// Encodes a row-major `height × width` mask (any non-zero byte is foreground).
    pub fn encode(mask: &[u8], height: usize, width: usize) -> Result<Rle, RleError> {
        let need = pixel_count(height, width)?;
        if mask.len() != need {
            return Err(RleError::SizeMismatch { height, width, got: mask.len(), need });
        }
        let mut counts = Vec::new();
        let mut current = false;
        let mut run = 0u32;
        for x in 0..width {
            for y in 0..height {
                let v = mask[y * width + x] != 0;
                if v != current {
                    counts.push(run);
                    run = 0;
                    current = v;
                }
                run += 1;
            }
        }
        counts.push(run);
        Ok(Rle { height, width, counts })
    }

    /// Decodes into a row-major mask of 0/1 bytes.
    pub fn decode(&self) -> Result<Vec<u8>, RleError> {
        let need = pixel_count(self.height, self.width)?;
        let sum: u64 = self.counts.iter().map(|&c| c as u64).sum();
        if sum != need as u64 {
            return Err(RleError::CountsSum { height: self.height, width: self.width, sum, need });
        }
        let mut out = vec![0u8; need];
        let mut idx = 0usize; // column-major position
        let mut value = 0u8;
        for &c in &self.counts {
            if value == 1 {
                for k in idx..idx + c as usize {
                    let (x, y) = (k / self.height, k % self.height);
                    out[y * self.width + x] = 1;
                }
            }
            idx += c as usize;
            value ^= 1;
        }
        Ok(out)
    }

    /// Number of foreground pixels (pycocotools `area`).
    pub fn area(&self) -> u64 {
        self.counts.iter().skip(1).step_by(2).map(|&c| c as u64).sum()
    }

    /// pycocotools' compressed counts string.
    pub fn to_counts_string(&self) -> String {
        let mut s = String::new();
        for (i, &c) in self.counts.iter().enumerate() {
            let mut x = c as i64;
            if i > 2 {
                x -= self.counts[i - 2] as i64;
            }
            loop {
                let mut ch = (x & 0x1f) as u8;
                x >>= 5;
                let more = if ch & 0x10 != 0 { x != -1 } else { x != 0 };
                if more {
                    ch |= 0x20;
                }
                s.push((ch + 48) as char);
                if !more {
                    break;
                }
            }
        }
        s
    }

    /// Parses pycocotools' compressed counts string for an image of the given size.
    pub fn from_counts_string(s: &str, height: usize, width: usize) -> Result<Rle, RleError> {
        let need = pixel_count(height, width)?;
        let bytes = s.as_bytes();
        let mut counts: Vec<u32> = Vec::new();
        let mut p = 0usize;
        while p < bytes.len() {
            let mut x: i64 = 0;
            let mut k = 0u32;
            loop {
                let b = *bytes.get(p).ok_or(RleError::Truncated)?;
                if !(48..48 + 64).contains(&b) {
                    return Err(RleError::BadChar(b as char, p));
                }
                if k >= 12 {
                    return Err(RleError::BadChar(b as char, p));
                }
                let c = (b - 48) as i64;
                x |= (c & 0x1f) << (5 * k);
                p += 1;
                k += 1;
                if c & 0x20 == 0 {
                    if c & 0x10 != 0 {
                        x |= -1i64 << (5 * k);
                    }
                    break;
                }
            }
            let m = counts.len();
            if m > 2 {
                x += counts[m - 2] as i64;
            }
            if x < 0 || x > u32::MAX as i64 {
                return Err(RleError::NegativeRun(m));
            }
            counts.push(x as u32);
        }
        let rle = Rle { height, width, counts };
        let sum: u64 = rle.counts.iter().map(|&c| c as u64).sum();
        if sum != need as u64 {
            return Err(RleError::CountsSum { height, width, sum, need });
        }
        Ok(rle)
    }

    /// An RLE from uncompressed counts (pycocotools `frPyObjects` with a list `counts`).
    pub fn from_counts(counts: Vec<u32>, height: usize, width: usize) -> Result<Rle, RleError> {
        let need = pixel_count(height, width)?;
        let sum: u64 = counts.iter().map(|&c| c as u64).sum();
        if sum != need as u64 {
            return Err(RleError::CountsSum { height, width, sum, need });
        }
        Ok(Rle { height, width, counts })
    }

    /// pycocotools `toBbox`: `[x, y, w, h]` of the foreground (all zero for an empty mask).
    pub fn to_bbox(&self) -> [f64; 4] {
        let (h, w) = (self.height as u64, self.width as u64);
        let m = self.counts.len() / 2 * 2;
        if m == 0 || h == 0 {
            return [0.0; 4];
        }
        let (mut xs, mut ys, mut xe, mut ye) = (w, h, 0u64, 0u64);
        let (mut cc, mut xp) = (0u64, 0u64);
        for j in 0..m {
            cc += self.counts[j] as u64;
            // The last pixel of a run of ones, or the first pixel of a run of ones.
            let t = cc.wrapping_sub((j % 2) as u64);
            let y = t % h;
            let x = (t - y) / h;
            if j % 2 == 0 {
                xp = x;
            } else if xp < x {
                ys = 0;
                ye = h - 1;
            }
            xs = xs.min(x);
            xe = xe.max(x);
            ys = ys.min(y);
            ye = ye.max(y);
        }
        [xs as f64, ys as f64, (xe - xs + 1) as f64, (ye - ys + 1) as f64]
    }

    /// |self ∧ other| by walking both run lists (sizes must match).
    pub fn intersection_area(&self, other: &Rle) -> u64 {
        let (a, b) = (&self.counts, &other.counts);
        let (mut ia, mut ib) = (0usize, 0usize);
        let (mut ra, mut rb) = (a.first().copied().unwrap_or(0) as u64, b.first().copied().unwrap_or(0) as u64);
        let (mut va, mut vb) = (false, false);
        let mut inter = 0u64;
        loop {
            // Skip exhausted runs (zero-length runs flip the value without covering pixels).
            while ra == 0 && ia + 1 < a.len() {
                ia += 1;
                ra = a[ia] as u64;
                va = !va;
            }
            while rb == 0 && ib + 1 < b.len() {
                ib += 1;
                rb = b[ib] as u64;
                vb = !vb;
            }
            if ra == 0 || rb == 0 {
                return inter;
            }
            let c = ra.min(rb);
            if va && vb {
                inter += c;
            }
            ra -= c;
            rb -= c;
        }
    }
}

/// pycocotools `bbIou` of two `[x, y, w, h]` boxes; for a crowd GT the union is the detection's
/// area.
pub fn bbox_iou(dt: &[f64; 4], gt: &[f64; 4], crowd: bool) -> f64 {
    let w = (dt[2] + dt[0]).min(gt[2] + gt[0]) - dt[0].max(gt[0]);
    if w <= 0.0 {
        return 0.0;
    }
    let h = (dt[3] + dt[1]).min(gt[3] + gt[1]) - dt[1].max(gt[1]);
    if h <= 0.0 {
        return 0.0;
    }
    let i = w * h;
    let da = dt[2] * dt[3];
    let u = if crowd { da } else { da + gt[2] * gt[3] - i };
    i / u
}

/// pycocotools `rleIou`: mask IoU of a detection and a GT (crowd GT: intersection / detection
/// area); −1 when the sizes differ, 0 when the boxes do not overlap.
pub fn mask_iou(dt: &Rle, gt: &Rle, crowd: bool) -> f64 {
    if bbox_iou(&dt.to_bbox(), &gt.to_bbox(), crowd) <= 0.0 {
        return 0.0;
    }
    if dt.height != gt.height || dt.width != gt.width {
        return -1.0;
    }
    let i = dt.intersection_area(gt);
    let u = if i == 0 {
        1
    } else if crowd {
        dt.area()
    } else {
        dt.area() + gt.area() - i
    };
    i as f64 / u as f64
}

impl Rle {
    pub fn to_json(&self) -> RleJson {
        RleJson { size: [self.height, self.width], counts: self.to_counts_string() }
    }

    pub fn from_json(j: &RleJson) -> Result<Rle, RleError> {
        Rle::from_counts_string(&j.counts, j.size[0], j.size[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_small() {
        let (h, w) = (5, 7);
        let mask: Vec<u8> = (0..h * w).map(|i| ((i * 7 + i / 3) % 5 == 0) as u8).collect();
        let rle = Rle::encode(&mask, h, w).unwrap();
        assert_eq!(rle.area(), mask.iter().map(|&v| v as u64).sum::<u64>());
        let s = rle.to_counts_string();
        let back = Rle::from_counts_string(&s, h, w).unwrap();
        assert_eq!(back, rle);
        assert_eq!(back.decode().unwrap(), mask);
    }

    #[test]
    fn known_pycocotools_string() {
        // pycocotools: encode(np.asfortranarray(np.eye(3, dtype=np.uint8)))['counts'] == b'013000'
        let eye = [1, 0, 0, 0, 1, 0, 0, 0, 1];
        let rle = Rle::encode(&eye, 3, 3).unwrap();
        assert_eq!(rle.counts, vec![0, 1, 3, 1, 3, 1]);
        assert_eq!(rle.to_counts_string(), "013000");
    }

    #[test]
    fn bbox_and_iou_match_pycocotools() {
        // pycocotools: a 4x5 mask with ones at rows 1..3, cols 1..4 -> toBbox [1, 1, 3, 2]
        let (h, w) = (4, 5);
        let a: Vec<u8> = (0..h * w).map(|i| ((1..3).contains(&(i / w)) && (1..4).contains(&(i % w))) as u8).collect();
        let b: Vec<u8> = (0..h * w).map(|i| ((i / w) >= 2 && (i % w) >= 2) as u8).collect();
        let (ra, rb) = (Rle::encode(&a, h, w).unwrap(), Rle::encode(&b, h, w).unwrap());
        assert_eq!(ra.to_bbox(), [1.0, 1.0, 3.0, 2.0]);
        let inter = a.iter().zip(&b).filter(|(&p, &q)| p & q != 0).count() as u64;
        assert_eq!(ra.intersection_area(&rb), inter);
        let union = ra.area() + rb.area() - inter;
        assert_eq!(mask_iou(&ra, &rb, false), inter as f64 / union as f64);
        assert_eq!(mask_iou(&ra, &rb, true), inter as f64 / ra.area() as f64);
        assert_eq!(Rle::encode(&[0; 6], 2, 3).unwrap().to_bbox(), [0.0; 4]);
    }

    #[test]
    fn bad_strings_are_errors() {
        assert!(Rle::from_counts_string("0 1", 3, 3).is_err());
        assert!(Rle::from_counts_string("0", 3, 3).is_err());
        assert!(Rle::from_counts_string(":", 3, 3).is_err()); // one run of 10 pixels in a 3x3 image
        assert_eq!(Rle::from_counts_string("9", 3, 3).unwrap().area(), 0);
        assert!(Rle::encode(&[0; 8], 3, 3).is_err());
        // h·w wraps to 0 in 64 bits: must not pass for an empty counts string.
        assert_eq!(Rle::from_counts_string("", 1 << 32, 1 << 32), Err(RleError::TooLarge { height: 1 << 32, width: 1 << 32 }));
        assert!(Rle::from_counts(vec![], 1 << 32, 1 << 32).is_err());
        assert!(Rle { height: usize::MAX, width: 2, counts: vec![] }.decode().is_err());
    }
}
