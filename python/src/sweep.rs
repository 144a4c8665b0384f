//! Parameter sweeps (`polarad sweep`).

use crate::convert::{check_tol, mc_options, overrides_of};
use crate::errors::{input, to_py};
use crate::progress::run_long;
use crate::scene::Scene;
use numpy::ndarray::{Array1, Array3};
use numpy::{IntoPyArray, PyArray3};
use polarad::optics::stokes::Stokes;
use polarad::optics::Polarization;
use polarad::radiosity::{self, solvers::SolverKind};
use polarad::report::sweep::{sweep_mc, sweep_solve, SweepSpec};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::{Path, PathBuf};

/// A parameter sweep (`polarad sweep`): the scene at `path` with `set` (base overrides)
/// and `sweep` = "PATH=START:STOP:STEP"; at every value a deterministic solve
/// (`method="dense"`) or a Monte Carlo run (`method="mc"`), for each transport in
/// `transport` ("polarized", "scalar" or "both"). Returns a dict: `value` (m,),
/// `transport` (list of m str), `stokes` (m, n, 4), `se` (m, n, 4) or None, `B`
/// (m, p, 4) or None, `positions` (n, 3), `names`.
#[pyfunction]
#[pyo3(signature = (path, sweep, set=None, method="dense", transport="polarized", solver="gauss-seidel", tol=1e-10, walks=100_000, seed=1, threads=None, mode="continuous", estimator="forward", progress=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn sweep<'py>(
    py: Python<'py>,
    path: PathBuf,
    sweep: &str,
    set: Option<&Bound<'py, PyAny>>,
    method: &str,
    transport: &str,
    solver: &str,
    tol: f64,
    walks: u64,
    seed: u64,
    threads: Option<usize>,
    mode: &str,
    estimator: &str,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let base = overrides_of(py, set)?;
    let spec = SweepSpec::parse(sweep).map_err(|e| to_py(py, e))?;
    let pols: Vec<Polarization> = match transport {
        "polarized" => vec![Polarization::Polarized],
        "scalar" => vec![Polarization::Scalar],
        "both" => Polarization::ALL.to_vec(),
        other => {
            return Err(input(
                py,
                format!("transport must be polarized, scalar or both, got '{other}'"),
            ))
        }
    };
    let p: &Path = &path;
    let points = match method {
        "dense" => {
            let kind = SolverKind::parse(solver).map_err(|e| to_py(py, e))?;
            check_tol(py, tol)?;
            let opts = radiosity::Options {
                solver: kind,
                tol,
                ..Default::default()
            };
            run_long(py, progress.as_ref(), |pr| {
                sweep_solve(p, &base, &spec, &pols, &opts, pr)
            })?
        }
        "mc" => {
            let opts = mc_options(py, walks, seed, threads, mode, estimator, false)?;
            run_long(py, progress.as_ref(), |pr| {
                sweep_mc(p, &base, &spec, &pols, &opts, pr)
            })?
        }
        other => {
            return Err(input(
                py,
                format!("method must be 'dense' or 'mc', got '{other}'"),
            ))
        }
    };
    let first = py
        .detach(|| polarad::report::sweep::scene_at(p, &base, &spec, spec.values[0]))
        .map_err(|e| to_py(py, e))?;
    let scene = Scene {
        inner: first,
        overrides: base,
    };
    let m = points.len();
    let n = scene.inner.detectors.len();
    let stack = |get: &dyn Fn(&polarad::report::sweep::SweepPoint) -> Option<&Vec<Stokes>>,
                 rows: usize|
     -> Option<Bound<'py, PyArray3<f64>>> {
        let mut flat = Vec::with_capacity(m * rows * 4);
        for pt in &points {
            let v = get(pt)?;
            flat.extend(v.iter().flat_map(|s| s.iter().copied()));
        }
        Array3::from_shape_vec((m, rows, 4), flat)
            .ok()
            .map(|a| a.into_pyarray(py))
    };
    let d = PyDict::new(py);
    d.set_item(
        "value",
        Array1::from_iter(points.iter().map(|p| p.value)).into_pyarray(py),
    )?;
    d.set_item(
        "transport",
        PyList::new(py, points.iter().map(|p| p.polarization.name()))?,
    )?;
    d.set_item("stokes", stack(&|p| Some(&p.irradiance), n))?;
    d.set_item("se", stack(&|p| p.std_error.as_ref(), n))?;
    d.set_item(
        "B",
        stack(&|p| p.radiosity.as_ref(), scene.inner.patches.len()),
    )?;
    d.set_item("positions", scene.positions(py))?;
    d.set_item("names", scene.names())?;
    d.set_item("path", &spec.path)?;
    Ok(d)
}
