//! The Python exceptions of the library's errors.

use polarad::error::Error;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyKeyboardInterrupt};
use pyo3::prelude::*;

create_exception!(
    _polarad,
    PolaradError,
    PyException,
    "Base class of every error polarad raises (its message is the command line's)."
);
create_exception!(
    _polarad,
    SceneError,
    PolaradError,
    "Bad input: a malformed or out-of-range scene (message `file:line:col: ...`, \
     attributes `file`, `line`, `col`) or a bad argument (then they are None)."
);
create_exception!(
    _polarad,
    MemoryLimitError,
    PolaradError,
    "The dense system would need more memory than allowed (attributes `needed`, `available`, in bytes)."
);
create_exception!(
    _polarad,
    NoConvergenceError,
    PolaradError,
    "An iterative solver stopped above its tolerance (attributes `solver`, `iterations`, `residual`)."
);
create_exception!(
    _polarad,
    IoError,
    PolaradError,
    "Reading or writing a file failed (attribute `path`)."
);
create_exception!(
    _polarad,
    FailureError,
    PolaradError,
    "Any other failure of the library (including an internal panic, which never crosses into Python as a crash)."
);

/// The Python exception of a library error: its own subclass of `PolaradError`, the same
/// message as the command line, the error's fields as attributes.
pub(crate) fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let msg = e.to_string();
    let err = match &e {
        Error::Parse { .. } | Error::Input(_) => SceneError::new_err(msg),
        Error::Memory { .. } => MemoryLimitError::new_err(msg),
        Error::NoConvergence { .. } => NoConvergenceError::new_err(msg),
        Error::Io { .. } => IoError::new_err(msg),
        Error::Cancelled => return PyKeyboardInterrupt::new_err(msg),
        Error::Failure(_) => FailureError::new_err(msg),
    };
    let v = err.value(py);
    let _ = (|| -> PyResult<()> {
        match e {
            Error::Parse {
                file, line, col, ..
            } => {
                v.setattr("file", file.display().to_string())?;
                v.setattr("line", line)?;
                v.setattr("col", col)?;
            }
            Error::Input(_) => {
                v.setattr("file", py.None())?;
                v.setattr("line", py.None())?;
                v.setattr("col", py.None())?;
            }
            Error::Memory {
                needed, available, ..
            } => {
                v.setattr("needed", needed)?;
                v.setattr("available", available)?;
            }
            Error::NoConvergence {
                solver,
                iterations,
                residual,
                ..
            } => {
                v.setattr("solver", solver)?;
                v.setattr("iterations", iterations)?;
                v.setattr("residual", residual)?;
            }
            Error::Io { path, .. } => v.setattr("path", path.display().to_string())?,
            _ => {}
        }
        Ok(())
    })();
    err
}

pub(crate) fn input(py: Python<'_>, msg: String) -> PyErr {
    to_py(py, Error::Input(msg))
}
