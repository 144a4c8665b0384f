//! Block SOR over the 4×4 patch blocks: x_i += ω A_ii⁻¹ (b − A x)_i with the newest x_j,
//! ω = [`SolverOptions::sor_omega`] (default 1.2). The same sweep (column or row form)
//! as [`super::gauss_seidel`]; ω = 1 reproduces block Gauss–Seidel exactly.

use super::{gauss_seidel::relaxed_sweeps, Monitor, Solved, Solver, SolverOptions};
use crate::error::Result;
use crate::progress::Progress;
use crate::radiosity::operator::Operator;

pub struct Sor;

impl Solver for Sor {
    fn name(&self) -> &'static str {
        "sor"
    }

    /// As Gauss–Seidel: x, r, a residual and the block inverses (4 vectors' worth).
    fn workspace_vectors(&self, _opts: &SolverOptions) -> u64 {
        7
    }

    fn solve(
        &self,
        op: &dyn Operator,
        b: &[f64],
        tol: f64,
        opts: &SolverOptions,
        progress: &dyn Progress,
    ) -> Result<Solved> {
        relaxed_sweeps(
            op,
            b,
            opts.sor_omega,
            Monitor::new(self.name(), tol, progress),
        )
    }
}
