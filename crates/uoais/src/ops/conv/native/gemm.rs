//! Single-threaded row-major SGEMM on slices, through the `gemm` crate candle's matmul uses.
//! The conv kernels parallelise over blocks of output pixels instead of inside the gemm: no
//! synchronisation per call, and it stays fast when other jobs share the cores.

/// A matrix view: `rows × cols` elements, element (r, c) at `r * stride + c * col_stride`.
#[derive(Clone, Copy)]
pub struct MatRef<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub stride: usize,
    pub col_stride: usize,
}

impl<'a> MatRef<'a> {
    /// Row-major with row stride `stride`.
    pub fn new(data: &'a [f32], rows: usize, cols: usize, stride: usize) -> Self {
        MatRef { data, rows, cols, stride, col_stride: 1 }
    }

    /// The transpose of the row-major `cols × rows` matrix with row stride `stride`.
    pub fn transposed(data: &'a [f32], rows: usize, cols: usize, stride: usize) -> Self {
        MatRef { data, rows, cols, stride: 1, col_stride: stride }
    }

    /// Rows and columns of a non-empty view never overlap.
    fn fits(&self) -> bool {
        let (big, small, n_small) = if self.stride >= self.col_stride {
            (self.stride, self.col_stride, self.cols)
        } else {
            (self.col_stride, self.stride, self.rows)
        };
        self.rows <= 1 && self.cols <= 1 || small >= 1 && big >= small * n_small
    }

    /// Elements the view reaches, from its first one.
    fn span(&self) -> usize {
        if self.rows == 0 || self.cols == 0 {
            0
        } else {
            (self.rows - 1) * self.stride + (self.cols - 1) * self.col_stride + 1
        }
    }
}

/// `c[..m, ..n] = a · b` with `a` m×k, `b` k×n, `c` row-major with row stride `ldc`.
pub fn sgemm(a: MatRef<'_>, b: MatRef<'_>, c: &mut [f32], ldc: usize) {
    gemm_into(a, b, c, ldc, false)
}

/// `c[..m, ..n] += a · b`, shapes as in [`sgemm`].
pub fn sgemm_acc(a: MatRef<'_>, b: MatRef<'_>, c: &mut [f32], ldc: usize) {
    gemm_into(a, b, c, ldc, true)
}

fn gemm_into(a: MatRef<'_>, b: MatRef<'_>, c: &mut [f32], ldc: usize, accumulate: bool) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert_eq!(b.rows, k, "sgemm: inner dimensions {k} and {}", b.rows);
    assert!(a.fits() && b.fits() && (n <= ldc || m <= 1), "sgemm: row stride smaller than the row");
    assert!(a.span() <= a.data.len() && b.span() <= b.data.len(), "sgemm: operand out of bounds");
    let c_span = if m == 0 || n == 0 { 0 } else { (m - 1) * ldc + n };
    assert!(c_span <= c.len(), "sgemm: output out of bounds");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if accumulate {
            return;
        }
        for r in 0..m {
            c[r * ldc..r * ldc + n].fill(0.0);
        }
        return;
    }
    // SAFETY: the asserts above keep every element the gemm reads or writes inside the slices;
    // `c` is borrowed mutably, so it cannot alias `a` or `b`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            ldc as isize,
            accumulate,
            a.data.as_ptr(),
            a.col_stride as isize,
            a.stride as isize,
            b.data.as_ptr(),
            b.col_stride as isize,
            b.stride as isize,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}
