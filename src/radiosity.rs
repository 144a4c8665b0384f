//! The deterministic solver (MODEL.md §6): assemble (I − K) B = B_e + B_lum, solve it,
//! and gather the detectors' Stokes irradiance E(r_d) = E_lum(r_d) + Σ_j G_dj B_j.

use crate::assembly::{
    point_from_source, region_from_source, Accuracy, Receiver, Response, Source,
};
use crate::error::{Error, Result};
use crate::scene::Scene;
use crate::solvers::{SolveReport, SolverKind, System};
use crate::stokes::Stokes;
use crate::transport::SurfacePoint;
use rayon::prelude::*;
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct Options {
    pub solver: SolverKind,
    /// Relative residual at which iterative solvers stop.
    pub tol: f64,
    /// Polarization-blind transport (ρ11 only).
    pub scalar: bool,
    pub accuracy: Accuracy,
    /// Largest number of bytes the dense system may take (None: 80% of available memory).
    pub memory_limit: Option<u64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            solver: SolverKind::GaussSeidel,
            tol: 1e-10,
            scalar: false,
            accuracy: Accuracy::default(),
            memory_limit: None,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Solution {
    /// Stokes radiosity B_i of each patch (in its exit frames).
    pub radiosity: Vec<Stokes>,
    /// Stokes irradiance E at each detector (in its incidence frames).
    pub detectors: Vec<Stokes>,
    pub report: SolveReport,
    pub assembly_seconds: f64,
    pub gather_seconds: f64,
    /// Bytes of the dense matrices the solve held at once.
    pub matrix_bytes: u64,
}

/// Bytes the chosen solver holds: the matrix, plus a copy for LU and Gauss–Seidel.
pub fn memory_needed(n_patches: usize, solver: SolverKind) -> u64 {
    let n = 4 * n_patches as u64;
    let copies = match solver {
        SolverKind::Lu | SolverKind::GaussSeidel => 2,
        _ => 1,
    };
    copies * n * n * 8
}

/// MemAvailable from /proc/meminfo, in bytes.
pub fn available_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn gib(b: u64) -> f64 {
    b as f64 / (1u64 << 30) as f64
}

/// Refuses, before any allocation, a dense system that would not fit.
pub fn check_memory(scene: &Scene, opts: &Options) -> Result<u64> {
    let need = memory_needed(scene.patches.len(), opts.solver);
    let limit = opts
        .memory_limit
        .or_else(|| available_memory().map(|a| a / 10 * 8))
        .unwrap_or(u64::MAX);
    if need > limit {
        return Err(Error::failure(format!(
            "the dense system of {} patches ({} unknowns) needs {:.2} GiB with solver {}, more than the {:.2} GiB allowed; \
             cut the surfaces more coarsely (divisions / patch_size), choose --solver jacobi or bicgstab (one copy of the matrix), \
             or use `polarad mc`",
            scene.patches.len(),
            4 * scene.patches.len(),
            gib(need),
            opts.solver.name(),
            gib(limit)
        )));
    }
    Ok(need)
}

/// The system (I − K) B = B_e + B_lum, A column-major.
pub fn assemble(scene: &Scene, scalar: bool, acc: &Accuracy) -> System {
    let np = scene.patches.len();
    let n = 4 * np;
    let geom = &scene.geometry;
    let parts_on: Vec<[usize; 1]> = scene.patches.iter().map(|p| [p.part]).collect();
    let mut a = vec![0.0; n * n];
    // Column block j holds K_ij for every receiver i: the light leaving patch j.
    a.par_chunks_mut(4 * n).enumerate().for_each(|(j, cols)| {
        let pj = &scene.patches[j];
        let src = Source {
            region: pj.region,
            normal: pj.normal,
            tangent: pj.tangent,
            on: &parts_on[j],
        };
        for (i, pi) in scene.patches.iter().enumerate() {
            if pi.part == pj.part {
                continue; // coplanar: k = 0
            }
            let recv = Receiver {
                region: pi.region,
                normal: pi.normal,
                tangent: pi.tangent,
                on: &parts_on[i],
                material: &scene.materials[pi.material],
            };
            let check = !geom.parts_clear(pi.part, pj.part);
            let k = region_from_source(&recv, scalar, &src, geom, check, acc);
            for c in 0..4 {
                for r in 0..4 {
                    cols[c * n + 4 * i + r] = -k[(r, c)];
                }
            }
        }
        for c in 0..4 {
            cols[c * n + 4 * j + c] += 1.0;
        }
    });
    let b = source_term(scene, scalar, acc);
    System { n, a, b }
}

/// B_e + B_lum per patch, flattened.
pub fn source_term(scene: &Scene, scalar: bool, acc: &Accuracy) -> Vec<f64> {
    let geom = &scene.geometry;
    let lum_clear: Vec<Vec<bool>> = scene
        .luminaires
        .iter()
        .map(|l| {
            (0..scene.parts.len())
                .map(|b| geom.set_part_clear(&l.region, l.normal, &l.on_parts, b))
                .collect()
        })
        .collect();
    let per_patch: Vec<Stokes> = scene
        .patches
        .par_iter()
        .map(|p| {
            let mat = &scene.materials[p.material];
            let mut b = if scalar {
                Stokes::new(mat.exitance[0], 0.0, 0.0, 0.0)
            } else {
                mat.exitance
            };
            let on = [p.part];
            let recv = Receiver {
                region: p.region,
                normal: p.normal,
                tangent: p.tangent,
                on: &on,
                material: mat,
            };
            for (li, l) in scene.luminaires.iter().enumerate() {
                let src = Source {
                    region: l.region,
                    normal: l.normal,
                    tangent: l.tangent,
                    on: &l.on_parts,
                };
                let k = region_from_source(&recv, scalar, &src, geom, !lum_clear[li][p.part], acc);
                b += k * l.exitance();
            }
            b
        })
        .collect();
    per_patch.iter().flat_map(|s| s.iter().copied()).collect()
}

/// E at every detector: E_lum(r_d) + Σ_j G_dj B_j.
pub fn gather(scene: &Scene, radiosity: &[Stokes], scalar: bool, acc: &Accuracy) -> Vec<Stokes> {
    let geom = &scene.geometry;
    scene
        .detectors
        .par_iter()
        .map(|d| {
            let recv = SurfacePoint {
                position: d.position,
                normal: d.normal,
                tangent: d.tangent,
                on: &d.on_parts,
            };
            let clear: Vec<bool> = (0..scene.parts.len())
                .map(|b| geom.point_part_clear(d.position, d.normal, &d.on_parts, b))
                .collect();
            let mut e = Stokes::zeros();
            for l in &scene.luminaires {
                let src = Source {
                    region: l.region,
                    normal: l.normal,
                    tangent: l.tangent,
                    on: &l.on_parts,
                };
                let check = !luminaire_clear_of_point(scene, l, d);
                let g =
                    point_from_source(&recv, Response::Detector, scalar, &src, geom, check, acc);
                e += g * l.exitance();
            }
            for (j, p) in scene.patches.iter().enumerate() {
                let b = radiosity[j];
                if b == Stokes::zeros() || d.on_parts.contains(&p.part) {
                    continue;
                }
                let on = [p.part];
                let src = Source {
                    region: p.region,
                    normal: p.normal,
                    tangent: p.tangent,
                    on: &on,
                };
                let g = point_from_source(
                    &recv,
                    Response::Detector,
                    scalar,
                    &src,
                    geom,
                    !clear[p.part],
                    acc,
                );
                e += g * b;
            }
            e
        })
        .collect()
}

/// Whether no part blocks the segments from a detector to a luminaire: every part is
/// either one the ends lie on, or has both ends on one side of its plane.
fn luminaire_clear_of_point(
    scene: &Scene,
    l: &crate::scene::Luminaire,
    d: &crate::scene::Detector,
) -> bool {
    let point = crate::shapes::Region::Triangle {
        v0: d.position,
        e1: glam::DVec3::ZERO,
        e2: glam::DVec3::ZERO,
    };
    scene.parts.iter().enumerate().all(|(c, part)| {
        if d.on_parts.contains(&c) || l.on_parts.contains(&c) {
            return true;
        }
        let o = part.region.anchor();
        let (a0, a1) = point.plane_extent(o, part.normal);
        let (b0, b1) = l.region.plane_extent(o, part.normal);
        let eps = 1e-9 * part.region.diameter();
        a0.min(b0) >= -eps || a1.max(b1) <= eps
    })
}

/// Assemble, solve and gather.
pub fn solve(scene: &Scene, opts: &Options) -> Result<Solution> {
    let matrix_bytes = check_memory(scene, opts)?;
    let t0 = Instant::now();
    let system = assemble(scene, opts.scalar, &opts.accuracy);
    let assembly_seconds = t0.elapsed().as_secs_f64();
    let report = system.solve(opts.solver, opts.tol)?;
    drop(system);
    let radiosity: Vec<Stokes> = report
        .x
        .chunks_exact(4)
        .map(Stokes::from_column_slice)
        .collect();
    let t1 = Instant::now();
    let detectors = gather(scene, &radiosity, opts.scalar, &opts.accuracy);
    let gather_seconds = t1.elapsed().as_secs_f64();
    Ok(Solution {
        radiosity,
        detectors,
        report,
        assembly_seconds,
        gather_seconds,
        matrix_bytes,
    })
}
