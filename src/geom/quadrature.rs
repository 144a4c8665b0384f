//! Gauss–Legendre rules on [0, 1] (Golub–Welsch with nalgebra's symmetric eigensolver).

use nalgebra::{DMatrix, SymmetricEigen};
use std::sync::OnceLock;

/// Highest order kept in the table.
pub const MAX_ORDER: usize = 16;

/// Nodes and weights of the n-point Gauss–Legendre rule on [0, 1] (weights sum to 1).
pub fn gauss_legendre(n: usize) -> &'static [(f64, f64)] {
    static TABLE: OnceLock<Vec<Vec<(f64, f64)>>> = OnceLock::new();
    let table = TABLE.get_or_init(|| (0..=MAX_ORDER).map(compute).collect());
    &table[n.clamp(1, MAX_ORDER)]
}

fn compute(n: usize) -> Vec<(f64, f64)> {
    if n == 0 {
        return Vec::new();
    }
    // Jacobi matrix of the Legendre recurrence: off-diagonal k / sqrt(4k² − 1).
    let mut j = DMatrix::<f64>::zeros(n, n);
    for k in 1..n {
        let b = k as f64 / ((4 * k * k - 1) as f64).sqrt();
        j[(k, k - 1)] = b;
        j[(k - 1, k)] = b;
    }
    let eig = SymmetricEigen::new(j);
    let mut rule: Vec<(f64, f64)> = (0..n)
        .map(|i| {
            let x = eig.eigenvalues[i];
            let v0 = eig.eigenvectors[(0, i)];
            // On [-1, 1] the weight is 2 v0²; mapped to [0, 1] it is v0².
            (0.5 * (x + 1.0), v0 * v0)
        })
        .collect();
    rule.sort_by(|a, b| a.0.total_cmp(&b.0));
    rule
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_polynomials_exactly() {
        for n in 1..=MAX_ORDER {
            let rule = gauss_legendre(n);
            for p in 0..(2 * n) {
                let q: f64 = rule.iter().map(|&(x, w)| w * x.powi(p as i32)).sum();
                let exact = 1.0 / (p as f64 + 1.0);
                assert!((q - exact).abs() < 1e-13, "n={n} p={p}: {q} vs {exact}");
            }
        }
    }
}
