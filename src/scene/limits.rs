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

/// The memory this process may still take, in bytes: the least of MemAvailable
/// (/proc/meminfo), the address-space limit (RLIMIT_AS, `ulimit -v`) less the address
/// space already mapped (VmSize), the data-segment limit (RLIMIT_DATA) less VmData, and
/// a cgroup v2 limit (memory.max) less its usage (memory.current). None where none of them
/// is known. Under `ulimit -v` a dense solve that MemAvailable alone would allow aborted
/// in the allocator (SIGABRT) instead of being refused.
pub fn available_memory() -> Option<u64> {
    [
        mem_available(),
        rlimit_headroom(libc::RLIMIT_AS, "VmSize:"),
        rlimit_headroom(libc::RLIMIT_DATA, "VmData:"),
        cgroup_headroom(),
    ]
    .into_iter()
    .flatten()
    .min()
}

/// The value of a "Key:   N kB" line of a /proc file, in bytes.
fn proc_kb(file: &str, key: &str) -> Option<u64> {
    let s = std::fs::read_to_string(file).ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb.saturating_mul(1024))
}

fn mem_available() -> Option<u64> {
    proc_kb("/proc/meminfo", "MemAvailable:")
}

/// A resource limit's soft value less what the process uses of it (None: unlimited).
fn rlimit_headroom(resource: libc::__rlimit_resource_t, used_key: &str) -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes the struct it is given and nothing else.
    if unsafe { libc::getrlimit(resource, &mut r) } != 0 || r.rlim_cur == libc::RLIM_INFINITY {
        return None;
    }
    let used = proc_kb("/proc/self/status", used_key).unwrap_or(0);
    Some(r.rlim_cur.saturating_sub(used))
}

/// The cgroup v2 memory limit of this process less its usage (None: no limit).
fn cgroup_headroom() -> Option<u64> {
    let cg = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = cg.lines().find_map(|l| l.strip_prefix("0::"))?;
    let dir = std::path::Path::new("/sys/fs/cgroup").join(path.trim_start_matches('/'));
    let max = std::fs::read_to_string(dir.join("memory.max")).ok()?;
    let max: u64 = max.trim().parse().ok()?; // "max": no limit
    let current: u64 = std::fs::read_to_string(dir.join("memory.current"))
        .ok()
        .and_then(|c| c.trim().parse().ok())
        .unwrap_or(0);
    Some(max.saturating_sub(current))
}

/// The memory a scene may use for its patches and detectors: 80 % of what the process
/// may still take ([`available_memory`]).
pub fn memory_allowed() -> u64 {
    available_memory().map_or(u64::MAX, |a| a / 10 * 8)
}
