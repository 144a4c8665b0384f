//! BiCGSTAB right-preconditioned by block Jacobi ([`super::precond::BlockJacobi`]).

use super::precond::BlockJacobi;
use super::{bicgstab::bicgstab, Monitor, Solved, Solver, SolverOptions};
use crate::error::Result;
use crate::progress::Progress;
use crate::radiosity::operator::Operator;

pub struct BicgstabBj;

impl Solver for BicgstabBj {
    fn name(&self) -> &'static str {
        "bicgstab-bj"
    }

    /// BiCGSTAB's 8, M⁻¹ p and M⁻¹ s, and the block inverses (4 vectors' worth).
    fn workspace_vectors(&self, _opts: &SolverOptions) -> u64 {
        14
    }

    fn solve(
        &self,
        op: &dyn Operator,
        b: &[f64],
        tol: f64,
        _opts: &SolverOptions,
        progress: &dyn Progress,
    ) -> Result<Solved> {
        let m = BlockJacobi::new(op);
        bicgstab(op, b, Some(&m), Monitor::new(self.name(), tol, progress))
    }
}
