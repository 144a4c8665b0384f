//! `polarad export`: writes the assembled system for other solvers: A.mtx, b.mtx, x.mtx
//! (MatrixMarket) and system.json. The library part is `polarad::radiosity::export`.

use super::{check_out_dir, check_tol, default_out, progress::TerminalProgress, SceneArgs};
use clap::Args;
use polarad::error::{Error, Result};
use polarad::optics::Polarization;
use polarad::radiosity::export::{self, SystemInfo};
use polarad::radiosity::solvers::{self, SolverKind, SolverOptions};
use polarad::radiosity::{self, assembly::Accuracy};
use polarad::report::output;
use polarad::report::records::{scene_fingerprint, to_json, FORMAT_VERSION};
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Args)]
pub struct ExportArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// File format: mtx (MatrixMarket coordinate, real general) is the only one.
    #[arg(long, default_value = "mtx")]
    pub format: String,
    /// Polarization-blind transport: only ρ11 (the Q, U, V rows become identity rows).
    #[arg(long)]
    pub scalar: bool,
    /// How A is built: dense. (`solve --method hierarchical` exists; exporting its
    /// leaf-level operator is not implemented.)
    #[arg(long, default_value = "dense")]
    pub method: String,
    /// The solver that computes x.mtx.
    #[arg(long, default_value = "lu")]
    pub solver: String,
    /// Relative residual for an iterative --solver.
    #[arg(long, default_value_t = 1e-12)]
    pub tol: f64,
    /// Output directory (default: results/<scene file stem>-export).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(a: &ExportArgs, quiet: bool) -> Result<()> {
    if a.format != "mtx" {
        return Err(Error::input(format!(
            "--format {}: only mtx (MatrixMarket) is supported",
            a.format
        )));
    }
    match a.method.as_str() {
        "dense" => {}
        "hierarchical" => {
            return Err(Error::input(
                "--method hierarchical: exporting the hierarchical operator is not implemented \
                 (solve with it through `polarad solve --method hierarchical`); use --method dense",
            ))
        }
        m => {
            return Err(Error::input(format!(
                "--method {m}: choose dense (exporting hierarchical is not implemented)"
            )))
        }
    }
    let solver = SolverKind::parse(&a.solver)?;
    check_tol(a.tol)?;
    let scene = a.scene.load()?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out(&a.scene.scene, "-export"));
    check_out_dir(&out)?;
    let polarization = Polarization::from_scalar_flag(a.scalar);
    let opts = radiosity::Options {
        solver,
        tol: a.tol,
        polarization,
        ..Default::default()
    };
    radiosity::check_memory(&scene, &opts)?;
    let progress = TerminalProgress::new(quiet);
    let system = radiosity::assemble_with(
        &scene,
        &scene.materials,
        polarization,
        &Accuracy::default(),
        &progress,
    );
    let op = system.operator();
    let report = solvers::solve_with_options(
        op,
        system.rhs(),
        solver,
        a.tol,
        &SolverOptions::default(),
        &progress,
    )?;
    let exported = export::dense_to_coo(op)?;
    let rho = export::spectral_radius(op, 2000);
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    export::save_mtx(&exported.a, &out.join("A.mtx"))?;
    export::save_mtx(&export::vector_to_coo(system.rhs()), &out.join("b.mtx"))?;
    export::save_mtx(&export::vector_to_coo(&report.x), &out.join("x.mtx"))?;
    let n = system.unknowns();
    let files = BTreeMap::from([
        (
            "A.mtx".to_string(),
            "A = I - K, MatrixMarket coordinate real general, 1-based, exact zeros dropped"
                .to_string(),
        ),
        (
            "b.mtx".to_string(),
            "right-hand side B_e + B_lum, n x 1 MatrixMarket coordinate, every entry written"
                .to_string(),
        ),
        (
            "x.mtx".to_string(),
            "solution B (Stokes radiosity), n x 1 MatrixMarket coordinate, every entry written"
                .to_string(),
        ),
    ]);
    let info = SystemInfo {
        format_version: FORMAT_VERSION,
        scene: scene.source.display().to_string(),
        overrides: a.scene.set.clone(),
        scene_fingerprint: scene_fingerprint(&scene),
        mode: if a.scalar { "scalar" } else { "polarized" }.to_string(),
        method: "dense".to_string(),
        n,
        patches: system.patches(),
        nnz: exported.a.nnz(),
        dropped_zeros: exported.dropped_zeros,
        unknown_order: export::UNKNOWN_ORDER.to_string(),
        components: ["I", "Q", "U", "V"].map(String::from),
        block_structure: export::block_structure(system.patches()),
        patch_areas: scene.patches.iter().map(|p| p.area).collect(),
        patch_parts: scene.patches.iter().map(|p| p.part).collect(),
        neumann_bound: 1.0 / (1.0 - rho.estimate),
        spectral_radius_k: rho.clone(),
        solver: solver.name().to_string(),
        solver_tol: a.tol,
        solver_iterations: report.iterations,
        solver_residual: report.residual,
        files,
    };
    output::write_atomic(&out.join("system.json"), &to_json(&info)?)?;
    println!(
        "{} patches, n = {n} unknowns (4 per patch: I, Q, U, V), A = I - K: {} non-zeros written, {} exact zeros dropped ({:.1}% of {})",
        system.patches(),
        exported.a.nnz(),
        exported.dropped_zeros,
        100.0 * exported.dropped_zeros as f64 / (n * n) as f64,
        n * n
    );
    println!(
        "spectral radius of K ≈ {:.6} (power iteration, {} steps{}), 1/(1 - ρ) = {:.2}",
        rho.estimate,
        rho.iterations,
        if rho.converged { "" } else { ", not converged" },
        info.neumann_bound
    );
    println!(
        "x by {}: {} iterations, relative residual {:.2e}",
        solver.name(),
        report.iterations,
        report.residual
    );
    println!(
        "wrote {}/{{A.mtx, b.mtx, x.mtx, system.json}}",
        out.display()
    );
    Ok(())
}
