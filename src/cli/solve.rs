//! `polarad solve`: the deterministic solve; writes detectors.csv, patches.csv and
//! summary.json.

use super::{check_out_dir, check_tol, default_out, progress::TerminalProgress, SceneArgs};
use clap::Args;
use polarad::error::Result;
use polarad::optics::Polarization;
use polarad::radiosity::{self, solvers::SolverKind};
use polarad::report::output;
use polarad::report::records::{
    detector_set_stats, scene_fingerprint, to_json, SolveSummary, FORMAT_VERSION,
};
use std::path::PathBuf;

#[derive(Args)]
pub struct SolveArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output directory (default: results/<scene file stem>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Linear solver: lu (dense LU), jacobi (Neumann series), gauss-seidel (block), bicgstab (Krylov).
    #[arg(long, default_value = "gauss-seidel")]
    pub solver: String,
    /// Relative residual ‖b − A x‖/‖b‖ at which iterative solvers stop.
    #[arg(long, default_value_t = 1e-10)]
    pub tol: f64,
    /// Polarization-blind transport: only ρ11 (Q = U = V = 0).
    #[arg(long)]
    pub scalar: bool,
}

pub fn run(a: &SolveArgs, quiet: bool) -> Result<()> {
    let solver = SolverKind::parse(&a.solver)?;
    check_tol(a.tol)?;
    let scene = a.scene.load()?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out(&a.scene.scene, ""));
    check_out_dir(&out)?;
    // Taken before any work: a second run into the same --out fails at once.
    let set = output::OutputSet::begin(&out)?;
    let polarization = Polarization::from_scalar_flag(a.scalar);
    let opts = radiosity::Options {
        solver,
        tol: a.tol,
        polarization,
        ..Default::default()
    };
    let sol = radiosity::solve_with(&scene, &opts, &TerminalProgress::new(quiet))?;
    let summary = SolveSummary {
        format_version: FORMAT_VERSION,
        scene_fingerprint: scene_fingerprint(&scene),
        scene: scene.source.display().to_string(),
        overrides: a.scene.set.clone(),
        mode: polarization,
        surfaces: scene.surfaces.len(),
        patches: scene.patches.len(),
        unknowns: 4 * scene.patches.len(),
        detectors: scene.detectors.len(),
        solver: solver.name().to_string(),
        tol: a.tol,
        iterations: sol.report.iterations,
        residual: sol.report.residual,
        assembly_seconds: sol.assembly_seconds,
        solve_seconds: sol.report.seconds,
        gather_seconds: sol.gather_seconds,
        matrix_bytes: sol.matrix_bytes,
        peak_memory_bytes: output::peak_memory_bytes(),
        detector_sets: detector_set_stats(&scene, &sol.detectors),
    };
    set.write(
        "detectors.csv",
        &output::detectors_csv(&scene, &sol.detectors, None)?,
    )?;
    set.write("patches.csv", &output::patches_csv(&scene, &sol.radiosity)?)?;
    set.write("summary.json", &to_json(&summary)?)?;
    println!(
        "{} patches ({} unknowns), solver {}: {} iterations, residual {:.2e}; assembly {:.2} s, solve {:.2} s, gather {:.2} s",
        scene.patches.len(),
        4 * scene.patches.len(),
        solver.name(),
        sol.report.iterations,
        sol.report.residual,
        sol.assembly_seconds,
        sol.report.seconds,
        sol.gather_seconds
    );
    print!(
        "{}",
        output::detector_table(&scene, &sol.detectors, None, 24)
    );
    for (name, s) in &summary.detector_sets {
        println!(
            "{name}: Emin {:.6} Eavg {:.6} Emax {:.6} uniformity {:.4}",
            s.e_min, s.e_avg, s.e_max, s.uniformity
        );
    }
    set.commit()?;
    println!(
        "wrote {}/{{detectors.csv, patches.csv, summary.json}}",
        out.display()
    );
    Ok(())
}
