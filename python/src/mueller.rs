//! Mueller matrices of the Fresnel and material models.

use crate::errors::input;
use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray3};
use polarad::optics::material::Material;
use pyo3::prelude::*;

/// The Fresnel Mueller matrix M_F(cos; n + ik) at each cosine, or with
/// `fresnel_fraction` and `lambert` the material matrix a·M_F + (1 − a)·ρ_d·E11:
/// an (m, 4, 4) float64 array. (`polarad.mueller` is the friendlier wrapper.)
#[pyfunction]
#[pyo3(signature = (n, k, cos, fresnel_fraction=None, lambert=None))]
pub(crate) fn mueller_nk<'py>(
    py: Python<'py>,
    n: f64,
    k: f64,
    cos: Vec<f64>,
    fresnel_fraction: Option<f64>,
    lambert: Option<f64>,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    if !(n.is_finite() && n > 0.0) {
        return Err(input(py, format!("eta must have a real part > 0, got {n}")));
    }
    if !k.is_finite() {
        return Err(input(
            py,
            format!("eta's imaginary part must be finite, got {k}"),
        ));
    }
    let k = k.abs();
    for &c in &cos {
        if !(0.0..=1.0).contains(&c) {
            return Err(input(py, format!("cos values must lie in [0, 1], got {c}")));
        }
    }
    let material = match (fresnel_fraction, lambert) {
        (Some(f), Some(l)) => {
            if !(0.0..=1.0).contains(&f) {
                return Err(input(
                    py,
                    format!("fresnel_fraction must lie in [0, 1], got {f}"),
                ));
            }
            if !(0.0..=1.0).contains(&l) {
                return Err(input(py, format!("lambert must lie in [0, 1], got {l}")));
            }
            Some(Material::new("python", l, f, n, k))
        }
        (None, None) => None,
        _ => {
            return Err(input(
                py,
                "fresnel_fraction and lambert go together: give both or neither".into(),
            ))
        }
    };
    let mut a = Array3::<f64>::zeros((cos.len(), 4, 4));
    for (i, &c) in cos.iter().enumerate() {
        let m = match &material {
            Some(mat) => mat.reflection_matrix(c),
            None => polarad::optics::fresnel::mueller(c, n, k),
        };
        for r in 0..4 {
            for col in 0..4 {
                a[(i, r, col)] = m[(r, col)] + 0.0;
            }
        }
    }
    Ok(a.into_pyarray(py))
}
