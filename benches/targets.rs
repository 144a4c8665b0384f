//! The speed and memory targets of the deterministic solve (docs/performance.md, "The
//! targets as ratios") as ratios against a baseline measured in the same run.
//!
//! `cargo bench --bench targets [-- FILTER...]` runs each row's `polarad solve` command
//! and, right before it, the baseline `polarad solve scenes/paper_room.toml --set
//! mesh.divisions=16` (the dense paper room at 1 536 patches, a = 0), which took 2.5 s
//! on the machine the targets were set on. The machine is shared and its speed changes by
//! 2× within an hour, so a row's time is quoted as its ratio to the baseline run just
//! before it, and a target of T seconds becomes a ratio of T / 2.5 s. Each pair runs
//! `POLARAD_TARGETS_ROUNDS` times (default 2); the row reports the median and range of its
//! ratios, the seconds that ratio means at a 2.5 s baseline (ratio × 2.5 s), and the
//! child's peak RSS (from `wait4`). A row still running at twice its target ratio is
//! stopped and reported as "> 2× target" (its accuracy is judged elsewhere: the bench
//! measures time and memory only). FILTER words keep the rows whose case name contains
//! one of them (`furniture`, `office`, ...). Not a criterion bench: one run of the boulder
//! room takes minutes, and criterion's ten samples per row would take hours.
//!
//! The row of a 10⁵-triangle OBJ writes its mesh first, with `python3
//! scenes/tools/make_boulder.py 6` (81 920 triangles), into the bench's scratch directory.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// The baseline command's time on the machine the targets were set on, seconds.
const BASELINE_SECONDS: f64 = 2.5;
const BASELINE: &str = "solve scenes/paper_room.toml --set mesh.divisions=16";

struct Row {
    case: &'static str,
    /// The target, seconds at a 2.5 s baseline (infinite: only that it runs).
    target_seconds: f64,
    /// The memory target, MB of peak RSS (infinite: none).
    target_mb: f64,
    /// The `polarad` arguments, as in docs/performance.md's targets table (split at
    /// spaces; `{scratch}` is the bench's scratch directory).
    args: &'static str,
}

const ROWS: &[Row] = &[
    Row {
        case: "glowing wall, defaults",
        target_seconds: f64::INFINITY,
        target_mb: f64::INFINITY,
        args: "solve tests/fixtures/glowing_wall.toml",
    },
    Row {
        case: "paper room a=0.6, --target-err 1e-4",
        target_seconds: 10.0,
        target_mb: f64::INFINITY,
        args: "solve scenes/paper_room.toml --target-err 1e-4 \
               --set materials.wall.fresnel_fraction=0.6",
    },
    Row {
        case: "furniture room, --target-err 1e-3",
        target_seconds: 10.0,
        target_mb: f64::INFINITY,
        args: "solve scenes/furniture_room.toml --target-err 1e-3",
    },
    Row {
        case: "furniture room, defaults",
        target_seconds: 5.0,
        target_mb: f64::INFINITY,
        args: "solve scenes/furniture_room.toml",
    },
    Row {
        case: "office, defaults",
        target_seconds: 60.0,
        target_mb: f64::INFINITY,
        args: "solve scenes/office.toml",
    },
    Row {
        case: "boulder room (OBJ, 20 480 triangles), defaults",
        target_seconds: 60.0,
        target_mb: f64::INFINITY,
        args: "solve scenes/boulder_room.toml",
    },
    Row {
        case: "boulder room (OBJ, 81 920 triangles), defaults",
        target_seconds: 120.0,
        target_mb: 8000.0,
        args: "solve {scratch}/boulder6_room.toml",
    },
    Row {
        case: "paper room 128 x 128 per wall",
        // The target is only that it runs inside 4 GB; no time target.
        target_seconds: f64::INFINITY,
        target_mb: 4000.0,
        args: "solve scenes/paper_room.toml --method hierarchical --min-depth 7 --max-depth 7 \
               --set materials.wall.fresnel_fraction=0.6",
    },
];

/// How a run ended.
enum Ran {
    /// It exited 0: wall seconds and peak RSS in KiB.
    Done(f64, u64),
    /// It was stopped at its deadline: the seconds it had run and its peak RSS in KiB.
    Stopped(f64, u64),
}

/// One run of `polarad ARGS -q --out DIR` (DIR fresh, removed afterwards), stopped with
/// SIGKILL if it is still running after `deadline` seconds. Its stderr goes to
/// DIR.stderr (a pipe left unread could fill and stall it), quoted if it fails.
fn run(args: &str, scratch: &Path, out: &Path, deadline: f64) -> Result<Ran, String> {
    let _ = std::fs::remove_dir_all(out);
    let log = out.with_extension("stderr");
    let stderr = std::fs::File::create(&log)
        .map_err(|e| format!("could not create {}: {e}", log.display()))?;
    let args = args.replace("{scratch}", &scratch.display().to_string());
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
    let mut stopped = false;
    let r = loop {
        let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
        if r != 0 {
            break r;
        }
        if !stopped && start.elapsed().as_secs_f64() > deadline {
            // SAFETY: the child is not reaped yet, so `pid` is still ours.
            unsafe { libc::kill(pid, libc::SIGKILL) };
            stopped = true;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let seconds = start.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(out);
    let err = std::fs::read_to_string(&log).unwrap_or_default();
    let _ = std::fs::remove_file(&log);
    if r != pid {
        return Err(format!("wait4 failed: {}", std::io::Error::last_os_error()));
    }
    if stopped {
        return Ok(Ran::Stopped(seconds, usage.ru_maxrss as u64));
    }
    if !(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0) {
        return Err(format!(
            "`polarad {args}` failed (status {status}): {}",
            err.trim()
        ));
    }
    Ok(Ran::Done(seconds, usage.ru_maxrss as u64))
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

/// The 81 920-triangle boulder room: scenes/boulder_room.toml with its mesh made by
/// `make_boulder.py 6`, both written into `scratch`.
fn write_boulder6(scratch: &Path) -> Result<(), String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let obj = Command::new("python3")
        .arg(root.join("scenes/tools/make_boulder.py"))
        .arg("6")
        .output()
        .map_err(|e| format!("could not run python3 scenes/tools/make_boulder.py: {e}"))?;
    if !obj.status.success() {
        return Err(format!(
            "make_boulder.py 6 failed: {}",
            String::from_utf8_lossy(&obj.stderr)
        ));
    }
    let write = |name: &str, bytes: &[u8]| {
        std::fs::write(scratch.join(name), bytes)
            .map_err(|e| format!("could not write {}: {e}", scratch.join(name).display()))
    };
    write("boulder6.obj", &obj.stdout)?;
    let scene = std::fs::read_to_string(root.join("scenes/boulder_room.toml"))
        .map_err(|e| format!("could not read scenes/boulder_room.toml: {e}"))?;
    let scene = scene.replace("meshes/boulder.obj", "boulder6.obj");
    if !scene.contains("boulder6.obj") {
        return Err("scenes/boulder_room.toml no longer names meshes/boulder.obj".into());
    }
    write("boulder6_room.toml", scene.as_bytes())
}

/// One row: its rounds, each right after a baseline run, and its table line (None when a
/// run failed, after saying why on stderr).
fn measure(row: &Row, rounds: usize, scratch: &Path, out: &Path) -> Option<String> {
    let target = row.target_seconds / BASELINE_SECONDS;
    let (mut base, mut times, mut ratios, mut peak) = (vec![], vec![], vec![], 0u64);
    let mut stopped = false;
    for k in 0..rounds {
        let b = match run(BASELINE, scratch, out, f64::INFINITY) {
            Ok(Ran::Done(b, _)) => b,
            Ok(Ran::Stopped(..)) => unreachable!("the baseline has no deadline"),
            Err(e) => {
                eprintln!("baseline: {e}");
                return None;
            }
        };
        let (t, rss) = match run(row.args, scratch, out, 2.0 * target * b) {
            Ok(Ran::Done(t, rss)) => (t, rss),
            Ok(Ran::Stopped(t, rss)) => {
                stopped = true;
                (t, rss)
            }
            Err(e) => {
                eprintln!("{}: {e}", row.case);
                return None;
            }
        };
        eprintln!(
            "{} round {}: baseline {b:.2} s, row {t:.2} s{}",
            row.case,
            k + 1,
            if stopped { " (stopped)" } else { "" }
        );
        base.push(b);
        times.push(t);
        ratios.push(t / b);
        peak = peak.max(rss);
        if stopped {
            break;
        }
    }
    let lo = ratios.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ratios.iter().copied().fold(0.0, f64::max);
    let m = median(&mut ratios);
    let mb = peak as f64 * 1024.0 / 1e6;
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let ratio = if stopped {
        format!("> {:.1} (stopped at 2× target)", 2.0 * target)
    } else {
        format!("{m:.2} ({lo:.2}–{hi:.2})")
    };
    let time_met = !target.is_finite() || (!stopped && hi <= target);
    let met = if mb > row.target_mb || stopped {
        "no"
    } else if time_met {
        "yes"
    } else if m <= target {
        "median only"
    } else {
        "no"
    };
    let targets = match (target.is_finite(), row.target_mb.is_finite()) {
        (true, true) => format!(
            "≤ {target:.1} ({} s), ≤ {} MB",
            row.target_seconds, row.target_mb
        ),
        (true, false) => format!("≤ {target:.1} ({} s)", row.target_seconds),
        (false, true) => format!("runs, ≤ {} MB", row.target_mb),
        (false, false) => "runs".to_string(),
    };
    Some(format!(
        "| {} | {} | {} | {ratio} | {}{:.1} s | {targets} | {met} | {mb:.0} MB |",
        row.case,
        fmt(&base),
        fmt(&times),
        if stopped { "> " } else { "" },
        m * BASELINE_SECONDS,
    ))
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
    let scratch: PathBuf =
        std::env::temp_dir().join(format!("polarad-targets-{}", std::process::id()));
    if let Err(e) = std::fs::create_dir_all(&scratch) {
        eprintln!("could not create {}: {e}", scratch.display());
        std::process::exit(1);
    }
    let out = scratch.join("out");
    if rows.iter().any(|r| r.args.contains("{scratch}/boulder6")) {
        if let Err(e) = write_boulder6(&scratch) {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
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
        match measure(row, rounds, &scratch, &out) {
            Some(line) => println!("{line}"),
            None => failed = true,
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    if failed {
        std::process::exit(1);
    }
}
