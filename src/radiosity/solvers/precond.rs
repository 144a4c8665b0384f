//! Block-Jacobi preconditioning for the Krylov solvers: M = blockdiag(A_ii), each 4×4
//! diagonal block inverted once ([`Operator::block_diagonal`]). Applied on the right
//! (A M⁻¹ y = b, x = M⁻¹ y), so the solvers still test the true residual b − A x.
//!
//! On polarad's assembled systems A_ii = I (a flat patch does not see itself), so M = I
//! and the preconditioned solvers take the same iterations as the plain ones; the
//! preconditioner matters on operators with non-trivial diagonal blocks.

use crate::radiosity::operator::Operator;
use nalgebra::{Matrix4, Vector4};

/// M⁻¹ of block Jacobi: one inverted 4×4 block per patch.
pub struct BlockJacobi {
    inv: Vec<Matrix4<f64>>,
}

impl BlockJacobi {
    /// The inverses of `op`'s diagonal blocks; a singular block is left as the identity.
    pub fn new(op: &dyn Operator) -> BlockJacobi {
        BlockJacobi {
            inv: op
                .block_diagonal()
                .into_iter()
                .map(|m| m.try_inverse().unwrap_or_else(Matrix4::identity))
                .collect(),
        }
    }

    /// z = M⁻¹ v.
    pub fn apply(&self, v: &[f64], z: &mut [f64]) {
        for (i, inv) in self.inv.iter().enumerate() {
            let d = inv * Vector4::from_column_slice(&v[4 * i..4 * i + 4]);
            z[4 * i..4 * i + 4].copy_from_slice(d.as_slice());
        }
    }
}

/// z = M⁻¹ v, or z = v without a preconditioner.
pub fn apply(m: Option<&BlockJacobi>, v: &[f64], z: &mut [f64]) {
    match m {
        Some(m) => m.apply(v, z),
        None => z.copy_from_slice(v),
    }
}
