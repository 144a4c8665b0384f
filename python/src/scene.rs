//! `Scene`: a validated scene, its geometry, and its solve and Monte Carlo runs.

use crate::convert::{
    check_tol, mc_options, overrides_of, parse_method, stokes_array, to_json_py, vec3_array,
};
use crate::errors::{input, to_py};
use crate::progress::run_long;
use crate::result::SolveResult;
use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray2};
use polarad::mc;
use polarad::optics::stokes::Stokes;
use polarad::optics::Polarization;
use polarad::radiosity::hierarchy::{self, HierOptions};
use polarad::radiosity::{self, method::Method, solvers::SolverKind};
use polarad::report::records::{ErrorTargetRecord, McSummary, SolveSummary};
use polarad::scene::Scene as CoreScene;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;
use std::time::Instant;

/// A validated scene (see docs/reference/scene-format.md). Build one with `Scene.load`,
/// `Scene.from_str` or `Scene.from_dict`.
#[pyclass(module = "polarad._polarad", frozen)]
pub(crate) struct Scene {
    pub(crate) inner: CoreScene,
    pub(crate) overrides: Vec<String>,
}

impl Scene {
    pub(crate) fn names(&self) -> Vec<String> {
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
    pub(crate) fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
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
pub(crate) fn toml_text(py: Python<'_>, d: &Bound<'_, PyAny>) -> PyResult<String> {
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
