//! Jacobi: x ← x + (b − A x), i.e. B ← b + K B, the bounce-by-bounce Neumann series
//! of eq. 25. Needs only [`Operator::apply`].

use super::{SolverOptions, norm, residual, rhs_norm, Monitor, Solved, Solver};
use crate::error::Result;
use crate::progress::Progress;
use crate::radiosity::operator::Operator;

pub struct Jacobi;

impl Solver for Jacobi {
    fn name(&self) -> &'static str {
        "jacobi"
    }

    /// x, r and A x.
    fn workspace_vectors(&self, _opts: &super::SolverOptions) -> u64 {
        3
    }

    fn solve(
        &self,
        op: &dyn Operator,
        b: &[f64],
        tol: f64,
        _opts: &SolverOptions,
        progress: &dyn Progress,
    ) -> Result<Solved> {
        let mut mon = Monitor::new(self.name(), tol, progress);
        let bn = rhs_norm(b);
        let mut x = b.to_vec();
        loop {
            let r = residual(op, b, &x);
            if mon.converged(norm(&r) / bn)? {
                return Ok(mon.solved(x));
            }
            for (xi, ri) in x.iter_mut().zip(&r) {
                *xi += ri;
            }
        }
    }
}
