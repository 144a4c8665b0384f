//! `polarad mc`: Monte Carlo local estimates; writes detectors.csv (with standard
//! errors) and summary.json (with the raw tallies).

use super::{
    check_out_dir, check_threads, check_walks, default_out, progress::TerminalProgress, SceneArgs,
};
use clap::Args;
use polarad::error::{Error, Result};
use polarad::mc::{self, McOptions, Mode};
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

pub fn run(a: &McArgs, quiet: bool) -> Result<()> {
    let mode = parse_mode(&a.mode)?;
    check_walks(a.walks)?;
    let threads = check_threads(a.threads)?;
    let scene = a.scene.load()?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out(&a.scene.scene, "-mc"));
    check_out_dir(&out)?;
    // Taken before any work: a second run into the same --out fails at once.
    let set = output::OutputSet::begin(&out)?;
    let polarization = Polarization::from_scalar_flag(a.scalar);
    let opts = McOptions {
        walks: a.walks,
        seed: a.seed,
        mode,
        polarization,
        threads,
    };
    let r = mc::run_with(&scene, &opts, &TerminalProgress::new(quiet))?;
    let summary = McSummary::new(&scene, &a.scene.set, &a.mode, polarization, a.seed, &r);
    set.write(
        "detectors.csv",
        &output::detectors_csv(&scene, &r.irradiance, Some(&r.std_error))?,
    )?;
    set.write("summary.json", &to_json(&summary)?)?;
    println!(
        "{} walks, {} collisions, {} local estimates in {:.2} s ({:.3e} local estimates/s)",
        r.walks, r.collisions, r.local_estimates, r.seconds, summary.local_estimates_per_second
    );
    print!(
        "{}",
        output::detector_table(&scene, &r.irradiance, Some(&r.std_error), 24)
    );
    set.commit()?;
    println!("wrote {}/{{detectors.csv, summary.json}}", out.display());
    Ok(())
}
