//! Block Gauss–Seidel over the 4×4 patch blocks: for each patch i in turn,
//! x_i += A_ii⁻¹ (b − A x)_i with the newest x_j (the classical forward sweep).
//!
//! Two forms of the same sweep, chosen by what the operator does cheaply:
//! - column ("shooting") form, when [`Operator::has_block_columns`]: keep the residual
//!   r = b − A x exact; δ = A_ii⁻¹ r_i, x_i += δ, r −= A[:, i] δ. On the dense operator it
//!   reads the column-major matrix contiguously and gives the residual for free;
//! - row ("gathering") form otherwise: δ = A_ii⁻¹ (b_i − (A x)_i) with
//!   [`Operator::block_row_times`], and one [`Operator::apply`] per sweep for the
//!   residual. A hierarchical operator gathers (A x)_i over the links into patch i.

use super::{SolverOptions, checked_residual, norm, residual, rhs_norm, Monitor, Solved, Solver};
use crate::error::Result;
use crate::progress::Progress;
use crate::radiosity::operator::Operator;
use nalgebra::{Matrix4, Vector4};

pub struct GaussSeidel;

impl Solver for GaussSeidel {
    fn name(&self) -> &'static str {
        "gauss-seidel"
    }

    fn aliases(&self) -> &'static [&'static str] {
        &["gs"]
    }

    /// x, r, a residual and the block inverses (4 vectors' worth).
    fn workspace_vectors(&self, _opts: &super::SolverOptions) -> u64 {
        7
    }

    fn solve(
        &self,
        op: &dyn Operator,
        b: &[f64],
        tol: f64,
        _opts: &SolverOptions,
        progress: &dyn Progress,
    ) -> Result<Solved> {
        relaxed_sweeps(op, b, 1.0, Monitor::new(self.name(), tol, progress))
    }
}

/// Block SOR sweeps: x_i += ω A_ii⁻¹ (b − A x)_i with the newest x_j. ω = 1 is block
/// Gauss–Seidel, bit for bit (a product by 1.0 is exact).
pub(crate) fn relaxed_sweeps(op: &dyn Operator, b: &[f64], omega: f64, mon: Monitor) -> Result<Solved> {
        let inv_diag: Vec<Matrix4<f64>> = op
            .block_diagonal()
            .into_iter()
            .map(|m| m.try_inverse().unwrap_or_else(Matrix4::identity) * omega)
            .collect();
        if op.has_block_columns() {
            column_form(op, b, &inv_diag, mon)
        } else {
            row_form(op, b, &inv_diag, mon)
        }
}

fn block(v: &[f64], i: usize) -> Vector4<f64> {
    Vector4::from_column_slice(&v[4 * i..4 * i + 4])
}

fn column_form(
    op: &dyn Operator,
    b: &[f64],
    inv_diag: &[Matrix4<f64>],
    mut mon: Monitor,
) -> Result<Solved> {
    let mut x = vec![0.0; op.nrows()];
    let mut r = b.to_vec();
    loop {
        let (res, _) = checked_residual(op, b, &x, &mut r, mon.tol());
        if mon.converged(res)? {
            return Ok(mon.solved(x));
        }
        for (i, inv) in inv_diag.iter().enumerate() {
            let d = inv * block(&r, i);
            for c in 0..4 {
                x[4 * i + c] += d[c];
            }
            op.sub_block_column(i, &d, &mut r);
        }
    }
}

fn row_form(
    op: &dyn Operator,
    b: &[f64],
    inv_diag: &[Matrix4<f64>],
    mut mon: Monitor,
) -> Result<Solved> {
    let bn = rhs_norm(b);
    let mut x = vec![0.0; op.nrows()];
    loop {
        if mon.converged(norm(&residual(op, b, &x)) / bn)? {
            return Ok(mon.solved(x));
        }
        for (i, inv) in inv_diag.iter().enumerate() {
            let d = inv * (block(b, i) - op.block_row_times(i, &x));
            for c in 0..4 {
                x[4 * i + c] += d[c];
            }
        }
    }
}
