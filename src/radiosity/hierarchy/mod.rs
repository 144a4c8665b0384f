//! Hierarchical polarized radiosity (Hanrahan–Salzman–Aupperle 1991) on the Stokes/Mueller
//! system of docs/model.md §6 and §10.
//!
//! - [`elements`]: one quadtree of elements per part; every element uses its part's
//!   normal and tangent (one exit-frame reference per part), so push–pull needs no
//!   rotation (eqs. 44–45);
//! - [`links`]: links between elements of different parts carrying the block of eq. 24
//!   (the dense assembly's integral), and the refinement oracle;
//! - [`operator`]: the hierarchy as an [`crate::radiosity::Operator`] over the leaves
//!   (apply = pull, gather, push), so the iterative solvers work on it unchanged;
//! - [`solve`]: refine → solve → refine with the new radiosities, the detector gather
//!   from the leaves, the scene patches' radiosities, and the error estimate;
//! - [`target`]: the solve refined level by level to an asked accuracy (`--target-err`).
//!
//! - [`clusters`]: a tree over the parts (Smits–Arvo–Greenberg, Sillion) whose clusters
//!   link as one, intensity only (docs/model.md §11); used above
//!   [`solve::CLUSTER_AUTO_PARTS`] parts or with `--clusters on`. Unclustered, the first
//!   links join every pair of facing parts, O(s²) in the number of parts.

pub mod clusters;
pub mod elements;
pub mod links;
pub mod operator;
pub mod solve;
pub mod target;

pub use elements::{Element, Hierarchy, Moment};
pub use links::{Block, Link};
pub use operator::HierarchicalOperator;
pub use solve::{
    solve, solve_with_error, ClusterMode, HierOptions, HierSolution, HierStats, CLUSTER_AUTO_PARTS,
    MAX_DEPTH, MAX_PARTS,
};
pub use target::{solve_to_target, ErrorTarget, TargetSolution, TargetStop};
