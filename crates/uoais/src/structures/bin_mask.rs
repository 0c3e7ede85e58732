//! Binary masks stored as the bounding window of their foreground.
//!
//! Every metric works on pairs of object masks that are small next to the 640×480 image, so a
//! mask keeps only its bounding window: counting an intersection touches the overlap of two
//! windows, not the image. All results are the same as on full-size arrays.

/// A binary mask of an `height × width` image whose foreground lies inside the window
/// `[y0, y0 + h) × [x0, x0 + w)`; `data` is that window, row-major, 0/1.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BinMask {
    pub height: usize,
    pub width: usize,
    y0: usize,
    x0: usize,
    h: usize,
    w: usize,
    data: Vec<u8>,
}

/// Pixel rectangle `[y0, y1) × [x0, x1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    pub y0: usize,
    pub x0: usize,
    pub y1: usize,
    pub x1: usize,
}

impl Rect {
    fn intersect(&self, o: &Rect) -> Option<Rect> {
        let r = Rect { y0: self.y0.max(o.y0), x0: self.x0.max(o.x0), y1: self.y1.min(o.y1), x1: self.x1.min(o.x1) };
        (r.y0 < r.y1 && r.x0 < r.x1).then_some(r)
    }
}

impl BinMask {
    pub fn empty(height: usize, width: usize) -> BinMask {
        BinMask { height, width, y0: 0, x0: 0, h: 0, w: 0, data: Vec::new() }
    }

    /// A mask with `window` (clamped to the image) and pixels from `f(y, x)`; the window is then
    /// shrunk to the foreground.
    pub fn from_fn(height: usize, width: usize, window: Rect, mut f: impl FnMut(usize, usize) -> bool) -> BinMask {
        let y1 = window.y1.min(height);
        let x1 = window.x1.min(width);
        if window.y0 >= y1 || window.x0 >= x1 {
            return BinMask::empty(height, width);
        }
        let (h, w) = (y1 - window.y0, x1 - window.x0);
        let mut data = vec![0u8; h * w];
        for y in 0..h {
            for x in 0..w {
                data[y * w + x] = f(window.y0 + y, window.x0 + x) as u8;
            }
        }
        BinMask { height, width, y0: window.y0, x0: window.x0, h, w, data }.shrunk()
    }

    /// A mask from a window and its row-major 0/1 data; the window is shrunk to the foreground.
    pub(crate) fn from_window(height: usize, width: usize, window: Rect, data: Vec<u8>) -> BinMask {
        let (h, w) = (window.y1 - window.y0, window.x1 - window.x0);
        debug_assert_eq!(data.len(), h * w);
        if h == 0 || w == 0 {
            return BinMask::empty(height, width);
        }
        BinMask { height, width, y0: window.y0, x0: window.x0, h, w, data }.shrunk()
    }

    /// From a full row-major `height × width` array (non-zero = foreground).
    pub fn from_full<T: Copy + Default + PartialEq>(full: &[T], height: usize, width: usize) -> BinMask {
        assert_eq!(full.len(), height * width, "mask buffer does not match its size");
        let zero = T::default();
        BinMask::from_fn(height, width, Rect { y0: 0, x0: 0, y1: height, x1: width }, |y, x| full[y * width + x] != zero)
    }

    /// Decodes a COCO RLE straight into its bounding window (cost ∝ foreground pixels).
    pub fn from_rle(rle: &crate::structures::rle::Rle) -> BinMask {
        let (height, width) = (rle.height, rle.width);
        let Some(win) = rle_window(rle) else { return BinMask::empty(height, width) };
        let (h, w) = (win.y1 - win.y0, win.x1 - win.x0);
        let mut data = vec![0u8; h * w];
        for (start, end) in one_runs(rle) {
            for k in start..end {
                let (x, y) = (k / height, k % height);
                data[(y - win.y0) * w + (x - win.x0)] = 1;
            }
        }
        BinMask { height, width, y0: win.y0, x0: win.x0, h, w, data }.shrunk()
    }

    /// The tight window of the foreground (empty masks get an empty window).
    fn shrunk(self) -> BinMask {
        let (mut ys, mut ye, mut xs, mut xe) = (usize::MAX, 0, usize::MAX, 0);
        for y in 0..self.h {
            let row = &self.data[y * self.w..(y + 1) * self.w];
            if let Some(first) = row.iter().position(|&v| v != 0) {
                let last = row.iter().rposition(|&v| v != 0).unwrap_or(first);
                ys = ys.min(y);
                ye = y + 1;
                xs = xs.min(first);
                xe = xe.max(last + 1);
            }
        }
        if ys == usize::MAX {
            return BinMask::empty(self.height, self.width);
        }
        if ys == 0 && xs == 0 && ye == self.h && xe == self.w {
            return self;
        }
        let (h, w) = (ye - ys, xe - xs);
        let mut data = Vec::with_capacity(h * w);
        for y in ys..ye {
            data.extend_from_slice(&self.data[y * self.w + xs..y * self.w + xe]);
        }
        BinMask { height: self.height, width: self.width, y0: self.y0 + ys, x0: self.x0 + xs, h, w, data }
    }

    /// The foreground's bounding window (`None` for an empty mask).
    pub fn window(&self) -> Option<Rect> {
        (self.h > 0).then_some(Rect { y0: self.y0, x0: self.x0, y1: self.y0 + self.h, x1: self.x0 + self.w })
    }

    pub fn is_empty(&self) -> bool {
        self.h == 0
    }

    /// Pixel value, 0 outside the window or the image.
    #[inline]
    pub fn get(&self, y: usize, x: usize) -> bool {
        y >= self.y0 && x >= self.x0 && y < self.y0 + self.h && x < self.x0 + self.w && {
            self.data[(y - self.y0) * self.w + (x - self.x0)] != 0
        }
    }

    /// Number of foreground pixels.
    pub fn count(&self) -> u64 {
        self.data.iter().map(|&v| v as u64).sum()
    }

    /// |self ∧ other|.
    pub fn and_count(&self, other: &BinMask) -> u64 {
        let (Some(a), Some(b)) = (self.window(), other.window()) else { return 0 };
        let Some(r) = a.intersect(&b) else { return 0 };
        let mut n = 0u64;
        for y in r.y0..r.y1 {
            let ra = &self.data[(y - self.y0) * self.w + (r.x0 - self.x0)..][..r.x1 - r.x0];
            let rb = &other.data[(y - other.y0) * other.w + (r.x0 - other.x0)..][..r.x1 - r.x0];
            n += ra.iter().zip(rb).map(|(&p, &q)| (p & q) as u64).sum::<u64>();
        }
        n
    }

    /// A new mask `op(self, other)` pixel by pixel over the union of the two windows.
    pub fn combine(&self, other: &BinMask, op: impl Fn(bool, bool) -> bool) -> BinMask {
        let window = match (self.window(), other.window()) {
            (None, None) => return BinMask::empty(self.height, self.width),
            (Some(a), None) | (None, Some(a)) => a,
            (Some(a), Some(b)) => Rect { y0: a.y0.min(b.y0), x0: a.x0.min(b.x0), y1: a.y1.max(b.y1), x1: a.x1.max(b.x1) },
        };
        BinMask::from_fn(self.height, self.width, window, |y, x| op(self.get(y, x), other.get(y, x)))
    }

    pub fn xor(&self, other: &BinMask) -> BinMask {
        self.combine(other, |a, b| a ^ b)
    }

    pub fn and_not(&self, other: &BinMask) -> BinMask {
        self.combine(other, |a, b| a && !b)
    }

    /// Row-major full-size 0/1 array.
    pub fn to_full(&self) -> Vec<u8> {
        let mut out = vec![0u8; self.height * self.width];
        for y in 0..self.h {
            for x in 0..self.w {
                out[(self.y0 + y) * self.width + self.x0 + x] = self.data[y * self.w + x];
            }
        }
        out
    }

    /// Calls `f(y, x)` for every foreground pixel.
    pub fn for_each_pixel(&self, mut f: impl FnMut(usize, usize)) {
        for y in 0..self.h {
            for x in 0..self.w {
                if self.data[y * self.w + x] != 0 {
                    f(self.y0 + y, self.x0 + x);
                }
            }
        }
    }
}

/// Column-major `[start, end)` pixel ranges of the non-empty foreground runs of `rle`, cut at
/// the image's last pixel (an `Rle` built by hand may have counts that do not sum to h·w).
fn one_runs(rle: &crate::structures::rle::Rle) -> impl Iterator<Item = (usize, usize)> + '_ {
    let total = rle.height.saturating_mul(rle.width);
    let mut idx = 0usize;
    rle.counts.iter().enumerate().filter_map(move |(r, &c)| {
        let start = idx.min(total);
        idx = idx.saturating_add(c as usize);
        let end = idx.min(total);
        (r % 2 == 1 && start < end).then_some((start, end))
    })
}

/// The bounding window of the foreground of `rle`. Computed from the runs rather than with
/// pycocotools' `toBbox`, which wraps around on zero-length runs (possible in a damaged file).
fn rle_window(rle: &crate::structures::rle::Rle) -> Option<Rect> {
    let height = rle.height;
    let (mut ys, mut ye, mut xs, mut xe) = (usize::MAX, 0, usize::MAX, 0);
    for (start, end) in one_runs(rle) {
        let (first, last) = (start, end - 1);
        let (x_first, x_last) = (first / height, last / height);
        xs = xs.min(x_first);
        xe = xe.max(x_last + 1);
        if x_first == x_last {
            ys = ys.min(first % height);
            ye = ye.max(last % height + 1);
        } else {
            (ys, ye) = (0, height);
        }
    }
    (xs < xe).then_some(Rect { y0: ys, x0: xs, y1: ye, x1: xe })
}

/// An integer label image (0 = background), row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelMap {
    pub height: usize,
    pub width: usize,
    pub labels: Vec<u32>,
}

impl LabelMap {
    pub fn zeros(height: usize, width: usize) -> LabelMap {
        LabelMap { height, width, labels: vec![0; height * width] }
    }

    /// Sorted distinct non-zero labels with their masks (one pass for the windows, one per label
    /// window for the pixels).
    pub fn objects(&self) -> Vec<(u32, BinMask)> {
        // Bounding windows, with a one-entry cache because labels come in long runs.
        let mut rects: Vec<(u32, Rect)> = Vec::new();
        let mut index: std::collections::HashMap<u32, usize> = Default::default();
        for y in 0..self.height {
            let row = &self.labels[y * self.width..(y + 1) * self.width];
            let mut x = 0;
            while x < row.len() {
                let l = row[x];
                let start = x;
                while x < row.len() && row[x] == l {
                    x += 1;
                }
                if l == 0 {
                    continue;
                }
                let k = *index.entry(l).or_insert_with(|| {
                    rects.push((l, Rect { y0: y, x0: start, y1: y + 1, x1: x }));
                    rects.len() - 1
                });
                let r = &mut rects[k].1;
                r.y0 = r.y0.min(y);
                r.x0 = r.x0.min(start);
                r.y1 = r.y1.max(y + 1);
                r.x1 = r.x1.max(x);
            }
        }
        rects.sort_by_key(|(l, _)| *l);
        rects
            .into_iter()
            .map(|(l, r)| {
                let w = r.x1 - r.x0;
                let mut data = Vec::with_capacity((r.y1 - r.y0) * w);
                for y in r.y0..r.y1 {
                    data.extend(self.labels[y * self.width + r.x0..y * self.width + r.x1].iter().map(|&v| (v == l) as u8));
                }
                (l, BinMask::from_window(self.height, self.width, r, data))
            })
            .collect()
    }

    /// Number of non-zero pixels.
    pub fn foreground_count(&self) -> u64 {
        self.labels.iter().filter(|&&l| l != 0).count() as u64
    }

    /// Writes `label` on every pixel of `mask` (later calls overwrite earlier ones).
    pub fn paint(&mut self, mask: &BinMask, label: u32) {
        let w = self.width;
        mask.for_each_pixel(|y, x| self.labels[y * w + x] = label);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_ops_match_full_arrays() {
        let (h, w) = (9, 11);
        let a: Vec<u8> = (0..h * w).map(|i| ((i * 7) % 5 == 0 && i % 11 > 2) as u8).collect();
        let b: Vec<u8> = (0..h * w).map(|i| ((i * 3) % 4 == 0 && i / 11 < 6) as u8).collect();
        let (ma, mb) = (BinMask::from_full(&a, h, w), BinMask::from_full(&b, h, w));
        assert_eq!(ma.to_full(), a);
        assert_eq!(ma.count(), a.iter().map(|&v| v as u64).sum::<u64>());
        let and: u64 = a.iter().zip(&b).map(|(&p, &q)| (p & q) as u64).sum();
        assert_eq!(ma.and_count(&mb), and);
        let xor: Vec<u8> = a.iter().zip(&b).map(|(&p, &q)| p ^ q).collect();
        assert_eq!(ma.xor(&mb).to_full(), xor);
        assert!(BinMask::from_full(&vec![0u8; h * w], h, w).is_empty());
        let rle = crate::structures::rle::Rle::encode(&a, h, w).unwrap();
        assert_eq!(BinMask::from_rle(&rle), ma);
    }

    #[test]
    fn rle_with_zero_length_runs_decodes() {
        use crate::structures::rle::Rle;
        // Valid sums, but runs of length 0 where pycocotools never writes them.
        let all = BinMask::from_rle(&Rle { height: 4, width: 4, counts: vec![0, 0, 16] });
        assert!(all.is_empty());
        let m = BinMask::from_rle(&Rle { height: 4, width: 4, counts: vec![5, 0, 0, 3, 8] });
        assert_eq!(m.count(), 3);
        assert!(m.get(1, 1) && m.get(2, 1) && m.get(3, 1) && !m.get(0, 1));
        // Counts beyond the image (a hand-built Rle) are cut at its last pixel.
        let over = BinMask::from_rle(&Rle { height: 2, width: 2, counts: vec![3, 100] });
        assert_eq!(over.count(), 1);
    }
}
