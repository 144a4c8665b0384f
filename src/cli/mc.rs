//! `polarad mc`: Monte Carlo local estimates; writes detectors.csv (with standard
//! errors) and summary.json (with the raw tallies).

use super::{
    check_out_dir, check_threads, check_walks, default_out, progress::TerminalProgress, SceneArgs,
};
use clap::Args;
use polarad::error::{Error, Result};
use polarad::mc::{self, Estimator, McOptions, Mode};
use polarad::optics::Polarization;
use polarad::report::output;
use polarad::report::records::{to_json, McSummary};
use std::path::PathBuf;

#[derive(Args)]
pub struct McArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Number of random walks.
    #[arg(long, default_value_t = 1_000_000)]
    pub walks: u64,
    /// Seed of the random streams: the same seed and walks give the same numbers on any
    /// number of threads.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// continuous: the exact equation; patches: move each collision to a uniform point of
    /// its patch, which estimates the deterministic patch system exactly.
    #[arg(long, default_value = "continuous")]
    pub mode: String,
    /// forward: walks from the sources with local estimates at every detector (cheap per
    /// detector, but its variance grows without bound as a detector nears a surface);
    /// adjoint: one walk from every detector carrying 4×4 importance (bounded weights:
    /// finite variance on a wall or in a corner; a walk costs one path per detector);
    /// combined: both, split by distance to the detector (MODEL.md eq. 42).
    #[arg(long, default_value = "forward")]
    pub estimator: String,
    /// Polarization-blind transport: only ρ11 (Q = U = V = 0).
    #[arg(long)]
    pub scalar: bool,
    /// Output directory (default: results/<scene file stem>-mc).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn parse_mode(s: &str) -> Result<Mode> {
    match s {
        "continuous" => Ok(Mode::Continuous),
        "patches" => Ok(Mode::Patches),
        other => Err(Error::input(format!(
            "--mode must be continuous or patches, got '{other}'"
        ))),
    }
}

pub fn parse_estimator(s: &str) -> Result<Estimator> {
    Estimator::parse(s).ok_or_else(|| {
        Error::input(format!(
            "--estimator must be forward, adjoint or combined, got '{s}'"
        ))
    })
}

pub fn run(a: &McArgs, quiet: bool) -> Result<()> {
    let mode = parse_mode(&a.mode)?;
    let estimator = parse_estimator(&a.estimator)?;
    check_walks(a.walks)?;
    let threads = check_threads(a.threads)?;
    let scene = a.scene.load()?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out(&a.scene.scene, "-mc"));
    check_out_dir(&out)?;
    let polarization = Polarization::from_scalar_flag(a.scalar);
    let opts = McOptions {
        walks: a.walks,
        seed: a.seed,
        mode,
        polarization,
        threads,
        estimator,
    };
    let r = mc::run_with(&scene, &opts, &TerminalProgress::new(quiet))?;
    let summary = McSummary::new(
        &scene,
        &a.scene.set,
        &a.mode,
        estimator,
        polarization,
        a.seed,
        &r,
    );
    output::write_atomic(
        &out.join("detectors.csv"),
        &output::detectors_csv(&scene, &r.irradiance, Some(&r.std_error))?,
    )?;
    output::write_atomic(&out.join("summary.json"), &to_json(&summary)?)?;
    println!(
        "{} walks, {} collisions, {} local estimates in {:.2} s ({:.3e} local estimates/s)",
        r.walks, r.collisions, r.local_estimates, r.seconds, summary.local_estimates_per_second
    );
    print!(
        "{}",
        output::detector_table(&scene, &r.irradiance, Some(&r.std_error), 24)
    );
    println!("wrote {}/{{detectors.csv, summary.json}}", out.display());
    Ok(())
}
