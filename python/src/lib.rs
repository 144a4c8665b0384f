//! `polarad._polarad`: the Python binding of the polarad library (PyO3 + numpy).
//!
//! The library stays free of Python; this crate only converts. Long runs release the
//! GIL and run on a thread of their own while the calling thread watches for Ctrl-C
//! (`Python::check_signals`) and calls the optional progress callback, a few times a
//! second; the library sees a request to stop through [`Progress::cancelled`] and
//! returns `Error::Cancelled`, raised here as `KeyboardInterrupt`.

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray2, PyArray3, PyArrayMethods};
use polarad::error::Error;
use polarad::mc::{self, Estimator, McOptions, Mode};
use polarad::optics::material::Material;
use polarad::optics::stokes::Stokes;
use polarad::optics::Polarization;
use polarad::progress::Progress;
use polarad::radiosity::hierarchy::{self, HierOptions};
use polarad::radiosity::{self, method::Method, solvers::SolverKind};
use polarad::report::compare::{self, CompareOptions, Frame, Row, Table};
use polarad::report::records::{ErrorTargetRecord, McSummary, SolveSummary};
use polarad::report::sweep::{sweep_mc, sweep_solve, SweepSpec};
use polarad::scene::Scene as CoreScene;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyKeyboardInterrupt};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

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
fn to_py(py: Python<'_>, e: Error) -> PyErr {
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

fn input(py: Python<'_>, msg: String) -> PyErr {
    to_py(py, Error::Input(msg))
}

// ---------------------------------------------------------------------------------------
// Progress, Ctrl-C and the GIL
// ---------------------------------------------------------------------------------------

#[derive(Default)]
struct State {
    phase: String,
    total: u64,
    done: u64,
    status: String,
}

/// The sink the library reports to. Workers only touch this state; Python is called
/// by the waiting thread alone.
#[derive(Default)]
struct Watch {
    stop: AtomicBool,
    state: Mutex<State>,
}

impl Progress for Watch {
    fn begin(&self, phase: &str, total: u64, _unit: &str) {
        if let Ok(mut s) = self.state.lock() {
            s.phase = phase.to_string();
            s.total = total;
            s.done = 0;
            s.status.clear();
        }
    }
    fn advance(&self, n: u64) {
        if let Ok(mut s) = self.state.lock() {
            s.done += n;
        }
    }
    fn status(&self, msg: &str) {
        if let Ok(mut s) = self.state.lock() {
            s.status = msg.to_string();
        }
    }
    fn cancelled(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// How often the waiting thread looks for Ctrl-C and calls the callback.
const POLL: Duration = Duration::from_millis(50);
const CALLBACK_EVERY: Duration = Duration::from_millis(200);

fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

/// Runs `f` without the GIL on a thread of its own, watching for Ctrl-C and calling
/// `callback(phase, done, total, status)`. A panic becomes `FailureError`; an exception
/// from the callback stops the run and is raised.
fn run_long<T: Send>(
    py: Python<'_>,
    callback: Option<&Py<PyAny>>,
    f: impl FnOnce(&dyn Progress) -> polarad::error::Result<T> + Send,
) -> PyResult<T> {
    let watch = Watch::default();
    let mut raised: Option<PyErr> = None;
    let outcome = py.detach(|| {
        std::thread::scope(|s| {
            let (tx, rx) = mpsc::channel();
            let w = &watch;
            s.spawn(move || {
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(w)));
                let _ = tx.send(r);
            });
            let mut last_call: Option<Instant> = None;
            let mut last_seen = (String::new(), u64::MAX, String::new());
            let mut poll = |finished: bool, raised: &mut Option<PyErr>| {
                Python::attach(|py| {
                    if raised.is_none() && !finished {
                        if let Err(e) = py.check_signals() {
                            *raised = Some(e);
                            watch.stop.store(true, Ordering::Relaxed);
                            return;
                        }
                    }
                    let Some(cb) = callback else { return };
                    if raised.is_some() {
                        return;
                    }
                    if !finished && last_call.is_some_and(|t| t.elapsed() < CALLBACK_EVERY) {
                        return;
                    }
                    let (phase, done, total, status) = match watch.state.lock() {
                        Ok(s) => (s.phase.clone(), s.done, s.total, s.status.clone()),
                        Err(_) => return,
                    };
                    if phase.is_empty()
                        || (last_seen.0 == phase && last_seen.1 == done && last_seen.2 == status)
                    {
                        return;
                    }
                    last_call = Some(Instant::now());
                    last_seen = (phase.clone(), done, status.clone());
                    if let Err(e) = cb.call1(py, (phase, done, total, status)) {
                        *raised = Some(e);
                        watch.stop.store(true, Ordering::Relaxed);
                    }
                });
            };
            loop {
                match rx.recv_timeout(POLL) {
                    Ok(r) => {
                        poll(true, &mut raised);
                        return r;
                    }
                    Err(mpsc::RecvTimeoutError::Timeout) => poll(false, &mut raised),
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        return Err(
                            Box::new("the worker thread vanished") as Box<dyn std::any::Any + Send>
                        )
                    }
                }
            }
        })
    });
    match outcome {
        Err(p) => Err(FailureError::new_err(format!(
            "internal error (a panic in polarad): {}",
            panic_message(p)
        ))),
        Ok(Ok(v)) => match raised {
            // A Ctrl-C that came after the run finished is still the user's.
            Some(e) => Err(e),
            None => Ok(v),
        },
        Ok(Err(e)) => match (e, raised) {
            (Error::Cancelled, Some(pe)) => Err(pe),
            (e, _) => Err(to_py(py, e)),
        },
    }
}

// ---------------------------------------------------------------------------------------
// Conversions
// ---------------------------------------------------------------------------------------

fn stokes_array<'py>(py: Python<'py>, v: &[Stokes]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = v.iter().flat_map(|s| s.iter().copied()).collect();
    Array2::from_shape_vec((v.len(), 4), flat)
        .expect("n × 4")
        .into_pyarray(py)
}

fn vec3_array<'py>(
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

fn to_json_py<T: serde::Serialize>(py: Python<'_>, v: &T) -> PyResult<Py<PyAny>> {
    let bytes = polarad::report::records::to_json(v).map_err(|e| to_py(py, e))?;
    json_to_py(py, &bytes)
}

/// `set=` as `PATH=VALUE` strings: a mapping {path: value} (values: str as written on
/// the command line, bool, int, float, or a list of numbers) or a sequence of
/// "PATH=VALUE" strings.
fn overrides_of(py: Python<'_>, set: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<String>> {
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

fn check_tol(py: Python<'_>, tol: f64) -> PyResult<()> {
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
fn parse_method(py: Python<'_>, method: &str) -> PyResult<Option<Method>> {
    Method::parse(method).map_err(|e| to_py(py, e))
}

fn mc_options(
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

// ---------------------------------------------------------------------------------------
// Scene
// ---------------------------------------------------------------------------------------

/// A validated scene (see docs/reference/scene-format.md). Build one with `Scene.load`,
/// `Scene.from_str` or `Scene.from_dict`.
#[pyclass(module = "polarad._polarad", frozen)]
struct Scene {
    inner: CoreScene,
    overrides: Vec<String>,
}

impl Scene {
    fn names(&self) -> Vec<String> {
        self.inner
            .detectors
            .iter()
            .map(|d| self.inner.detector_sets[d.set].name.clone())
            .collect()
    }

    fn patches_dict<'py>(
        &self,
        py: Python<'py>,
        b: Option<&[Stokes]>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.inner;
        let d = PyDict::new(py);
        d.set_item(
            "centroid",
            vec3_array(py, s.patches.iter().map(|p| p.centroid.to_array())),
        )?;
        d.set_item(
            "normal",
            vec3_array(py, s.patches.iter().map(|p| p.normal.to_array())),
        )?;
        d.set_item(
            "area",
            Array1::from_iter(s.patches.iter().map(|p| p.area)).into_pyarray(py),
        )?;
        d.set_item(
            "surface",
            PyList::new(
                py,
                s.patches
                    .iter()
                    .map(|p| s.surfaces[p.surface].name.as_str()),
            )?,
        )?;
        d.set_item(
            "part",
            PyList::new(py, s.patches.iter().map(|p| s.parts[p.part].name.as_str()))?,
        )?;
        if let Some(b) = b {
            d.set_item("B", stokes_array(py, b))?;
        }
        Ok(d)
    }

    fn result(
        &self,
        py: Python<'_>,
        method: &str,
        e: &[Stokes],
        se: Option<&[Stokes]>,
        b: Option<&[Stokes]>,
        summary: Py<PyAny>,
    ) -> PyResult<SolveResult> {
        let se = se.map(|v| stokes_array(py, v).into_any().unbind());
        Ok(SolveResult {
            method: method.to_string(),
            stokes: stokes_array(py, e).into_any().unbind(),
            err: se.as_ref().map(|a| a.clone_ref(py)),
            se,
            positions: self.positions(py).into_any().unbind(),
            names: self.names(),
            patches: self.patches_dict(py, b)?.into_any().unbind(),
            summary,
        })
    }
}

#[pymethods]
impl Scene {
    /// Reads and validates a scene file.
    ///
    /// `set` overrides values of the file before validation, like the command line's
    /// `--set`: a dict `{"materials.wall.fresnel_fraction": 0.3}` or a list of
    /// `"PATH=VALUE"` strings. Raises `SceneError` (message `file:line:col: ...`).
    #[staticmethod]
    #[pyo3(signature = (path, set=None))]
    fn load(py: Python<'_>, path: PathBuf, set: Option<&Bound<'_, PyAny>>) -> PyResult<Scene> {
        let overrides = overrides_of(py, set)?;
        let inner = py
            .detach(|| CoreScene::load(&path, &overrides))
            .map_err(|e| to_py(py, e))?;
        Ok(Scene { inner, overrides })
    }

    /// Parses a scene from TOML text; `path` names it in messages and anchors relative
    /// paths (meshes). `set` as in `Scene.load`.
    #[staticmethod]
    #[pyo3(signature = (text, path=PathBuf::from("<string>"), set=None))]
    fn from_str(
        py: Python<'_>,
        text: &str,
        path: PathBuf,
        set: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Scene> {
        let overrides = overrides_of(py, set)?;
        let inner = py
            .detach(|| CoreScene::from_str(text, &path, &overrides))
            .map_err(|e| to_py(py, e))?;
        Ok(Scene { inner, overrides })
    }

    /// Builds a scene from a dict of the same structure as the TOML file (tables are
    /// dicts, arrays of tables such as `surfaces` are lists of dicts). It is written as
    /// TOML and parsed, so errors point at that text (`toml_text(d)` shows it).
    #[staticmethod]
    #[pyo3(signature = (d, path=PathBuf::from("<dict>"), set=None))]
    fn from_dict(
        py: Python<'_>,
        d: &Bound<'_, PyAny>,
        path: PathBuf,
        set: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Scene> {
        let text = toml_text(py, d)?;
        Scene::from_str(py, &text, path, set)
    }

    /// A short human-readable summary (what `polarad check` prints).
    fn summary(&self) -> String {
        self.inner.summary()
    }

    /// The file the scene came from (or the name given to `from_str` / `from_dict`).
    #[getter]
    fn source(&self) -> String {
        self.inner.source.display().to_string()
    }

    /// The `PATH=VALUE` overrides applied to the file.
    #[getter]
    fn overrides(&self) -> Vec<String> {
        self.overrides.clone()
    }

    /// Detector positions, an (n, 3) float64 array, in file order.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vec3_array(
            py,
            self.inner.detectors.iter().map(|d| d.position.to_array()),
        )
    }

    /// Detector normals, an (n, 3) float64 array.
    #[getter]
    fn normals<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vec3_array(py, self.inner.detectors.iter().map(|d| d.normal.to_array()))
    }

    /// The detector set's name of every detector (a list of n str).
    #[getter(names)]
    fn names_py(&self) -> Vec<String> {
        self.names()
    }

    /// The detector sets: {name: (start, stop)}, the slice of the detectors in each.
    #[getter]
    fn detector_sets<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for s in &self.inner.detector_sets {
            d.set_item(&s.name, (s.range.start, s.range.end))?;
        }
        Ok(d)
    }

    /// The patches as a dict of arrays: centroid (p, 3), normal (p, 3), area (p,),
    /// and the names of their surface and part (lists).
    #[getter]
    fn patches<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.patches_dict(py, None)
    }

    fn __len__(&self) -> usize {
        self.inner.detectors.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "<polarad.Scene {} : {} patches, {} detectors>",
            self.inner.source.display(),
            self.inner.patches.len(),
            self.inner.detectors.len()
        )
    }

    /// The deterministic solve (`polarad solve`). `method="auto"` (the default) takes
    /// dense where no part of the scene hides another and hierarchical otherwise, as the
    /// command line does (hierarchical when `eps` or `target_err` is given, dense with
    /// `solver="lu"`). `method="dense"`: assemble the dense patch system, solve it with
    /// `solver` ("lu", "jacobi", "gauss-seidel", "bicgstab", "gmres", ...; default
    /// "gauss-seidel") to relative residual `tol`, gather the detectors.
    /// `method="hierarchical"`: the hierarchical solve refined to `eps` (default 1e-4;
    /// `solver` default "jacobi", "lu" refused), as `polarad solve --method
    /// hierarchical`; with `target_err=R` refined level by level until every detector's
    /// error columns are at most R × its I (`max_seconds`: start no level predicted to end
    /// past it), as `polarad solve --target-err`: the summary's "error_target" says what
    /// was reached. `err` holds the I_err..V_err columns (for both methods),
    /// `patches["B"]` the per-patch means of the leaves. `scalar`: intensity-only
    /// transport. `progress(phase, done, total, status)` is called a few times a second.
    /// Releases the GIL; Ctrl-C raises KeyboardInterrupt.
    #[pyo3(signature = (method="auto", solver=None, tol=1e-10, scalar=false, eps=None, target_err=None, max_seconds=None, progress=None))]
    #[allow(clippy::too_many_arguments)]
    fn solve(
        &self,
        py: Python<'_>,
        method: &str,
        solver: Option<&str>,
        tol: f64,
        scalar: bool,
        eps: Option<f64>,
        target_err: Option<f64>,
        max_seconds: Option<f64>,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<SolveResult> {
        let given = parse_method(py, method)?;
        let (method, _) = Method::choose(
            given,
            eps.is_some() || target_err.is_some(),
            solver == Some("lu"),
            &self.inner,
        );
        let kind = match solver {
            Some(s) => SolverKind::parse(s).map_err(|e| to_py(py, e))?,
            None => method.default_solver(),
        };
        method.check_solver(kind).map_err(|e| to_py(py, e))?;
        check_tol(py, tol)?;
        if eps.is_some() && method != Method::Hierarchical {
            return Err(input(
                py,
                "eps applies only to method='hierarchical'".into(),
            ));
        }
        let target = match target_err {
            Some(r) => {
                if method != Method::Hierarchical {
                    return Err(input(
                        py,
                        "target_err refines a hierarchical solve (method='hierarchical'); a dense solve's accuracy is set by the mesh".into(),
                    ));
                }
                Some(
                    hierarchy::ErrorTarget::new(r)
                        .and_then(|t| t.with_max_seconds(max_seconds))
                        .map_err(|e| to_py(py, e))?,
                )
            }
            None => {
                if max_seconds.is_some() {
                    return Err(input(
                        py,
                        "max_seconds limits a target_err solve; give target_err with it".into(),
                    ));
                }
                None
            }
        };
        let polarization = Polarization::from_scalar_flag(scalar);
        let opts = radiosity::Options {
            solver: kind,
            tol,
            polarization,
            ..Default::default()
        };
        let scene = &self.inner;
        if method == Method::Hierarchical {
            let eps = eps.unwrap_or(HierOptions::default().eps);
            if !(eps.is_finite() && eps > 0.0 && eps < 0.25) {
                return Err(input(
                    py,
                    format!("eps must lie in (0, 0.25) (the error columns also solve at 4 × eps), got {eps}"),
                ));
            }
            let h = HierOptions {
                eps,
                ..Default::default()
            };
            let t0 = Instant::now();
            let (fine, err, coarse, record) = match target {
                None => {
                    let (fine, err, coarse) = run_long(py, progress.as_ref(), |p| {
                        hierarchy::solve_with_error(scene, &opts, &h, p)
                    })?;
                    (fine, err, coarse, None)
                }
                Some(t) => {
                    let r = run_long(py, progress.as_ref(), |p| {
                        hierarchy::solve_to_target(scene, &opts, &h, t, p)
                    })?;
                    let record = ErrorTargetRecord::new(&r);
                    (r.fine, r.err, r.coarse, Some(record))
                }
            };
            let mut summary = SolveSummary::hierarchical(
                scene,
                &self.overrides,
                &opts,
                fine.eps,
                &fine,
                &coarse,
                t0.elapsed().as_secs_f64(),
            );
            summary.error_target = record;
            let summary = to_json_py(py, &summary)?;
            let mut r = self.result(
                py,
                "hierarchical",
                &fine.detectors,
                None,
                Some(&fine.patch_radiosity),
                summary,
            )?;
            r.err = Some(stokes_array(py, &err).into_any().unbind());
            return Ok(r);
        }
        // The error columns from a second solve at half the divisions (docs/model.md
        // eq. 73), as the command line's `polarad solve` writes them.
        let (sol, err, coarse) = run_long(py, progress.as_ref(), |p| {
            radiosity::solve_with_error(scene, &opts, p)
        })?;
        let summary = SolveSummary::dense_with_error(scene, &self.overrides, &opts, &sol, &coarse);
        let summary = to_json_py(py, &summary)?;
        let mut r = self.result(
            py,
            "dense",
            &sol.detectors,
            None,
            Some(&sol.radiosity),
            summary,
        )?;
        r.err = Some(stokes_array(py, &err).into_any().unbind());
        Ok(r)
    }

    /// Monte Carlo local estimates (`polarad mc`): `walks` random walks from seed
    /// `seed` (the same seed and walks give the same numbers on any number of
    /// `threads`, and the same as the command line); `mode` "continuous" or "patches";
    /// `estimator` "forward", "adjoint" or "combined". The result has standard errors
    /// `se` (also as `err`). Releases the GIL; Ctrl-C raises KeyboardInterrupt.
    #[pyo3(signature = (walks=1_000_000, seed=1, threads=None, mode="continuous", estimator="forward", scalar=false, progress=None))]
    #[allow(clippy::too_many_arguments)]
    fn mc(
        &self,
        py: Python<'_>,
        walks: u64,
        seed: u64,
        threads: Option<usize>,
        mode: &str,
        estimator: &str,
        scalar: bool,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<SolveResult> {
        if walks == 1 {
            // As `polarad mc --walks 1` refuses it: one walk has no standard error (se
            // would be inf).
            return Err(input(
                py,
                "walks=1: standard errors need at least 2 walks".into(),
            ));
        }
        let opts = mc_options(py, walks, seed, threads, mode, estimator, scalar)?;
        let scene = &self.inner;
        let r = run_long(py, progress.as_ref(), |p| mc::run_with(scene, &opts, p))?;
        let summary = McSummary::new(
            scene,
            &self.overrides,
            mode,
            opts.estimator,
            opts.polarization,
            seed,
            &r,
        );
        let summary = to_json_py(py, &summary)?;
        self.result(py, "mc", &r.irradiance, Some(&r.std_error), None, summary)
    }
}

/// The TOML text `Scene.from_dict(d)` parses.
#[pyfunction]
fn toml_text(py: Python<'_>, d: &Bound<'_, PyAny>) -> PyResult<String> {
    let json: String = py
        .import("json")?
        .call_method1("dumps", (d,))
        .map_err(|e| input(py, format!("the scene dict cannot be written as TOML: {e}")))?
        .extract()?;
    let value: serde_json::Value = serde_json::from_str(&json)
        .map_err(|e| input(py, format!("the scene dict cannot be read: {e}")))?;
    if !value.is_object() {
        return Err(input(py, "the scene must be a dict".into()));
    }
    toml::to_string(&value)
        .map_err(|e| input(py, format!("the scene dict cannot be written as TOML: {e}")))
}

// ---------------------------------------------------------------------------------------
// Result
// ---------------------------------------------------------------------------------------

/// The detectors' Stokes irradiance of a solve or a Monte Carlo run.
#[pyclass(module = "polarad._polarad", name = "Result", frozen, get_all)]
struct SolveResult {
    /// "dense", "hierarchical" or "mc".
    method: String,
    /// (n, 4) float64: I, Q, U, V at each detector, in its incidence frames.
    stokes: Py<PyAny>,
    /// (n, 4) float64 standard errors (Monte Carlo), or None.
    se: Option<Py<PyAny>>,
    /// The error estimate: `se` for Monte Carlo, the I_err..V_err columns for the
    /// deterministic solves (hierarchical: eq. 68, dense: eq. 73 of docs/model.md).
    err: Option<Py<PyAny>>,
    /// (n, 3) float64 detector positions.
    positions: Py<PyAny>,
    /// The detector set's name of each detector.
    names: Vec<String>,
    /// Dict of patch arrays: centroid, normal, area, surface, part, and B (p, 4),
    /// the Stokes radiosity (deterministic solves only).
    patches: Py<PyAny>,
    /// The run's record, as the command line's summary.json.
    summary: Py<PyAny>,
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

// ---------------------------------------------------------------------------------------
// Mueller matrices and sweeps
// ---------------------------------------------------------------------------------------

/// The Fresnel Mueller matrix M_F(cos; n + ik) at each cosine, or with
/// `fresnel_fraction` and `lambert` the material matrix a·M_F + (1 − a)·ρ_d·E11:
/// an (m, 4, 4) float64 array. (`polarad.mueller` is the friendlier wrapper.)
#[pyfunction]
#[pyo3(signature = (n, k, cos, fresnel_fraction=None, lambert=None))]
fn mueller_nk<'py>(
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

/// A parameter sweep (`polarad sweep`): the scene at `path` with `set` (base overrides)
/// and `sweep` = "PATH=START:STOP:STEP"; at every value a deterministic solve
/// (`method="dense"`) or a Monte Carlo run (`method="mc"`), for each transport in
/// `transport` ("polarized", "scalar" or "both"). Returns a dict: `value` (m,),
/// `transport` (list of m str), `stokes` (m, n, 4), `se` (m, n, 4) or None, `B`
/// (m, p, 4) or None, `positions` (n, 3), `names`.
#[pyfunction]
#[pyo3(signature = (path, sweep, set=None, method="dense", transport="polarized", solver="gauss-seidel", tol=1e-10, walks=100_000, seed=1, threads=None, mode="continuous", estimator="forward", progress=None))]
#[allow(clippy::too_many_arguments)]
fn sweep<'py>(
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

// ---------------------------------------------------------------------------------------
// Compare
// ---------------------------------------------------------------------------------------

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
fn compare_results<'py>(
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
    m.add_class::<Scene>()?;
    m.add_class::<SolveResult>()?;
    m.add_function(wrap_pyfunction!(mueller_nk, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(compare_results, m)?)?;
    m.add_function(wrap_pyfunction!(toml_text, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
