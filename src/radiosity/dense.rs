//! The dense operator: A = I − K stored column-major (faer's layout), 4N × 4N.

use crate::radiosity::operator::Operator;
use faer::linalg::matmul::matmul;
use faer::{get_global_parallelism, Accum, MatMut, MatRef};
use nalgebra::{Matrix4, Vector4};

/// A = I − K as a dense column-major matrix of 4N × 4N f64: column block j holds K_ij
/// for every receiver i, the light leaving patch j.
pub struct DenseOperator {
    n: usize,
    a: Vec<f64>,
}

impl DenseOperator {
    /// Bytes of one dense matrix for `n_patches` patches: (4N)² f64. The only place this
    /// size is written; [`crate::radiosity::solvers::dense_memory_needed`] counts copies.
    pub fn matrix_bytes(n_patches: usize) -> u64 {
        let n = 4 * n_patches as u64;
        n * n * std::mem::size_of::<f64>() as u64
    }

    /// The operator of the column-major n × n matrix `a`.
    pub fn from_column_major(n: usize, a: Vec<f64>) -> DenseOperator {
        assert_eq!(
            a.len(),
            n * n,
            "a dense {n} × {n} matrix has {} entries",
            n * n
        );
        assert_eq!(n % 4, 0, "the patch system has 4 unknowns per patch");
        DenseOperator { n, a }
    }

    /// The matrix, column-major.
    pub fn matrix(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.a, self.n, self.n)
    }

    /// The column-major entries.
    pub fn as_slice(&self) -> &[f64] {
        &self.a
    }

    /// Column `c` of the matrix.
    pub fn column(&self, c: usize) -> &[f64] {
        &self.a[c * self.n..(c + 1) * self.n]
    }

    /// The column-major entries, by value.
    pub fn into_column_major(self) -> Vec<f64> {
        self.a
    }
}

impl Operator for DenseOperator {
    fn name(&self) -> &'static str {
        "dense"
    }

    fn nrows(&self) -> usize {
        self.n
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        let n = self.n;
        matmul(
            MatMut::from_column_major_slice_mut(y, n, 1),
            Accum::Replace,
            self.matrix(),
            MatRef::from_column_major_slice(x, n, 1),
            1.0,
            get_global_parallelism(),
        );
    }

    fn transpose_apply(&self, x: &[f64], y: &mut [f64]) -> crate::error::Result<()> {
        let n = self.n;
        matmul(
            MatMut::from_column_major_slice_mut(y, n, 1),
            Accum::Replace,
            self.matrix().transpose(),
            MatRef::from_column_major_slice(x, n, 1),
            1.0,
            get_global_parallelism(),
        );
        Ok(())
    }

    fn block_diagonal(&self) -> Vec<Matrix4<f64>> {
        let n = self.n;
        (0..n / 4)
            .map(|i| Matrix4::from_fn(|r, c| self.a[(4 * i + c) * n + 4 * i + r]))
            .collect()
    }

    fn block_row_times(&self, i: usize, x: &[f64]) -> Vector4<f64> {
        let mut y = Vector4::zeros();
        for (c, &xc) in x.iter().enumerate() {
            if xc != 0.0 {
                let col = &self.column(c)[4 * i..4 * i + 4];
                for r in 0..4 {
                    y[r] += col[r] * xc;
                }
            }
        }
        y
    }

    fn has_block_columns(&self) -> bool {
        true
    }

    /// Reads the 4 columns of patch j contiguously; skips a zero component of `d`.
    fn sub_block_column(&self, j: usize, d: &Vector4<f64>, r: &mut [f64]) {
        for c in 0..4 {
            if d[c] != 0.0 {
                for (rv, av) in r.iter_mut().zip(self.column(4 * j + c)) {
                    *rv -= av * d[c];
                }
            }
        }
    }

    fn memory_bytes(&self) -> u64 {
        (self.a.len() * std::mem::size_of::<f64>()) as u64
    }

    fn as_dense(&self) -> Option<MatRef<'_, f64>> {
        Some(self.matrix())
    }
}
