//! The speed and memory targets of `--method hierarchical` (docs/performance.md,
//! "The targets") as ratios against a baseline measured in the same run.
//!
//! `cargo bench --bench targets [-- FILTER...]` runs each row's `polarad solve` command
//! and, right before it, the baseline `polarad solve scenes/paper_room.toml --set
//! mesh.divisions=16` (the dense paper room at 1 536 patches, a = 0), which took 2.5 s
//! on the machine the targets were set on. The machine is shared and its speed changes by 2× within an hour, so
//! a row's time is quoted as its ratio to the baseline run just before it, and a target of
//! T seconds becomes a ratio of T / 2.5 s. Each pair runs `POLARAD_TARGETS_ROUNDS` times
//! (default 2); the row reports the median and range of its ratios, the seconds that
//! ratio means at a 2.5 s baseline (ratio × 2.5 s), and the child's peak RSS (from
//! `wait4`). FILTER words keep the rows whose case name contains one of them (`furniture`,
//! `office`, ...). Not a criterion bench: one run of the boulder room takes half a minute,
//! and criterion's ten samples per row would take half an hour.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// The baseline command's time on the machine the targets were set on, seconds.
const BASELINE_SECONDS: f64 = 2.5;
const BASELINE: &str = "solve scenes/paper_room.toml --set mesh.divisions=16";

struct Row {
    case: &'static str,
    /// The target, seconds at a 2.5 s baseline.
    target_seconds: f64,
    /// The `polarad` arguments, as in docs/performance.md's targets table (split at spaces).
    args: &'static str,
}

const ROWS: &[Row] = &[
    Row {
        case: "paper room a=0.6, eps 2e-6, importance 0",
        target_seconds: 10.0,
        args: "solve scenes/paper_room.toml --method hierarchical --eps 2e-6 --importance 0 \
               --set materials.wall.fresnel_fraction=0.6",
    },
    Row {
        case: "paper room a=0.6, eps 4e-6",
        target_seconds: 10.0,
        args: "solve scenes/paper_room.toml --method hierarchical --eps 4e-6 \
               --set materials.wall.fresnel_fraction=0.6",
    },
    Row {
        case: "furniture room, importance 0.75",
        target_seconds: 10.0,
        args: "solve scenes/furniture_room.toml --method hierarchical --importance 0.75",
    },
    Row {
        case: "furniture room, importance 0.5",
        target_seconds: 10.0,
        args: "solve scenes/furniture_room.toml --method hierarchical --importance 0.5",
    },
    Row {
        case: "office",
        target_seconds: 60.0,
        args: "solve scenes/office.toml --method hierarchical",
    },
    Row {
        case: "boulder room (OBJ, 20 480 triangles)",
        target_seconds: 60.0,
        args: "solve scenes/boulder_room.toml --method hierarchical",
    },
    Row {
        case: "paper room 128 x 128 per wall",
        // The target is only that it runs inside 4 GB; no time target.
        target_seconds: f64::INFINITY,
        args: "solve scenes/paper_room.toml --method hierarchical --min-depth 7 --max-depth 7 \
               --set materials.wall.fresnel_fraction=0.6",
    },
];

/// One run of `polarad ARGS -q --out DIR` (DIR fresh, removed afterwards): wall seconds
/// and the child's peak RSS in KiB. Its stderr goes to DIR.stderr (a pipe left unread
/// could fill and stall it), quoted if it fails.
fn run(args: &str, out: &Path) -> Result<(f64, u64), String> {
    let _ = std::fs::remove_dir_all(out);
    let log = out.with_extension("stderr");
    let stderr = std::fs::File::create(&log)
        .map_err(|e| format!("could not create {}: {e}", log.display()))?;
    let start = Instant::now();
    let child = Command::new(env!("CARGO_BIN_EXE_polarad"))
        .args(args.split_whitespace())
        .arg("-q")
        .arg("--out")
        .arg(out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .map_err(|e| format!("could not start polarad: {e}"))?;
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: `rusage` is plain data that wait4 fills; the child is ours and not yet
    // reaped (std never waits on a Child it is not asked to).
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    let seconds = start.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(out);
    let err = std::fs::read_to_string(&log).unwrap_or_default();
    let _ = std::fs::remove_file(&log);
    if r != pid {
        return Err(format!("wait4 failed: {}", std::io::Error::last_os_error()));
    }
    if !(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0) {
        return Err(format!(
            "`polarad {args}` failed (status {status}): {}",
            err.trim()
        ));
    }
    Ok((seconds, usage.ru_maxrss as u64))
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() {
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let rounds: usize = match std::env::var("POLARAD_TARGETS_ROUNDS") {
        Ok(s) => match s.parse() {
            Ok(n) if n >= 1 => n,
            _ => {
                eprintln!("POLARAD_TARGETS_ROUNDS must be a whole number ≥ 1, not {s:?}");
                std::process::exit(2);
            }
        },
        Err(_) => 2,
    };
    let rows: Vec<&Row> = ROWS
        .iter()
        .filter(|r| filters.is_empty() || filters.iter().any(|f| r.case.contains(f.as_str())))
        .collect();
    if rows.is_empty() {
        eprintln!(
            "no row's case contains {filters:?}; the cases: {}",
            ROWS.iter().map(|r| r.case).collect::<Vec<_>>().join("; ")
        );
        std::process::exit(2);
    }
    let out: PathBuf = std::env::temp_dir().join(format!("polarad-targets-{}", std::process::id()));
    println!(
        "baseline: polarad {BASELINE} (targets set at {BASELINE_SECONDS} s); {rounds} round(s), \
         each row right after a baseline run"
    );
    println!(
        "| case | baseline s | row s | ratio (median, range) | at a 2.5 s baseline | target | met | peak RSS |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut failed = false;
    for row in rows {
        let (mut base, mut times, mut ratios, mut peak) = (vec![], vec![], vec![], 0u64);
        for k in 0..rounds {
            let pair = run(BASELINE, &out).and_then(|b| run(row.args, &out).map(|t| (b, t)));
            match pair {
                Ok(((b, _), (t, rss))) => {
                    eprintln!(
                        "{} round {}: baseline {b:.2} s, row {t:.2} s",
                        row.case,
                        k + 1
                    );
                    base.push(b);
                    times.push(t);
                    ratios.push(t / b);
                    peak = peak.max(rss);
                }
                Err(e) => {
                    eprintln!("{}: {e}", row.case);
                    failed = true;
                    break;
                }
            }
        }
        if ratios.is_empty() {
            continue;
        }
        let lo = ratios.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = ratios.iter().copied().fold(0.0, f64::max);
        let m = median(&mut ratios);
        let target = row.target_seconds / BASELINE_SECONDS;
        let fmt = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!(
            "| {} | {} | {} | {m:.2} ({lo:.2}–{hi:.2}) | {:.1} s | {} | {} | {:.0} MB |",
            row.case,
            fmt(&base),
            fmt(&times),
            m * BASELINE_SECONDS,
            if target.is_finite() {
                format!("≤ {target:.1} ({} s)", row.target_seconds)
            } else {
                "runs".to_string()
            },
            if !target.is_finite() || hi <= target {
                "yes"
            } else if m <= target {
                "median only"
            } else {
                "no"
            },
            peak as f64 * 1024.0 / 1e6,
        );
    }
    if failed {
        std::process::exit(1);
    }
}
