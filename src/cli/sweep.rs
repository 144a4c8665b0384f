//! `polarad sweep`: step one scene value and solve (or run Monte Carlo) at each; writes
//! sweep.csv and sweep.svg.

use super::{
    check_out_dir, check_threads, check_walks, default_out, mc::parse_mode,
    progress::TerminalProgress,
};
use clap::Args;
use polarad::error::{Error, Result};
use polarad::mc::McOptions;
use polarad::optics::Polarization;
use polarad::radiosity::{self, solvers::SolverKind};
use polarad::report::output;
use polarad::report::sweep::{self, SweepSpec};
use std::path::PathBuf;

#[derive(Args)]
pub struct SweepArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    /// The swept value PATH=START:STOP:STEP (exactly one), and any fixed overrides
    /// PATH=VALUE, e.g. --set materials.wall.fresnel_fraction=0:1:0.1
    #[arg(long = "set", value_name = "PATH=VALUE", required = true)]
    pub set: Vec<String>,
    /// solve (deterministic) or mc (Monte Carlo at every value: adds I_se,Q_se,U_se,V_se
    /// columns to sweep.csv and error bars of ±2 standard errors to sweep.svg).
    #[arg(long, default_value = "solve")]
    pub method: String,
    /// Polarization-blind transport only.
    #[arg(long, conflicts_with = "both")]
    pub scalar: bool,
    /// Both polarized and polarization-blind transport.
    #[arg(long)]
    pub both: bool,
    /// Output directory (default: results/<scene file stem>-sweep).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Linear solver for --method solve.
    #[arg(long, default_value = "gauss-seidel")]
    pub solver: String,
    /// Walks per value for --method mc.
    #[arg(long, default_value_t = 200_000)]
    pub walks: u64,
    /// Seed for --method mc (the same at every value).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Monte Carlo mode for --method mc: continuous or patches.
    #[arg(long, default_value = "continuous")]
    pub mode: String,
    /// Worker threads for --method mc (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Splits --set values into the one sweep range and the fixed overrides.
fn split_sweep(set: &[String]) -> Result<(SweepSpec, Vec<String>)> {
    let (ranges, fixed): (Vec<&String>, Vec<&String>) = set
        .iter()
        .partition(|s| s.split_once('=').is_some_and(|(_, v)| v.contains(':')));
    if ranges.len() != 1 {
        return Err(Error::input(format!(
            "sweep needs exactly one --set PATH=START:STOP:STEP (got {}), e.g. --set materials.wall.fresnel_fraction=0:1:0.1",
            ranges.len()
        )));
    }
    Ok((
        SweepSpec::parse(ranges[0])?,
        fixed.into_iter().cloned().collect(),
    ))
}

pub fn run(a: &SweepArgs, quiet: bool) -> Result<()> {
    let (spec, fixed) = split_sweep(&a.set)?;
    let modes: Vec<Polarization> = if a.both {
        Polarization::ALL.to_vec()
    } else {
        vec![Polarization::from_scalar_flag(a.scalar)]
    };
    let progress = TerminalProgress::new(quiet);
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out(&a.scene, "-sweep"));
    check_out_dir(&out)?;
    // Taken before any work: a second run into the same --out fails at once.
    let set = output::OutputSet::begin(&out)?;
    let first = sweep::scene_at(&a.scene, &fixed, &spec, spec.values[0])?;
    let points = match a.method.as_str() {
        "solve" => sweep::sweep_solve(
            &a.scene,
            &fixed,
            &spec,
            &modes,
            &radiosity::Options {
                solver: SolverKind::parse(&a.solver)?,
                ..Default::default()
            },
            &progress,
        )?,
        "mc" => {
            check_walks(a.walks)?;
            let threads = check_threads(a.threads)?;
            let opts = McOptions {
                walks: a.walks,
                seed: a.seed,
                mode: parse_mode(&a.mode)?,
                threads,
                ..Default::default()
            };
            sweep::sweep_mc(&a.scene, &fixed, &spec, &modes, &opts, &progress)?
        }
        other => {
            return Err(Error::input(format!(
                "--method must be solve or mc, got '{other}'"
            )))
        }
    };
    set.write("sweep.csv", &sweep::sweep_csv(&first, &points, false)?)?;
    let series = sweep::sweep_series(&first, &points);
    polarad::report::plot::line_chart(
        &set.path("sweep"),
        &["svg"],
        &format!("Illuminance against {}", spec.path),
        &spec.path,
        "illuminance E.I",
        &series,
    )?;
    let with_se = points.iter().any(|p| p.std_error.is_some());
    println!(
        "{:>10} {:>10} E.I at the first detectors{}",
        "value",
        "mode",
        if with_se { " (± standard error)" } else { "" }
    );
    for p in &points {
        let row: Vec<String> = (0..p.irradiance.len().min(6))
            .map(|i| match &p.std_error {
                Some(se) => format!("{:.6}±{:.1e}", p.irradiance[i][0], se[i][0]),
                None => format!("{:.6}", p.irradiance[i][0]),
            })
            .collect();
        println!(
            "{:>10} {:>10} {}",
            output::num(p.value),
            p.polarization.name(),
            row.join(" ")
        );
    }
    set.commit()?;
    println!("wrote {}/{{sweep.csv, sweep.svg}}", out.display());
    Ok(())
}
