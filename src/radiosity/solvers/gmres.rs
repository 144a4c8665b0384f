//! Restarted GMRES(m) (Saad & Schultz 1986) on [`Operator::apply`]: Arnoldi with modified
//! Gram–Schmidt, the least-squares problem kept triangular by Givens rotations, a restart
//! every m iterations (m = [`SolverOptions::gmres_restart`], default 30), optionally
//! right-preconditioned ([`super::precond`]).
//!
//! One iteration is one Arnoldi step (one `apply`). Within a cycle the convergence test
//! uses the rotated residual |g_{j+1}|/‖b‖ (with right preconditioning it is the true
//! residual's norm in exact arithmetic); a cycle ends when that meets the tolerance or
//! after m steps, and the next cycle starts from the true residual b − A x, which is
//! what is tested for convergence. So GMRES never stops on its recurrence alone.
//!
//! faer 0.24 has no GMRES; the `faer_gmres` crate (0.6, on faer 0.24) is left
//! preconditioned (it tests ‖M⁻¹(b − A x)‖) and has no per-iteration hook for progress,
//! cancellation and the residual history, so GMRES is written here.

use super::precond::{self, BlockJacobi};
use super::{dot, norm, residual, rhs_norm, Monitor, Solved, Solver, SolverOptions};
use crate::error::Result;
use crate::progress::Progress;
use crate::radiosity::operator::Operator;

pub struct Gmres;

impl Solver for Gmres {
    fn name(&self) -> &'static str {
        "gmres"
    }

    /// x, r, w and the m + 1 Krylov vectors.
    fn workspace_vectors(&self, opts: &SolverOptions) -> u64 {
        opts.gmres_restart as u64 + 4
    }

    fn solve(
        &self,
        op: &dyn Operator,
        b: &[f64],
        tol: f64,
        opts: &SolverOptions,
        progress: &dyn Progress,
    ) -> Result<Solved> {
        gmres(
            op,
            b,
            opts.gmres_restart,
            None,
            Monitor::new(self.name(), tol, progress),
        )
    }
}

/// GMRES(m) with the right preconditioner `m_inv` (None: unpreconditioned).
pub(crate) fn gmres(
    op: &dyn Operator,
    b: &[f64],
    m: usize,
    m_inv: Option<&BlockJacobi>,
    mut mon: Monitor,
) -> Result<Solved> {
    let n = op.nrows();
    // A Krylov space holds at most n directions: m ≥ n is full GMRES.
    let m = m.clamp(1, n.max(1));
    let bn = rhs_norm(b);
    let tol = mon.tol();
    let mut x = vec![0.0; n];
    // Krylov basis V (m + 1 vectors), Hessenberg H column by column (m + 1 rows each),
    // rotations (c, s), rotated right-hand side g.
    let mut v: Vec<Vec<f64>> = vec![vec![0.0; n]; m + 1];
    let mut h = vec![vec![0.0; m + 1]; m];
    let (mut cs, mut sn) = (vec![0.0; m], vec![0.0; m]);
    let mut g = vec![0.0; m + 1];
    let mut w = vec![0.0; n];
    let mut z = vec![0.0; n];
    loop {
        let r = residual(op, b, &x);
        let beta = norm(&r);
        if mon.converged(beta / bn)? {
            return Ok(mon.solved(x));
        }
        for (vi, ri) in v[0].iter_mut().zip(&r) {
            *vi = ri / beta;
        }
        g.fill(0.0);
        g[0] = beta;
        let mut k = 0; // steps done in this cycle
        for j in 0..m {
            // w = A M⁻¹ v_j, orthogonalized against v_0..v_j (modified Gram–Schmidt).
            precond::apply(m_inv, &v[j], &mut z);
            op.apply(&z, &mut w);
            let hj = &mut h[j];
            for (i, vi) in v.iter().enumerate().take(j + 1) {
                let hij = dot(&w, vi);
                hj[i] = hij;
                for (wk, vk) in w.iter_mut().zip(vi) {
                    *wk -= hij * vk;
                }
            }
            let hn = norm(&w);
            hj[j + 1] = hn;
            // Apply the previous rotations to the new column, then a new one.
            for i in 0..j {
                let t = cs[i] * hj[i] + sn[i] * hj[i + 1];
                hj[i + 1] = -sn[i] * hj[i] + cs[i] * hj[i + 1];
                hj[i] = t;
            }
            let d = hj[j].hypot(hj[j + 1]);
            (cs[j], sn[j]) = if d == 0.0 {
                (1.0, 0.0)
            } else {
                (hj[j] / d, hj[j + 1] / d)
            };
            hj[j] = if d == 0.0 { hj[j] } else { d };
            hj[j + 1] = 0.0;
            g[j + 1] = -sn[j] * g[j];
            g[j] *= cs[j];
            k = j + 1;
            let est = g[j + 1].abs() / bn;
            // A happy breakdown (hn = 0) means the Krylov space holds the solution.
            if !(est.is_finite()) || (est > tol && hn > 0.0 && j + 1 < m) {
                if mon.converged(est)? {
                    break;
                }
                for (vk, wk) in v[j + 1].iter_mut().zip(&w) {
                    *vk = wk / hn;
                }
            } else {
                break;
            }
        }
        // y = H⁻¹ g (upper triangular k × k), x += M⁻¹ V y.
        let mut y = vec![0.0; k];
        for i in (0..k).rev() {
            let mut s = g[i];
            for (l, yl) in y.iter().enumerate().skip(i + 1) {
                s -= h[l][i] * yl;
            }
            y[i] = if h[i][i] != 0.0 { s / h[i][i] } else { 0.0 };
        }
        w.fill(0.0);
        for (yi, vi) in y.iter().zip(&v) {
            for (wk, vk) in w.iter_mut().zip(vi) {
                *wk += yi * vk;
            }
        }
        precond::apply(m_inv, &w, &mut z);
        for (xk, zk) in x.iter_mut().zip(&z) {
            *xk += zk;
        }
    }
}
