//! `polarad mc`: Monte Carlo local estimates; writes detectors.csv (with standard
//! errors) and summary.json (with the raw tallies).

use super::{
    check_out_dir, check_threads, check_walks, default_out, load_in_frame, parse_frame,
    progress::TerminalProgress, SceneArgs, FRAME_HELP,
};
use clap::Args;
use polarad::error::{Error, Result};
use polarad::mc::{self, Estimator, McOptions, Mode, StoppedBy, Target};
use polarad::optics::Polarization;
use polarad::report::records::{
    to_json, BlockRange, BlockRecord, BlocksRecord, McSummary, TargetRecord, FORMAT_VERSION,
};
use polarad::report::{grids, output};
use std::path::PathBuf;

#[derive(Args)]
pub struct McArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Number of random walks (default 1000000). With --target-se or --max-seconds: the
    /// most walks to run (default: no cap).
    #[arg(long)]
    pub walks: Option<u64>,
    /// Keep sampling until every detector's relative standard error on I, se(I)/|I|, is
    /// at most R (or --max-seconds, or --walks). Stops only at checkpoints that depend
    /// on the tallies, not on the threads: the result is the plain run of `--walks N`
    /// for the N it reports, bit for bit.
    #[arg(long, value_name = "R")]
    pub target_se: Option<f64>,
    /// Stop after about S seconds (between blocks); the walks done are recorded, and
    /// `--walks` with that number reproduces the numbers.
    #[arg(long, value_name = "S")]
    pub max_seconds: Option<f64>,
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
    /// combined: per detector the better of the two, chosen by a discarded pilot of 1024
    /// walks of each from the seed (same for any threads or shards; summary.json
    /// `choice`; docs/model.md eq. 79).
    #[arg(long, default_value = "forward")]
    pub estimator: String,
    /// Polarization-blind transport: only ρ11 (Q = U = V = 0).
    #[arg(long)]
    pub scalar: bool,
    /// Run only blocks A to B-1 of the run of --walks (blocks of 4096 walks, the last may
    /// be short): a shard for `polarad merge`. Also writes blocks.json (every block's raw
    /// tallies), so that merged shards are bit for bit one run over all blocks.
    #[arg(long, value_name = "A..B")]
    pub blocks: Option<String>,
    #[arg(long, default_value = "meridian", value_name = "meridian|axis:X,Y,Z", help = FRAME_HELP)]
    pub frame: String,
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

/// "A..B" (B exclusive).
pub fn parse_blocks(s: &str) -> Result<std::ops::Range<u64>> {
    let bad = || {
        Error::input(format!(
            "--blocks must be A..B with integers A < B (blocks A to B-1), got '{s}'"
        ))
    };
    let (a, b) = s.split_once("..").ok_or_else(bad)?;
    let a: u64 = a.trim().parse().map_err(|_| bad())?;
    let b: u64 = b.trim().parse().map_err(|_| bad())?;
    if a >= b {
        return Err(bad());
    }
    Ok(a..b)
}

/// The walk cap of a budgeted run without --walks: 2^50 walks (weeks on two cores).
const NO_CAP: u64 = 1 << 50;

/// Which processes run the blocks: this one, or the ranks of an MPI job.
enum Ranks<'a> {
    Alone,
    #[cfg(feature = "mpi")]
    Mpi(&'a super::mpi::World),
    /// Never built: only keeps the lifetime used in a build without the feature.
    #[cfg(not(feature = "mpi"))]
    #[allow(dead_code)]
    Never(std::marker::PhantomData<&'a ()>),
}

pub fn run(a: &McArgs, quiet: bool) -> Result<()> {
    #[cfg(feature = "mpi")]
    {
        let world = super::mpi::World::init()?;
        if world.size() > 1 {
            // An error on any rank ends every rank (MPI_Abort), so none waits forever.
            return match run_on(a, quiet, Ranks::Mpi(&world)) {
                Ok(()) => Ok(()),
                Err(e) => world.fail(&e),
            };
        }
    }
    run_on(a, quiet, Ranks::Alone)
}

fn run_on(a: &McArgs, quiet: bool, ranks: Ranks) -> Result<()> {
    let root = match &ranks {
        #[cfg(feature = "mpi")]
        Ranks::Mpi(w) => w.rank() == 0,
        _ => true,
    };
    let mode = parse_mode(&a.mode)?;
    let estimator = parse_estimator(&a.estimator)?;
    let budgeted = a.target_se.is_some() || a.max_seconds.is_some();
    let target = Target {
        rel_se: a.target_se,
        max_seconds: a.max_seconds,
    };
    target.check()?;
    if budgeted && a.blocks.is_some() {
        return Err(Error::input(
            "--blocks runs a fixed shard of --walks; it cannot be combined with --target-se or --max-seconds",
        ));
    }
    let walks = a.walks.unwrap_or(if budgeted { NO_CAP } else { 1_000_000 });
    check_walks(walks)?;
    let threads = check_threads(a.threads)?;
    let total_blocks = mc::block_count(walks);
    let range = match &a.blocks {
        Some(b) => {
            let r = parse_blocks(b)?;
            if r.end > total_blocks {
                return Err(Error::input(format!(
                    "--blocks {b}: a run of {} walks has {total_blocks} blocks (0..{total_blocks}) of {} walks",
                    walks,
                    mc::BLOCK_WALKS
                )));
            }
            r
        }
        None => 0..total_blocks,
    };
    let frame = parse_frame(&a.frame)?;
    let scene = load_in_frame(&a.scene, frame)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| default_out(&a.scene.scene, "-mc"));
    // Checked and taken before any work: a second run into the same --out fails at once.
    // Only the process that writes (rank 0 of an MPI job) checks it and takes it: another
    // rank checking it after rank 0 took its lock saw "another polarad run is writing
    // there" and ended the job (an error on rank 0 alone ends the job as well).
    if root {
        check_out_dir(&out)?;
    }
    let set = if root {
        Some(output::OutputSet::begin(&out)?)
    } else {
        None
    };
    let polarization = Polarization::from_scalar_flag(a.scalar);
    let opts = McOptions {
        walks,
        seed: a.seed,
        mode,
        polarization,
        threads,
        estimator,
    };
    let keep = a.blocks.is_some();
    let progress = TerminalProgress::new(quiet || !root);
    let (r, blocks, outcome) = match &ranks {
        #[cfg(feature = "mpi")]
        Ranks::Mpi(_) if budgeted => {
            return Err(Error::input(
                "--target-se and --max-seconds run on one process; under mpirun give --walks N (the ranks share its blocks)",
            ))
        }
        #[cfg(feature = "mpi")]
        Ranks::Mpi(w) => match w.run_blocks(&scene, &opts, range.clone(), keep, &progress)? {
            Some((r, b)) => (r, b, None),
            None => return Ok(()), // not rank 0: its blocks are sent
        },
        _ if budgeted => {
            let (r, o) = mc::run_to_target(&scene, &opts, target, &progress)?;
            (r, Vec::new(), Some(o))
        }
        _ => {
            let (r, b) = mc::run_blocks(&scene, &opts, range.clone(), keep, &progress)?;
            (r, b, None)
        }
    };
    let Some(set) = set else {
        return Err(Error::failure("only rank 0 writes the results"));
    };
    // A shard of one walk (the last block of a run of 4096·k + 1 walks) has no standard
    // error of its own, but its tallies are what a merge needs: it is written without
    // detectors.csv. A whole run of one walk is refused.
    let one_walk_shard = r.walks < 2 && a.blocks.is_some();
    if r.walks < 2 && !one_walk_shard {
        // Its standard errors would be infinite, and no infinity is written.
        return Err(Error::input(format!(
            "--walks {}: this run has {} walk, and standard errors need at least 2; nothing is written",
            walks, r.walks
        )));
    }
    let mut summary = McSummary::new(
        &scene,
        &a.scene.set,
        &a.mode,
        estimator,
        polarization,
        a.seed,
        &r,
    );
    summary.blocks = Some(match &outcome {
        // A budgeted run is the plain run of the walks it did (an adjoint one, whose
        // detectors have counts of their own, only covers those blocks: merge knows it).
        Some(_) => BlockRange {
            start: 0,
            end: mc::block_count(r.walks),
            total: mc::block_count(r.walks),
            run_walks: r.walks,
        },
        None => BlockRange {
            start: range.start,
            end: range.end,
            total: total_blocks,
            run_walks: walks,
        },
    });
    summary.target = outcome.as_ref().map(|o| TargetRecord {
        rel_se: a.target_se,
        max_seconds: a.max_seconds,
        max_walks: a.walks,
        stopped_by: o.stopped_by,
        worst_rel_se: o.worst_rel_se,
        worst_detector: o.worst_detector,
        checkpoints: o.checkpoints,
        unlit_detectors: o.unlit.clone(),
    });
    #[cfg(feature = "mpi")]
    if let Ranks::Mpi(w) = &ranks {
        summary.mpi_ranks = Some(w.size());
        let shares: Vec<String> = (0..w.size())
            .map(|k| {
                let s = polarad::mc::batches::rank_share(&range, k, w.size());
                format!("rank {k}: {}..{}", s.start, s.end)
            })
            .collect();
        println!(
            "MPI: {} ranks ({}), tallies summed on rank 0 in block order: the same numbers as one process",
            w.size(),
            shares.join(", ")
        );
    }
    if a.blocks.is_some() {
        let rec = BlocksRecord {
            format_version: FORMAT_VERSION,
            fingerprint: summary.fingerprint.clone(),
            seed: a.seed,
            walks,
            blocks: blocks.iter().map(BlockRecord::from_block).collect(),
            choice: summary.choice.clone(),
        };
        set.write("blocks.json", &to_json(&rec)?)?;
    }
    let se = (!one_walk_shard).then_some(r.std_error.as_slice());
    if !one_walk_shard {
        set.write(
            "detectors.csv",
            &output::detectors_csv(&scene, &r.irradiance, se)?,
        )?;
    }
    set.write("summary.json", &to_json(&summary)?)?;
    let grid_files = if one_walk_shard {
        Vec::new()
    } else {
        grids::write_outputs(&set, &scene, &summary.grids, &r.irradiance, "mc")?
    };
    println!(
        "{} walks, {} collisions, {} local estimates in {:.2} s ({:.3e} local estimates/s)",
        r.walks, r.collisions, r.local_estimates, r.seconds, summary.local_estimates_per_second
    );
    print!("{}", output::detector_table(&scene, &r.irradiance, se, 24));
    if let Some(c) = &r.choice {
        let f = c.iter().filter(|&&e| e == Estimator::Forward).count();
        println!(
            "combined: {f} detector(s) took the forward walks, {} the adjoint paths (pilot of {} walks each, discarded; summary.json choice)",
            c.len() - f,
            mc::choice::PILOT_WALKS
        );
    }
    super::print_frame(&scene);
    print!("{}", grids::grid_table(&summary.grids));
    set.commit()?;
    if let Some(o) = &outcome {
        let why = match o.stopped_by {
            StoppedBy::Target if !o.unlit.is_empty() => {
                "every detector that saw light reached the target"
            }
            StoppedBy::Target => "every detector reached the target",
            StoppedBy::MaxSeconds => "--max-seconds ran out",
            StoppedBy::Walks => "--walks reached",
        };
        let again = if r.tally.uniform() {
            format!(
                "`--walks {}` with --seed {} gives these numbers again",
                r.walks, a.seed
            )
        } else {
            let (lo, hi) = (
                r.tally.counts.iter().min().copied().unwrap_or(0),
                r.tally.counts.iter().max().copied().unwrap_or(0),
            );
            let again = if o.stopped_by == StoppedBy::MaxSeconds {
                "stopped by the clock, so no flags give exactly these numbers again".to_string()
            } else {
                format!(
                    "the same --target-se, --seed {}, --estimator{} give these numbers again",
                    a.seed,
                    a.walks
                        .map(|w| format!(" and --walks {w}"))
                        .unwrap_or_default()
                )
            };
            format!(
                "each detector got the adjoint paths it needed ({lo} to {hi} walks, per detector in summary.json tallies); {again}"
            )
        };
        println!(
            "stopped after {} walks: {why}; largest se(I)/I = {:.3e} at detector {}{}; {again}",
            r.walks,
            o.worst_rel_se,
            o.worst_detector,
            a.target_se
                .map(|t| format!(" (target {t:e})"))
                .unwrap_or_default(),
        );
    }
    if let Some(o) = outcome.as_ref().filter(|o| !o.unlit.is_empty()) {
        let list: Vec<String> = o.unlit.iter().take(20).map(|d| d.to_string()).collect();
        eprintln!(
            "warning: {} detector(s) saw no light in their walks (I = 0 ± 0): {}{}; a relative \
             standard error cannot be measured there, so they have NOT reached the target \
             (summary.json target.unlit_detectors); light that reaches them rarely needs more \
             --walks, or another --estimator (forward scores every detector a source can see)",
            o.unlit.len(),
            list.join(", "),
            if o.unlit.len() > 20 { ", …" } else { "" }
        );
    }
    if a.blocks.is_some() {
        println!(
            "shard: blocks {}..{} of {total_blocks} (seed {}, --walks {}); merge the shards with `polarad merge`",
            range.start, range.end, a.seed, walks
        );
        if one_walk_shard {
            println!(
                "note: a shard of 1 walk has no standard error, so no detectors.csv; its tallies are in blocks.json for `polarad merge`"
            );
            println!("wrote {}/{{summary.json, blocks.json}}", out.display());
        } else {
            println!(
                "wrote {}/{{detectors.csv, summary.json, blocks.json{}}}",
                out.display(),
                grids::listed(&grid_files)
            );
        }
    } else {
        println!(
            "wrote {}/{{detectors.csv, summary.json{}}}",
            out.display(),
            grids::listed(&grid_files)
        );
    }
    Ok(())
}
