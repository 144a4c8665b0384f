//! `mpirun -n K polarad mc` (cargo feature `mpi`): the outputs are bit for bit those of one
//! process with `--threads 1` — detectors.csv byte for byte, the raw tallies (and a
//! shard's blocks.json) bit for bit — for K = 2 and 3, every estimator, a shard, more ranks
//! than blocks, and an axis frame; an input error on every rank ends the job with exit 2
//! instead of hanging. Needs an MPI installation (`.ci/run` installs Open MPI):
//! `cargo test --release --features mpi --test mpi`.
#![cfg(feature = "mpi")]

#[path = "common/mod.rs"]
mod common;
use common::text;

use polarad::report::records::{from_json, McSummary};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const ROOM: &str = "scenes/metal_room.toml";
const SMALL: &str = "mesh.divisions=3";
/// 4 blocks, the last one short (1000 walks).
const WALKS: &str = "13288";

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_polarad")
}

/// Runs `cmd`, failing the test (and killing it) after `limit`: a hang is a failure.
fn run_limited(mut cmd: Command, limit: Duration) -> Output {
    let mut child = cmd
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("cannot start the command (is MPI installed? see .ci/run)");
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "{cmd:?} still running after {limit:?}\nstdout:\n{}\nstderr:\n{}",
                text(&o.stdout),
                text(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `mpirun -n K polarad ARGS` (Open MPI: allowed as root, and oversubscribed, since a
/// 2-core machine runs 3 ranks).
fn mpirun(k: usize, args: &[&str]) -> Output {
    let version = Command::new("mpirun")
        .arg("--version")
        .output()
        .expect("mpirun not found: install MPI (Debian: openmpi-bin libopenmpi-dev)");
    let mut cmd = Command::new("mpirun");
    if text(&version.stdout).contains("Open MPI") {
        cmd.arg("--oversubscribe")
            .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
    }
    cmd.args(["-n", &k.to_string(), bin()]).args(args);
    run_limited(cmd, Duration::from_secs(120))
}

fn alone(args: &[&str]) -> Output {
    let mut cmd = Command::new(bin());
    cmd.args(args);
    run_limited(cmd, Duration::from_secs(120))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The same bits: detectors.csv (and blocks.json) byte for byte, and the tallies,
/// counts and collisions of summary.json equal as numbers read back exactly.
fn assert_same(one: &Path, many: &Path, ranks: usize) {
    for f in ["detectors.csv", "blocks.json"] {
        let (a, b) = (one.join(f), many.join(f));
        if a.exists() || b.exists() {
            assert_eq!(
                std::fs::read(&a).unwrap(),
                std::fs::read(&b).unwrap(),
                "{f} of {} and {} differ",
                one.display(),
                many.display()
            );
        }
    }
    let a: McSummary = from_json(&one.join("summary.json")).unwrap();
    let b: McSummary = from_json(&many.join("summary.json")).unwrap();
    assert_eq!(a.tallies, b.tallies);
    assert_eq!(
        (a.walks, a.collisions, a.local_estimates),
        (b.walks, b.collisions, b.local_estimates)
    );
    assert_eq!((&a.fingerprint, &a.blocks), (&b.fingerprint, &b.blocks));
    assert_eq!(a.mpi_ranks, None);
    assert_eq!(b.mpi_ranks, Some(ranks));
}

#[test]
fn mpi_runs_are_bit_identical_to_one_process() {
    let d = common::empty_dir("mpi-runs");
    let base = ["-q", "mc", ROOM, "--set", SMALL, "--seed", "7"];
    // The adjoint estimator runs one path per detector (61 here) per walk: 2 blocks.
    let cases: [(&str, &str, &[&str]); 4] = [
        ("forward", WALKS, &[]),
        (
            "adjoint",
            "5000",
            &["--estimator", "adjoint", "--mode", "patches"],
        ),
        (
            "combined-shard",
            WALKS,
            &["--estimator", "combined", "--blocks", "1..4"],
        ),
        ("axis", WALKS, &["--frame", "axis:0,1,0"]),
    ];
    for (tag, walks, extra) in cases {
        let one = d.join(format!("{tag}-1"));
        let mut args: Vec<&str> = base.to_vec();
        args.extend_from_slice(&["--walks", walks]);
        args.extend_from_slice(extra);
        let mut a1 = args.clone();
        a1.extend_from_slice(&["--threads", "1", "--out", s(&one)]);
        common::assert_exit(&alone(&a1), 0, &format!("{tag}: one process"));
        for k in [2, 3] {
            let many = d.join(format!("{tag}-{k}"));
            let mut ak = args.clone();
            ak.extend_from_slice(&["--out", s(&many)]);
            let o = mpirun(k, &ak);
            common::assert_exit(&o, 0, &format!("{tag}: mpirun -n {k}"));
            assert!(
                text(&o.stdout).contains(&format!("MPI: {k} ranks")),
                "{tag}: {}",
                text(&o.stdout)
            );
            assert_same(&one, &many, k);
        }
    }
    // More ranks than blocks (2 blocks, 3 ranks): a rank with no blocks still agrees.
    let one = d.join("few-1");
    let many = d.join("few-3");
    let args = ["-q", "mc", ROOM, "--set", SMALL, "--walks", "5000"];
    let mut a1 = args.to_vec();
    a1.extend_from_slice(&["--threads", "1", "--out", s(&one)]);
    common::assert_exit(&alone(&a1), 0, "few blocks: one process");
    let mut ak = args.to_vec();
    ak.extend_from_slice(&["--out", s(&many)]);
    common::assert_exit(&mpirun(3, &ak), 0, "few blocks: mpirun -n 3");
    assert_same(&one, &many, 3);
}

#[test]
fn an_error_on_every_rank_ends_the_job_with_its_exit_code() {
    let d = common::empty_dir("mpi-bad");
    let o = mpirun(
        2,
        &[
            "-q",
            "mc",
            "tests/fixtures/bad_scene.toml",
            "--walks",
            "100",
            "--out",
            s(&d.join("o")),
        ],
    );
    assert_eq!(o.status.code(), Some(2), "stderr:\n{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("error (MPI rank"),
        "{}",
        text(&o.stderr)
    );
    assert!(!d.join("o").join("summary.json").exists());
}
