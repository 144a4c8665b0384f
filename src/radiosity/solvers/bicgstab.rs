//! BiCGSTAB (van der Vorst 1992), unpreconditioned here and right-preconditioned by
//! block Jacobi in [`super::bicgstab_bj`]. Needs only [`Operator::apply`].
//!
//! (faer 0.24's `matrix_free::bicgstab` returned Ok with a relative residual of 0.9 on
//! this system in our tests, so the textbook recurrence is used instead. faer 0.24.4 is
//! the newest release; with `InitialGuessStatus::Zero` it never sets r = b and iterates
//! on uninitialized scratch memory: see `examples/faer_bicgstab_repro.rs` and docs/reference/known-issues.md.)

use super::precond::{self, BlockJacobi};
use super::{SolverOptions, checked_residual, dot, norm, rhs_norm, Monitor, Solved, Solver};
use crate::error::{Error, Result};
use crate::progress::Progress;
use crate::radiosity::operator::Operator;

pub struct Bicgstab;

impl Solver for Bicgstab {
    fn name(&self) -> &'static str {
        "bicgstab"
    }

    fn aliases(&self) -> &'static [&'static str] {
        &["krylov"]
    }

    /// x, r, r̂₀, v, p, s, t and a residual.
    fn workspace_vectors(&self, _opts: &super::SolverOptions) -> u64 {
        8
    }

    fn solve(
        &self,
        op: &dyn Operator,
        b: &[f64],
        tol: f64,
        _opts: &SolverOptions,
        progress: &dyn Progress,
    ) -> Result<Solved> {
        bicgstab(op, b, None, Monitor::new(self.name(), tol, progress))
    }
}

/// BiCGSTAB with the right preconditioner `m_inv` (None: unpreconditioned): A M⁻¹ y = b,
/// x = M⁻¹ y, with x and the true-residual recurrence r = b − A x updated directly.
pub(crate) fn bicgstab(
    op: &dyn Operator,
    b: &[f64],
    m_inv: Option<&BlockJacobi>,
    mut mon: Monitor,
) -> Result<Solved> {
        let n = op.nrows();
        let solver = mon.solver();
        let tol = mon.tol();
        let mut x = vec![0.0; n];
        let mut r = b.to_vec();
        let mut r0 = r.clone();
        let (mut rho, mut alpha, mut omega) = (1.0, 1.0, 1.0);
        let mut v = vec![0.0; n];
        let mut p = vec![0.0; n];
        let mut s = vec![0.0; n];
        let mut t = vec![0.0; n];
        let (mut ph, mut sh) = match m_inv {
            Some(_) => (vec![0.0; n], vec![0.0; n]),
            None => (Vec::new(), Vec::new()),
        };
        loop {
            let (res, replaced) = checked_residual(op, b, &x, &mut r, tol);
            if replaced {
                // The recurrence drifted from the true residual: restart from it.
                r0.clone_from(&r);
                (rho, alpha, omega) = (1.0, 1.0, 1.0);
                v.fill(0.0);
                p.fill(0.0);
            }
            if mon.converged(res)? {
                return Ok(mon.solved(x));
            }
            let rho_new = dot(&r0, &r);
            if rho_new == 0.0 || omega == 0.0 {
                return Err(breakdown(solver, mon.iterations(), norm(&r) / rhs_norm(b)));
            }
            let beta = (rho_new / rho) * (alpha / omega);
            rho = rho_new;
            for i in 0..n {
                p[i] = r[i] + beta * (p[i] - omega * v[i]);
            }
            let pv = if m_inv.is_some() {
                precond::apply(m_inv, &p, &mut ph);
                &ph
            } else {
                &p
            };
            op.apply(pv, &mut v);
            let r0v = dot(&r0, &v);
    if r0v == 0.0 {
        return Err(breakdown(solver, mon.iterations(), norm(&r) / rhs_norm(b)));
    }
    alpha = rho / r0v;
            for i in 0..n {
                s[i] = r[i] - alpha * v[i];
            }
            let sv = if m_inv.is_some() {
                precond::apply(m_inv, &s, &mut sh);
                &sh
            } else {
                &s
            };
            op.apply(sv, &mut t);
            let tt = dot(&t, &t);
            omega = if tt > 0.0 { dot(&t, &s) / tt } else { 0.0 };
            for i in 0..n {
                x[i] += alpha * pv[i] + omega * sv[i];
                r[i] = s[i] - omega * t[i];
            }
        }
}

/// ρ = 0, r̂₀·v = 0 or ω = 0: the recurrence cannot go on.
fn breakdown(solver: &'static str, iterations: usize, residual: f64) -> Error {
    Error::NoConvergence {
        solver,
        iterations,
        residual,
        message: format!(
            "solver {solver} broke down (ρ, r̂₀·v or ω = 0) after {iterations} iterations at a \
             relative residual of {residual:.3e}; try --solver lu or gauss-seidel"
        ),
    }
}
