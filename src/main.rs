//! The `polarad` command line: a thin layer over the library.
//!
//! Exit codes: 0 success, 2 bad input (scene or arguments), 1 any other failure.

use clap::{Args, Parser, Subcommand};
use polarad::error::{Error, Result};
use polarad::optics::material::Material;
use polarad::radiosity;
use polarad::radiosity::solvers::SolverKind;
use polarad::report::output;
use polarad::scene::Scene;
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "polarad",
    version,
    about = "Polarized radiosity: Stokes-vector light transport between diffuse/Fresnel surfaces",
    long_about = "polarad computes how light bounces around a scene while keeping track of its \
polarization (Stokes vectors I, Q, U, V). It solves the same model two independent ways: a \
deterministic 4x4-block patch system (`solve`) and Monte Carlo local estimates (`mc`).\n\n\
Exit codes: 0 success, 2 bad input (scene file or arguments), 1 any other failure.",
    after_help = "Examples:\n  polarad check scenes/paper_room.toml\n  polarad solve scenes/paper_room.toml --set materials.wall.fresnel_fraction=0.3\n  polarad mueller --eta 1.5 --cos 1,0.8,0.5"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a scene file and print a summary (surfaces, patches, area, flux, detectors).
    Check(SceneArgs),
    /// Print the Fresnel (or material) Mueller matrix at given incidence cosines, as CSV.
    Mueller(MuellerArgs),
    /// Deterministic solve: writes detectors.csv, patches.csv and summary.json.
    Solve(SolveArgs),
    /// Monte Carlo local estimates: writes detectors.csv (with standard errors) and summary.json.
    Mc(McArgs),
    /// Step one scene value and solve at each: writes sweep.csv and sweep.svg.
    Sweep(SweepArgs),
    /// The seed paper's experiment on scenes/paper_room.toml: a = 0…1, polarized and
    /// scalar, a Monte Carlo check, paper.csv, figures (SVG and PNG) and a table.
    Paper(PaperArgs),
}

#[derive(Args)]
struct PaperArgs {
    /// Output directory.
    #[arg(long, default_value = "results/paper")]
    out: PathBuf,
    /// The room (default: the bundled scenes/paper_room.toml).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Walks of each Monte Carlo check (a = 0, 0.2, 0.6, 1).
    #[arg(long, default_value_t = 1_000_000)]
    walks: u64,
    /// Seed of the Monte Carlo checks.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

#[derive(Args)]
struct McArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Number of random walks.
    #[arg(long, default_value_t = 1_000_000)]
    walks: u64,
    /// Seed of the random streams: the same seed and walks give the same numbers on any
    /// number of threads.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// continuous: the exact equation; patches: move each collision to a uniform point of
    /// its patch, which estimates the deterministic patch system exactly.
    #[arg(long, default_value = "continuous")]
    mode: String,
    /// Polarization-blind transport: only ρ11 (Q = U = V = 0).
    #[arg(long)]
    scalar: bool,
    /// Output directory (default: results/<scene file stem>-mc).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Args)]
struct SweepArgs {
    /// The scene file (TOML).
    scene: PathBuf,
    /// The swept value PATH=START:STOP:STEP (exactly one), and any fixed overrides
    /// PATH=VALUE, e.g. --set materials.wall.fresnel_fraction=0:1:0.1
    #[arg(long = "set", value_name = "PATH=VALUE", required = true)]
    set: Vec<String>,
    /// solve (deterministic) or mc (Monte Carlo, adds _se columns).
    #[arg(long, default_value = "solve")]
    method: String,
    /// Polarization-blind transport only.
    #[arg(long, conflicts_with = "both")]
    scalar: bool,
    /// Both polarized and polarization-blind transport.
    #[arg(long)]
    both: bool,
    /// Output directory (default: results/<scene file stem>-sweep).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Linear solver for --method solve.
    #[arg(long, default_value = "gauss-seidel")]
    solver: String,
    /// Walks per value for --method mc.
    #[arg(long, default_value_t = 200_000)]
    walks: u64,
    /// Seed for --method mc.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

#[derive(Args, Clone)]
struct SceneArgs {
    /// The scene file (TOML; see README.md for the format).
    scene: PathBuf,
    /// Override a value of the scene file, e.g. --set materials.wall.fresnel_fraction=0.3
    /// (array entries by index: --set surfaces.0.divisions=4). Repeatable.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    set: Vec<String>,
}

#[derive(Args)]
struct MuellerArgs {
    /// Real part n of the complex index η = n + ik (n > 0).
    #[arg(long, allow_hyphen_values = true)]
    eta: f64,
    /// Imaginary part k of η (k >= 0; the sign is irrelevant to the matrix).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    k: f64,
    /// Comma-separated incidence cosines in [0, 1], e.g. 1,0.8,0.5.
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_hyphen_values = true
    )]
    cos: Vec<f64>,
    /// Fresnel fraction a in [0, 1]: print the material matrix a·M_F + (1 − a)·ρ_d·E11.
    #[arg(long, requires = "lambert", allow_hyphen_values = true)]
    fresnel_fraction: Option<f64>,
    /// Lambertian reflectance ρ_d in [0, 1] (with --fresnel-fraction).
    #[arg(long, requires = "fresnel_fraction", allow_hyphen_values = true)]
    lambert: Option<f64>,
}

#[derive(Args)]
struct SolveArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Output directory (default: results/<scene file stem>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Linear solver: lu (dense LU), jacobi (Neumann series), gauss-seidel (block), bicgstab (Krylov).
    #[arg(long, default_value = "gauss-seidel")]
    solver: String,
    /// Relative residual ‖b − A x‖/‖b‖ at which iterative solvers stop.
    #[arg(long, default_value_t = 1e-10)]
    tol: f64,
    /// Polarization-blind transport: only ρ11 (Q = U = V = 0).
    #[arg(long)]
    scalar: bool,
}

fn main() {
    // Die quietly on a closed pipe (`polarad … | head`) instead of panicking in println!.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            std::process::exit(code);
        }
    };
    let res = match cli.command {
        Command::Check(a) => cmd_check(&a),
        Command::Mueller(a) => cmd_mueller(&a),
        Command::Solve(a) => cmd_solve(&a),
        Command::Mc(a) => cmd_mc(&a),
        Command::Sweep(a) => cmd_sweep(&a),
        Command::Paper(a) => cmd_paper(&a),
    };
    if let Err(e) = res {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}

fn load(a: &SceneArgs) -> Result<Scene> {
    Scene::load(&a.scene, &a.set)
}

fn cmd_check(a: &SceneArgs) -> Result<()> {
    let scene = load(a)?;
    print!("{}", scene.summary());
    println!("ok");
    Ok(())
}

fn cmd_mueller(a: &MuellerArgs) -> Result<()> {
    if !(a.eta.is_finite() && a.eta > 0.0) {
        return Err(Error::input(format!("--eta must be > 0, got {}", a.eta)));
    }
    if !(a.k.is_finite() && a.k >= 0.0) {
        return Err(Error::input(format!("--k must be >= 0, got {}", a.k)));
    }
    for &c in &a.cos {
        if !(0.0..=1.0).contains(&c) {
            return Err(Error::input(format!(
                "--cos values must lie in [0, 1], got {c}"
            )));
        }
    }
    let material = match (a.fresnel_fraction, a.lambert) {
        (Some(f), Some(l)) => {
            if !(0.0..=1.0).contains(&f) {
                return Err(Error::input(format!(
                    "--fresnel-fraction must lie in [0, 1], got {f}"
                )));
            }
            if !(0.0..=1.0).contains(&l) {
                return Err(Error::input(format!(
                    "--lambert must lie in [0, 1], got {l}"
                )));
            }
            Some(Material::new("cli", l, f, a.eta, a.k))
        }
        _ => None,
    };
    let mut out = String::from("cos");
    for r in 0..4 {
        for c in 0..4 {
            out.push_str(&format!(",m{r}{c}"));
        }
    }
    out.push('\n');
    for &c in &a.cos {
        let m = match &material {
            Some(mat) => mat.reflection_matrix(c),
            None => polarad::optics::fresnel::mueller(c, a.eta, a.k),
        };
        out.push_str(&output::num(c));
        for r in 0..4 {
            for col in 0..4 {
                out.push(',');
                out.push_str(&format!("{:.9}", m[(r, col)] + 0.0));
            }
        }
        out.push('\n');
    }
    print!("{out}");
    Ok(())
}

fn default_out(scene: &Path) -> PathBuf {
    let stem = scene
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("scene");
    PathBuf::from("results").join(stem)
}

fn check_tol(tol: f64) -> Result<()> {
    if !(tol.is_finite() && tol > 0.0 && tol < 1.0) {
        return Err(Error::input(format!("--tol must lie in (0, 1), got {tol}")));
    }
    Ok(())
}

fn cmd_solve(a: &SolveArgs) -> Result<()> {
    let solver = SolverKind::parse(&a.solver)?;
    check_tol(a.tol)?;
    let scene = load(&a.scene)?;
    let out = a.out.clone().unwrap_or_else(|| default_out(&a.scene.scene));
    let opts = radiosity::Options {
        solver,
        tol: a.tol,
        scalar: a.scalar,
        ..Default::default()
    };
    let sol = radiosity::solve(&scene, &opts)?;
    let summary = serde_json::json!({
        "scene": scene.source.display().to_string(),
        "overrides": a.scene.set,
        "mode": if a.scalar { "scalar" } else { "polarized" },
        "surfaces": scene.surfaces.len(),
        "patches": scene.patches.len(),
        "unknowns": 4 * scene.patches.len(),
        "detectors": scene.detectors.len(),
        "solver": solver.name(),
        "tol": a.tol,
        "iterations": sol.report.iterations,
        "residual": sol.report.residual,
        "assembly_seconds": sol.assembly_seconds,
        "solve_seconds": sol.report.seconds,
        "gather_seconds": sol.gather_seconds,
        "matrix_bytes": sol.matrix_bytes,
        "peak_memory_bytes": output::peak_memory_bytes(),
        "detector_sets": output::detector_set_stats(&scene, &sol.detectors),
    });
    output::write_atomic(
        &out.join("detectors.csv"),
        &output::detectors_csv(&scene, &sol.detectors, None)?,
    )?;
    output::write_atomic(
        &out.join("patches.csv"),
        &output::patches_csv(&scene, &sol.radiosity)?,
    )?;
    output::write_atomic(&out.join("summary.json"), &output::json_bytes(&summary)?)?;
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
    for (name, s) in output::detector_set_stats(&scene, &sol.detectors)
        .as_object()
        .into_iter()
        .flatten()
    {
        println!(
            "{name}: Emin {:.6} Eavg {:.6} Emax {:.6} uniformity {:.4}",
            s["Emin"].as_f64().unwrap_or(0.0),
            s["Eavg"].as_f64().unwrap_or(0.0),
            s["Emax"].as_f64().unwrap_or(0.0),
            s["uniformity"].as_f64().unwrap_or(0.0)
        );
    }
    println!(
        "wrote {}/{{detectors.csv, patches.csv, summary.json}}",
        out.display()
    );
    Ok(())
}

/// Splits --set values into the one sweep range and the fixed overrides.
fn split_sweep(set: &[String]) -> Result<(polarad::report::sweep::SweepSpec, Vec<String>)> {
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
        polarad::report::sweep::SweepSpec::parse(ranges[0])?,
        fixed.into_iter().cloned().collect(),
    ))
}

fn cmd_sweep(a: &SweepArgs) -> Result<()> {
    use polarad::report::sweep;
    let (spec, fixed) = split_sweep(&a.set)?;
    let modes: Vec<bool> = if a.both {
        vec![false, true]
    } else {
        vec![a.scalar]
    };
    let solver = SolverKind::parse(&a.solver)?;
    let first = sweep::scene_at(&a.scene, &fixed, &spec, spec.values[0])?;
    let points = match a.method.as_str() {
        "solve" => sweep::sweep_solve(
            &a.scene,
            &fixed,
            &spec,
            &modes,
            &radiosity::Options {
                solver,
                ..Default::default()
            },
        )?,
        "mc" => sweep_mc(a, &spec, &fixed, &modes)?,
        other => {
            return Err(Error::input(format!(
                "--method must be solve or mc, got '{other}'"
            )))
        }
    };
    let out = a.out.clone().unwrap_or_else(|| {
        let mut d = default_out(&a.scene).into_os_string();
        d.push("-sweep");
        PathBuf::from(d)
    });
    output::write_atomic(
        &out.join("sweep.csv"),
        &sweep::sweep_csv(&first, &points, false)?,
    )?;
    let series = sweep::sweep_series(&first, &points);
    polarad::report::plot::line_chart(
        &out.join("sweep"),
        &["svg"],
        &format!("Illuminance against {}", spec.path),
        &spec.path,
        "illuminance E.I",
        &series,
    )?;
    println!("{:>10} {:>10} E.I at the first detectors", "value", "mode");
    for p in &points {
        let row: Vec<String> = p
            .irradiance
            .iter()
            .take(6)
            .map(|e| format!("{:.6}", e[0]))
            .collect();
        println!(
            "{:>10} {:>10} {}",
            output::num(p.value),
            sweep::mode_name(p.scalar),
            row.join(" ")
        );
    }
    println!("wrote {}/{{sweep.csv, sweep.svg}}", out.display());
    Ok(())
}

fn sweep_mc(
    _a: &SweepArgs,
    _spec: &polarad::report::sweep::SweepSpec,
    _fixed: &[String],
    _modes: &[bool],
) -> Result<Vec<polarad::report::sweep::SweepPoint>> {
    Err(Error::input("--method mc is not available in this build"))
}

fn cmd_mc(a: &McArgs) -> Result<()> {
    use polarad::mc::{self, McOptions, Mode};
    let mode = match a.mode.as_str() {
        "continuous" => Mode::Continuous,
        "patches" => Mode::Patches,
        other => {
            return Err(Error::input(format!(
                "--mode must be continuous or patches, got '{other}'"
            )))
        }
    };
    if a.walks == 0 {
        return Err(Error::input("--walks must be at least 1"));
    }
    if a.threads == Some(0) {
        return Err(Error::input("--threads must be at least 1"));
    }
    let scene = load(&a.scene)?;
    let out = a.out.clone().unwrap_or_else(|| {
        let mut d = default_out(&a.scene.scene).into_os_string();
        d.push("-mc");
        PathBuf::from(d)
    });
    let opts = McOptions {
        walks: a.walks,
        seed: a.seed,
        mode,
        scalar: a.scalar,
        threads: a.threads,
        progress: true,
    };
    let r = mc::run(&scene, &opts)?;
    let tallies: Vec<serde_json::Value> = (0..scene.detectors.len())
        .map(|i| {
            serde_json::json!({
                "detector": i,
                "sum": r.tally.sum[i].as_slice(),
                "sum_sq": r.tally.sum_sq[i].as_slice(),
            })
        })
        .collect();
    let summary = serde_json::json!({
        "scene": scene.source.display().to_string(),
        "overrides": a.scene.set,
        "mode": a.mode,
        "transport": if a.scalar { "scalar" } else { "polarized" },
        "seed": a.seed,
        "walks": r.walks,
        "collisions": r.collisions,
        "local_estimates": r.local_estimates,
        "seconds": r.seconds,
        "collisions_per_second": r.collisions as f64 / r.seconds.max(1e-12),
        "local_estimates_per_second": r.local_estimates as f64 / r.seconds.max(1e-12),
        "detector_sets": output::detector_set_stats(&scene, &r.irradiance),
        "tallies": { "count": r.tally.count, "per_detector": tallies },
    });
    output::write_atomic(
        &out.join("detectors.csv"),
        &output::detectors_csv(&scene, &r.irradiance, Some(&r.std_error))?,
    )?;
    output::write_atomic(&out.join("summary.json"), &output::json_bytes(&summary)?)?;
    println!(
        "{} walks, {} collisions, {} local estimates in {:.2} s ({:.3e} local estimates/s)",
        r.walks,
        r.collisions,
        r.local_estimates,
        r.seconds,
        r.local_estimates as f64 / r.seconds.max(1e-12)
    );
    print!(
        "{}",
        output::detector_table(&scene, &r.irradiance, Some(&r.std_error), 24)
    );
    println!("wrote {}/{{detectors.csv, summary.json}}", out.display());
    Ok(())
}

fn cmd_paper(a: &PaperArgs) -> Result<()> {
    use polarad::apps::paper;
    if a.walks == 0 {
        return Err(Error::input("--walks must be at least 1"));
    }
    let opts = paper::PaperOptions {
        scene: a.scene.clone().unwrap_or_else(paper::default_scene),
        out: a.out.clone(),
        walks: a.walks,
        seed: a.seed,
    };
    let r = paper::run(&opts)?;
    println!(
        "The seed paper's room ({}, {} patches): floor-centre illuminance against the Fresnel fraction a",
        opts.scene.display(),
        r.patches
    );
    print!("{}", paper::table_text(&r.rows));
    println!("finished in {:.1} s; wrote:", r.seconds);
    for f in &r.files {
        println!("  {}", f.display());
    }
    Ok(())
}
