//! GMRES(m) right-preconditioned by block Jacobi ([`super::precond::BlockJacobi`]): the
//! GMRES of [`super::gmres`] on A M⁻¹, M = blockdiag(A_ii).

use super::precond::BlockJacobi;
use super::{gmres::gmres, Monitor, Solved, Solver, SolverOptions};
use crate::error::Result;
use crate::progress::Progress;
use crate::radiosity::operator::Operator;

pub struct GmresBj;

impl Solver for GmresBj {
    fn name(&self) -> &'static str {
        "gmres-bj"
    }

    /// GMRES's vectors, M⁻¹ v, and the block inverses (4 vectors' worth).
    fn workspace_vectors(&self, opts: &SolverOptions) -> u64 {
        opts.gmres_restart as u64 + 9
    }

    fn solve(
        &self,
        op: &dyn Operator,
        b: &[f64],
        tol: f64,
        opts: &SolverOptions,
        progress: &dyn Progress,
    ) -> Result<Solved> {
        let m = BlockJacobi::new(op);
        gmres(
            op,
            b,
            opts.gmres_restart,
            Some(&m),
            Monitor::new(self.name(), tol, progress),
        )
    }
}
