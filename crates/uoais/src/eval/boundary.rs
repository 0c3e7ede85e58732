//! Boundary maps and boundary true positives (`seg2bmap`, `boundary_overlap` of
//! `eval/compute_PRF.py`; EVALUATION.md §4).

use crate::structures::bin_mask::{BinMask, Rect};

/// The official boundary tolerance: `bound_th = 0.003` of the image diagonal, rounded up
/// (`ceil(0.003 * hypot(H, W))` = 3 px at 640×480, 1 px at 64×48).
pub fn tolerance_radius(height: usize, width: usize) -> usize {
    let diag = ((height * height + width * width) as f64).sqrt();
    (0.003 * diag).ceil() as usize
}

/// Offsets of scikit-image `disk(r)`: every (dy, dx) with dy² + dx² ≤ r².
pub fn disk_offsets(r: usize) -> Vec<(isize, isize)> {
    let r = r as isize;
    let mut v = Vec::new();
    for dy in -r..=r {
        for dx in -r..=r {
            if dy * dy + dx * dx <= r * r {
                v.push((dy, dx));
            }
        }
    }
    v
}

/// DAVIS `seg2bmap`: the 1-pixel boundary, offset half a pixel towards the origin. On the last
/// row only horizontal changes count, on the last column only vertical ones, and the
/// bottom-right pixel is never a boundary pixel (so a full-image mask has no boundary).
pub fn seg2bmap(m: &BinMask) -> BinMask {
    let Some(win) = m.window() else { return BinMask::empty(m.height, m.width) };
    let (hh, ww) = (m.height, m.width);
    // b(y, x) can only be set where (y, x) or one of its E/S/SE neighbours is foreground.
    let (y0, x0) = (win.y0.saturating_sub(1), win.x0.saturating_sub(1));
    let (h, w) = (win.y1 - y0, win.x1 - x0);
    // The mask over the window plus one row and column (zero beyond the image).
    let (ph, pw) = (h + 1, w + 1);
    let mut s = vec![false; ph * pw];
    m.for_each_pixel(|y, x| s[(y - y0) * pw + (x - x0)] = true);
    let mut data = vec![0u8; h * w];
    for dy in 0..h {
        let (y, r, rs) = (y0 + dy, dy * pw, (dy + 1) * pw);
        for dx in 0..w {
            let x = x0 + dx;
            let c = s[r + dx];
            let (e, so, se) = (s[r + dx + 1], s[rs + dx], s[rs + dx + 1]);
            let last_row = y + 1 == hh;
            let last_col = x + 1 == ww;
            let v = if last_row && last_col {
                false
            } else if last_col {
                c ^ so
            } else if last_row {
                c ^ e
            } else {
                (c ^ e) | (c ^ so) | (c ^ se)
            };
            data[dy * w + dx] = v as u8;
        }
    }
    BinMask::from_window(hh, ww, Rect { y0, x0, y1: y0 + h, x1: x0 + w }, data)
}

/// Binary dilation by the disk of radius `r` (OpenCV `dilate` with scikit-image `disk(r)`,
/// one iteration; pixels outside the image do not contribute). Each foreground pixel stamps
/// the disk as one horizontal span per row.
pub fn dilate(m: &BinMask, r: usize) -> BinMask {
    let Some(win) = m.window() else { return BinMask::empty(m.height, m.width) };
    let (y0, x0) = (win.y0.saturating_sub(r), win.x0.saturating_sub(r));
    let (y1, x1) = ((win.y1 + r).min(m.height), (win.x1 + r).min(m.width));
    let (h, w) = (y1 - y0, x1 - x0);
    // Half-width of the disk on row offset dy: the largest dx with dx² + dy² ≤ r².
    let half: Vec<usize> = (0..=r).map(|dy| (0..=r).rev().find(|dx| dx * dx + dy * dy <= r * r).unwrap_or(0)).collect();
    let mut data = vec![0u8; h * w];
    m.for_each_pixel(|y, x| {
        for yy in y.saturating_sub(r)..(y + r + 1).min(y1) {
            let hw = half[yy.abs_diff(y)];
            let (a, b) = (x.saturating_sub(hw).max(x0), (x + hw + 1).min(x1));
            data[(yy - y0) * w + (a - x0)..(yy - y0) * w + (b - x0)].fill(1);
        }
    });
    BinMask::from_window(m.height, m.width, Rect { y0, x0, y1, x1 }, data)
}

/// A mask's boundary map and its dilation by the official tolerance, computed once per object
/// (the official code recomputes both for every pair; the counts are the same).
#[derive(Debug, Clone)]
pub struct Boundary {
    pub bmap: BinMask,
    pub dilated: BinMask,
}

impl Boundary {
    pub fn of(m: &BinMask) -> Boundary {
        let r = tolerance_radius(m.height, m.width);
        let bmap = seg2bmap(m);
        let dilated = dilate(&bmap, r);
        Boundary { bmap, dilated }
    }

    /// Number of boundary pixels (`np.sum(seg2bmap(mask))`).
    pub fn len(&self) -> u64 {
        self.bmap.count()
    }

    pub fn is_empty(&self) -> bool {
        self.bmap.is_empty()
    }
}

/// `boundary_overlap(pred, gt)`: (precision TPs, recall TPs) =
/// (|bmap(pred) ∧ dilate(bmap(gt))|, |bmap(gt) ∧ dilate(bmap(pred))|).
pub fn boundary_overlap(pred: &Boundary, gt: &Boundary) -> (u64, u64) {
    (pred.bmap.and_count(&gt.dilated), gt.bmap.and_count(&pred.dilated))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn official_radius_and_disk() {
        assert_eq!(tolerance_radius(480, 640), 3);
        assert_eq!(tolerance_radius(48, 64), 1);
        assert_eq!(disk_offsets(3).len(), 1 + 5 + 5 + 7 + 5 + 5 + 1);
        assert_eq!(disk_offsets(1).len(), 5);
    }

    #[test]
    fn seg2bmap_properties() {
        let (h, w) = (6, 7);
        // single pixel → its top-left 2x2 block
        let mut px = vec![0u8; h * w];
        px[2 * w + 3] = 1;
        let b = seg2bmap(&BinMask::from_full(&px, h, w)).to_full();
        let set: Vec<usize> = (0..h * w).filter(|&i| b[i] != 0).collect();
        assert_eq!(set, vec![w + 2, w + 3, 2 * w + 2, 2 * w + 3]);
        // full image → no boundary
        assert!(seg2bmap(&BinMask::from_full(&vec![1u8; h * w], h, w)).is_empty());
        // dilation = union of the disk offsets, clipped to the image
        let mut pts = vec![0u8; h * w];
        pts[0] = 1;
        pts[3 * w + 4] = 1;
        let d = dilate(&BinMask::from_full(&pts, h, w), 3).to_full();
        let offsets = disk_offsets(3);
        for y in 0..h {
            for x in 0..w {
                let want = [(0isize, 0isize), (3, 4)].iter().any(|&(py, px)| offsets.contains(&(y as isize - py, x as isize - px)));
                assert_eq!(d[y * w + x] != 0, want, "({y}, {x})");
            }
        }
    }
}
