//! Hostile but fair input gets a clear error (file:line:col, exit 2), never a
//! panic, an abort, a hang or a NaN; and the output files of a run form a set. One test
//! per class of finding; each failed before its fix.

use crate::common::{self, polarad, spawn, stderr};
use polarad::error::Error;
use polarad::scene::Scene;
use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

const NAME: &str = "virtual/hostile.toml";

/// A small valid scene: a floor, a lamp above it, a detector grid on it.
const FLOOR: &str = r#"[materials.wall]
lambert = 0.5

[[surfaces]]
name = "floor"
type = "quad"
origin = [0.0, 0.0, 0.0]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, 1.0, 0.0]
material = "wall"

[[luminaires]]
name = "lamp"
type = "disk"
center = [0.5, 0.5, 1.0]
normal = [0.0, 0.0, -1.0]
radius = 0.1
flux = 1.0

[[detectors]]
name = "grid"
type = "grid"
origin = [0.0, 0.0, 0.0]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, 1.0, 0.0]
counts = [3, 3]
"#;

fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "{from:?} must occur once");
    text.replacen(from, to, 1)
}

fn load(text: &str) -> Result<Scene, Error> {
    Scene::from_str(text, Path::new(NAME), &[])
}

/// (line, column), 1-based, of the first occurrence of `needle`.
fn pos(text: &str, needle: &str) -> (usize, usize) {
    let i = text
        .find(needle)
        .unwrap_or_else(|| panic!("{needle:?} not in the text"));
    let line = text[..i].matches('\n').count() + 1;
    let col = i - text[..i].rfind('\n').map_or(0, |j| j + 1) + 1;
    (line, col)
}

/// The message of the input error `text` must give, which must start at the position of
/// `at` and mention each of `parts`.
fn refused_at(text: &str, at: &str, parts: &[&str]) -> String {
    let r = load(text);
    let msg = match r {
        Err(e) if e.is_input() => e.to_string(),
        Err(e) => panic!("expected an input error, got {e:?}"),
        Ok(_) => panic!("the scene loaded, but it should have been refused:\n{text}"),
    };
    let (line, col) = pos(text, at);
    assert!(
        msg.starts_with(&format!("{NAME}:{line}:{col}: ")),
        "expected {NAME}:{line}:{col}, got: {msg}"
    );
    for p in parts {
        assert!(msg.contains(p), "{msg:?} does not mention {p:?}");
    }
    msg
}

// ---------------------------------------------------------------------------------------
// Findings 1 and 2: the patch and detector counts are checked before any allocation.
// ---------------------------------------------------------------------------------------

#[test]
fn patch_and_detector_counts_are_checked_before_anything_is_allocated() {
    // patch_size = 1e-9 on a 1 m quad: 1e18 patches ("capacity overflow" before).
    let text = edit(
        FLOOR,
        "material = \"wall\"\n\n[[lum",
        "material = \"wall\"\npatch_size = 1e-9\n\n[[lum",
    );
    refused_at(
        &text,
        "1e-9",
        &["floor", "1.0e18 patches", "1000000", "MAX_PATCHES"],
    );
    // The same from [mesh].
    let text = format!("[mesh]\npatch_size = 1e-6\n{FLOOR}");
    refused_at(&text, "1e-6", &["MAX_PATCHES"]);
    // Disk rings × sectors, each within 1..=100000.
    let text = edit(
        FLOOR,
        "[[luminaires]]",
        "[[surfaces]]\ntype = \"disk\"\ncenter = [0.5, 0.5, 0.5]\nnormal = [0.0, 0.0, 1.0]\nradius = 0.1\nrings = 100000\nsectors = 100000\nmaterial = \"wall\"\n\n[[luminaires]]",
    );
    refused_at(&text, "[[surfaces]]\ntype = \"disk\"", &["MAX_PATCHES"]);
    // Grid detectors counts = [10000, 10000] (each allowed): 1e8 points.
    let text = edit(FLOOR, "counts = [3, 3]", "counts = [10000, 10000]");
    refused_at(
        &text,
        "[10000, 10000]",
        &["100000000 points", "MAX_DETECTORS"],
    );

    // On the command line, for check and solve: --set mesh.divisions=20000 (within
    // 1..=100000) gives the message at the file's line, naming the override, exit 2.
    for cmd in ["check", "solve"] {
        let o = polarad(
            &[
                cmd,
                "scenes/paper_room.toml",
                "--set",
                "mesh.divisions=20000",
                "--out",
                "/nonexistent/never",
            ][..if cmd == "check" { 4 } else { 6 }],
        );
        assert_eq!(o.status.code(), Some(2), "{cmd}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.starts_with("error: scenes/paper_room.toml:6:13: --set 'mesh.divisions=20000': surface 'room' would be cut into 2.4e9 patches"),
            "{e}"
        );
        assert!(e.contains("MAX_PATCHES"), "{e}");
    }
}

// ---------------------------------------------------------------------------------------
// Finding 4: only regular OBJ files of a bounded size are read.
// ---------------------------------------------------------------------------------------

#[test]
fn obj_files_must_be_regular_files_of_bounded_size() {
    let dir = common::empty_dir("hostile-obj");
    let fifo = dir.join("fifo.obj");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let big = dir.join("big.obj");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(polarad::scene::limits::MAX_OBJ_BYTES + 1)
        .unwrap();
    let cases = [
        ("/dev/zero".to_string(), "a character device"),
        (dir.to_str().unwrap().to_string(), "a directory"),
        (fifo.to_str().unwrap().to_string(), "a FIFO"),
        (big.to_str().unwrap().to_string(), "MAX_OBJ_BYTES"),
    ];
    for (file, why) in cases {
        let text = edit(
            FLOOR,
            "[[luminaires]]",
            &format!("[[surfaces]]\ntype = \"mesh\"\nfile = \"{file}\"\nmaterial = \"wall\"\n\n[[luminaires]]"),
        );
        // A FIFO would block open() for ever, /dev/zero read for ever.
        refused_at(&text, &format!("\"{file}\""), &["OBJ file", why]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------------------
// Finding 5: disk radii are range-checked.
// ---------------------------------------------------------------------------------------

#[test]
fn disk_radii_are_range_checked() {
    for bad in ["1e-200", "1e200", "1e-10", "2e12"] {
        let text = edit(FLOOR, "radius = 0.1", &format!("radius = {bad}"));
        refused_at(&text, bad, &["luminaire 'lamp': radius", "1e-9", "1e12"]);
        let text = edit(
            FLOOR,
            "[[luminaires]]",
            &format!("[[surfaces]]\nname = \"plate\"\ntype = \"disk\"\ncenter = [0.5, 0.5, 0.5]\nnormal = [0.0, 0.0, 1.0]\nradius = {bad}\nmaterial = \"wall\"\n\n[[luminaires]]"),
        );
        refused_at(
            &text,
            &format!("{bad}\nmaterial"),
            &["surface 'plate': radius", "MIN_RADIUS"],
        );
    }
    load(&edit(FLOOR, "radius = 0.1", "radius = 1e-6")).unwrap();
}

// ---------------------------------------------------------------------------------------
// Finding 11: coplanar overlapping surfaces are refused, naming both.
// ---------------------------------------------------------------------------------------

const RUGS: &str = r#"
[[surfaces]]
name = "rug1"
type = "quad"
origin = [0.1, 0.1, 0.0]
edge1 = [0.4, 0.0, 0.0]
edge2 = [0.0, 0.4, 0.0]
material = "wall"

[[surfaces]]
name = "rug2"
type = "quad"
origin = [0.3, 0.3, 0.0]
edge1 = [0.4, 0.0, 0.0]
edge2 = [0.0, 0.4, 0.0]
material = "wall"
"#;

#[test]
fn coplanar_overlapping_surfaces_are_refused() {
    // Two rugs off the floor, overlapping each other.
    let rugs = RUGS.replace(", 0.0]\nedge1", ", 0.01]\nedge1");
    let text = edit(
        FLOOR,
        "\n[[luminaires]]",
        &format!("{rugs}\n[[luminaires]]"),
    );
    let (l1, _) = pos(&text, "name = \"rug1\"");
    let second = text.rfind("[[surfaces]]").unwrap();
    let (l2, c2) = pos(&text[..], &text[second..second + 30]);
    let msg = load(&text).unwrap_err().to_string();
    assert!(
        msg.starts_with(&format!(
            "{NAME}:{l2}:{c2}: surface 'rug2' overlaps surface 'rug1', defined at line {}",
            l1 - 1
        )),
        "{msg}"
    );
    // A rug on the floor overlaps the floor (a quad), or a box's floor face.
    let text = edit(
        FLOOR,
        "\n[[luminaires]]",
        &format!(
            "{}\n[[luminaires]]",
            &RUGS[..RUGS.find("\n[[surfaces]]\nname = \"rug2\"").unwrap()]
        ),
    );
    let msg = load(&text).unwrap_err().to_string();
    assert!(
        msg.contains("surface 'rug1' overlaps surface 'floor'"),
        "{msg}"
    );
    let boxed = "[materials.wall]\nlambert = 0.5\n\n[[surfaces]]\nname = \"room\"\ntype = \"box\"\nmin = [0.0, 0.0, 0.0]\nmax = [1.0, 1.0, 1.0]\nmaterial = \"wall\"\n";
    let text = edit(
        FLOOR,
        FLOOR.split("\n[[luminaires]]").next().unwrap(),
        &format!(
            "{boxed}{}",
            &RUGS[..RUGS.find("\n[[surfaces]]\nname = \"rug2\"").unwrap()]
        ),
    );
    let text = edit(
        &text,
        "counts = [3, 3]",
        "counts = [3, 3]\nnormal = [0.0, 0.0, 1.0]",
    );
    let msg = load(&text).unwrap_err().to_string();
    assert!(
        msg.contains("surface 'rug1' overlaps surface 'room' (part 'room/z_min')"),
        "{msg}"
    );
    // Touching along an edge, or back to back: fine.
    let touching = RUGS
        .replace("[0.3, 0.3, 0.0]", "[0.5, 0.1, 0.01]")
        .replace("[0.1, 0.1, 0.0]", "[0.1, 0.1, 0.01]");
    load(&edit(
        FLOOR,
        "\n[[luminaires]]",
        &format!("{touching}\n[[luminaires]]"),
    ))
    .unwrap();
    let back = RUGS.replace("[0.1, 0.1, 0.0]", "[0.1, 0.1, 0.5]").replace(
        "origin = [0.3, 0.3, 0.0]\nedge1 = [0.4, 0.0, 0.0]\nedge2 = [0.0, 0.4, 0.0]",
        "origin = [0.3, 0.3, 0.5]\nedge1 = [0.0, 0.4, 0.0]\nedge2 = [0.4, 0.0, 0.0]",
    );
    load(&edit(
        FLOOR,
        "\n[[luminaires]]",
        &format!("{back}\n[[luminaires]]"),
    ))
    .unwrap();
    // Every bundled scene and corpus scene still loads.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for dir in ["scenes", "tests/fixtures/fuzz"] {
        for e in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                Scene::load(&p, &[]).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Finding 12: magnitudes where the arithmetic stops being meaningful are refused.
// ---------------------------------------------------------------------------------------

#[test]
fn magnitudes_are_bounded() {
    let mat = |extra: &str| {
        edit(
            FLOOR,
            "lambert = 0.5\n",
            &format!("lambert = 0.5\n{extra}\n"),
        )
    };
    refused_at(&mat("ior = 1e200"), "1e200", &["ior", "MAX_IOR", "1e6"]);
    refused_at(&mat("ior = 1e-7"), "1e-7", &["ior", "MIN_IOR"]);
    refused_at(
        &mat("ior = [1.5, 1e7]"),
        "[1.5, 1e7]",
        &["k must be >= 0", "MAX_IOR_K"],
    );
    refused_at(&mat("exitance = 1e200"), "1e200", &["exitance", "MAX_FLUX"]);
    refused_at(
        &edit(FLOOR, "flux = 1.0", "flux = 1e305"),
        "1e305",
        &["flux", "1e100", "MAX_FLUX"],
    );
    load(&mat("ior = [1e6, 1e6]")).unwrap();
    // mueller printed NaN with exit 0 for these.
    for args in [["--eta", "1e308"], ["--eta", "1e-308"], ["--k", "1e300"]] {
        let mut a = vec!["mueller", "--eta", "1.5", "--cos", "1,0.5,0"];
        if args[0] == "--eta" {
            a[2] = args[1];
        } else {
            a.extend(args);
        }
        let o = polarad(&a);
        assert_eq!(o.status.code(), Some(2), "{a:?}: {}", stderr(&o));
        assert!(!String::from_utf8_lossy(&o.stdout).contains("NaN"));
        assert!(stderr(&o).contains("1e6"), "{}", stderr(&o));
    }
    let o = polarad(&["mueller", "--eta", "1e6", "--k", "1e6", "--cos", "1,0.5,0"]);
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout).to_lowercase();
    assert!(!out.contains("nan") && !out.contains("inf"), "{out}");
}

// ---------------------------------------------------------------------------------------
// Finding 13: over-long arrays are refused as too-short ones are.
// ---------------------------------------------------------------------------------------

#[test]
fn over_long_arrays_are_refused() {
    let cases = [
        (
            "counts = [3, 3]",
            "counts = [3, 3, 3]",
            "[3, 3, 3]",
            "invalid length 3, expected an array of length 2",
        ),
        (
            "edge2 = [0.0, 1.0, 0.0]\nmaterial",
            "edge2 = [0.0, 1.0, 0.0, 7.0]\nmaterial",
            "[0.0, 1.0, 0.0, 7.0]",
            "invalid length 4, expected an array of length 3",
        ),
        (
            "center = [0.5, 0.5, 1.0]",
            "center = [0.5, 0.5, 1.0, 1.0]",
            "[0.5, 0.5, 1.0, 1.0]",
            "length 3",
        ),
        (
            "normal = [0.0, 0.0, -1.0]",
            "normal = [0.0, 0.0, -1.0, 0.0]",
            "[0.0, 0.0, -1.0, 0.0]",
            "length 3",
        ),
        (
            "flux = 1.0",
            "flux = 1.0\nstokes = [1, 0, 0, 0, 0]",
            "[1, 0, 0, 0, 0]",
            "invalid length 5, expected an array of length 4",
        ),
    ];
    for (from, to, at, what) in cases {
        refused_at(&edit(FLOOR, from, to), at, &[what]);
    }
    // max = [1, 1, 1, 7] of a box, vertices of four coordinates.
    let boxed = edit(FLOOR, "type = \"quad\"\norigin = [0.0, 0.0, 0.0]\nedge1 = [1.0, 0.0, 0.0]\nedge2 = [0.0, 1.0, 0.0]", "type = \"box\"\nmin = [0.0, 0.0, 0.0]\nmax = [1, 1, 1, 7]");
    refused_at(&boxed, "[1, 1, 1, 7]", &["length 3"]);
    let tri = edit(FLOOR, "type = \"quad\"\norigin = [0.0, 0.0, 0.0]\nedge1 = [1.0, 0.0, 0.0]\nedge2 = [0.0, 1.0, 0.0]", "type = \"triangle\"\nvertices = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 2.0], [0.0, 1.0, 0.0]]");
    // At the vertex that is too long.
    refused_at(&tri, "[1.0, 0.0, 0.0, 2.0]", &["length 3"]);
    // Pairs inside number-or-array values.
    let mat = |extra: &str| {
        edit(
            FLOOR,
            "lambert = 0.5\n",
            &format!("lambert = 0.5\n{extra}\n"),
        )
    };
    refused_at(
        &mat("ior = [1.5, 0.1, 3.0]"),
        "[1.5, 0.1, 3.0]",
        &["[n, k]"],
    );
    let div = edit(
        FLOOR,
        "material = \"wall\"\n\n[[lum",
        "material = \"wall\"\ndivisions = [2, 2, 2]\n\n[[lum",
    );
    refused_at(&div, "[2, 2, 2]", &["divisions"]);
}

// ---------------------------------------------------------------------------------------
// Finding 17: an error in a value that --set gave says so.
// ---------------------------------------------------------------------------------------

#[test]
fn an_error_in_a_set_value_names_the_override() {
    let o = polarad(&[
        "check",
        "scenes/paper_room.toml",
        "--set",
        "materials.wall.lambert=",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o)
            .starts_with("error: scenes/paper_room.toml:9:11: --set 'materials.wall.lambert=': "),
        "{}",
        stderr(&o)
    );
    let r = Scene::from_str(
        FLOOR,
        Path::new(NAME),
        &["luminaires.0.radius=1e300".to_string()],
    );
    let msg = r.unwrap_err().to_string();
    let (l, c) = pos(FLOOR, "0.1\nflux");
    assert!(
        msg.starts_with(&format!(
            "{NAME}:{l}:{c}: --set 'luminaires.0.radius=1e300': luminaire 'lamp': radius"
        )),
        "{msg}"
    );
}

// ---------------------------------------------------------------------------------------
// Finding 16: the outputs of a run are a set.
// ---------------------------------------------------------------------------------------

fn mc_args<'a>(out: &'a str, walks: &'a str) -> Vec<&'a str> {
    vec![
        "mc",
        "scenes/paper_room.toml",
        "--set",
        "mesh.divisions=2",
        "--walks",
        walks,
        "--threads",
        "1",
        "--quiet",
        "--out",
        out,
    ]
}

/// The names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Waits until the run holds the lock of `out` (it is past loading, into its work).
fn wait_for_lock(dir: &Path, child: &mut Child) {
    let t = Instant::now();
    while !dir.join(".out.lock").exists() {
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

fn snapshot(out: &Path) -> Vec<(String, Vec<u8>)> {
    names(out)
        .into_iter()
        .map(|n| {
            let b = std::fs::read(out.join(&n)).unwrap();
            (n, b)
        })
        .collect()
}

#[test]
fn killed_runs_leave_the_old_set_whole_and_no_litter() {
    use std::os::unix::process::ExitStatusExt;
    let dir = common::empty_dir("hostile-kill");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let first = polarad(&mc_args(o, "2000"));
    assert!(first.status.success(), "{}", stderr(&first));
    let old = snapshot(&out);
    assert_eq!(
        old.iter().map(|x| x.0.as_str()).collect::<Vec<_>>(),
        [".polarad-output", "detectors.csv", "summary.json"]
    );

    // SIGINT and SIGTERM during the run: the old set stays, nothing else is left.
    for sig in [libc::SIGINT, libc::SIGTERM] {
        let mut child = spawn(&mc_args(o, "2000000000"));
        wait_for_lock(&dir, &mut child);
        assert!(names(&dir).iter().any(|n| n.starts_with(".out.tmp")));
        unsafe { libc::kill(child.id() as i32, sig) };
        let status = child.wait().unwrap();
        assert_eq!(status.signal(), Some(sig), "{status:?}");
        assert_eq!(names(&dir), ["out"], "litter after signal {sig}");
        assert_eq!(snapshot(&out), old);
    }

    // SIGKILL cannot be caught: the old set stays whole; the next run takes over the
    // dead run's lock and removes its leftovers.
    let mut child = spawn(&mc_args(o, "2000000000"));
    wait_for_lock(&dir, &mut child);
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(snapshot(&out), old);
    let next = polarad(&mc_args(o, "3000"));
    assert!(next.status.success(), "{}", stderr(&next));
    assert_eq!(names(&dir), ["out"]);
    let new = snapshot(&out);
    assert_eq!(
        new.iter().map(|x| x.0.as_str()).collect::<Vec<_>>(),
        [".polarad-output", "detectors.csv", "summary.json"]
    );
    assert_ne!(new, old);

    // A solve into the mc directory replaces the whole set (no stale file of another run).
    let s = polarad(&[
        "solve",
        "scenes/paper_room.toml",
        "--set",
        "mesh.divisions=2",
        "--quiet",
        "--out",
        o,
    ]);
    assert!(s.status.success(), "{}", stderr(&s));
    assert_eq!(
        names(&out),
        [
            ".polarad-output",
            "detectors.csv",
            "patches.csv",
            "summary.json"
        ]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_second_run_into_the_same_out_fails_clearly() {
    let dir = common::empty_dir("hostile-lock");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let mut child = spawn(&mc_args(o, "2000000000"));
    wait_for_lock(&dir, &mut child);
    let second = polarad(&mc_args(o, "1000"));
    assert_eq!(second.status.code(), Some(1));
    let e = stderr(&second);
    assert!(
        e.contains(&format!(
            "--out {o}: another polarad run (pid {}) is writing there",
            child.id()
        )),
        "{e}"
    );
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    child.wait().unwrap();
    assert_eq!(names(&dir), Vec::<String>::new());
    // A directory with files polarad did not write is not replaced.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let r = polarad(&mc_args(o, "1000"));
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("holds 'notes.txt'"), "{}", stderr(&r));
    assert_eq!(names(&out), ["notes.txt"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Finding 6: in a closed lossless box (reflectance 1) a walk never ended, even with
/// `--walks 1`, and LU returned a number for a singular system. Both solvers now refuse
/// the scene before any work (`Scene::check_steady_state`), with exit 2; an open box of
/// the same walls still runs. (Walks are also capped at MAX_COLLISIONS collisions.)
#[test]
fn a_closed_lossless_enclosure_is_refused_not_hung() {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/lossless_box.toml");
    let dir = std::env::temp_dir().join(format!("polarad-lossless-{}", std::process::id()));
    let o = polarad(&[
        "mc",
        scene.to_str().unwrap(),
        "--walks",
        "1",
        "--out",
        dir.join("mc").to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("closed lossless enclosure"), "{err}");
    assert!(!dir.join("mc").exists(), "no output set from a failed run");
    for solver in ["gauss-seidel", "lu"] {
        let o = polarad(&[
            "solve",
            scene.to_str().unwrap(),
            "--solver",
            solver,
            "--out",
            dir.join(solver).to_str().unwrap(),
        ]);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{solver}: {}",
            String::from_utf8_lossy(&o.stdout)
        );
        assert!(String::from_utf8_lossy(&o.stderr).contains("closed lossless enclosure"));
    }
    // Reflectance 1 − 1e-9: a steady state exists, but a walk lasts ~10⁹ collisions; it is
    // stopped at MAX_COLLISIONS (10⁶) and the run fails instead of hanging.
    let long = polarad(&[
        "mc",
        scene.to_str().unwrap(),
        "--set",
        "materials.white.lambert=0.999999999",
        "--walks",
        "1",
        "--out",
        dir.join("long").to_str().unwrap(),
    ]);
    assert_eq!(long.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&long.stderr).contains("MAX_COLLISIONS"));
    // The same box with walls of reflectance 0.999: a steady state exists.
    let open = polarad(&[
        "mc",
        scene.to_str().unwrap(),
        "--set",
        "materials.white.lambert=0.999",
        "--walks",
        "2000",
        "--out",
        dir.join("open").to_str().unwrap(),
    ]);
    assert_eq!(
        open.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&open.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
