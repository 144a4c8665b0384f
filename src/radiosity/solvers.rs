//! Linear solvers for the 4×4-block system (I − K) B = b, behind one interface.
//!
//! The matrix A = I − K is stored dense, column-major (faer's layout), 4N × 4N.

use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef};
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolverKind {
    /// Dense LU with partial pivoting (faer).
    Lu,
    /// Jacobi: x ← x + (b − A x), i.e. B ← b + K B, the bounce-by-bounce Neumann series.
    Jacobi,
    /// Block Gauss–Seidel over the 4×4 patch blocks.
    GaussSeidel,
    /// BiCGSTAB (Krylov), unpreconditioned.
    Bicgstab,
}

impl SolverKind {
    pub const ALL: [SolverKind; 4] = [
        SolverKind::Lu,
        SolverKind::Jacobi,
        SolverKind::GaussSeidel,
        SolverKind::Bicgstab,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            SolverKind::Lu => "lu",
            SolverKind::Jacobi => "jacobi",
            SolverKind::GaussSeidel => "gauss-seidel",
            SolverKind::Bicgstab => "bicgstab",
        }
    }

    pub fn parse(s: &str) -> Result<SolverKind> {
        match s {
            "lu" => Ok(SolverKind::Lu),
            "jacobi" => Ok(SolverKind::Jacobi),
            "gauss-seidel" | "gs" => Ok(SolverKind::GaussSeidel),
            "bicgstab" | "krylov" => Ok(SolverKind::Bicgstab),
            _ => Err(Error::input(format!(
                "unknown solver '{s}'; choose one of: lu, jacobi, gauss-seidel, bicgstab"
            ))),
        }
    }
}

/// A dense system A x = b with A column-major.
pub struct System {
    pub n: usize,
    pub a: Vec<f64>,
    pub b: Vec<f64>,
}

#[derive(Clone, Debug)]
pub struct SolveReport {
    pub x: Vec<f64>,
    pub solver: SolverKind,
    pub iterations: usize,
    /// ‖b − A x‖₂ / ‖b‖₂ at the end.
    pub residual: f64,
    pub seconds: f64,
}

/// Iteration cap of the iterative solvers.
pub const MAX_ITERATIONS: usize = 10_000;

impl System {
    pub fn matrix(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.a, self.n, self.n)
    }

    /// r = b − A x.
    pub fn residual_vec(&self, x: &[f64]) -> Vec<f64> {
        let xm = MatRef::from_column_major_slice(x, self.n, 1);
        let ax: Mat<f64> = self.matrix() * xm;
        (0..self.n).map(|i| self.b[i] - ax[(i, 0)]).collect()
    }

    pub fn relative_residual(&self, x: &[f64]) -> f64 {
        let bn = norm(&self.b);
        if bn == 0.0 {
            return norm(&self.residual_vec(x));
        }
        norm(&self.residual_vec(x)) / bn
    }

    pub fn solve(&self, kind: SolverKind, tol: f64) -> Result<SolveReport> {
        let t0 = Instant::now();
        let n = self.n;
        let mut iterations = 0;
        let x = match kind {
            SolverKind::Lu => {
                let lu = self.matrix().partial_piv_lu();
                let b = MatRef::from_column_major_slice(&self.b, n, 1);
                let x = lu.solve(b);
                iterations = 1;
                (0..n).map(|i| x[(i, 0)]).collect()
            }
            SolverKind::Jacobi => {
                let mut x = self.b.clone();
                let bn = norm(&self.b).max(f64::MIN_POSITIVE);
                loop {
                    let r = self.residual_vec(&x);
                    if norm(&r) / bn <= tol {
                        break;
                    }
                    if iterations >= MAX_ITERATIONS {
                        return Err(no_convergence(kind, norm(&r) / bn));
                    }
                    for i in 0..n {
                        x[i] += r[i];
                    }
                    iterations += 1;
                }
                x
            }
            SolverKind::GaussSeidel => self.gauss_seidel(tol, &mut iterations)?,
            SolverKind::Bicgstab => self.bicgstab(tol, &mut iterations)?,
        };
        let residual = self.relative_residual(&x);
        Ok(SolveReport {
            x,
            solver: kind,
            iterations,
            residual,
            seconds: t0.elapsed().as_secs_f64(),
        })
    }

    /// Block Gauss–Seidel on 4×4 blocks, in its column form: keep the residual
    /// r = b − A x exact; for each patch i in turn, δ = A_ii⁻¹ r_i, x_i += δ and
    /// r −= A[:, i] δ. This is the classical forward sweep (each update sees the newest
    /// x_j), reads the column-major matrix contiguously and gives the residual for free.
    fn gauss_seidel(&self, tol: f64, iterations: &mut usize) -> Result<Vec<f64>> {
        let n = self.n;
        let nb = n / 4;
        let inv_diag: Vec<nalgebra::Matrix4<f64>> = (0..nb)
            .map(|i| {
                let m = nalgebra::Matrix4::from_fn(|r, c| self.a[(4 * i + c) * n + 4 * i + r]);
                m.try_inverse().unwrap_or_else(nalgebra::Matrix4::identity)
            })
            .collect();
        let mut x = vec![0.0; n];
        let mut r = self.b.clone();
        let bn = norm(&self.b).max(f64::MIN_POSITIVE);
        loop {
            let res = norm(&r) / bn;
            if res <= tol {
                return Ok(x);
            }
            if *iterations >= MAX_ITERATIONS {
                return Err(no_convergence(SolverKind::GaussSeidel, res));
            }
            for i in 0..nb {
                let ri = nalgebra::Vector4::new(r[4 * i], r[4 * i + 1], r[4 * i + 2], r[4 * i + 3]);
                let d = inv_diag[i] * ri;
                for c in 0..4 {
                    x[4 * i + c] += d[c];
                    if d[c] != 0.0 {
                        let col = &self.a[(4 * i + c) * n..(4 * i + c + 1) * n];
                        for (rv, av) in r.iter_mut().zip(col) {
                            *rv -= av * d[c];
                        }
                    }
                }
            }
            *iterations += 1;
        }
    }

    /// Unpreconditioned BiCGSTAB (van der Vorst 1992), with faer doing the products.
    /// (faer 0.24's `matrix_free::bicgstab` returned Ok with a relative residual of 0.9
    /// on this system in our tests, so the textbook recurrence is used instead.)
    fn bicgstab(&self, tol: f64, iterations: &mut usize) -> Result<Vec<f64>> {
        let n = self.n;
        let a = self.matrix();
        let matvec = |v: &[f64]| -> Vec<f64> {
            let m: Mat<f64> = a * MatRef::from_column_major_slice(v, n, 1);
            (0..n).map(|i| m[(i, 0)]).collect()
        };
        let bn = norm(&self.b).max(f64::MIN_POSITIVE);
        let mut x = vec![0.0; n];
        let mut r = self.b.clone();
        let r0 = r.clone();
        let (mut rho, mut alpha, mut omega) = (1.0, 1.0, 1.0);
        let mut v = vec![0.0; n];
        let mut p = vec![0.0; n];
        while norm(&r) / bn > tol {
            if *iterations >= MAX_ITERATIONS {
                return Err(no_convergence(SolverKind::Bicgstab, norm(&r) / bn));
            }
            let rho_new = dot(&r0, &r);
            if rho_new == 0.0 || omega == 0.0 {
                return Err(Error::failure(
                    "bicgstab broke down (ρ or ω = 0); try --solver lu or gauss-seidel",
                ));
            }
            let beta = (rho_new / rho) * (alpha / omega);
            rho = rho_new;
            for i in 0..n {
                p[i] = r[i] + beta * (p[i] - omega * v[i]);
            }
            v = matvec(&p);
            alpha = rho / dot(&r0, &v);
            let s: Vec<f64> = (0..n).map(|i| r[i] - alpha * v[i]).collect();
            let t = matvec(&s);
            let tt = dot(&t, &t);
            omega = if tt > 0.0 { dot(&t, &s) / tt } else { 0.0 };
            for i in 0..n {
                x[i] += alpha * p[i] + omega * s[i];
                r[i] = s[i] - omega * t[i];
            }
            *iterations += 1;
        }
        Ok(x)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(v: &[f64]) -> f64 {
    dot(v, v).sqrt()
}

fn no_convergence(kind: SolverKind, res: f64) -> Error {
    Error::failure(format!(
        "solver {} did not reach the tolerance in {MAX_ITERATIONS} iterations (relative residual {res:.3e}); \
         the scene may reflect almost all light (ρ → 1): try --solver lu",
        kind.name()
    ))
}
