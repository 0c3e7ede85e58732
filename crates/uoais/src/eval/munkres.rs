//! Step-by-step port of the official `eval/munkres.py` (Brian Clapper's Munkres 1.0.6 with
//! NumPy zero padding).
//!
//! Which of several optimal assignments is returned matters: zero-F pairs are kept in the
//! matching and carry boundary true positives and occlusion-classification outcomes, so a
//! generic optimal solver gives different numbers (fixtures README §7.2). The scan orders, the
//! exact `== 0` tests and the order of the floating-point updates below are the official ones.

const STAR: u8 = 1;
const PRIME: u8 = 2;

struct State {
    c: Vec<f64>,
    n: usize,
    row_covered: Vec<bool>,
    col_covered: Vec<bool>,
    marked: Vec<u8>,
    z0: (usize, usize),
}

/// Minimum-cost assignment of the `rows × cols` row-major cost matrix `cost`, as the official
/// `Munkres().compute(cost)`: the starred `(row, col)` pairs with `row < rows`, `col < cols`,
/// in row-major order (min(rows, cols) pairs).
pub fn compute(cost: &[f64], rows: usize, cols: usize) -> Vec<(usize, usize)> {
    assert_eq!(cost.len(), rows * cols, "cost matrix size");
    if rows == 0 || cols == 0 {
        return Vec::new();
    }
    // pad_matrix: np.pad with zeros along the shorter side.
    let n = rows.max(cols);
    let mut c = vec![0.0f64; n * n];
    for i in 0..rows {
        c[i * n..i * n + cols].copy_from_slice(&cost[i * cols..(i + 1) * cols]);
    }
    let mut s = State { c, n, row_covered: vec![false; n], col_covered: vec![false; n], marked: vec![0; n * n], z0: (0, 0) };
    let mut step = 1;
    loop {
        step = match step {
            1 => s.step1(),
            2 => s.step2(),
            3 => s.step3(),
            4 => s.step4(),
            5 => s.step5(),
            6 => s.step6(),
            _ => break,
        };
    }
    let mut out = Vec::new();
    for i in 0..rows {
        for j in 0..cols {
            if s.marked[i * n + j] == STAR {
                out.push((i, j));
            }
        }
    }
    out
}

impl State {
    /// Subtract each row's minimum from the row (no column reduction).
    fn step1(&mut self) -> u32 {
        let n = self.n;
        for i in 0..n {
            let row = &mut self.c[i * n..(i + 1) * n];
            // Python's min() over the row: first minimum by `<`.
            let mut minval = row[0];
            for &v in row.iter().skip(1) {
                if v < minval {
                    minval = v;
                }
            }
            for v in row.iter_mut() {
                *v -= minval;
            }
        }
        2
    }

    /// Star every zero that has no starred zero in its row or column (row-major scan).
    fn step2(&mut self) -> u32 {
        let n = self.n;
        for i in 0..n {
            for j in 0..n {
                if self.c[i * n + j] == 0.0 && !self.col_covered[j] && !self.row_covered[i] {
                    self.marked[i * n + j] = STAR;
                    self.col_covered[j] = true;
                    self.row_covered[i] = true;
                }
            }
        }
        self.clear_covers();
        3
    }

    /// Cover every starred column; done when n columns are covered.
    fn step3(&mut self) -> u32 {
        let n = self.n;
        let mut count = 0;
        for i in 0..n {
            for j in 0..n {
                if self.marked[i * n + j] == STAR {
                    self.col_covered[j] = true;
                    count += 1;
                }
            }
        }
        if count >= n {
            7
        } else {
            4
        }
    }

    fn step4(&mut self) -> u32 {
        let n = self.n;
        loop {
            let Some((row, col)) = self.find_a_zero() else { return 6 };
            self.marked[row * n + col] = PRIME;
            match self.find_in_row(row, STAR) {
                Some(star_col) => {
                    self.row_covered[row] = true;
                    self.col_covered[star_col] = false;
                }
                None => {
                    self.z0 = (row, col);
                    return 5;
                }
            }
        }
    }

    /// Alternating path of primes and stars from Z0; toggle it, clear covers and primes.
    fn step5(&mut self) -> u32 {
        let n = self.n;
        let mut path = vec![self.z0];
        loop {
            let last_col = path[path.len() - 1].1;
            let Some(row) = self.find_in_col(last_col, STAR) else { break };
            path.push((row, last_col));
            // The official code takes the first prime of the row; one always exists here.
            let col = self.find_in_row(row, PRIME).unwrap_or(usize::MAX);
            if col == usize::MAX {
                break;
            }
            path.push((row, col));
        }
        for &(r, c) in &path {
            let m = &mut self.marked[r * n + c];
            *m = if *m == STAR { 0 } else { STAR };
        }
        self.clear_covers();
        for m in self.marked.iter_mut() {
            if *m == PRIME {
                *m = 0;
            }
        }
        3
    }

    /// Add the smallest uncovered value to covered rows and subtract it from uncovered columns,
    /// element by element in one row-major sweep (the float rounding follows that order).
    fn step6(&mut self) -> u32 {
        let n = self.n;
        let mut minval = i64::MAX as f64; // sys.maxsize
        for i in 0..n {
            for j in 0..n {
                if !self.row_covered[i] && !self.col_covered[j] && minval > self.c[i * n + j] {
                    minval = self.c[i * n + j];
                }
            }
        }
        for i in 0..n {
            for j in 0..n {
                if self.row_covered[i] {
                    self.c[i * n + j] += minval;
                }
                if !self.col_covered[j] {
                    self.c[i * n + j] -= minval;
                }
            }
        }
        4
    }

    /// First row (top to bottom) holding an uncovered zero, and the **last** such zero in it.
    fn find_a_zero(&self) -> Option<(usize, usize)> {
        let n = self.n;
        for i in 0..n {
            let mut found = None;
            for j in 0..n {
                if self.c[i * n + j] == 0.0 && !self.row_covered[i] && !self.col_covered[j] {
                    found = Some((i, j));
                }
            }
            if found.is_some() {
                return found;
            }
        }
        None
    }

    fn find_in_row(&self, row: usize, mark: u8) -> Option<usize> {
        (0..self.n).find(|&j| self.marked[row * self.n + j] == mark)
    }

    fn find_in_col(&self, col: usize, mark: u8) -> Option<usize> {
        (0..self.n).find(|&i| self.marked[i * self.n + col] == mark)
    }

    fn clear_covers(&mut self) {
        self.row_covered.iter_mut().for_each(|v| *v = false);
        self.col_covered.iter_mut().for_each(|v| *v = false);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn total(m: &[f64], cols: usize, a: &[(usize, usize)]) -> f64 {
        a.iter().map(|&(i, j)| m[i * cols + j]).sum()
    }

    #[test]
    fn official_self_test_matrices() {
        // The matrices and expected totals of munkres.py's own `__main__` block.
        let cases: [(&[f64], usize, usize, f64); 4] = [
            (&[400., 150., 400., 400., 450., 600., 300., 225., 300.], 3, 3, 850.),
            (&[400., 150., 400., 1., 400., 450., 600., 2., 300., 225., 300., 3.], 3, 4, 452.),
            (&[10., 10., 8., 9., 8., 1., 9., 7., 4.], 3, 3, 18.),
            (&[10., 10., 8., 11., 9., 8., 1., 1., 9., 7., 4., 10.], 3, 4, 15.),
        ];
        for (m, r, c, want) in cases {
            let a = compute(m, r, c);
            assert_eq!(a.len(), r.min(c));
            assert_eq!(total(m, c, &a), want);
        }
    }

    #[test]
    fn tall_matrix_and_ties() {
        let m = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(compute(&m, 3, 2), vec![(0, 0), (1, 1)]);
        assert!(compute(&[], 0, 3).is_empty());
    }
}
