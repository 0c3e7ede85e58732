//! Fast-marching bookkeeping shared by the Telea fill: the bordered grid, the narrow band set-up
//! and the outward distance pass, as OpenCV 4.8's `icvInpaint` / `icvCalcFMM` do them.
//!
//! All grids are (h+2)×(w+2): image pixel (y, x) lives at (y+1, x+1) and the one-pixel frame is
//! always "known" (0), which is what keeps every neighbour access in bounds.

use super::queue::FmmQueue;

/// Pixel states (OpenCV's KNOWN / BAND / INSIDE / CHANGE).
pub(crate) const KNOWN: u8 = 0;
pub(crate) const BAND: u8 = 1;
pub(crate) const INSIDE: u8 = 2;
const CHANGE: u8 = 3;

/// Initial arrival time of every pixel not on the band.
const FAR: f32 = 1.0e6;

/// A (h+2)×(w+2) grid stored row major.
#[derive(Debug, Clone)]
pub(crate) struct Grid<T> {
    pub rows: usize,
    pub cols: usize,
    pub v: Vec<T>,
}

impl<T: Copy> Grid<T> {
    pub fn filled(rows: usize, cols: usize, value: T) -> Self {
        Grid { rows, cols, v: vec![value; rows * cols] }
    }
    #[inline]
    pub fn at(&self, i: usize, j: usize) -> T {
        self.v[i * self.cols + j]
    }
    #[inline]
    pub fn set(&mut self, i: usize, j: usize, value: T) {
        self.v[i * self.cols + j] = value;
    }
    fn clear_frame(&mut self, value: T) {
        let (r, c) = (self.rows, self.cols);
        for j in 0..c {
            self.set(0, j, value);
            self.set(r - 1, j, value);
        }
        for i in 0..r {
            self.set(i, 0, value);
            self.set(i, c - 1, value);
        }
    }
}

/// Everything the Telea pass needs: the unknown-pixel map, arrival times and the queue of the
/// narrow band, ready to march inwards.
pub(crate) struct Marching {
    /// INSIDE where the pixel is still to be filled, anything else = known.
    pub state: Grid<u8>,
    pub t: Grid<f32>,
    pub queue: FmmQueue,
}

/// Builds the band, the outer distance field and the queue for `mask` (h×w, non-zero = fill).
/// Returns None where OpenCV returns early and leaves the image unchanged (empty mask, or a mask
/// with no known pixel within `range`).
pub(crate) fn prepare(mask: &[u8], h: usize, w: usize, range: usize) -> Option<Marching> {
    let (rows, cols) = (h + 2, w + 2);
    let mut inside = Grid::filled(rows, cols, KNOWN);
    for y in 0..h {
        for x in 0..w {
            if mask[y * w + x] != 0 {
                inside.set(y + 1, x + 1, INSIDE);
            }
        }
    }

    // Narrow band = 4-neighbourhood dilation minus the mask. The queue capacity check of
    // OpenCV (`Init`) fails only when the dilation is empty, i.e. when nothing is masked.
    let dilated = dilate(&inside, 1, true);
    if dilated.v.iter().all(|&v| v == 0) {
        return None;
    }
    let mut band = subtract(&dilated, &inside);
    band.clear_frame(0);

    let mut t = Grid::filled(rows, cols, FAR);
    let mut queue = FmmQueue::new();
    for i in 0..rows {
        for j in 0..cols {
            if band.at(i, j) != 0 {
                queue.push(i, j, 0.0);
                t.set(i, j, 0.0);
            }
        }
    }

    // Distances of the known pixels within `range` of the hole, marched outwards from the band
    // and stored negated (Telea weights by the level-set distance on both sides).
    let ring = subtract(&dilate(&inside, range, false), &inside);
    if ring.v.iter().all(|&v| v == 0) {
        return None;
    }
    let mut outer_queue = FmmQueue::new();
    for i in 0..rows {
        for j in 0..cols {
            if band.at(i, j) != 0 {
                outer_queue.push(i, j, 0.0);
            }
        }
    }
    let mut ring = subtract(&ring, &band);
    ring.clear_frame(0);
    march_outwards(&mut ring, &mut t, &mut outer_queue);

    Some(Marching { state: inside, t, queue })
}

/// `icvCalcFMM(..., negate = true)` on the ring: every non-zero ring pixel is INSIDE here.
fn march_outwards(f: &mut Grid<u8>, t: &mut Grid<f32>, queue: &mut FmmQueue) {
    while let Some((ii, jj)) = queue.pop() {
        f.set(ii, jj, CHANGE);
        for (i, j) in neighbours4(ii, jj) {
            // OpenCV's bound here is i <= rows (not rows-1); the frame is never INSIDE, so the
            // extra row/column it admits is never updated. The checks below keep reads in bounds.
            if i == 0 || j == 0 || i >= f.rows - 1 || j >= f.cols - 1 {
                continue;
            }
            if f.at(i, j) == INSIDE {
                let dist = arrival_time(f, t, i, j);
                t.set(i, j, dist);
                f.set(i, j, BAND);
                queue.push(i, j, dist);
            }
        }
    }
    for k in 0..f.v.len() {
        if f.v[k] == CHANGE {
            f.v[k] = KNOWN;
            t.v[k] = -t.v[k];
        }
    }
}

/// The four neighbours in OpenCV's visiting order: up, left, down, right. Wrapping subtraction
/// turns "row -1" into a huge index that every caller's bounds check rejects.
#[inline]
pub(crate) fn neighbours4(i: usize, j: usize) -> [(usize, usize); 4] {
    [(i.wrapping_sub(1), j), (i, j.wrapping_sub(1)), (i + 1, j), (i, j + 1)]
}

/// Arrival time of (i, j): the minimum over the four quadrant solutions (`min4` of
/// `FastMarching_solve`).
#[inline]
pub(crate) fn arrival_time(f: &Grid<u8>, t: &Grid<f32>, i: usize, j: usize) -> f32 {
    let a = solve(f, t, (i - 1, j), (i, j - 1));
    let b = solve(f, t, (i + 1, j), (i, j - 1));
    let c = solve(f, t, (i - 1, j), (i, j + 1));
    let d = solve(f, t, (i + 1, j), (i, j + 1));
    let ab = if a < b { a } else { b };
    let cd = if c < d { c } else { d };
    if ab < cd {
        ab
    } else {
        cd
    }
}

/// Eikonal update from two orthogonal neighbours, in double precision as in OpenCV.
fn solve(f: &Grid<u8>, t: &Grid<f32>, p1: (usize, usize), p2: (usize, usize)) -> f32 {
    let a11 = t.at(p1.0, p1.1) as f64;
    let a22 = t.at(p2.0, p2.1) as f64;
    let m12 = if a11 < a22 { a11 } else { a22 };
    let known1 = f.at(p1.0, p1.1) != INSIDE;
    let known2 = f.at(p2.0, p2.1) != INSIDE;
    let sol = match (known1, known2) {
        (true, true) => {
            let d = a11 - a22;
            if d.abs() >= 1.0 {
                1.0 + m12
            } else {
                (a11 + a22 + (2.0 - d * d).sqrt()) * 0.5
            }
        }
        (true, false) => 1.0 + a11,
        (false, true) => 1.0 + a22,
        (false, false) => 1.0 + m12,
    };
    sol as f32
}

/// Grey dilation of the grid with a (2r+1)² square, or with the 3×3 cross when `cross`; pixels
/// outside the grid do not contribute (OpenCV's default dilation border).
fn dilate(src: &Grid<u8>, r: usize, cross: bool) -> Grid<u8> {
    let (rows, cols) = (src.rows, src.cols);
    let mut out = Grid::filled(rows, cols, 0u8);
    if cross {
        for i in 0..rows {
            for j in 0..cols {
                let mut m = src.at(i, j);
                for (ni, nj) in neighbours4(i, j) {
                    if ni < rows && nj < cols {
                        m = m.max(src.at(ni, nj));
                    }
                }
                out.set(i, j, m);
            }
        }
        return out;
    }
    // Separable: max along rows, then along columns.
    let mut tmp = Grid::filled(rows, cols, 0u8);
    for i in 0..rows {
        for j in 0..cols {
            let lo = j.saturating_sub(r);
            let hi = (j + r).min(cols - 1);
            let m = (lo..=hi).map(|jj| src.at(i, jj)).max().unwrap_or(0);
            tmp.set(i, j, m);
        }
    }
    for i in 0..rows {
        let lo = i.saturating_sub(r);
        let hi = (i + r).min(rows - 1);
        for j in 0..cols {
            let m = (lo..=hi).map(|ii| tmp.at(ii, j)).max().unwrap_or(0);
            out.set(i, j, m);
        }
    }
    out
}

/// Saturating per-pixel a − b (cvSub on 8-bit images).
fn subtract(a: &Grid<u8>, b: &Grid<u8>) -> Grid<u8> {
    Grid { rows: a.rows, cols: a.cols, v: a.v.iter().zip(&b.v).map(|(&x, &y)| x.saturating_sub(y)).collect() }
}
