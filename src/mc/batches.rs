//! Batch means of the work-plane grids' points (docs/guide/work-planes.md): the I sums of
//! consecutive blocks, kept in memory so that the spread of a grid's Emin, Ē, Emax and U0
//! from batch to batch gives their standard errors and the noise bias of Emin and Emax.
//!
//! Only the grid points are kept, in at most [`MAX_BATCHES`] batches: when they are full,
//! neighbours are added pairwise and the batches hold twice as many blocks. Blocks are
//! added in block order (as the tally is), so the batches, like the tally, do not depend
//! on the threads; a merge that re-adds a seed's blocks from zero makes the same batches.

use super::{BlockTally, BLOCK_WALKS};
use crate::scene::Scene;
use std::ops::Range;

/// The most batches kept (even: two full batches become one).
pub const MAX_BATCHES: usize = 64;

/// The I sums of consecutive blocks at the watched detectors.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    /// Blocks added.
    pub blocks: u64,
    /// Walks of those blocks.
    pub walks: u64,
    /// Walks that scored each watched detector.
    pub counts: Vec<u64>,
    /// Σ I per watched detector.
    pub sum: Vec<f64>,
}

/// The batches of a run (or of a merge that re-added its blocks in order).
#[derive(Clone, Debug, PartialEq)]
pub struct GridBatches {
    /// The watched detectors (every point of every work-plane grid), ascending.
    pub detectors: Vec<usize>,
    /// Blocks per full batch (a power of two).
    pub blocks_per_batch: u64,
    pub batches: Vec<Batch>,
}

impl GridBatches {
    /// Batches for the points of the scene's work-plane grids; None when it has none.
    pub fn for_scene(scene: &Scene) -> Option<GridBatches> {
        let mut detectors: Vec<usize> = scene
            .detector_sets
            .iter()
            .filter(|s| s.work_plane.is_some())
            .flat_map(|s| s.range.clone())
            .collect();
        if detectors.is_empty() {
            return None;
        }
        detectors.sort_unstable();
        detectors.dedup();
        Some(GridBatches {
            detectors,
            blocks_per_batch: 1,
            batches: Vec::new(),
        })
    }

    /// The slot of detector `d` in the batches' vectors.
    pub fn slot(&self, d: usize) -> Option<usize> {
        self.detectors.binary_search(&d).ok()
    }

    /// Adds the next block (the caller keeps the block order).
    pub fn add(&mut self, b: &BlockTally) {
        let full = |x: &Batch| x.blocks >= self.blocks_per_batch;
        if self.batches.last().is_none_or(full) {
            if self.batches.len() == MAX_BATCHES {
                self.pair_up();
            }
            let n = self.detectors.len();
            self.batches.push(Batch {
                blocks: 0,
                walks: 0,
                counts: vec![0; n],
                sum: vec![0.0; n],
            });
        }
        let last = self.batches.last_mut().expect("a batch was pushed");
        last.blocks += 1;
        last.walks += b.tally.count;
        for (k, &d) in self.detectors.iter().enumerate() {
            last.counts[k] += b.tally.counts[d];
            last.sum[k] += b.tally.sum[d][0];
        }
    }

    /// Adds neighbouring batches pairwise (all are full): half as many, twice the blocks.
    fn pair_up(&mut self) {
        let old = std::mem::take(&mut self.batches);
        let mut it = old.into_iter();
        while let Some(mut a) = it.next() {
            if let Some(b) = it.next() {
                a.blocks += b.blocks;
                a.walks += b.walks;
                for k in 0..a.sum.len() {
                    a.counts[k] += b.counts[k];
                    a.sum[k] += b.sum[k];
                }
            }
            self.batches.push(a);
        }
        self.blocks_per_batch *= 2;
    }

    /// The batches of equal size (full, of whole blocks, every watched point scored):
    /// the ones whose spread the statistics read. A short last batch is left out.
    pub fn equal(&self) -> Vec<&Batch> {
        let walks = self.blocks_per_batch * BLOCK_WALKS;
        self.batches
            .iter()
            .filter(|b| {
                b.blocks == self.blocks_per_batch
                    && b.walks == walks
                    && b.counts.iter().all(|&c| c == walks)
            })
            .collect()
    }
}

/// Rank `rank`'s contiguous share (`mpirun -n K polarad mc`, cargo feature `mpi`) of `range` among `size` ranks: blocks
/// start + rank·n/size to start + (rank+1)·n/size (some are empty when n < size).
pub fn rank_share(range: &Range<u64>, rank: usize, size: usize) -> Range<u64> {
    let n = (range.end - range.start) as u128;
    let at = |r: usize| range.start + (r as u128 * n / size as u128) as u64;
    at(rank)..at(rank + 1)
}

#[cfg(test)]
mod tests {
    use super::rank_share;

    #[test]
    fn shares_partition_the_range_in_order() {
        for (start, end) in [(0u64, 1u64), (0, 7), (3, 10), (5, 6), (0, 24415)] {
            for size in 1..9 {
                let r = start..end;
                let mut next = start;
                for rank in 0..size {
                    let s = rank_share(&r, rank, size);
                    assert_eq!(s.start, next);
                    assert!(s.end >= s.start);
                    next = s.end;
                }
                assert_eq!(next, end);
            }
        }
    }
}
