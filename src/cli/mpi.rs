//! `mpirun -n K polarad mc ...` (cargo feature `mpi`, rsmpi 0.8 on the system's MPI
//! library): the random-number blocks of the run are dealt to the K ranks, contiguously
//! (rank r runs blocks A + r·n/K to A + (r+1)·n/K of the n blocks A..B), each rank runs
//! its share with its own threads and keeps every block's tallies, and rank 0 adds all
//! blocks in global block order, from zero, with [`mc::BlockSum`] — the additions a
//! single process makes, in the same order — so the result is bit for bit the one of
//! `polarad mc` on one process (with any `--threads`). Only rank 0 writes files or prints
//! results.
//!
//! Rank 0 receives the blocks rank by rank, block by block (two messages each: a header
//! of five u64 and the 8 × detectors f64 sums), adding each as it arrives, so it holds
//! one other rank's block at a time; a rank holds its own blocks (64 bytes × detectors
//! each) until it has sent them. MPI keeps the messages of one sender to one receiver in
//! order. Any error on any rank is printed with the rank and ends the whole job with
//! `MPI_Abort` and the error's exit code, so no rank is left waiting.

use polarad::error::{Error, Result};
use polarad::mc::batches::rank_share;
use polarad::mc::{self, BlockSum, BlockTally, McOptions, McResult, Tally};
use polarad::optics::stokes::Stokes;
use polarad::progress::Progress;
use polarad::scene::Scene;
use std::ops::Range;
use std::time::Instant;

use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Threading;

/// The MPI world of this process (size 1 when not started by mpirun/srun).
pub struct World {
    // Finalizes MPI when dropped (after `world`).
    _universe: Universe,
    world: SimpleCommunicator,
}

impl World {
    /// Initializes MPI. Only the main thread calls MPI (the worker threads never do), so
    /// `Funneled` suffices.
    pub fn init() -> Result<World> {
        let (universe, _) = mpi::initialize_with_threading(Threading::Funneled)
            .ok_or_else(|| Error::failure("MPI was already initialized"))?;
        let world = universe.world();
        Ok(World {
            _universe: universe,
            world,
        })
    }

    pub fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    pub fn size(&self) -> usize {
        self.world.size() as usize
    }

    /// Prints `e` with this rank and ends every rank of the job with its exit code.
    pub fn fail(&self, e: &Error) -> ! {
        eprintln!("error (MPI rank {} of {}): {e}", self.rank(), self.size());
        self.world.abort(e.exit_code())
    }

    /// Runs this rank's share of `range` (the run of `opts.walks`). On rank 0: the result
    /// of all blocks, summed in block order, and (with `keep`) every block in order; on
    /// the other ranks None, once their blocks are sent.
    pub fn run_blocks(
        &self,
        scene: &Scene,
        opts: &McOptions,
        range: Range<u64>,
        keep: bool,
        progress: &dyn Progress,
    ) -> Result<Option<(McResult, Vec<BlockTally>)>> {
        let t0 = Instant::now();
        let (rank, size) = (self.rank(), self.size());
        let nd = scene.detectors.len();
        let mine = rank_share(&range, rank, size);
        let (own, choice) = if mine.is_empty() {
            // The combined estimator's choice is the seed's, whoever runs the pilot.
            let choice = if rank == 0 {
                mc::combined_choice(scene, opts)?
            } else {
                None
            };
            (Vec::new(), choice)
        } else {
            let (r, b) = mc::run_blocks(scene, opts, mine, true, progress)?;
            (b, r.choice)
        };
        if rank != 0 {
            let root = self.world.process_at_rank(0);
            for b in &own {
                let (head, data) = pack(b);
                root.send(&head[..]);
                root.send(&data[..]);
            }
            return Ok(None);
        }
        let mut sum = BlockSum::new(nd);
        let mut kept = Vec::new();
        // The work-plane grids' batches, added in the same block order as the tally.
        let mut grid = mc::batches::GridBatches::for_scene(scene);
        for b in own {
            sum.add(&b)?;
            if let Some(g) = &mut grid {
                g.add(&b);
            }
            if keep {
                kept.push(b);
            }
        }
        for r in 1..size {
            let from = self.world.process_at_rank(r as i32);
            for expected in rank_share(&range, r, size) {
                let (head, _) = from.receive_vec::<u64>();
                let (data, _) = from.receive_vec::<f64>();
                let b = unpack(&head, &data, nd, expected)
                    .map_err(|m| Error::failure(format!("MPI rank {r} sent a bad block: {m}")))?;
                sum.add(&b)?;
                if let Some(g) = &mut grid {
                    g.add(&b);
                }
                if keep {
                    kept.push(b);
                }
            }
        }
        if kept.iter().any(|b| b.capped) {
            // Each rank fails on its own capped walks first; this cannot be reached.
            return Err(Error::failure(format!(
                "a random walk made more than {} collisions",
                mc::MAX_COLLISIONS
            )));
        }
        let mut r = McResult::from_tally(
            sum.tally,
            sum.collisions,
            sum.local_estimates,
            t0.elapsed().as_secs_f64(),
        );
        r.grid_batches = grid;
        r.choice = choice;
        Ok(Some((r, kept)))
    }
}

/// A block as ([index, count, collisions, local estimates, capped], sums then sums of
/// squares, 4 per detector each).
fn pack(b: &BlockTally) -> ([u64; 5], Vec<f64>) {
    let head = [
        b.index,
        b.tally.count,
        b.collisions,
        b.local_estimates,
        b.capped as u64,
    ];
    let data = b
        .tally
        .sum
        .iter()
        .chain(&b.tally.sum_sq)
        .flat_map(|s| s.iter().copied())
        .collect();
    (head, data)
}

fn unpack(
    head: &[u64],
    data: &[f64],
    nd: usize,
    expected: u64,
) -> std::result::Result<BlockTally, String> {
    if head.len() != 5 || data.len() != 8 * nd {
        return Err(format!(
            "{} header words and {} numbers, expected 5 and {}",
            head.len(),
            data.len(),
            8 * nd
        ));
    }
    if head[0] != expected {
        return Err(format!("block {} where block {expected} was due", head[0]));
    }
    let four = |k: usize| Stokes::from_column_slice(&data[4 * k..4 * k + 4]);
    Ok(BlockTally {
        index: head[0],
        tally: Tally {
            count: head[1],
            // MPI runs have fixed walks (no --target-se): every walk scores every detector.
            counts: vec![head[1]; nd],
            sum: (0..nd).map(four).collect(),
            sum_sq: (nd..2 * nd).map(four).collect(),
        },
        collisions: head[2],
        local_estimates: head[3],
        capped: head[4] != 0,
    })
}
