//! `compare_results`: the statistics of `polarad compare`.

use crate::errors::{input, to_py};
use crate::result::SolveResult;
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray2, PyArrayMethods};
use polarad::report::compare::{self, CompareOptions, Frame, Row, Table};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// A comparison input: a `Result`, or a path (a result directory or a CSV).
fn table_of(py: Python<'_>, x: &Bound<'_, PyAny>, what: &str) -> PyResult<Table> {
    if let Ok(r) = x.downcast::<SolveResult>() {
        let r = r.get();
        let rows_of = |a: &Py<PyAny>| -> PyResult<Vec<Vec<f64>>> {
            let a = a.bind(py).downcast::<PyArray2<f64>>()?.readonly();
            Ok(a.as_array().outer_iter().map(|r| r.to_vec()).collect())
        };
        let four = |v: &[f64]| [v[0], v[1], v[2], v[3]];
        let stokes: Vec<[f64; 4]> = rows_of(&r.stokes)?.iter().map(|v| four(v)).collect();
        let pos: Vec<[f64; 3]> = rows_of(&r.positions)?
            .iter()
            .map(|v| [v[0], v[1], v[2]])
            .collect();
        let se: Option<Vec<[f64; 4]>> = match &r.se {
            Some(a) => Some(rows_of(a)?.iter().map(|v| four(v)).collect()),
            None => None,
        };
        // A deterministic result's error columns (Monte Carlo's `err` is its `se`), read
        // as the command line reads them from detectors.csv.
        let err: Option<Vec<[f64; 4]>> = match (&r.se, &r.err) {
            (None, Some(a)) => Some(rows_of(a)?.iter().map(|v| four(v)).collect()),
            _ => None,
        };
        let rows = (0..stokes.len())
            .map(|i| Row {
                row: i + 1,
                label: r.names[i].clone(),
                pos: pos[i],
                normal: None,
                s: stokes[i],
                se: se.as_ref().map_or([0.0; 4], |v| v[i]),
                err: err.as_ref().map_or([0.0; 4], |v| v[i]),
                direction: None,
            })
            .collect();
        return Ok(Table {
            source: format!("<{what}: {} Result>", r.method),
            rows,
            has_se: se.is_some(),
            has_err: err.is_some(),
            frame: None,
        });
    }
    let path: PathBuf = x.extract().map_err(|_| {
        input(
            py,
            format!("{what} must be a polarad.Result, a result directory or a CSV path"),
        )
    })?;
    py.detach(|| compare::read_table(&path))
        .map_err(|e| to_py(py, e))
}

/// The statistics of `polarad compare` between a reference and a candidate, each a
/// `Result`, a result directory (its detectors.csv) or a CSV `x,y,z,I,Q,U,V[,I_se..]
/// [,I_err..][,nx,ny,nz]`, rows matched by position within `pos_tol`; `frame` is the
/// candidate's Stokes frame ("meridian", "flip-u", "flip-v", or "axis:X,Y,Z", which a CSV
/// must make convertible with dx,dy,dz and nx,ny,nz columns, docs/guide/checking-your-mc.md). Returns a dict:
/// `components` {I, Q, U, V: {n, mean_abs_ref, mean_abs_cand, max_abs_z, max_at_row,
/// rms_diff_pct, within_2sigma, chi2, p_value, floored}}, `max_abs_z`, `mean_abs_i`,
/// `sigma_floor`, `matched`, `unmatched_reference` / `unmatched_candidate` (row
/// indices), and per matched pair `reference_index`, `candidate_index`, `diff`, `sigma`,
/// `z` ((m, 4) arrays).
#[pyfunction]
#[pyo3(signature = (reference, candidate, frame="meridian", pos_tol=1e-5))]
pub(crate) fn compare_results<'py>(
    py: Python<'py>,
    reference: &Bound<'py, PyAny>,
    candidate: &Bound<'py, PyAny>,
    frame: &str,
    pos_tol: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let opts = CompareOptions {
        pos_tol,
        frame: Frame::parse(frame).map_err(|e| to_py(py, e))?,
    };
    let r = table_of(py, reference, "reference")?;
    let c = table_of(py, candidate, "candidate")?;
    let cmp = compare::compare(&r, &c, &opts).map_err(|e| to_py(py, e))?;
    let d = PyDict::new(py);
    d.set_item("reference", &r.source)?;
    d.set_item("candidate", &c.source)?;
    d.set_item("frame", frame)?;
    d.set_item("matched", cmp.pairs.len())?;
    d.set_item("unmatched_reference", &cmp.unmatched_reference)?;
    d.set_item("unmatched_candidate", &cmp.unmatched_candidate)?;
    d.set_item("mean_abs_i", cmp.mean_abs_i)?;
    d.set_item("sigma_floor", cmp.sigma_floor)?;
    d.set_item("max_abs_z", cmp.max_abs_z())?;
    let comps = PyDict::new(py);
    for s in &cmp.components {
        let e = PyDict::new(py);
        e.set_item("n", s.n)?;
        e.set_item("mean_abs_ref", s.mean_abs_ref)?;
        e.set_item("mean_abs_cand", s.mean_abs_cand)?;
        e.set_item("max_abs_z", s.max_abs_z)?;
        e.set_item("max_at", s.max_at)?;
        e.set_item("max_at_row", r.rows[cmp.pairs[s.max_at].reference].row)?;
        e.set_item("rms_diff_pct", s.rms_diff_pct)?;
        e.set_item("within_2sigma", s.within_2sigma)?;
        e.set_item("chi2", s.chi2)?;
        e.set_item("p_value", s.p_value)?;
        e.set_item("floored", s.floored)?;
        comps.set_item(s.name, e)?;
    }
    d.set_item("components", comps)?;
    let m = cmp.pairs.len();
    let arr = |f: &dyn Fn(&compare::Pair) -> [f64; 4]| {
        let flat: Vec<f64> = cmp.pairs.iter().flat_map(f).collect();
        Array2::from_shape_vec((m, 4), flat)
            .expect("m × 4")
            .into_pyarray(py)
    };
    d.set_item("diff", arr(&|p| p.diff))?;
    d.set_item("sigma", arr(&|p| p.sigma))?;
    d.set_item("z", arr(&|p| p.z))?;
    d.set_item(
        "reference_index",
        Array1::from_iter(cmp.pairs.iter().map(|p| p.reference as i64)).into_pyarray(py),
    )?;
    d.set_item(
        "candidate_index",
        Array1::from_iter(cmp.pairs.iter().map(|p| p.candidate as i64)).into_pyarray(py),
    )?;
    Ok(d)
}
