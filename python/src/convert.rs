//! Conversions between Python values and the library's: arrays, JSON, options.

use crate::errors::{input, to_py, FailureError};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2};
use polarad::mc::{Estimator, McOptions, Mode};
use polarad::optics::stokes::Stokes;
use polarad::optics::Polarization;
use polarad::radiosity::method::Method;
use pyo3::prelude::*;
use pyo3::types::PyDict;

pub(crate) fn stokes_array<'py>(py: Python<'py>, v: &[Stokes]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = v.iter().flat_map(|s| s.iter().copied()).collect();
    Array2::from_shape_vec((v.len(), 4), flat)
        .expect("n × 4")
        .into_pyarray(py)
}

pub(crate) fn vec3_array<'py>(
    py: Python<'py>,
    v: impl ExactSizeIterator<Item = [f64; 3]>,
) -> Bound<'py, PyArray2<f64>> {
    let n = v.len();
    let flat: Vec<f64> = v.flat_map(|p| p.into_iter()).collect();
    Array2::from_shape_vec((n, 3), flat)
        .expect("n × 3")
        .into_pyarray(py)
}

fn json_to_py(py: Python<'_>, bytes: &[u8]) -> PyResult<Py<PyAny>> {
    let text = std::str::from_utf8(bytes)
        .map_err(|e| FailureError::new_err(format!("summary is not UTF-8: {e}")))?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

pub(crate) fn to_json_py<T: serde::Serialize>(py: Python<'_>, v: &T) -> PyResult<Py<PyAny>> {
    let bytes = polarad::report::records::to_json(v).map_err(|e| to_py(py, e))?;
    json_to_py(py, &bytes)
}

/// `set=` as `PATH=VALUE` strings: a mapping {path: value} (values: str as written on
/// the command line, bool, int, float, or a list of numbers) or a sequence of
/// "PATH=VALUE" strings.
pub(crate) fn overrides_of(
    py: Python<'_>,
    set: Option<&Bound<'_, PyAny>>,
) -> PyResult<Vec<String>> {
    let Some(set) = set else { return Ok(vec![]) };
    if set.is_none() {
        return Ok(vec![]);
    }
    let json = py.import("json")?;
    let value_text = |v: &Bound<'_, PyAny>| -> PyResult<String> {
        if let Ok(s) = v.extract::<String>() {
            Ok(s)
        } else {
            json.call_method1("dumps", (v,))?.extract::<String>()
        }
    };
    if let Ok(d) = set.downcast::<PyDict>() {
        let mut out = Vec::new();
        for (k, v) in d.iter() {
            let k: String = k.extract()?;
            out.push(format!("{k}={}", value_text(&v)?));
        }
        return Ok(out);
    }
    if set.extract::<String>().is_ok() {
        return Err(input(
            py,
            "set= must be a dict {path: value} or a list of 'PATH=VALUE' strings, not a str".into(),
        ));
    }
    set.extract::<Vec<String>>().map_err(|_| {
        input(
            py,
            "set= must be a dict {path: value} or a list of 'PATH=VALUE' strings".into(),
        )
    })
}

pub(crate) fn check_tol(py: Python<'_>, tol: f64) -> PyResult<()> {
    if !(tol.is_finite() && tol > 0.0 && tol < 1.0) {
        return Err(input(py, format!("tol must lie in (0, 1), got {tol}")));
    }
    Ok(())
}

fn parse_mode(py: Python<'_>, s: &str) -> PyResult<Mode> {
    match s {
        "continuous" => Ok(Mode::Continuous),
        "patches" => Ok(Mode::Patches),
        other => Err(input(
            py,
            format!("mode must be continuous or patches, got '{other}'"),
        )),
    }
}

fn parse_estimator(py: Python<'_>, s: &str) -> PyResult<Estimator> {
    Estimator::parse(s).ok_or_else(|| {
        input(
            py,
            format!("estimator must be forward, adjoint or combined, got '{s}'"),
        )
    })
}

/// `Scene.solve`'s method: the library's names (`auto` gives None).
pub(crate) fn parse_method(py: Python<'_>, method: &str) -> PyResult<Option<Method>> {
    Method::parse(method).map_err(|e| to_py(py, e))
}

pub(crate) fn mc_options(
    py: Python<'_>,
    walks: u64,
    seed: u64,
    threads: Option<usize>,
    mode: &str,
    estimator: &str,
    scalar: bool,
) -> PyResult<McOptions> {
    if walks == 0 {
        return Err(input(py, "walks must be at least 1".into()));
    }
    if threads == Some(0) {
        return Err(input(py, "threads must be at least 1".into()));
    }
    Ok(McOptions {
        walks,
        seed,
        mode: parse_mode(py, mode)?,
        polarization: Polarization::from_scalar_flag(scalar),
        threads,
        estimator: parse_estimator(py, estimator)?,
    })
}
