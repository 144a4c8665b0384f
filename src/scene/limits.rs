//! The limits (and defaults) of the scene format, named once: validation checks against
//! these constants and its messages quote them. docs/reference/exit-codes-and-limits.md lists them.

/// Largest coordinate magnitude accepted (areas and kernels stay far from overflow).
pub const MAX_COORDINATE: f64 = 1e12;

/// Default divisions per edge when neither the surface nor `[mesh]` says.
pub const DEFAULT_DIVISIONS: usize = 8;

/// Largest number of divisions per edge (surface and `[mesh]` divisions, disk rings and
/// sectors).
pub const MAX_DIVISIONS: usize = 100_000;

/// Largest number of points per edge of a grid detector (`counts`).
pub const MAX_GRID_COUNT: i64 = 10_000;

/// Largest number of patches a scene may be cut into (all surfaces together). It is
/// checked, with the memory the patches need, before any patch is made.
pub const MAX_PATCHES: u64 = 1_000_000;

/// Largest number of detector points of a scene (all sets together), checked before
/// any point is made.
pub const MAX_DETECTORS: u64 = 1_000_000;

/// Smallest radius of a disk (surface or luminaire): below it the area and the kernels
/// near the disk stop being meaningful in f64 (the largest is [`MAX_COORDINATE`]).
pub const MIN_RADIUS: f64 = 1e-9;

/// Largest size of a scene file (bytes); only regular files are read.
pub const MAX_SCENE_BYTES: u64 = 64 << 20;

/// Largest size of a table or record `compare` and `merge` read (detectors.csv,
/// summary.json, blocks.json): a million detectors' rows take about 250 MB.
pub const MAX_TABLE_BYTES: u64 = 1 << 30;

/// Largest size of an OBJ file (bytes); only regular files are read.
pub const MAX_OBJ_BYTES: u64 = 256 << 20;

/// Bounds of the real part n of an index of refraction η = n + ik (scene `ior` and
/// `polarad mueller --eta`).
pub const MIN_IOR: f64 = 1e-6;
/// See [`MIN_IOR`].
pub const MAX_IOR: f64 = 1e6;
/// Largest imaginary part k of η (scene `ior = [n, k]` and `polarad mueller --k`).
pub const MAX_IOR_K: f64 = 1e6;

/// Largest luminaire flux and material exitance: beyond it sums over patches and walks
/// may overflow f64.
pub const MAX_FLUX: f64 = 1e100;

/// Index of refraction of a material that gives none.
pub const DEFAULT_IOR: f64 = 1.5;

/// MemAvailable from /proc/meminfo, in bytes (None where there is no /proc).
pub fn available_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb.saturating_mul(1024))
}

/// The memory a scene may use for its patches and detectors: 80 % of MemAvailable.
pub fn memory_allowed() -> u64 {
    available_memory().map_or(u64::MAX, |a| a / 10 * 8)
}
