//! `polarad._polarad`: the Python binding of the polarad library (PyO3 + numpy).
//!
//! The library stays free of Python; this crate only converts. Long runs release the
//! GIL and run on a thread of their own while the calling thread watches for Ctrl-C
//! (`Python::check_signals`) and calls the optional progress callback, a few times a
//! second; the library sees a request to stop through [`Progress::cancelled`](polarad::progress::Progress::cancelled) and
//! returns `Error::Cancelled`, raised here as `KeyboardInterrupt`.

mod compare_results;
mod convert;
mod errors;
mod mueller;
mod progress;
mod result;
mod scene;
mod sweep;

use errors::{
    FailureError, IoError, MemoryLimitError, NoConvergenceError, PolaradError, SceneError,
};
use pyo3::prelude::*;

/// The version of the polarad library this module was built from.
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _polarad(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("PolaradError", py.get_type::<PolaradError>())?;
    m.add("SceneError", py.get_type::<SceneError>())?;
    m.add("MemoryLimitError", py.get_type::<MemoryLimitError>())?;
    m.add("NoConvergenceError", py.get_type::<NoConvergenceError>())?;
    m.add("IoError", py.get_type::<IoError>())?;
    m.add("FailureError", py.get_type::<FailureError>())?;
    m.add_class::<scene::Scene>()?;
    m.add_class::<result::SolveResult>()?;
    m.add_function(wrap_pyfunction!(mueller::mueller_nk, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(compare_results::compare_results, m)?)?;
    m.add_function(wrap_pyfunction!(scene::toml_text, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
