//! The system A x = b written out for other solvers (`polarad export`): MatrixMarket files
//! through nalgebra-sparse's `io`, and a JSON description of the unknowns.
//!
//! - `A.mtx`: A = I − K, `%%matrixmarket matrix coordinate real general`, 1-based
//!   (row, column, value) triplets in column-major order, exact zeros dropped (their
//!   count is in `system.json`); values printed with Rust's shortest round-trip f64
//!   format, so they read back bit for bit;
//! - `b.mtx`, `x.mtx`: the right-hand side and the solution as n × 1 matrices in the same
//!   *coordinate* format with every entry written, zeros included (nalgebra-sparse
//!   writes only the coordinate format; `scipy.io.mmread(...).toarray().ravel()` gives
//!   the dense vector);
//! - `system.json` ([`SystemInfo`]): unknown `4·patch + c` is Stokes component c ∈ (I, Q,
//!   U, V) of patch `patch`; A is N × N blocks of 4 × 4 (block (i, j) = rows 4i..4i+3,
//!   columns 4j..4j+3: δ_ij I − K_ij, the Mueller-like transfer from patch j to i); the
//!   patch areas; the scene fingerprint; a power-iteration estimate of the spectral
//!   radius of K.

use crate::error::{Error, Result};
use crate::radiosity::operator::Operator;
use nalgebra_sparse::CooMatrix;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A, b and x as written, with what was dropped.
pub struct Exported {
    pub a: CooMatrix<f64>,
    /// Entries of the dense A that are exactly 0 and were not written.
    pub dropped_zeros: usize,
}

/// The coordinate form of a dense operator, exact zeros dropped; refuses an operator
/// without a dense matrix.
pub fn dense_to_coo(op: &dyn Operator) -> Result<Exported> {
    let a = op.as_dense().ok_or_else(|| {
        Error::input(format!(
            "export needs the dense matrix, and the {} operator has none",
            op.name()
        ))
    })?;
    let n = op.nrows();
    let mut coo = CooMatrix::new(n, n);
    let mut dropped = 0;
    for c in 0..n {
        for r in 0..n {
            let v = a[(r, c)];
            if v == 0.0 {
                dropped += 1;
            } else {
                coo.push(r, c, v);
            }
        }
    }
    Ok(Exported {
        a: coo,
        dropped_zeros: dropped,
    })
}

/// A vector as an n × 1 coordinate matrix with every entry (zeros included).
pub fn vector_to_coo(v: &[f64]) -> CooMatrix<f64> {
    let mut coo = CooMatrix::new(v.len(), 1);
    for (i, &x) in v.iter().enumerate() {
        coo.push(i, 0, x);
    }
    coo
}

/// The dense vector of an n × 1 coordinate matrix (duplicates summed).
pub fn coo_to_vector(m: &CooMatrix<f64>) -> Vec<f64> {
    let mut v = vec![0.0; m.nrows()];
    for (r, _, x) in m.triplet_iter() {
        v[r] += x;
    }
    v
}

/// Writes `m` to `path` in MatrixMarket coordinate format.
pub fn save_mtx(m: &CooMatrix<f64>, path: &Path) -> Result<()> {
    nalgebra_sparse::io::save_to_matrix_market_file(m, path).map_err(|e| Error::io(path, e))
}

/// Reads a MatrixMarket coordinate file.
pub fn load_mtx(path: &Path) -> Result<CooMatrix<f64>> {
    nalgebra_sparse::io::load_coo_from_matrix_market_file(path)
        .map_err(|e| Error::failure(format!("cannot read {}: {e}", path.display())))
}

/// A power-iteration estimate of the spectral radius of K = I − A.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SpectralRadius {
    /// ‖K v‖/‖v‖ at the last iterate.
    pub estimate: f64,
    pub iterations: usize,
    /// |last estimate − the one before| / estimate: below 1e-10 the iteration converged.
    pub last_change: f64,
    pub converged: bool,
}

/// Power iteration on K v = v − A v (only [`Operator::apply`]), from v = 1 on every
/// I component (K's dominant eigenvector is non-negative there), until the ratio
/// changes by less than 1e-10 relative or after `max_iter` steps.
pub fn spectral_radius(op: &dyn Operator, max_iter: usize) -> SpectralRadius {
    let n = op.nrows();
    let mut v: Vec<f64> = (0..n).map(|i| if i % 4 == 0 { 1.0 } else { 0.0 }).collect();
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let nv = norm(&v).max(f64::MIN_POSITIVE);
    v.iter_mut().for_each(|x| *x /= nv);
    let mut av = vec![0.0; n];
    let (mut est, mut change) = (0.0f64, f64::INFINITY);
    let mut it = 0;
    while it < max_iter {
        it += 1;
        op.apply(&v, &mut av);
        // K v = v − A v, into av.
        for (a, x) in av.iter_mut().zip(&v) {
            *a = x - *a;
        }
        let nk = norm(&av);
        change = if nk > 0.0 { (nk - est).abs() / nk } else { 0.0 };
        est = nk;
        if nk == 0.0 || !nk.is_finite() {
            break;
        }
        for (x, a) in v.iter_mut().zip(&av) {
            *x = a / nk;
        }
        if change < 1e-10 {
            break;
        }
    }
    SpectralRadius {
        estimate: est,
        iterations: it,
        last_change: change,
        converged: change < 1e-10,
    }
}

/// The 4×4 block structure, in words and numbers.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BlockStructure {
    pub block_size: usize,
    pub blocks_per_side: usize,
    pub description: String,
}

/// `system.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SystemInfo {
    pub format_version: u32,
    pub scene: String,
    pub overrides: Vec<String>,
    pub scene_fingerprint: String,
    /// "polarized" or "scalar".
    pub mode: String,
    /// How A was built: "dense".
    pub method: String,
    /// Unknowns, 4 × patches.
    pub n: usize,
    pub patches: usize,
    /// Entries written to A.mtx.
    pub nnz: usize,
    /// Exact zeros of the dense A not written.
    pub dropped_zeros: usize,
    pub unknown_order: String,
    pub components: [String; 4],
    pub block_structure: BlockStructure,
    /// Area of each patch (m²), in patch order.
    pub patch_areas: Vec<f64>,
    /// The part (surface piece) of each patch: K_ij = 0 when patches i and j are on the
    /// same part, so every diagonal block A_ii is the identity.
    pub patch_parts: Vec<usize>,
    pub spectral_radius_k: SpectralRadius,
    /// 1/(1 − ρ(K)): the Neumann-series bound on ‖A⁻¹‖ growth and, roughly, the number
    /// of Jacobi iterations per decade of residual × ln 10.
    pub neumann_bound: f64,
    /// The solver that produced x.mtx, its tolerance, iterations and true residual.
    pub solver: String,
    pub solver_tol: f64,
    pub solver_iterations: usize,
    pub solver_residual: f64,
    /// The files and their formats.
    pub files: std::collections::BTreeMap<String, String>,
}

/// The text of `unknown_order`.
pub const UNKNOWN_ORDER: &str = "patch-major: 0-based unknown 4*p + c is Stokes component c \
(0 = I, 1 = Q, 2 = U, 3 = V) of patch p (MatrixMarket indices are 1-based: 4*p + c + 1)";

/// The text of the block structure.
pub fn block_structure(patches: usize) -> BlockStructure {
    BlockStructure {
        block_size: 4,
        blocks_per_side: patches,
        description: "A = I - K is patches x patches blocks of 4x4: block (i, j) = rows \
4i..4i+3, columns 4j..4j+3 = delta_ij I - K_ij, where K_ij maps the Stokes radiosity of \
patch j to the reflected radiosity of patch i (Mueller matrices in each patch's frames). \
K_ij = 0 for patches on the same flat part, so A_ii = I. Conductors couple all four \
components; dielectrics leave V almost uncoupled. In scalar mode only the I entries of \
K are non-zero (the Q, U, V rows are identity rows, b = 0 there)."
            .to_string(),
    }
}
