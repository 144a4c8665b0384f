//! Dense LU with partial pivoting (faer), on operators that store their matrix.

use super::{SolverOptions, names, Solved, Solver};
use crate::error::{Error, Result};
use crate::progress::Progress;
use crate::radiosity::operator::Operator;
use faer::linalg::solvers::Solve;
use faer::MatRef;

/// Above this relative residual (and above the tolerance) LU's answer is refused: the
/// system is singular or nearly so. A backward-stable LU of a well-posed radiosity
/// system leaves ~1e-16.
pub const SINGULAR_RESIDUAL: f64 = 1e-8;

pub struct Lu;

impl Solver for Lu {
    fn name(&self) -> &'static str {
        "lu"
    }

    /// The matrix and its factors.
    fn dense_copies(&self) -> u64 {
        2
    }

    /// The factors are the second dense copy; b and x.
    fn workspace_vectors(&self, _opts: &super::SolverOptions) -> u64 {
        2
    }

    fn solve(
        &self,
        op: &dyn Operator,
        b: &[f64],
        _tol: f64,
        _opts: &SolverOptions,
        progress: &dyn Progress,
    ) -> Result<Solved> {
        let a = op.as_dense().ok_or_else(|| {
            Error::input(format!(
                "solver lu needs a dense matrix, and the {} operator has none; choose one of: {}",
                op.name(),
                names(|k| k.solver().dense_copies() == 1)
            ))
        })?;
        crate::progress::check_cancelled(progress)?;
        progress.status("lu: factorizing");
        let n = op.nrows();
        let lu = a.partial_piv_lu();
        let x = lu.solve(MatRef::from_column_major_slice(b, n, 1));
        progress.advance(1);
        Ok(Solved::direct((0..n).map(|i| x[(i, 0)]).collect()))
    }

    /// Refuses a non-finite solution or a residual above both `tol` and
    /// [`SINGULAR_RESIDUAL`]: a (near-)singular system.
    fn accept(&self, residual: f64, tol: f64, iterations: usize) -> Result<()> {
        if residual.is_finite() && residual <= tol.max(SINGULAR_RESIDUAL) {
            return Ok(());
        }
        let message = if residual.is_finite() {
            format!(
                "the system is singular or nearly so: LU's solution leaves a relative residual \
                 of {residual:.3e} (tolerance {tol:.1e})"
            )
        } else {
            "the system is singular: LU's solution is not finite".to_string()
        };
        Err(Error::NoConvergence {
            solver: self.name(),
            iterations,
            residual,
            message,
        })
    }
}
