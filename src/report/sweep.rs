//! Parameter sweeps: one scene value stepped from START to STOP, the solver run at each.
//!
//! Deterministic sweeps over materials' `lambert` and `fresnel_fraction` reuse one
//! [`Basis`] (the system is linear in them), so a sweep costs two assemblies instead of
//! one per value; anything else is re-assembled at each value.

use crate::error::{Error, Result};
use crate::mc::{self, McOptions};
use crate::optics::stokes::Stokes;
use crate::optics::Polarization;
use crate::progress::{check_cancelled, Progress};
use crate::radiosity::{self, same_transport_geometry, Basis, Options};
use crate::report::output::{csv_bytes, num};
use crate::scene::Scene;
use std::path::Path;

/// `PATH=START:STOP:STEP`, the values START, START + STEP, … up to STOP inclusive.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSpec {
    pub path: String,
    pub values: Vec<f64>,
}

/// Largest number of values a sweep may take.
pub const MAX_VALUES: usize = 10_000;

impl SweepSpec {
    pub fn parse(s: &str) -> Result<SweepSpec> {
        let bad = |why: &str| {
            Error::input(format!("--set '{s}': {why}; expected PATH=START:STOP:STEP, e.g. materials.wall.fresnel_fraction=0:1:0.1"))
        };
        let (path, range) = s.split_once('=').ok_or_else(|| bad("no '='"))?;
        let parts: Vec<&str> = range.split(':').collect();
        if parts.len() != 3 {
            return Err(bad("the range needs three numbers separated by ':'"));
        }
        let nums: Vec<f64> = parts
            .iter()
            .map(|p| {
                p.trim()
                    .parse::<f64>()
                    .map_err(|_| bad(&format!("'{p}' is not a number")))
            })
            .collect::<Result<_>>()?;
        let (start, stop, step) = (nums[0], nums[1], nums[2]);
        if !(start.is_finite() && stop.is_finite() && step.is_finite()) {
            return Err(bad("the numbers must be finite"));
        }
        if step <= 0.0 || stop < start {
            return Err(bad("STEP must be > 0 and STOP >= START"));
        }
        // Count in floating point before converting: (STOP − START)/STEP may exceed any
        // integer (0:1:1e-20, 0:1e300:1).
        let count = ((stop - start) / step + 1e-9).floor() + 1.0;
        if !(count.is_finite() && count <= MAX_VALUES as f64) {
            return Err(bad(&format!(
                "that is {count:.3e} values, more than {MAX_VALUES}"
            )));
        }
        let n = count as usize;
        // Values are formed as start + k·step and rounded to 12 significant digits so that
        // 0.1·3 prints as 0.3.
        let values = (0..n)
            .map(|k| {
                let v = start + step * k as f64;
                format!("{v:.12e}").parse::<f64>().unwrap_or(v)
            })
            .collect();
        let path = path.trim();
        if path.is_empty() {
            return Err(bad("the path is empty"));
        }
        Ok(SweepSpec {
            path: path.to_string(),
            values,
        })
    }

    /// The override that sets the swept value.
    pub fn override_at(&self, v: f64) -> String {
        format!("{}={}", self.path, num(v))
    }
}

/// The result of one solve in a sweep.
#[derive(Clone, Debug)]
pub struct SweepPoint {
    pub value: f64,
    pub polarization: Polarization,
    /// "solve" or "mc".
    pub method: &'static str,
    pub irradiance: Vec<Stokes>,
    pub std_error: Option<Vec<Stokes>>,
    /// Patch radiosity (deterministic solves only).
    pub radiosity: Option<Vec<Stokes>>,
}

/// Loads the scene at one sweep value.
pub fn scene_at(path: &Path, base: &[String], spec: &SweepSpec, v: f64) -> Result<Scene> {
    let mut o = base.to_vec();
    o.push(spec.override_at(v));
    Scene::load(path, &o)
}

/// Deterministic solves at every value, for each transport in `polarizations`.
pub fn sweep_solve(
    path: &Path,
    base: &[String],
    spec: &SweepSpec,
    polarizations: &[Polarization],
    opts: &Options,
    progress: &dyn Progress,
) -> Result<Vec<SweepPoint>> {
    let first = scene_at(path, base, spec, spec.values[0])?;
    let np = first.patches.len();
    // The basis path holds two dense matrices beside the combined system; fall back to
    // plain solves when they do not fit.
    let use_basis = Basis::memory_needed(np, opts.solver) <= radiosity::memory_limit(opts)
        && spec.values.len() * polarizations.len() > 1;
    let basis = if use_basis {
        Some(Basis::assemble(&first, &opts.accuracy))
    } else {
        None
    };
    let mut out = Vec::new();
    progress.begin(
        "sweep",
        (spec.values.len() * polarizations.len()) as u64,
        "solves",
    );
    for &v in &spec.values {
        let scene = scene_at(path, base, spec, v)?;
        for &polarization in polarizations {
            check_cancelled(progress)?;
            let o = Options {
                polarization,
                ..opts.clone()
            };
            let sol = match &basis {
                Some(b) if same_transport_geometry(&first, &scene) => {
                    radiosity::solve_system(&scene, &b.system(&scene, polarization), &o)?
                }
                _ => radiosity::solve(&scene, &o)?,
            };
            out.push(SweepPoint {
                value: v,
                polarization,
                method: "solve",
                irradiance: sol.detectors,
                std_error: None,
                radiosity: Some(sol.radiosity),
            });
            progress.advance(1);
        }
    }
    progress.end();
    Ok(out)
}

/// Monte Carlo runs at every value, for each transport in `polarizations`, each with
/// `opts` (walks, seed, mode, threads); the points carry standard errors. Every value
/// uses the same seed, so neighbouring values are correlated (common random numbers:
/// differences between values are less noisy than the values themselves).
pub fn sweep_mc(
    path: &Path,
    base: &[String],
    spec: &SweepSpec,
    polarizations: &[Polarization],
    opts: &McOptions,
    progress: &dyn Progress,
) -> Result<Vec<SweepPoint>> {
    let mut out = Vec::new();
    let total = spec.values.len() as u64 * polarizations.len() as u64 * opts.walks;
    progress.begin("sweep mc", total, "walks");
    for &v in &spec.values {
        let scene = scene_at(path, base, spec, v)?;
        for &polarization in polarizations {
            check_cancelled(progress)?;
            let o = McOptions {
                polarization,
                ..opts.clone()
            };
            let r = mc::run(&scene, &o)?;
            out.push(SweepPoint {
                value: v,
                polarization,
                method: "mc",
                irradiance: r.irradiance,
                std_error: Some(r.std_error),
                radiosity: None,
            });
            progress.advance(opts.walks);
        }
    }
    progress.end();
    Ok(out)
}

/// sweep.csv (`value,mode,detector,name,x,y,z,I,Q,U,V` plus `_se` columns when any point
/// has standard errors); with `with_method`, a leading `method` column (paper.csv).
pub fn sweep_csv(scene: &Scene, points: &[SweepPoint], with_method: bool) -> Result<Vec<u8>> {
    let with_se = points.iter().any(|p| p.std_error.is_some());
    csv_bytes(
        &sweep_header(with_method, with_se),
        sweep_rows(scene, points, with_method, with_se).into_iter(),
    )
}

pub fn sweep_header(with_method: bool, with_se: bool) -> Vec<&'static str> {
    let mut header: Vec<&str> = Vec::new();
    if with_method {
        header.push("method");
    }
    header.extend([
        "value", "mode", "detector", "name", "x", "y", "z", "I", "Q", "U", "V",
    ]);
    if with_se {
        header.extend(["I_se", "Q_se", "U_se", "V_se"]);
    }
    header
}

/// The rows of sweep.csv for `points`, all solved on `scene`'s detectors.
pub fn sweep_rows(
    scene: &Scene,
    points: &[SweepPoint],
    with_method: bool,
    with_se: bool,
) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    for p in points {
        for (i, d) in scene.detectors.iter().enumerate() {
            let mut r = Vec::new();
            if with_method {
                r.push(p.method.to_string());
            }
            r.extend([
                num(p.value),
                p.polarization.name().to_string(),
                i.to_string(),
                scene.detector_sets[d.set].name.clone(),
                num(d.position.x),
                num(d.position.y),
                num(d.position.z),
            ]);
            r.extend(p.irradiance[i].iter().map(|x| num(*x)));
            if with_se {
                match &p.std_error {
                    Some(se) => r.extend(se[i].iter().map(|x| num(*x))),
                    None => r.extend(std::iter::repeat_n(String::new(), 4)),
                }
            }
            rows.push(r);
        }
    }
    rows
}

/// Series for sweep.svg: each detector of sets with at most 12 points, and the average of
/// larger sets, in each mode; error bars of 2 standard errors where known.
pub fn sweep_series(scene: &Scene, points: &[SweepPoint]) -> Vec<crate::report::plot::Series> {
    let mut series = Vec::new();
    let modes: Vec<Polarization> = Polarization::ALL
        .into_iter()
        .filter(|&m| points.iter().any(|p| p.polarization == m))
        .collect();
    for polarization in modes {
        let pts: Vec<&SweepPoint> = points
            .iter()
            .filter(|p| p.polarization == polarization)
            .collect();
        let suffix = if polarization.is_scalar() {
            " (scalar)"
        } else {
            ""
        };
        for set in &scene.detector_sets {
            let members: Vec<Vec<usize>> = if set.range.len() <= 12 {
                set.range.clone().map(|i| vec![i]).collect()
            } else {
                vec![set.range.clone().collect()]
            };
            for m in members {
                let label = if m.len() == 1 {
                    let d = &scene.detectors[m[0]];
                    format!(
                        "{} ({:.2}, {:.2}, {:.2}){suffix}",
                        set.name, d.position.x, d.position.y, d.position.z
                    )
                } else {
                    format!("{} average{suffix}", set.name)
                };
                let avg = |v: &[Stokes]| m.iter().map(|&i| v[i][0]).sum::<f64>() / m.len() as f64;
                let points_xy: Vec<(f64, f64)> =
                    pts.iter().map(|p| (p.value, avg(&p.irradiance))).collect();
                let err = if pts.iter().all(|p| p.std_error.is_some()) {
                    Some(
                        pts.iter()
                            .map(|p| {
                                let se = p.std_error.as_ref().unwrap();
                                2.0 * (m.iter().map(|&i| se[i][0] * se[i][0]).sum::<f64>()).sqrt()
                                    / m.len() as f64
                            })
                            .collect(),
                    )
                } else {
                    None
                };
                series.push(crate::report::plot::Series {
                    label,
                    points: points_xy,
                    err,
                    markers_only: false,
                });
            }
        }
    }
    series
}
