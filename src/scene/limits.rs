//! The limits (and defaults) of the scene format, named once: validation checks against
//! these constants and its messages quote them.

/// Largest coordinate magnitude accepted (areas and kernels stay far from overflow).
pub const MAX_COORDINATE: f64 = 1e12;

/// Default divisions per edge when neither the surface nor `[mesh]` says.
pub const DEFAULT_DIVISIONS: usize = 8;

/// Largest number of divisions per edge (surface and `[mesh]` divisions, disk rings and
/// sectors).
pub const MAX_DIVISIONS: usize = 100_000;

/// Largest number of points per edge of a grid detector (`counts`).
pub const MAX_GRID_COUNT: i64 = 10_000;

/// Index of refraction of a material that gives none.
pub const DEFAULT_IOR: f64 = 1.5;
