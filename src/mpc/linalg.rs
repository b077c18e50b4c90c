//! Row-major dense matrices, just what the condensing and the Jacobians need (the products
//! that matter run on slices: the condensing's in `sqp`, the predictor's Jacobian through
//! `matrixmultiply`).

/// A `rows × cols` row-major matrix.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Matrix {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns (the row stride of `data`).
    pub cols: usize,
    /// `rows × cols` entries, row after row.
    pub data: Vec<f64>,
}

impl Matrix {
    /// A `rows × cols` matrix of zeros.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }
    /// The matrix with these rows; rows of different lengths are an error, not a panic.
    pub fn from_rows(rows: &[Vec<f64>]) -> super::MpcResult<Self> {
        let cols = rows.first().map_or(0, Vec::len);
        if let Some(bad) = rows.iter().find(|r| r.len() != cols) {
            return Err(super::MpcError::Dimension {
                what: "matrix row",
                expected: cols,
                got: bad.len(),
            });
        }
        Ok(Self {
            rows: rows.len(),
            cols,
            data: rows.concat(),
        })
    }
    /// Entry `(r, c)`; like slice indexing, out of range panics (an internal invariant: every
    /// caller sizes its matrices from the same dimensions).
    #[inline]
    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.data[r * self.cols + c]
    }
    /// Sets entry `(r, c)` to `v`; out of range panics, as in [`Matrix::get`].
    #[inline]
    pub fn set(&mut self, r: usize, c: usize, v: f64) {
        self.data[r * self.cols + c] = v;
    }
    /// Makes this a `rows × cols` matrix of zeros, reusing the buffer (no allocation when it
    /// already holds `rows × cols` entries or more).
    pub fn reset(&mut self, rows: usize, cols: usize) {
        self.rows = rows;
        self.cols = cols;
        self.data.clear();
        self.data.resize(rows * cols, 0.0);
    }
    /// Row `r` as a slice.
    pub fn row(&self, r: usize) -> &[f64] {
        &self.data[r * self.cols..(r + 1) * self.cols]
    }
    /// Row `r` as a mutable slice.
    pub fn row_mut(&mut self, r: usize) -> &mut [f64] {
        &mut self.data[r * self.cols..(r + 1) * self.cols]
    }
    /// Rows `from..to` as a new matrix.
    pub fn rows_range(&self, from: usize, to: usize) -> Matrix {
        Matrix {
            rows: to - from,
            cols: self.cols,
            data: self.data[from * self.cols..to * self.cols].to_vec(),
        }
    }
    /// The largest entrywise `|a − b|` (over the shorter of the two data vectors; callers
    /// compare matrices of equal shape, e.g. analytic against finite-difference Jacobians).
    pub fn max_abs_diff(&self, other: &Matrix) -> f64 {
        self.data
            .iter()
            .zip(&other.data)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }
    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.data.iter().all(|x| x.is_finite())
    }
}
