//! A sparse matrix of `f64`, the shape every subdivision and limit operator takes here: row `i`
//! lists the control points that point `i` is an affine combination of. The storage, the product
//! and the transpose are faer's.

use super::SubdivError;
use faer::sparse::linalg::matmul::sparse_sparse_matmul;
use faer::sparse::{SparseRowMat, SparseRowMatRef, Triplet};
use faer::Par;
use glam::DVec3;
use rayon::prelude::*;

/// A sparse `rows x cols` matrix in compressed-sparse-row form: faer's [`SparseRowMat`] with
/// `u32` indices ([`SparseMatrix::as_faer`] lends it out). The column indices of each row are
/// strictly increasing, and no stored value is zero. For the subdivision and limit operators of
/// this module every row is an affine combination: its values are positive and sum to one.
/// faer's indices are signed at heart, so dimensions and entry counts stay below `2^31`.
#[derive(Clone, Debug)]
pub struct SparseMatrix(SparseRowMat<u32, f64>);

impl PartialEq for SparseMatrix {
    fn eq(&self, other: &Self) -> bool {
        self.rows() == other.rows()
            && self.cols() == other.cols()
            && (0..self.rows()).all(|i| self.row(i) == other.row(i))
    }
}

/// The error of a matrix whose dimensions or entry count faer's `u32` indices cannot hold.
const TOO_LARGE: SubdivError = SubdivError::TooLarge { count: usize::MAX };

impl SparseMatrix {
    /// The `n x n` identity. Panics when `n >= 2^31`.
    pub fn identity(n: usize) -> SparseMatrix {
        Self::try_identity(n).expect("identity too large for u32 indices")
    }

    /// [`SparseMatrix::identity`], with [`SubdivError::TooLarge`] for an `n` faer's indices
    /// cannot hold.
    pub(crate) fn try_identity(n: usize) -> Result<SparseMatrix, SubdivError> {
        let mut b = RowBuilder::new(n);
        for i in 0..n {
            b.push_row(&[(i as u32, 1.0)]);
        }
        b.finish()
    }

    /// Builds the matrix from one list of `(column, value)` entries per row; repeated columns in
    /// a row are summed and zeros dropped. Every column must be below `cols`.
    pub(crate) fn from_rows(
        cols: usize,
        rows: Vec<Vec<(u32, f64)>>,
    ) -> Result<SparseMatrix, SubdivError> {
        let mut b = RowBuilder::new(cols);
        for r in rows {
            b.push_row(&r);
        }
        b.finish()
    }

    /// The faer matrix, for faer's sparse algorithms.
    pub fn as_faer(&self) -> SparseRowMatRef<'_, u32, f64> {
        self.0.as_ref()
    }

    /// Number of rows (the points produced).
    pub fn rows(&self) -> usize {
        self.0.nrows()
    }

    /// Number of columns (the control points).
    pub fn cols(&self) -> usize {
        self.0.ncols()
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.0.val().len()
    }

    /// Row `i`: its column indices (increasing) and values. Panics when `i >= rows()`.
    pub fn row(&self, i: usize) -> (&[u32], &[f64]) {
        (self.0.col_idx_of_row_raw(i), self.0.val_of_row(i))
    }

    /// The entry at `(i, j)` (zero when not stored). Panics when `i >= rows()`.
    pub fn get(&self, i: usize, j: u32) -> f64 {
        let (c, v) = self.row(i);
        c.binary_search(&j).map_or(0.0, |k| v[k])
    }

    /// `self * points`: one output point per row. `points.len()` must equal `cols()` (panics
    /// otherwise).
    pub fn apply(&self, points: &[[f64; 3]]) -> Vec<[f64; 3]> {
        assert_eq!(
            points.len(),
            self.cols(),
            "point count must match the columns"
        );
        let points: Vec<DVec3> = points.iter().map(|&p| p.into()).collect();
        self.apply_vec(&points)
            .into_iter()
            .map(|p| p.to_array())
            .collect()
    }

    /// The product `self * rhs` (first apply `rhs`, then `self`), exact zeros dropped. Panics
    /// when `self.cols() != rhs.rows()` or when the product has `2^31` entries or more.
    pub fn mul(&self, rhs: &SparseMatrix) -> SparseMatrix {
        self.try_mul(rhs)
            .expect("product too large for u32 indices")
    }

    /// [`SparseMatrix::mul`], with [`SubdivError::TooLarge`] for a product faer's indices
    /// cannot hold.
    pub(crate) fn try_mul(&self, rhs: &SparseMatrix) -> Result<SparseMatrix, SubdivError> {
        assert_eq!(self.cols(), rhs.rows(), "inner dimensions must agree");
        // faer multiplies column-major matrices: (self rhs)^T = rhs^T self^T, and the transpose
        // of a row-major matrix is the column-major view of the same arrays.
        let t = sparse_sparse_matmul(rhs.0.transpose(), self.0.transpose(), 1.0, Par::Seq)
            .map_err(|_| TOO_LARGE)?;
        without_zeros(t.into_transpose())
    }

    /// The transpose.
    pub fn transpose(&self) -> SparseMatrix {
        SparseMatrix(
            self.0
                .transpose()
                .to_row_major()
                .expect("out of memory transposing a sparse matrix"),
        )
    }

    /// `self * points` for `DVec3` points, rows computed in parallel.
    pub(crate) fn apply_vec(&self, points: &[DVec3]) -> Vec<DVec3> {
        debug_assert_eq!(points.len(), self.cols());
        (0..self.rows())
            .into_par_iter()
            .map(|i| {
                let (c, v) = self.row(i);
                c.iter()
                    .zip(v)
                    .fold(DVec3::ZERO, |p, (&j, &w)| p + points[j as usize] * w)
            })
            .collect()
    }
}

/// `m` without its exact zeros (left by cancellation), so that the pattern is the true support.
fn without_zeros(m: SparseRowMat<u32, f64>) -> Result<SparseMatrix, SubdivError> {
    if !m.val().contains(&0.0) {
        return Ok(SparseMatrix(m));
    }
    let mut b = RowBuilder::new(m.ncols());
    for i in 0..m.nrows() {
        let (c, v) = (m.col_idx_of_row_raw(i), m.val_of_row(i));
        let row: Vec<(u32, f64)> = c.iter().copied().zip(v.iter().copied()).collect();
        b.push_row(&row);
    }
    b.finish()
}

/// Appends rows one at a time, as triplets for faer.
pub(crate) struct RowBuilder {
    rows: usize,
    cols: usize,
    entries: Vec<Triplet<u32, u32, f64>>,
}

impl RowBuilder {
    pub(crate) fn new(cols: usize) -> RowBuilder {
        RowBuilder {
            rows: 0,
            cols,
            entries: Vec::new(),
        }
    }

    /// Appends the entries as the next row; repeated columns are summed and zeros dropped by
    /// [`RowBuilder::finish`].
    pub(crate) fn push_row(&mut self, entries: &[(u32, f64)]) {
        let i = self.rows as u32;
        self.entries
            .extend(entries.iter().filter(|e| e.1 != 0.0).map(|&(j, w)| {
                debug_assert!((j as usize) < self.cols);
                Triplet::new(i, j, w)
            }));
        self.rows += 1;
    }

    /// The matrix, or [`SubdivError::TooLarge`] when faer's `u32` indices cannot hold it.
    pub(crate) fn finish(self) -> Result<SparseMatrix, SubdivError> {
        if self.rows > u32::MAX as usize {
            return Err(TOO_LARGE);
        }
        let m = SparseRowMat::try_new_from_triplets(self.rows, self.cols, &self.entries)
            .map_err(|_| TOO_LARGE)?;
        without_zeros(m)
    }
}
