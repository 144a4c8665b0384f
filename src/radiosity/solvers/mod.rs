//! Linear solvers for the 4×4-block system A x = b, A = I − K (eq. 25), behind one interface.
//!
//! Every solver sees the matrix only through [`Operator`] (dense, matrix-free or
//! hierarchical alike) and implements [`Solver`] in a file of its own. The registry
//! below is the one list of solvers: adding one is a new file here plus one registry
//! line, which declares its module, its [`SolverKind`] variant and its place in
//! [`SolverKind::ALL`].
//!
//! [`solve`] runs the chosen solver, then checks its answer honestly: it computes the
//! true relative residual ‖b − A x‖/‖b‖ and returns [`Error::NoConvergence`] when it is
//! above the tolerance or not finite, whatever the solver's own recurrence said.

use crate::error::{Error, Result};
use crate::progress::Progress;
use crate::radiosity::dense::DenseOperator;
use crate::radiosity::operator::Operator;
use std::time::Instant;

/// Declares the solver modules, [`SolverKind`] and [`SolverKind::ALL`] from one list of
/// `Variant => module::Type` lines.
macro_rules! registry {
    ($($(#[$doc:meta])* $variant:ident => $module:ident :: $solver:ident,)*) => {
        $(pub mod $module;)*

        /// A linear solver, by name (see [`SolverKind::parse`]).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum SolverKind {
            $($(#[$doc])* $variant,)*
        }

        impl SolverKind {
            /// Every solver, in registry order.
            pub const ALL: [SolverKind; [$(stringify!($variant)),*].len()] =
                [$(SolverKind::$variant),*];

            /// The solver's implementation.
            pub fn solver(self) -> &'static dyn Solver {
                match self {
                    $(SolverKind::$variant => &$module::$solver,)*
                }
            }
        }
    };
}

registry! {
    /// Dense LU with partial pivoting (faer).
    Lu => lu::Lu,
    /// Jacobi: x ← x + (b − A x), i.e. B ← b + K B, the bounce-by-bounce Neumann series.
    Jacobi => jacobi::Jacobi,
    /// Block Gauss–Seidel over the 4×4 patch blocks.
    GaussSeidel => gauss_seidel::GaussSeidel,
    /// BiCGSTAB (Krylov), unpreconditioned.
    Bicgstab => bicgstab::Bicgstab,
    /// Restarted GMRES(m) (Krylov; m = [`SolverOptions::gmres_restart`]), unpreconditioned.
    Gmres => gmres::Gmres,
    /// Block SOR over the 4×4 patch blocks (ω = [`SolverOptions::sor_omega`]); ω = 1 is
    /// block Gauss–Seidel.
    Sor => sor::Sor,
    /// BiCGSTAB, right-preconditioned by block Jacobi (the inverted 4×4 diagonal blocks).
    BicgstabBj => bicgstab_bj::BicgstabBj,
    /// GMRES(m), right-preconditioned by block Jacobi (the inverted 4×4 diagonal blocks).
    GmresBj => gmres_bj::GmresBj,
}

pub mod precond;

/// The solvers' tunable parameters. Solvers ignore the ones that are not theirs;
/// [`solve`] uses [`SolverOptions::default`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverOptions {
    /// GMRES(m): Krylov vectors kept before a restart (m ≥ 1). Default 30.
    pub gmres_restart: usize,
    /// SOR: the relaxation factor ω, 0 < ω < 2. Default 1.2; 1 is Gauss–Seidel.
    pub sor_omega: f64,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            gmres_restart: 30,
            sor_omega: 1.2,
        }
    }
}

impl SolverOptions {
    /// Refuses (as bad input) a restart of 0 or an ω outside (0, 2).
    pub fn check(&self) -> Result<()> {
        if self.gmres_restart == 0 || self.gmres_restart > MAX_GMRES_RESTART {
            return Err(Error::input(format!(
                "the GMRES restart length m must lie in 1..={MAX_GMRES_RESTART} \
                 (MAX_GMRES_RESTART; m at or above the number of unknowns is full GMRES), not {}",
                self.gmres_restart
            )));
        }
        if !(self.sor_omega > 0.0 && self.sor_omega < 2.0) {
            return Err(Error::input(format!(
                "the SOR relaxation factor ω must lie in (0, 2), not {}",
                self.sor_omega
            )));
        }
        Ok(())
    }
}

/// Largest GMRES restart length m: each of the m + 1 Krylov vectors takes 8 bytes per
/// unknown, and a length beyond the unknowns is cut to their number (full GMRES).
pub const MAX_GMRES_RESTART: usize = 10_000;

/// A linear solver of A x = b.
pub trait Solver: Sync {
    /// The name the command line takes (`--solver NAME`) and reports.
    fn name(&self) -> &'static str;

    /// Other names `parse` accepts.
    fn aliases(&self) -> &'static [&'static str] {
        &[]
    }

    /// How many copies of a dense matrix the solver holds at once on a dense operator,
    /// the operator's own included (LU: the matrix and its factors).
    fn dense_copies(&self) -> u64 {
        1
    }

    /// Solves A x = b to relative residual `tol` with the tunable parameters of `opts`
    /// (solvers without parameters ignore them), reporting each iteration's relative
    /// residual to `progress` (`status`, then `advance(1)`) and returning
    /// [`Error::Cancelled`] when `progress.cancelled()`.
    fn solve(
        &self,
        op: &dyn Operator,
        b: &[f64],
        tol: f64,
        opts: &SolverOptions,
        progress: &dyn Progress,
    ) -> Result<Solved>;

    /// Work vectors of n = [`Operator::nrows`] f64 the solver allocates (the answer and
    /// residual included; 4×4 block inverses count as 4 vectors), for the memory estimate
    /// of `bench-solvers`. An estimate from the code, not a measurement.
    fn workspace_vectors(&self, _opts: &SolverOptions) -> u64 {
        3
    }

    /// Accepts or refuses the answer given its true relative residual. The default (for
    /// iterative solvers) refuses a residual above `tol` or not finite.
    fn accept(&self, residual: f64, tol: f64, iterations: usize) -> Result<()> {
        if residual.is_finite() && residual <= tol {
            Ok(())
        } else {
            Err(no_convergence(self.name(), iterations, residual, tol))
        }
    }
}

/// What a [`Solver`] returns before [`solve`] checks it.
pub struct Solved {
    pub x: Vec<f64>,
    pub iterations: usize,
    /// The relative residual the solver tested after 0, 1, 2, … iterations (empty for a
    /// direct solver).
    pub history: Vec<f64>,
    /// Seconds since the solver started at each entry of `history`.
    pub history_seconds: Vec<f64>,
}

impl Solved {
    /// The answer of a direct solver (one step, no history).
    pub fn direct(x: Vec<f64>) -> Solved {
        Solved {
            x,
            iterations: 1,
            history: Vec::new(),
            history_seconds: Vec::new(),
        }
    }
}

impl SolverKind {
    pub fn name(&self) -> &'static str {
        self.solver().name()
    }

    /// The solver called `s` (its name or one of its aliases).
    pub fn parse(s: &str) -> Result<SolverKind> {
        SolverKind::ALL
            .into_iter()
            .find(|k| k.name() == s || k.solver().aliases().contains(&s))
            .ok_or_else(|| {
                Error::input(format!(
                    "unknown solver '{s}'; choose one of: {}",
                    names(|_| true)
                ))
            })
    }
}

/// The names of the solvers that pass `keep`, comma-separated.
pub fn names(keep: impl Fn(SolverKind) -> bool) -> String {
    SolverKind::ALL
        .into_iter()
        .filter(|&k| keep(k))
        .map(|k| k.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Bytes a dense system of `n_patches` patches needs with solver `kind`: the copies of
/// the matrix it holds at once (one for the iterative solvers, two for LU).
pub fn memory_needed(n_patches: usize, kind: SolverKind) -> u64 {
    kind.solver().dense_copies() * DenseOperator::matrix_bytes(n_patches)
}

#[derive(Clone, Debug)]
pub struct SolveReport {
    pub x: Vec<f64>,
    pub solver: SolverKind,
    pub iterations: usize,
    /// ‖b − A x‖₂ / ‖b‖₂ at the end, computed from x (not the solver's recurrence).
    pub residual: f64,
    pub seconds: f64,
    /// The relative residual per iteration: entry k after k iterations (the solver's
    /// convergence test: true or recurrence residual, see each solver); the last entry is
    /// the true final residual. A direct solver has the single entry `residual`.
    pub history: Vec<f64>,
    /// Seconds since the start of the solve at each entry of `history`.
    pub history_seconds: Vec<f64>,
}

/// Iteration cap of the iterative solvers.
pub const MAX_ITERATIONS: usize = 10_000;

/// Solves A x = b with `kind` to relative residual `tol`, reporting the iterations to
/// `progress`; refuses an answer whose true residual is above `tol` (LU: a singular
/// system).
pub fn solve(
    op: &dyn Operator,
    b: &[f64],
    kind: SolverKind,
    tol: f64,
    progress: &dyn Progress,
) -> Result<SolveReport> {
    solve_with_options(op, b, kind, tol, &SolverOptions::default(), progress)
}

/// [`solve`] from a first guess `x0` (defect correction): solves A δ = r₀ = b − A x₀ to
/// the relative tolerance tol·‖b‖/‖r₀‖, so that x = x₀ + δ has ‖b − A x‖ ≤ tol·‖b‖ as
/// [`solve`] asks, and returns x with its residual relative to b; the history is
/// rescaled to ‖b‖. When x₀ already meets `tol` no iteration is run. A good guess (the
/// previous cycle's radiosities in a hierarchical solve) saves the iterations that would
/// bring the residual down to ‖r₀‖/‖b‖ from 1.
pub fn solve_from(
    op: &dyn Operator,
    b: &[f64],
    x0: &[f64],
    kind: SolverKind,
    tol: f64,
    progress: &dyn Progress,
) -> Result<SolveReport> {
    assert_eq!(x0.len(), b.len(), "the first guess has the wrong length");
    check_tol(tol)?;
    let t0 = Instant::now();
    let r0 = residual(op, b, x0);
    let (bn, rn) = (norm(b), norm(&r0));
    if bn == 0.0 || !(rn.is_finite() && x0.iter().all(|x| x.is_finite())) {
        return solve(op, b, kind, tol, progress);
    }
    if rn <= tol * bn {
        let residual = rn / bn;
        return Ok(SolveReport {
            x: x0.to_vec(),
            solver: kind,
            iterations: 0,
            residual,
            seconds: t0.elapsed().as_secs_f64(),
            history: vec![residual],
            history_seconds: vec![t0.elapsed().as_secs_f64()],
        });
    }
    let mut report = solve(op, &r0, kind, tol * bn / rn, progress)?;
    for (x, d) in report.x.iter_mut().zip(x0) {
        *x += d;
    }
    report.residual = relative_residual(op, b, &report.x);
    let scale = rn / bn;
    for h in &mut report.history {
        *h *= scale;
    }
    if let Some(last) = report.history.last_mut() {
        *last = report.residual;
    }
    report.seconds = t0.elapsed().as_secs_f64();
    Ok(report)
}

/// [`solve`] with the solvers' tunable parameters `opts` (GMRES restart, SOR ω).
pub fn solve_with_options(
    op: &dyn Operator,
    b: &[f64],
    kind: SolverKind,
    tol: f64,
    opts: &SolverOptions,
    progress: &dyn Progress,
) -> Result<SolveReport> {
    opts.check()?;
    assert_eq!(
        op.nrows(),
        b.len(),
        "the right-hand side has {} entries for {} unknowns",
        b.len(),
        op.nrows()
    );
    check_tol(tol)?;
    let t0 = Instant::now();
    let solver = kind.solver();
    let Solved {
        x,
        iterations,
        mut history,
        mut history_seconds,
    } = solver.solve(op, b, tol, opts, progress)?;
    let residual = relative_residual(op, b, &x);
    solver.accept(residual, tol, iterations)?;
    let seconds = t0.elapsed().as_secs_f64();
    // The last entry is the honest one.
    history.pop();
    history_seconds.pop();
    if history.is_empty() {
        // A direct solver: x = 0 (residual 1), then its answer.
        history.push(1.0);
        history_seconds.push(0.0);
    }
    history.push(residual);
    history_seconds.push(seconds);
    Ok(SolveReport {
        x,
        solver: kind,
        iterations,
        residual,
        seconds,
        history,
        history_seconds,
    })
}

/// A solver tolerance must be a positive finite number.
fn check_tol(tol: f64) -> Result<()> {
    if tol > 0.0 && tol.is_finite() {
        Ok(())
    } else {
        Err(Error::input(format!(
            "the solver tolerance must be a positive number, not {tol}"
        )))
    }
}

/// r = b − A x.
pub fn residual(op: &dyn Operator, b: &[f64], x: &[f64]) -> Vec<f64> {
    let mut ax = vec![0.0; op.nrows()];
    op.apply(x, &mut ax);
    b.iter().zip(&ax).map(|(bi, ai)| bi - ai).collect()
}

/// ‖b − A x‖₂ / ‖b‖₂ (‖b − A x‖₂ when b = 0).
pub fn relative_residual(op: &dyn Operator, b: &[f64], x: &[f64]) -> f64 {
    let r = norm(&residual(op, b, x));
    let bn = norm(b);
    if bn == 0.0 {
        r
    } else {
        r / bn
    }
}

pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

pub fn norm(v: &[f64]) -> f64 {
    dot(v, v).sqrt()
}

/// ‖b‖₂, kept away from 0 so that iterative solvers can divide by it.
pub(crate) fn rhs_norm(b: &[f64]) -> f64 {
    norm(b).max(f64::MIN_POSITIVE)
}

/// Below this relative residual an iterative solve's progress is set by rounding: ‖b − Ax‖
/// is formed in f64, to about ε·‖A‖‖x‖ ≈ 1e-16 × the condition number.
pub const ROUND_OFF_TOL: f64 = 1e-14;

/// The [`Error::NoConvergence`] of `solver` stopped after `iterations` at `residual`: a
/// residual stalled by rounding (a tolerance below [`ROUND_OFF_TOL`]) is told apart from one
/// that falls too slowly (ρ → 1).
pub fn no_convergence(solver: &'static str, iterations: usize, residual: f64, tol: f64) -> Error {
    let message = if residual.is_finite() && tol < ROUND_OFF_TOL && residual < 1e3 * ROUND_OFF_TOL {
        format!(
            "solver {solver} did not reach the tolerance {tol:.1e} in {iterations} iterations: \
             its relative residual stalled at {residual:.3e}, where rounding in double precision \
             leaves it; choose a tolerance of {ROUND_OFF_TOL:.0e} or more"
        )
    } else if residual.is_finite() {
        format!(
            "solver {solver} did not reach the tolerance {tol:.1e} in {iterations} iterations \
             (relative residual {residual:.3e}); the scene may reflect almost all light (ρ → 1): \
             try --solver lu"
        )
    } else {
        format!(
            "solver {solver} diverged: the relative residual is not finite after {iterations} \
             iterations; the system has non-finite entries or is far from diagonally dominant \
             (check that reflectances are at most 1)"
        )
    };
    Error::NoConvergence {
        solver,
        iterations,
        residual,
        message,
    }
}

/// What every iterative solver does once per iteration: report the residual, count the
/// iteration, and stop on convergence, cancellation, a non-finite residual or the cap.
pub struct Monitor<'a> {
    solver: &'static str,
    tol: f64,
    progress: &'a dyn Progress,
    iterations: usize,
    start: Instant,
    history: Vec<f64>,
    history_seconds: Vec<f64>,
}

impl<'a> Monitor<'a> {
    pub fn new(solver: &'static str, tol: f64, progress: &'a dyn Progress) -> Self {
        Monitor {
            solver,
            tol,
            progress,
            iterations: 0,
            start: Instant::now(),
            history: Vec::new(),
            history_seconds: Vec::new(),
        }
    }

    /// Given the relative residual after [`iterations`](Monitor::iterations) iterations:
    /// `Ok(true)` when it meets the tolerance, `Ok(false)` when the solver should run
    /// one more iteration (then counted), an error when it must stop.
    pub fn converged(&mut self, residual: f64) -> Result<bool> {
        self.history.push(residual);
        self.history_seconds
            .push(self.start.elapsed().as_secs_f64());
        self.progress.status(&format!(
            "{}: iteration {}, residual {residual:.2e}",
            self.solver, self.iterations
        ));
        if residual <= self.tol {
            return Ok(true);
        }
        if !residual.is_finite() || self.iterations >= MAX_ITERATIONS {
            return Err(no_convergence(
                self.solver,
                self.iterations,
                residual,
                self.tol,
            ));
        }
        if self.progress.cancelled() {
            return Err(Error::Cancelled);
        }
        self.iterations += 1;
        self.progress.advance(1);
        Ok(false)
    }

    pub fn tol(&self) -> f64 {
        self.tol
    }

    /// The name of the solver being monitored.
    pub fn solver(&self) -> &'static str {
        self.solver
    }

    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// The answer `x` after the iterations counted so far.
    pub fn solved(self, x: Vec<f64>) -> Solved {
        Solved {
            x,
            iterations: self.iterations,
            history: self.history,
            history_seconds: self.history_seconds,
        }
    }
}

/// The relative residual to test for convergence, for solvers that update r by a
/// recurrence: when the recurrence says converged, r is replaced by the true residual
/// b − A x (rounding makes the two drift apart), so that a solver never stops above
/// the tolerance. Returns the residual to test and whether r was replaced.
pub fn checked_residual(
    op: &dyn Operator,
    b: &[f64],
    x: &[f64],
    r: &mut Vec<f64>,
    tol: f64,
) -> (f64, bool) {
    let bn = rhs_norm(b);
    let res = norm(r) / bn;
    if res > tol {
        return (res, false);
    }
    let true_r = residual(op, b, x);
    let t = norm(&true_r) / bn;
    if t <= tol {
        (res, false)
    } else {
        *r = true_r;
        (t, true)
    }
}

#[cfg(test)]
mod no_convergence_tests {
    use super::*;

    /// A tolerance below rounding is named as such, not blamed on ρ → 1 (which a scene of
    /// ρ = 0.38 at --tol 1e-300 was).
    #[test]
    fn a_tolerance_below_rounding_is_named_as_such() {
        let e = no_convergence("jacobi", 10000, 3e-17, 1e-300).to_string();
        assert!(e.contains("rounding") && !e.contains("ρ → 1"), "{e}");
        let e = no_convergence("jacobi", 10000, 1e-6, 1e-10).to_string();
        assert!(e.contains("ρ → 1"), "{e}");
    }
}
