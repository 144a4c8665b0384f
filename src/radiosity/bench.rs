//! Solver benchmarks on one assembled system (`polarad bench-solvers`): every solver over
//! N repeats, with iterations, wall time (median, min–max), final true relative
//! residual, difference to LU, an estimate of the extra memory, and the residual history.

use crate::error::{Error, Result};
use crate::progress::Silent;
use crate::radiosity::dense::DenseOperator;
use crate::radiosity::operator::Operator;
use crate::radiosity::solvers::{self, SolverKind, SolverOptions};
use crate::report::output::{csv_bytes, num};

/// One solver's results.
#[derive(Clone, Debug)]
pub struct BenchRow {
    pub solver: String,
    /// "ok", or the solver's error (no convergence, breakdown, ...).
    pub status: String,
    pub iterations: usize,
    pub repeats: usize,
    /// Wall seconds of one solve (the honest residual check included): median, min, max
    /// over the repeats; NaN when the solver failed.
    pub median_seconds: f64,
    pub min_seconds: f64,
    pub max_seconds: f64,
    /// ‖b − A x‖/‖b‖ of the answer (of the last iterate when the solver failed).
    pub residual: f64,
    /// max_i |x_i − x_LU,i| / max_i |x_LU,i| (NaN without a dense LU reference or on
    /// failure).
    pub max_diff_to_lu: f64,
    /// Estimated bytes beyond the operator: extra dense copies (LU's factors) plus the
    /// solver's work vectors ([`solvers::Solver::workspace_vectors`]). An estimate from
    /// the code, not a measurement.
    pub extra_memory_bytes: u64,
    /// (iteration, seconds, relative residual) of the first repeat.
    pub history: Vec<(usize, f64, f64)>,
}

/// Runs each of `kinds` `repeat` times on A x = b (tolerance `tol`, parameters `opts`).
/// A solver that fails gives a row whose status is its error; the others go on.
pub fn bench_solvers(
    op: &dyn Operator,
    b: &[f64],
    kinds: &[SolverKind],
    tol: f64,
    repeat: usize,
    opts: &SolverOptions,
) -> Result<Vec<BenchRow>> {
    if repeat == 0 {
        return Err(Error::input("--repeat must be at least 1"));
    }
    opts.check()?;
    let reference = if op.as_dense().is_some() {
        Some(solvers::solve(op, b, SolverKind::Lu, tol, &Silent)?.x)
    } else {
        None
    };
    let n = op.nrows();
    let mut rows = Vec::new();
    for &kind in kinds {
        let s = kind.solver();
        let extra = (s.dense_copies().saturating_sub(1)) * DenseOperator::matrix_bytes(n / 4)
            + s.workspace_vectors(opts) * (n * std::mem::size_of::<f64>()) as u64;
        let mut times = Vec::new();
        let mut first = None;
        let mut failure = None;
        for _ in 0..repeat {
            match solvers::solve_with_options(op, b, kind, tol, opts, &Silent) {
                Ok(r) => {
                    times.push(r.seconds);
                    first.get_or_insert(r);
                }
                Err(e) => {
                    failure = Some(e);
                    break;
                }
            }
        }
        let row = match (first, failure) {
            (Some(r), None) => {
                times.sort_by(f64::total_cmp);
                let m = times.len();
                let median = if m % 2 == 1 {
                    times[m / 2]
                } else {
                    0.5 * (times[m / 2 - 1] + times[m / 2])
                };
                let diff = reference
                    .as_ref()
                    .map_or(f64::NAN, |x| max_rel_diff(&r.x, x));
                BenchRow {
                    solver: kind.name().to_string(),
                    status: "ok".to_string(),
                    iterations: r.iterations,
                    repeats: m,
                    median_seconds: median,
                    min_seconds: times[0],
                    max_seconds: times[m - 1],
                    residual: r.residual,
                    max_diff_to_lu: diff,
                    extra_memory_bytes: extra,
                    history: r
                        .history
                        .iter()
                        .zip(&r.history_seconds)
                        .enumerate()
                        .map(|(k, (&res, &t))| (k, t, res))
                        .collect(),
                }
            }
            (_, e) => {
                let e = e.expect("a failed solve has an error");
                let (iterations, residual) = match &e {
                    crate::error::Error::NoConvergence {
                        iterations,
                        residual,
                        ..
                    } => (*iterations, *residual),
                    _ => (0, f64::NAN),
                };
                BenchRow {
                    solver: kind.name().to_string(),
                    status: format!("failed: {e}"),
                    iterations,
                    repeats: 0,
                    median_seconds: f64::NAN,
                    min_seconds: f64::NAN,
                    max_seconds: f64::NAN,
                    residual,
                    max_diff_to_lu: f64::NAN,
                    extra_memory_bytes: extra,
                    history: Vec::new(),
                }
            }
        };
        rows.push(row);
    }
    Ok(rows)
}

/// max_i |x_i − r_i| / max_i |r_i|.
pub fn max_rel_diff(x: &[f64], reference: &[f64]) -> f64 {
    let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let d = x
        .iter()
        .zip(reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    if scale > 0.0 {
        d / scale
    } else {
        d
    }
}

/// Columns of bench.csv.
pub const BENCH_COLUMNS: [&str; 11] = [
    "solver",
    "status",
    "iterations",
    "repeats",
    "median_seconds",
    "min_seconds",
    "max_seconds",
    "final_residual",
    "max_rel_diff_to_lu",
    "extra_memory_bytes_estimate",
    "unknowns",
];

/// bench.csv: one row per solver.
pub fn bench_csv(rows: &[BenchRow], unknowns: usize) -> Result<Vec<u8>> {
    csv_bytes(
        &BENCH_COLUMNS,
        rows.iter().map(|r| {
            vec![
                r.solver.clone(),
                r.status.clone(),
                r.iterations.to_string(),
                r.repeats.to_string(),
                num(r.median_seconds),
                num(r.min_seconds),
                num(r.max_seconds),
                num(r.residual),
                num(r.max_diff_to_lu),
                r.extra_memory_bytes.to_string(),
                unknowns.to_string(),
            ]
        }),
    )
}

/// history.csv: solver, iteration, seconds, residual (first repeat of each solver).
pub fn history_csv(rows: &[BenchRow]) -> Result<Vec<u8>> {
    csv_bytes(
        &["solver", "iteration", "seconds", "residual"],
        rows.iter().flat_map(|r| {
            r.history
                .iter()
                .map(|&(k, t, res)| vec![r.solver.clone(), k.to_string(), num(t), num(res)])
        }),
    )
}

/// The terminal table.
pub fn table(rows: &[BenchRow]) -> String {
    let mut s = format!(
        "{:<12} {:>6} {:>11} {:>23} {:>10} {:>10} {:>11}  {}\n",
        "solver", "iters", "median ms", "min–max ms", "residual", "Δ to LU", "extra MiB*", "status"
    );
    for r in rows {
        let status = if r.status.len() > 60 {
            format!("{}…", &r.status[..r.status.floor_char_boundary_compat(60)])
        } else {
            r.status.clone()
        };
        s += &format!(
            "{:<12} {:>6} {:>11.3} {:>23} {:>10.2e} {:>10.2e} {:>11.3}  {}\n",
            r.solver,
            r.iterations,
            1e3 * r.median_seconds,
            format!("{:.3}–{:.3}", 1e3 * r.min_seconds, 1e3 * r.max_seconds),
            r.residual,
            r.max_diff_to_lu,
            r.extra_memory_bytes as f64 / (1u64 << 20) as f64,
            status
        );
    }
    s += "* extra memory is an estimate: the solver's work vectors plus extra dense copies (LU's factors)\n";
    s
}

trait FloorCharBoundary {
    fn floor_char_boundary_compat(&self, i: usize) -> usize;
}

impl FloorCharBoundary for String {
    fn floor_char_boundary_compat(&self, mut i: usize) -> usize {
        while !self.is_char_boundary(i) {
            i -= 1;
        }
        i
    }
}
