//! `Result`: the detectors' Stokes irradiance of a solve or a Monte Carlo run.

use crate::errors::input;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// The detectors' Stokes irradiance of a solve or a Monte Carlo run.
#[pyclass(module = "polarad._polarad", name = "Result", frozen, get_all)]
pub(crate) struct SolveResult {
    /// "dense", "hierarchical" or "mc".
    pub(crate) method: String,
    /// (n, 4) float64: I, Q, U, V at each detector, in its incidence frames.
    pub(crate) stokes: Py<PyAny>,
    /// (n, 4) float64 standard errors (Monte Carlo), or None.
    pub(crate) se: Option<Py<PyAny>>,
    /// The error estimate: `se` for Monte Carlo, the I_err..V_err columns for the
    /// deterministic solves (hierarchical: eq. 68, dense: eq. 73 of docs/model.md).
    pub(crate) err: Option<Py<PyAny>>,
    /// (n, 3) float64 detector positions.
    pub(crate) positions: Py<PyAny>,
    /// The detector set's name of each detector.
    pub(crate) names: Vec<String>,
    /// Dict of patch arrays: centroid, normal, area, surface, part, and B (p, 4),
    /// the Stokes radiosity (deterministic solves only).
    pub(crate) patches: Py<PyAny>,
    /// The run's record, as the command line's summary.json.
    pub(crate) summary: Py<PyAny>,
}

#[pymethods]
impl SolveResult {
    /// The rows of detector set `name`: a new Result-like dict with stokes, se,
    /// positions of that set only.
    fn select<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
        let idx: Vec<usize> = self
            .names
            .iter()
            .enumerate()
            .filter(|(_, n)| n.as_str() == name)
            .map(|(i, _)| i)
            .collect();
        if idx.is_empty() {
            return Err(input(
                py,
                format!("no detector set '{name}'; the sets are {:?}", {
                    let mut v = self.names.clone();
                    v.dedup();
                    v
                }),
            ));
        }
        let idx_arr = PyList::new(py, &idx)?;
        let d = PyDict::new(py);
        let take = |a: &Py<PyAny>| a.bind(py).get_item(&idx_arr);
        d.set_item("stokes", take(&self.stokes)?)?;
        d.set_item(
            "se",
            match &self.se {
                Some(se) => take(se)?.unbind(),
                None => py.None(),
            },
        )?;
        d.set_item("positions", take(&self.positions)?)?;
        d.set_item("index", idx)?;
        Ok(d)
    }

    fn __len__(&self) -> usize {
        self.names.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "<polarad.Result {}: {} detectors>",
            self.method,
            self.names.len()
        )
    }
}
