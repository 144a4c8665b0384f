//! Output directories: nothing of the user's is ever deleted or overwritten, and the
//! files of a run are written whole or not at all. polarad replaces an existing `--out`
//! only when it is empty or carries polarad's mark (`.polarad-output`) and holds nothing
//! else; a symbolic link is followed; a merge or compare never writes over its input; the
//! lock of an `--out` is taken over only from a run known to be dead; SIGHUP cleans up
//! like SIGTERM. Each test failed before its fix. Run in release:
//! `cargo test --release --test integration output_sets::`.

use polarad::report::records::{from_json, BlocksRecord};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::common;
use common::{assert_exit, polarad, spawn, text};

const ROOM: &str = "scenes/paper_room.toml";
const SMALL: &str = "mesh.divisions=2";
const MARKER: &str = ".polarad-output";

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn mc_args<'a>(out: &'a str, walks: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "-q",
        "mc",
        ROOM,
        "--set",
        SMALL,
        "--walks",
        walks,
        "--threads",
        "1",
    ];
    v.extend_from_slice(extra);
    v.extend_from_slice(&["--out", out]);
    v
}

fn mc(out: &Path, walks: &str, extra: &[&str]) -> Output {
    polarad(&mc_args(s(out), walks, extra))
}

/// The names in `dir`, sorted (hidden ones too).
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

// ---------------------------------------------------------------------------------------
// Ownership of --out: by polarad's mark, not by file names.
// ---------------------------------------------------------------------------------------

/// A user's file named like one of polarad's outputs was deleted by mc, solve and export
/// (ownership was judged by the file name); bench.csv was refused. Now any directory
/// without polarad's mark is refused (exit 2), its files untouched, whatever their names.
#[test]
fn user_files_with_polarad_names_are_never_replaced() {
    let d = common::empty_dir("outsets-names");
    let mine = d.join("mine");
    for name in [
        "detectors.csv",
        "summary.json",
        "patches.csv",
        "blocks.json",
        "compare.csv",
        "sweep.csv",
        "A.mtx",
        "system.json",
        "bench.csv",
    ] {
        std::fs::create_dir_all(&mine).unwrap();
        let f = mine.join(name);
        std::fs::write(&f, "x,y,z,I,Q,U,V\nmine\n").unwrap();
        for cmd in [
            mc_args(s(&mine), "1000", &[]),
            vec!["-q", "solve", ROOM, "--set", SMALL, "--out", s(&mine)],
            vec!["-q", "export", ROOM, "--set", SMALL, "--out", s(&mine)],
        ] {
            let o = polarad(&cmd);
            assert_exit(
                &o,
                2,
                &format!("{} into a directory holding {name}", cmd[1]),
            );
            let e = text(&o.stderr);
            assert!(
                e.contains(&format!("holds '{name}'")) && e.contains(MARKER),
                "{e}"
            );
            assert_eq!(read(&f), "x,y,z,I,Q,U,V\nmine\n", "{name} changed");
            assert_eq!(names(&mine), [name]);
        }
        std::fs::remove_dir_all(&mine).unwrap();
    }

    // A directory polarad wrote is replaced; with a file added or changed it is not.
    let out = d.join("out");
    assert_exit(&mc(&out, "1000", &[]), 0, "mc into a new directory");
    assert_eq!(names(&out), [MARKER, "detectors.csv", "summary.json"]);
    let marker = read(&out.join(MARKER));
    assert!(
        marker.contains("\"detectors.csv\"") && marker.contains("\"mc\""),
        "{marker}"
    );
    assert_exit(&mc(&out, "2000", &[]), 0, "mc into its own result");
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let o = mc(&out, "1000", &[]);
    assert_exit(&o, 2, "a result with a file added");
    assert!(
        text(&o.stderr).contains("holds 'notes.txt'"),
        "{}",
        text(&o.stderr)
    );
    std::fs::remove_file(out.join("notes.txt")).unwrap();
    let before = read(&out.join("summary.json"));
    std::fs::write(out.join("detectors.csv"), "my own numbers\n").unwrap();
    let o = mc(&out, "1000", &[]);
    assert_exit(&o, 2, "a result with a file changed");
    assert!(
        text(&o.stderr).contains("'detectors.csv' is not the file polarad wrote"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(read(&out.join("detectors.csv")), "my own numbers\n");
    assert_eq!(read(&out.join("summary.json")), before);
    // A result of an older polarad (no mark) is refused too, with what to do.
    std::fs::remove_file(out.join("detectors.csv")).unwrap();
    std::fs::remove_file(out.join(MARKER)).unwrap();
    let o = mc(&out, "1000", &[]);
    assert_exit(&o, 2, "an unmarked result");
    assert!(text(&o.stderr).contains("choose a new or empty one"));
    // An empty directory is fine.
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert_exit(&mc(&empty, "1000", &[]), 0, "mc into an empty directory");
    let _ = std::fs::remove_dir_all(&d);
}

/// `--out LINK` to a result directory replaced the link by a real directory and left its
/// target stale. Now the link is followed: the target is replaced (atomically, as any
/// --out) and the link kept. A link to a user's directory or to nothing is refused.
#[test]
fn a_symlinked_out_is_followed_and_kept() {
    let d = common::empty_dir("outsets-link");
    let (target, link) = (d.join("target"), d.join("link"));
    assert_exit(&mc(&target, "1000", &[]), 0, "mc into the target");
    let old = read(&target.join("summary.json"));
    std::os::unix::fs::symlink(&target, &link).unwrap();
    assert_exit(
        &mc(&link, "2000", &["--seed", "5"]),
        0,
        "mc through the link",
    );
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    let new = read(&target.join("summary.json"));
    assert_ne!(new, old, "the target was not updated");
    assert!(new.contains("\"seed\": 5"), "{new}");
    assert_eq!(names(&d), ["link", "target"], "litter");

    // To a user's directory: refused, untouched.
    let user = d.join("user");
    std::fs::create_dir_all(&user).unwrap();
    std::fs::write(user.join("summary.json"), "mine").unwrap();
    let ulink = d.join("ulink");
    std::os::unix::fs::symlink(&user, &ulink).unwrap();
    assert_exit(
        &mc(&ulink, "1000", &[]),
        2,
        "mc through a link to a user directory",
    );
    assert_eq!(read(&user.join("summary.json")), "mine");
    // To nothing: refused, nothing made.
    let dangling = d.join("dangling");
    std::os::unix::fs::symlink(d.join("nowhere"), &dangling).unwrap();
    let o = mc(&dangling, "1000", &[]);
    assert_exit(&o, 2, "mc through a dangling link");
    assert!(
        text(&o.stderr).contains("symbolic link"),
        "{}",
        text(&o.stderr)
    );
    assert!(!d.join("nowhere").exists());
    let _ = std::fs::remove_dir_all(&d);
}

// ---------------------------------------------------------------------------------------
// compare --out and merge --out
// ---------------------------------------------------------------------------------------

/// `compare --out DIR` wrote into any directory and overwrote a user's compare.csv. Now
/// its files are an output set like every command's; `--out` an input is refused.
#[test]
fn compare_writes_a_set_and_never_over_user_files_or_its_inputs() {
    let d = common::empty_dir("outsets-compare");
    let (a, b) = (d.join("a"), d.join("b"));
    assert_exit(&mc(&a, "4000", &[]), 0, "mc a");
    assert_exit(&mc(&b, "4000", &["--seed", "2"]), 0, "mc b");
    let user = d.join("user");
    std::fs::create_dir_all(&user).unwrap();
    std::fs::write(user.join("compare.csv"), "mine").unwrap();
    let o = polarad(&["compare", s(&a), s(&b), "--out", s(&user)]);
    assert_exit(&o, 2, "compare into a user directory");
    assert_eq!(read(&user.join("compare.csv")), "mine");
    assert_eq!(names(&user), ["compare.csv"]);

    let before = read(&a.join("detectors.csv"));
    for out in [&a, &b] {
        let o = polarad(&["compare", s(&a), s(&b), "--out", s(out)]);
        assert_exit(&o, 2, "compare --out one of its inputs");
        assert!(
            text(&o.stderr).contains("is the input"),
            "{}",
            text(&o.stderr)
        );
    }
    assert_eq!(read(&a.join("detectors.csv")), before);

    let out = d.join("cmp");
    let o = polarad(&[
        "compare",
        s(&a),
        s(&b),
        "--out",
        s(&out),
        "--max-z",
        "1e-300",
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o.stderr));
    assert_eq!(
        names(&out),
        [MARKER, "compare.csv", "compare.png", "compare.svg"]
    );
    // --max-z 1e-300 printed as given, not as 300 digits.
    let so = text(&o.stdout);
    let last = so.lines().last().unwrap();
    assert!(last.ends_with("> --max-z 1e-300"), "{last}");
    // A second compare replaces its own set.
    let o = polarad(&["compare", s(&a), s(&a), "--out", s(&out)]);
    assert_exit(&o, 0, "compare into its own result");
    let _ = std::fs::remove_dir_all(&d);
}

/// `merge A S2 --out A` replaced its input A (exit 0): A's blocks.json was gone and A
/// could not be merged again. Now refused (exit 2), also through another spelling.
#[test]
fn merge_never_writes_over_an_input() {
    let d = common::empty_dir("outsets-merge");
    let (a, s2) = (d.join("A"), d.join("S2"));
    assert_exit(&mc(&a, "8192", &["--blocks", "0..1"]), 0, "shard A");
    assert_exit(&mc(&s2, "4096", &["--seed", "2"]), 0, "run S2");
    let blocks = read(&a.join("blocks.json"));
    let other = format!("{}/../A", s(&s2));
    for out in [s(&a), other.as_str()] {
        let o = polarad(&["-q", "merge", s(&a), s(&s2), "--out", out]);
        assert_exit(&o, 2, "merge --out an input");
        assert!(
            text(&o.stderr).contains("is the input"),
            "{}",
            text(&o.stderr)
        );
    }
    assert_eq!(read(&a.join("blocks.json")), blocks);
    let o = polarad(&["-q", "merge", s(&a), s(&s2), "--out", s(&d.join("m"))]);
    assert_exit(&o, 0, "merge elsewhere");
    let _ = std::fs::remove_dir_all(&d);
}

/// Misleading merges: an edited block index was reported as "its blocks hold N walks,
/// the summary N"; a negative sum_sq was taken as a standard error of 0 and the merge
/// called bit for bit; a shard of exactly 1 walk was refused, so a run of 4096·k + 1
/// walks could not be completed from shards.
#[test]
fn merge_names_what_is_wrong_and_takes_one_walk_shards() {
    let d = common::empty_dir("outsets-merge-msg");
    let (s0, s1, full) = (d.join("s0"), d.join("s1"), d.join("full"));
    assert_exit(&mc(&s0, "4097", &["--blocks", "0..1"]), 0, "shard 0..1");
    let o = mc(&s1, "4097", &["--blocks", "1..2"]);
    assert_exit(&o, 0, "a shard of one walk");
    assert!(
        text(&o.stdout).contains("no detectors.csv"),
        "{}",
        text(&o.stdout)
    );
    assert_eq!(names(&s1), [MARKER, "blocks.json", "summary.json"]);
    assert_exit(&mc(&full, "4097", &[]), 0, "the whole run");
    let m = d.join("m");
    let o = polarad(&["-q", "merge", s(&s0), s(&s1), "--out", s(&m)]);
    assert_exit(&o, 0, "merge with a one-walk shard");
    assert!(text(&o.stdout).contains("bit for bit the single run"));
    assert_eq!(
        read(&m.join("detectors.csv")),
        read(&full.join("detectors.csv"))
    );

    // An edited block index.
    let bad = d.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    for f in ["summary.json", "blocks.json"] {
        std::fs::copy(s0.join(f), bad.join(f)).unwrap();
    }
    let blocks = read(&s0.join("blocks.json"));
    std::fs::write(
        bad.join("blocks.json"),
        blocks.replace("\"index\": 0", "\"index\": 1"),
    )
    .unwrap();
    let o = polarad(&["-q", "merge", s(&bad), s(&s1), "--out", s(&d.join("x"))]);
    assert_exit(&o, 2, "an edited block index");
    let e = text(&o.stderr);
    assert!(
        e.contains("block 1, outside the summary's blocks 0..1"),
        "{e}"
    );

    // A negative sum of squares.
    let mut rec: BlocksRecord = from_json(&s0.join("blocks.json")).unwrap();
    rec.blocks[0].sum_sq[3][0] = -rec.blocks[0].sum_sq[3][0].abs() - 1.0;
    std::fs::write(
        bad.join("blocks.json"),
        polarad::report::records::to_json(&rec).unwrap(),
    )
    .unwrap();
    let o = polarad(&["-q", "merge", s(&bad), s(&s1), "--out", s(&d.join("x"))]);
    assert_exit(&o, 2, "a negative sum_sq");
    let e = text(&o.stderr);
    assert!(
        e.contains("block 0, detector 3") && e.contains("sum_sq"),
        "{e}"
    );
    assert!(!d.join("x").exists());
    let _ = std::fs::remove_dir_all(&d);
}

// ---------------------------------------------------------------------------------------
// The lock
// ---------------------------------------------------------------------------------------

fn lock_text(host: &str, boot_id: &str, pid: i64) -> String {
    let ns = std::fs::read_link("/proc/self/ns/pid").unwrap();
    format!(
        "polarad-lock 1\nhost {host}\nboot_id {boot_id}\npid_ns {}\npid {pid}\nstart 1\nwritten {}\n",
        ns.display(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs()
    )
}

fn this_host() -> String {
    let mut buf = [0u8; 256];
    unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    let n = buf.iter().position(|&b| b == 0).unwrap();
    String::from_utf8_lossy(&buf[..n]).into_owned()
}

fn boot_id() -> String {
    read(Path::new("/proc/sys/kernel/random/boot_id"))
        .trim()
        .to_string()
}

/// A pid that is not alive here (a reaped child's).
fn dead_pid() -> i64 {
    let mut c = Command::new("true").spawn().unwrap();
    c.wait().unwrap();
    c.id() as i64
}

/// The lock judged liveness by pid alone: a run whose pid this process cannot see (a
/// container, another pid namespace, another machine) was taken for dead, its lock taken
/// over and its temporary directory deleted; and a lock whose pid had been reused blocked
/// every later run. Now a lock is held with flock while its run lives: a held lock is
/// never taken over, whatever its pid; one of another machine (boot id) neither, with a
/// message saying how to remove it; a lock nobody holds, of this machine, is stale.
#[test]
fn a_lock_is_taken_over_only_from_a_run_known_to_be_dead() {
    use std::os::unix::io::AsRawFd;
    let d = common::empty_dir("outsets-lock");
    let out = d.join("out");
    let lock = d.join(".out.lock");
    let running = d.join(".out.tmp4000000");

    // A live run in another pid namespace: its pid is dead here, but it holds the flock.
    let pid = dead_pid();
    std::fs::write(&lock, lock_text(&this_host(), &boot_id(), pid)).unwrap();
    std::fs::create_dir_all(&running).unwrap();
    std::fs::write(running.join("detectors.csv"), "being written").unwrap();
    let held = std::fs::File::open(&lock).unwrap();
    assert_eq!(
        unsafe { libc::flock(held.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) },
        0
    );
    let o = mc(&out, "1000", &[]);
    assert_exit(&o, 1, "mc while a run of another namespace holds the lock");
    assert!(
        text(&o.stderr).contains(&format!("another polarad run (pid {pid}) is writing there")),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(read(&running.join("detectors.csv")), "being written");
    drop(held);

    // A run on another machine (another boot id): never taken over; the message says how.
    std::fs::write(
        &lock,
        lock_text("node7", "00000000-0000-0000-0000-000000000000", 12),
    )
    .unwrap();
    let o = mc(&out, "1000", &[]);
    assert_exit(&o, 1, "mc while a run of another machine holds the lock");
    let e = text(&o.stderr);
    assert!(
        e.contains("another machine (host node7, pid 12)")
            && e.contains(&format!("remove {}", lock.display())),
        "{e}"
    );
    assert_eq!(read(&running.join("detectors.csv")), "being written");

    // Left by a dead run of this machine whose pid is now another process's (pid 1 is
    // always alive): stale, taken over, the dead run's leftovers removed.
    std::fs::write(&lock, lock_text(&this_host(), &boot_id(), 1)).unwrap();
    let o = mc(&out, "1000", &[]);
    assert_exit(&o, 0, "mc after a run whose pid was reused");
    assert_eq!(names(&d), ["out"]);
    let _ = std::fs::remove_dir_all(&d);
}

/// The scenario itself, where the machine allows it (root and util-linux's `unshare`): a
/// run in a new pid namespace does not take over a live run's lock.
#[test]
fn a_run_in_another_pid_namespace_does_not_take_a_live_lock() {
    let probe = Command::new("unshare")
        .args(["-p", "-f", "--mount-proc", "true"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        eprintln!("unshare -p is not available here: the namespace case is covered by a_lock_is_taken_over_only_from_a_run_known_to_be_dead");
        return;
    }
    let d = common::empty_dir("outsets-ns");
    let out = d.join("out");
    let mut first = spawn(&mc_args(s(&out), "2000000000", &[]));
    wait_for(&d.join(".out.lock"), &mut first);
    let o = Command::new("unshare")
        .args(["-p", "-f", "--mount-proc", env!("CARGO_BIN_EXE_polarad")])
        .args(&mc_args(s(&out), "1000", &[])[..])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_exit(&o, 1, "mc from another pid namespace");
    assert!(first.try_wait().unwrap().is_none(), "the first run died");
    assert!(names(&d).iter().any(|n| n.starts_with(".out.tmp")));
    unsafe { libc::kill(first.id() as i32, libc::SIGTERM) };
    first.wait().unwrap();
    assert_eq!(names(&d), Vec::<String>::new());
    let _ = std::fs::remove_dir_all(&d);
}

// ---------------------------------------------------------------------------------------
// Signals
// ---------------------------------------------------------------------------------------

fn wait_for(lock: &Path, child: &mut Child) {
    let t = Instant::now();
    while !lock.exists() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        // A guard against a run that never takes its lock (a hang), not a speed check.
        assert!(
            t.elapsed() < Duration::from_secs(300),
            "no lock after 300 s"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(200));
}

/// SIGHUP (a closed terminal) left `.out.lock` and `.out.tmpPID` behind; it now cleans up
/// like SIGTERM. A run started with SIGHUP ignored (`nohup`) keeps running.
#[test]
fn sighup_cleans_up_and_nohup_is_respected() {
    use std::os::unix::process::{CommandExt, ExitStatusExt};
    let d = common::empty_dir("outsets-hup");
    let out = d.join("out");
    assert_exit(&mc(&out, "1000", &[]), 0, "first run");
    let old = read(&out.join("summary.json"));
    // A run with SIGHUP's disposition set to `hup` (the default, or ignored as under a
    // test harness started with `nohup`, which the child would otherwise inherit).
    let start = |hup: libc::sighandler_t| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_polarad"));
        cmd.args(mc_args(s(&out), "2000000000", &[]))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        unsafe {
            cmd.pre_exec(move || {
                libc::signal(libc::SIGHUP, hup);
                Ok(())
            });
        }
        cmd.spawn().unwrap()
    };
    let mut child = start(libc::SIG_DFL);
    wait_for(&d.join(".out.lock"), &mut child);
    unsafe { libc::kill(child.id() as i32, libc::SIGHUP) };
    // A run that outlives the signal by 60 s has ignored it: fail rather than hang.
    let t0 = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if t0.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the run was still going 60 s after SIGHUP");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.signal(), Some(libc::SIGHUP), "{status:?}");
    assert_eq!(names(&d), ["out"], "litter after SIGHUP");
    assert_eq!(read(&out.join("summary.json")), old);

    let mut child = start(libc::SIG_IGN);
    wait_for(&d.join(".out.lock"), &mut child);
    unsafe { libc::kill(child.id() as i32, libc::SIGHUP) };
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        child.try_wait().unwrap().is_none(),
        "an ignored SIGHUP ended the run"
    );
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    child.wait().unwrap();
    assert_eq!(names(&d), ["out"]);
    let _ = std::fs::remove_dir_all(&d);
}
