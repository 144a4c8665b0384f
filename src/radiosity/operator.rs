//! The system matrix A = I − K as a linear operator (in the spirit of faer's `LinOp`),
//! and the system A x = b the solvers take.
//!
//! The solvers in [`crate::radiosity::solvers`] see only [`Operator`]: the dense matrix
//! ([`crate::radiosity::dense::DenseOperator`]) is one implementation, and a matrix-free
//! or hierarchical operator plugs in by implementing the same trait, without touching
//! any solver.
//!
//! The unknowns are one Stokes 4-vector per patch, patch-major: unknown `4 i + c` is
//! component c (I, Q, U, V) of patch i, and A is made of 4×4 blocks A_ij.

use crate::error::{Error, Result};
use faer::MatRef;
use nalgebra::{Matrix4, Vector4};

/// A = I − K of a patch system, as the solvers use it.
///
/// What each solver needs:
/// - Jacobi and BiCGSTAB: [`apply`](Operator::apply) only;
/// - block Gauss–Seidel: [`block_diagonal`](Operator::block_diagonal) and
///   [`block_row_times`](Operator::block_row_times) (the *gather* form: the new value of
///   patch i from the light arriving at it, which a hierarchical operator computes by
///   gathering over the links into patch i and its ancestors). An operator that stores
///   columns contiguously (the dense one) also offers the *shooting* form
///   [`sub_block_column`](Operator::sub_block_column) and says so with
///   [`has_block_columns`](Operator::has_block_columns); Gauss–Seidel then uses it. Both
///   forms give the same forward sweep;
/// - LU: [`as_dense`](Operator::as_dense); it refuses an operator without one.
///
/// Implementations must be deterministic: the same input gives the same output bits.
pub trait Operator: Send + Sync {
    /// A short name for messages ("dense", "hierarchical", ...).
    fn name(&self) -> &'static str;

    /// Number of unknowns, 4 × the number of patches.
    fn nrows(&self) -> usize;

    /// Number of patches (4×4 blocks along the diagonal).
    fn npatches(&self) -> usize {
        self.nrows() / 4
    }

    /// y = A x. `x` and `y` have [`nrows`](Operator::nrows) entries.
    fn apply(&self, x: &[f64], y: &mut [f64]);

    /// y = Aᵀ x, for adjoint solves and transpose-based Krylov methods. Optional: the
    /// default refuses with an error naming the operator.
    fn transpose_apply(&self, _x: &[f64], _y: &mut [f64]) -> Result<()> {
        Err(Error::failure(format!(
            "the {} operator cannot apply its transpose",
            self.name()
        )))
    }

    /// The 4×4 diagonal blocks A_ii, one per patch.
    fn block_diagonal(&self) -> Vec<Matrix4<f64>>;

    /// (A x)_i = Σ_j A_ij x_j, the 4 rows of patch i applied to `x` (the gather form
    /// of a block Gauss–Seidel update).
    fn block_row_times(&self, i: usize, x: &[f64]) -> Vector4<f64>;

    /// Whether [`sub_block_column`](Operator::sub_block_column) is cheap (O(n), not the
    /// cost of a whole [`apply`](Operator::apply)).
    fn has_block_columns(&self) -> bool {
        false
    }

    /// r ← r − A[:, j]·d, with A[:, j] the 4 columns of patch j (the shooting form of a
    /// block Gauss–Seidel update). The default is correct but costs one
    /// [`apply`](Operator::apply); operators that store columns override it and
    /// [`has_block_columns`](Operator::has_block_columns).
    fn sub_block_column(&self, j: usize, d: &Vector4<f64>, r: &mut [f64]) {
        let n = self.nrows();
        let mut e = vec![0.0; n];
        e[4 * j..4 * j + 4].copy_from_slice(d.as_slice());
        let mut y = vec![0.0; n];
        self.apply(&e, &mut y);
        for (ri, yi) in r.iter_mut().zip(&y) {
            *ri -= yi;
        }
    }

    /// Bytes the operator holds.
    fn memory_bytes(&self) -> u64;

    /// The matrix, column-major, when the operator stores it densely (for LU and for
    /// export); None otherwise.
    fn as_dense(&self) -> Option<MatRef<'_, f64>> {
        None
    }
}

/// The system A x = b: an operator and its right-hand side B_e + B_lum.
pub struct System {
    op: Box<dyn Operator>,
    b: Vec<f64>,
}

impl System {
    /// The system of `op` and `b`; `b` must have one entry per unknown.
    pub fn new(op: Box<dyn Operator>, b: Vec<f64>) -> System {
        assert_eq!(
            op.nrows(),
            b.len(),
            "the right-hand side has {} entries for {} unknowns",
            b.len(),
            op.nrows()
        );
        System { op, b }
    }

    /// The operator A.
    pub fn operator(&self) -> &dyn Operator {
        self.op.as_ref()
    }

    /// The right-hand side b.
    pub fn rhs(&self) -> &[f64] {
        &self.b
    }

    /// Number of unknowns (4 × patches).
    pub fn unknowns(&self) -> usize {
        self.b.len()
    }

    /// Number of patches.
    pub fn patches(&self) -> usize {
        self.b.len() / 4
    }

    /// The dense matrix, column-major, if the operator is dense.
    pub fn dense(&self) -> Option<MatRef<'_, f64>> {
        self.op.as_dense()
    }

    /// ‖b − A x‖₂ / ‖b‖₂ (‖b − A x‖₂ when b = 0).
    pub fn relative_residual(&self, x: &[f64]) -> f64 {
        crate::radiosity::solvers::relative_residual(self.operator(), &self.b, x)
    }

    /// The parts: the operator and b.
    pub fn into_parts(self) -> (Box<dyn Operator>, Vec<f64>) {
        (self.op, self.b)
    }
}
