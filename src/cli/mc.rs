//! `polarad mc`: Monte Carlo local estimates; writes detectors.csv (with standard
//! errors) and summary.json (with the raw tallies).

use super::{
    check_out_dir, check_threads, check_walks, default_out, load_in_frame, parse_frame,
    progress::TerminalProgress, SceneArgs, FRAME_HELP,
};
use clap::Args;
use polarad::error::{Error, Result};
use polarad::mc::{self, Estimator, McOptions, Mode};
use polarad::optics::Polarization;
use polarad::report::output;
use polarad::report::records::{
    to_json, BlockRange, BlockRecord, BlocksRecord, McSummary, FORMAT_VERSION,
};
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
    check_walks(a.walks)?;
    let threads = check_threads(a.threads)?;
    let total_blocks = mc::block_count(a.walks);
    let range = match &a.blocks {
        Some(b) => {
            let r = parse_blocks(b)?;
            if r.end > total_blocks {
                return Err(Error::input(format!(
                    "--blocks {b}: a run of {} walks has {total_blocks} blocks (0..{total_blocks}) of {} walks",
                    a.walks,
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
    check_out_dir(&out)?;
    // Taken before any work: a second run into the same --out fails at once. Only the
    // process that writes (rank 0 of an MPI job) takes it.
    let set = if root {
        Some(output::OutputSet::begin(&out)?)
    } else {
        None
    };
    let polarization = Polarization::from_scalar_flag(a.scalar);
    let opts = McOptions {
        walks: a.walks,
        seed: a.seed,
        mode,
        polarization,
        threads,
        estimator,
    };
    let keep = a.blocks.is_some();
    let progress = TerminalProgress::new(quiet || !root);
    let (r, blocks) = match &ranks {
        #[cfg(feature = "mpi")]
        Ranks::Mpi(w) => match w.run_blocks(&scene, &opts, range.clone(), keep, &progress)? {
            Some(res) => res,
            None => return Ok(()), // not rank 0: its blocks are sent
        },
        _ => mc::run_blocks(&scene, &opts, range.clone(), keep, &progress)?,
    };
    let Some(set) = set else {
        return Err(Error::failure("only rank 0 writes the results"));
    };
    let mut summary = McSummary::new(
        &scene,
        &a.scene.set,
        &a.mode,
        estimator,
        polarization,
        a.seed,
        &r,
    );
    summary.blocks = Some(BlockRange {
        start: range.start,
        end: range.end,
        total: total_blocks,
        run_walks: a.walks,
    });
    #[cfg(feature = "mpi")]
    if let Ranks::Mpi(w) = &ranks {
        summary.mpi_ranks = Some(w.size());
        let shares: Vec<String> = (0..w.size())
            .map(|k| {
                let s = super::mpi::share(&range, k, w.size());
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
            walks: a.walks,
            blocks: blocks.iter().map(BlockRecord::from_block).collect(),
        };
        set.write("blocks.json", &to_json(&rec)?)?;
    }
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
    super::print_frame(&scene);
    set.commit()?;
    if a.blocks.is_some() {
        println!(
            "shard: blocks {}..{} of {total_blocks} (seed {}, --walks {}); merge the shards with `polarad merge`",
            range.start, range.end, a.seed, a.walks
        );
        println!(
            "wrote {}/{{detectors.csv, summary.json, blocks.json}}",
            out.display()
        );
    } else {
        println!("wrote {}/{{detectors.csv, summary.json}}", out.display());
    }
    Ok(())
}
