//! The `polarad` command line: exit codes (0 ok, 2 bad input, 1 other failure), where
//! messages go, and the formats of `check` and `mueller`.

use crate::common::{self, assert_exit, polarad, stderr, stdout};
use std::path::Path;
use std::process::Command;

/// 1-based (line, column) where `needle` + `offset` bytes lies in `text`.
fn pos_of(text: &str, needle: &str, offset: usize) -> (usize, usize) {
    assert_eq!(
        text.matches(needle).count(),
        1,
        "{needle:?} must occur once"
    );
    let at = text.find(needle).unwrap() + offset;
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().unwrap().chars().count() + 1;
    (line, col)
}

#[test]
fn check_paper_room() {
    let path = "scenes/paper_room.toml";
    let o = polarad(&["check", path]);
    assert_exit(&o, 0, "check paper_room");
    let out = stdout(&o);
    // The expected patch count, from the file: one box of 6 faces, divisions² patches each.
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(path)).unwrap();
    let v: toml::Table = text.parse().unwrap();
    let surfaces = v["surfaces"].as_array().unwrap();
    assert_eq!(surfaces.len(), 1);
    assert_eq!(surfaces[0]["type"].as_str(), Some("box"));
    assert!(surfaces[0].get("divisions").is_none() && surfaces[0].get("patch_size").is_none());
    let div = v["mesh"]["divisions"].as_integer().unwrap() as usize;
    let patches = 6 * div * div;
    let line = out
        .lines()
        .find(|l| l.starts_with("patches"))
        .unwrap_or_else(|| panic!("no 'patches' line in:\n{out}"));
    let words: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(words.get(1), Some(&patches.to_string().as_str()), "{line}");
    assert!(
        line.contains(&format!("({} unknowns)", 4 * patches)),
        "{line}"
    );
    assert!(out.contains("paper_room.toml"), "{out}");
    assert!(out.lines().any(|l| l.trim() == "ok"), "{out}");
    assert!(stderr(&o).is_empty(), "unexpected stderr: {}", stderr(&o));
}

#[test]
fn check_with_an_override() {
    let o = polarad(&[
        "check",
        "scenes/paper_room.toml",
        "--set",
        "mesh.divisions=3",
    ]);
    assert_exit(&o, 0, "check --set mesh.divisions=3");
    assert!(
        stdout(&o)
            .lines()
            .any(|l| l.starts_with("patches") && l.split_whitespace().nth(1) == Some("54")),
        "{}",
        stdout(&o)
    );
}

#[test]
fn check_bad_scene() {
    let path = "tests/fixtures/bad_scene.toml";
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(path)).unwrap();
    let (line, col) = pos_of(&text, "lambert = 1.25", "lambert = ".len());
    let o = polarad(&["check", path]);
    assert_exit(&o, 2, "check bad_scene");
    let err = stderr(&o);
    assert!(
        err.contains(&format!("{path}:{line}:{col}:")),
        "expected {path}:{line}:{col}: in stderr:\n{err}"
    );
    assert!(err.contains("lambert") && err.contains("[0, 1]"), "{err}");
    assert!(!stdout(&o).contains("ok"), "stdout: {}", stdout(&o));
}

#[test]
fn check_missing_file() {
    let o = polarad(&["check", "tests/fixtures/no_such_scene.toml"]);
    assert_exit(&o, 2, "check missing file");
    assert!(stderr(&o).contains("no_such_scene.toml"), "{}", stderr(&o));
}

#[test]
fn check_bad_set_syntax() {
    for bad in [
        "materials.wall.fresnel_fraction",
        "=0.3",
        "materials..lambert=0.3",
    ] {
        let o = polarad(&["check", "scenes/paper_room.toml", "--set", bad]);
        assert_exit(&o, 2, &format!("--set {bad}"));
        let err = stderr(&o);
        assert!(err.contains("--set") && err.contains(bad), "{err}");
    }
    let o = polarad(&[
        "check",
        "scenes/paper_room.toml",
        "--set",
        "materials.nope.lambert=0.3",
    ]);
    assert_exit(&o, 2, "--set to a missing path");
    assert!(stderr(&o).contains("nope"), "{}", stderr(&o));
}

/// Fresnel reflectances (Rs, Rp) of a dielectric of index n at incidence cosine c.
fn fresnel(n: f64, c: f64) -> (f64, f64) {
    let s2 = 1.0 - c * c;
    let ct = (1.0 - s2 / (n * n)).sqrt();
    let rs = (c - n * ct) / (c + n * ct);
    let rp = (n * c - ct) / (n * c + ct);
    (rs * rs, rp * rp)
}

#[test]
fn mueller_csv() {
    let o = polarad(&["mueller", "--eta", "1.5", "--cos", "1,0.5"]);
    assert_exit(&o, 0, "mueller");
    let out = stdout(&o);
    let lines: Vec<&str> = out.lines().collect();
    let mut header = vec!["cos".to_string()];
    for r in 0..4 {
        for c in 0..4 {
            header.push(format!("m{r}{c}"));
        }
    }
    assert_eq!(lines[0], header.join(","));
    assert_eq!(lines.len(), 3, "{out}");
    let rows: Vec<Vec<f64>> = lines[1..]
        .iter()
        .map(|l| {
            l.split(',')
                .map(|x| {
                    x.parse::<f64>()
                        .unwrap_or_else(|_| panic!("bad number {x:?} in {l}"))
                })
                .collect()
        })
        .collect();
    for r in &rows {
        assert_eq!(r.len(), 17, "{r:?}");
    }
    assert_eq!(rows[0][0], 1.0);
    assert_eq!(rows[1][0], 0.5);
    // Normal incidence: R = ((n − 1)/(n + 1))² = 0.04, unpolarizing.
    assert!((rows[0][1] - 0.04).abs() < 1e-6, "m00 = {}", rows[0][1]);
    assert!(
        rows[0][2].abs() < 1e-9 && rows[0][5].abs() < 1e-9,
        "{:?}",
        rows[0]
    );
    // At cos = 0.5: m00 = (Rs + Rp)/2 and |m01| = |Rs − Rp|/2 (row-major: m01 is entry 2).
    let (rs, rp) = fresnel(1.5, 0.5);
    assert!(
        (rows[1][1] - 0.5 * (rs + rp)).abs() < 1e-8,
        "m00 = {} vs {}",
        rows[1][1],
        0.5 * (rs + rp)
    );
    assert!(
        (rows[1][2].abs() - 0.5 * (rs - rp).abs()).abs() < 1e-8,
        "m01 = {}",
        rows[1][2]
    );
    assert!(
        (rows[1][6] - rows[1][1]).abs() < 1e-8,
        "m11 = {} must equal m00",
        rows[1][6]
    );
    assert!(
        (rows[1][5] - rows[1][2]).abs() < 1e-8,
        "m10 = {} must equal m01",
        rows[1][5]
    );
    // m22 = m33 = ±sqrt(Rs Rp) (no phase shift for a real index), m23 = m32 = 0.
    assert!(
        (rows[1][11].abs() - (rs * rp).sqrt()).abs() < 1e-8,
        "m22 = {}",
        rows[1][11]
    );
    assert!(
        (rows[1][16] - rows[1][11]).abs() < 1e-9
            && rows[1][12].abs() < 1e-9
            && rows[1][15].abs() < 1e-9
    );
    for idx in [3, 4, 7, 8, 9, 10, 13, 14] {
        // m02, m03, m12, m13, m20, m21, m30, m31 vanish.
        assert!(rows[1][idx].abs() < 1e-9, "entry {idx} = {}", rows[1][idx]);
    }
}

#[test]
fn mueller_bad_arguments() {
    let o = polarad(&["mueller", "--eta", "-1", "--cos", "1"]);
    assert_exit(&o, 2, "mueller --eta -1");
    assert!(stderr(&o).contains("--eta"), "{}", stderr(&o));
    assert!(stdout(&o).is_empty(), "{}", stdout(&o));
    let o = polarad(&["mueller", "--eta", "1.5", "--cos", "1.5"]);
    assert_exit(&o, 2, "mueller --cos 1.5");
    assert!(stderr(&o).contains("--cos"), "{}", stderr(&o));
    let o = polarad(&["mueller", "--eta", "1.5"]);
    assert_exit(&o, 2, "mueller without --cos");
}

#[test]
fn help_lists_subcommands() {
    let o = polarad(&["--help"]);
    assert_exit(&o, 0, "--help");
    let out = stdout(&o);
    for sub in ["check", "mueller", "solve"] {
        assert!(
            out.lines().any(|l| l.trim_start().starts_with(sub)),
            "--help does not list '{sub}':\n{out}"
        );
    }
    let o = polarad(&["frobnicate"]);
    assert_exit(&o, 2, "an unknown subcommand");
}

/// An `--out` that names an existing file is a bad argument (exit 2), found
/// before any work; a huge `--threads` is clamped with a notice, not obeyed.
#[test]
fn out_naming_a_file_is_a_bad_argument_and_threads_are_clamped() {
    let file = common::scratch_dir("out-file");
    std::fs::write(&file, "x").unwrap();
    for cmd in ["solve", "mc"] {
        let o = polarad(&[
            cmd,
            "scenes/paper_room.toml",
            "--set",
            "mesh.divisions=2",
            "--out",
            file.to_str().unwrap(),
        ]);
        assert_exit(&o, 2, cmd);
        assert!(stderr(&o).contains("is not a directory"), "{}", stderr(&o));
    }
    let out = common::scratch_dir("threads");
    let o = polarad(&[
        "mc",
        "scenes/paper_room.toml",
        "--walks",
        "5000",
        "--threads",
        "10000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_exit(&o, 0, "mc --threads 10000");
    assert!(stderr(&o).contains("clamped"), "{}", stderr(&o));
    let _ = std::fs::remove_file(&file);
    let _ = std::fs::remove_dir_all(&out);
}

/// `mc --target-se`: stops when every detector reached the target, says how to reproduce
/// the run, records the budget in summary.json, and gives the numbers of `--walks N` for
/// the N it reports; bad budgets and shards with a budget are refused (exit 2).
#[test]
fn mc_target_se_reports_and_reproduces() {
    let dir = common::scratch_dir("cli-target");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let base = [
        "mc",
        "scenes/paper_room.toml",
        "--set",
        "mesh.divisions=4",
        "--estimator",
        "adjoint",
        "-q",
    ];
    let mut args = base.to_vec();
    args.extend(["--target-se", "1e-2", "--out", a.to_str().unwrap()]);
    let o = polarad(&args);
    assert_exit(&o, 0, "mc --target-se");
    let text = stdout(&o);
    assert!(text.contains("every detector reached the target"), "{text}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["target"]["stopped_by"], "target");
    assert!(summary["target"]["worst_rel_se"].as_f64().unwrap() <= 1e-2);
    let walks = summary["walks"].as_u64().unwrap().to_string();
    assert!(text.contains(&format!("`--walks {walks}`")), "{text}");
    let mut args = base.to_vec();
    args.extend(["--walks", &walks, "--out", b.to_str().unwrap()]);
    assert_exit(&polarad(&args), 0, "mc --walks N");
    assert_eq!(
        std::fs::read_to_string(a.join("detectors.csv")).unwrap(),
        std::fs::read_to_string(b.join("detectors.csv")).unwrap()
    );
    for (extra, needle) in [
        (vec!["--target-se", "0"], "--target-se must lie in (0, 1)"),
        (
            vec!["--max-seconds", "0"],
            "--max-seconds must be a positive",
        ),
        (
            vec!["--target-se", "1e-3", "--blocks", "0..2"],
            "cannot be combined with --target-se",
        ),
    ] {
        let c = dir.join("c");
        let mut args = base.to_vec();
        args.extend(extra.iter().copied());
        args.extend(["--out", c.to_str().unwrap()]);
        let o = polarad(&args);
        assert_exit(&o, 2, needle);
        assert!(stderr(&o).contains(needle), "{}", stderr(&o));
        assert!(!c.exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// An adjoint `--target-se` run that needs several checkpoints gives each detector the
/// paths it needs: stdout says so (and not that `--walks N` reproduces it), summary.json
/// carries the per-detector walk counts, which read back (a merge with a run of another
/// seed adds them: counts + that run's walks), and the merge does not claim to be
/// bit-identical to a single run.
#[test]
fn mc_adjoint_target_gives_each_detector_its_walks() {
    let dir = common::scratch_dir("cli-alloc");
    let (a, b, m) = (dir.join("a"), dir.join("b"), dir.join("m"));
    // The floor line and one grid point: 12 detectors.
    let base = [
        "mc",
        "scenes/paper_room.toml",
        "--set",
        "detectors.1.counts=[1,1]",
        "--estimator",
        "adjoint",
        "-q",
    ];
    let mut args = base.to_vec();
    args.extend(["--target-se", "3e-4", "--out", a.to_str().unwrap()]);
    let o = polarad(&args);
    assert_exit(&o, 0, "mc --target-se (adjoint)");
    let text = stdout(&o);
    assert!(
        text.contains("each detector got the adjoint paths it needed"),
        "{text}"
    );
    assert!(!text.contains("`--walks"), "{text}");
    let read = |d: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    let sa = read(&a);
    let walks = sa["walks"].as_u64().unwrap();
    let counts: Vec<u64> = sa["tallies"]["per_detector"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["count"].as_u64().unwrap_or(walks))
        .collect();
    assert!(counts.iter().any(|&n| n < walks), "{counts:?}");
    assert!(sa["target"]["worst_rel_se"].as_f64().unwrap() <= 3e-4);
    let mut args = base.to_vec();
    args.extend([
        "--walks",
        "5000",
        "--seed",
        "2",
        "--out",
        b.to_str().unwrap(),
    ]);
    assert_exit(&polarad(&args), 0, "mc --walks 5000 --seed 2");
    let o = polarad(&[
        "merge",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        m.to_str().unwrap(),
    ]);
    assert_exit(&o, 0, "merge");
    let sm = read(&m);
    assert_eq!(sm["merge"]["identical_to_single_run"], false);
    let merged: Vec<u64> = sm["tallies"]["per_detector"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["count"].as_u64().unwrap_or(walks + 5000))
        .collect();
    let want: Vec<u64> = counts.iter().map(|n| n + 5000).collect();
    assert_eq!(merged, want);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `solve --method hierarchical --min-depth D --max-depth D`: every part is split to
/// exactly depth D (6 walls × 4^D leaves in summary.json); depths that are out of order,
/// too deep, given to the dense method, or too many leaves for the memory limit are
/// refused with a message and nothing written.
#[test]
fn solve_hierarchical_depth_flags() {
    let dir = common::scratch_dir("cli-depth");
    let ok = dir.join("ok");
    let mut args = vec!["solve", "scenes/paper_room.toml", "-q"];
    args.extend([
        "--method",
        "hierarchical",
        "--eps",
        "1e-2",
        "--min-depth",
        "4",
        "--max-depth",
        "4",
        "--out",
        ok.to_str().unwrap(),
    ]);
    assert_exit(&polarad(&args), 0, "solve --min-depth 4 --max-depth 4");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ok.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["hierarchical"]["leaves"], 6 * 256);
    // A min depth whose leaves cannot fit anywhere: the office's 270 parts × 4^12 leaves
    // (about 2 TB), refused before any is made, whatever the machine's memory.
    for (extra, code, needle) in [
        (
            vec![
                "--method",
                "hierarchical",
                "--min-depth",
                "5",
                "--max-depth",
                "4",
            ],
            2,
            "--min-depth 5 is deeper than --max-depth 4",
        ),
        (
            vec!["--method", "hierarchical", "--max-depth", "13"],
            2,
            "--max-depth must be at most 12",
        ),
        // Not blamed on --max-depth, which was not given.
        (
            vec!["--method", "hierarchical", "--min-depth", "13"],
            2,
            "--min-depth must be at most 12, got 13",
        ),
        (
            vec![
                "--method",
                "hierarchical",
                "--max-depth",
                "2",
                "--eps",
                "1e-2",
            ],
            0,
            "",
        ),
        (
            vec!["--method", "hierarchical", "--clusters", "maybe"],
            2,
            "--clusters must be auto, on or off, got \"maybe\"",
        ),
        (
            vec!["--method", "dense", "--clusters", "on"],
            2,
            "--clusters applies only to --method hierarchical",
        ),
        (
            vec!["--method", "dense", "--min-depth", "2"],
            2,
            "apply only to --method hierarchical",
        ),
        (
            vec!["--method", "hierarchical", "--importance", "-1"],
            2,
            "--importance must be a finite number >= 0, got -1",
        ),
        (
            vec!["--method", "dense", "--importance", "8"],
            2,
            "--importance applies only to --method hierarchical",
        ),
        (
            vec![
                "--method",
                "hierarchical",
                "--min-depth",
                "12",
                "--max-depth",
                "12",
                "--scene-file",
                "scenes/office.toml",
            ],
            2,
            "lower --min-depth",
        ),
    ] {
        let c = dir.join("c");
        // "--scene-file F" (test-only marker) replaces the paper room by F.
        let mut args: Vec<&str> = vec!["solve", "-q"];
        match extra.iter().position(|&x| x == "--scene-file") {
            Some(i) => {
                args.push(extra[i + 1]);
                args.extend(extra[..i].iter().copied());
            }
            None => {
                args.push("scenes/paper_room.toml");
                args.extend(extra.iter().copied());
            }
        }
        args.extend(["--out", c.to_str().unwrap()]);
        let o = polarad(&args);
        assert_exit(&o, code, needle);
        if code == 0 {
            // --max-depth 2 alone lowers the min depth with it: 4² leaves per wall.
            let summary: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(c.join("summary.json")).unwrap())
                    .unwrap();
            assert_eq!(summary["hierarchical"]["leaves"], 6 * 16);
            let _ = std::fs::remove_dir_all(&c);
            continue;
        }
        assert!(stderr(&o).contains(needle), "{}", stderr(&o));
        assert!(!c.exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A dense solve of a scene whose parts hide one another says on stderr that it may take
/// long and which method suits it (before the work, so that it is seen while waiting);
/// the paper room, a convex enclosure, solves without it.
#[test]
fn dense_solve_of_an_occluded_scene_points_to_the_hierarchy() {
    let dir = common::scratch_dir("occluded");
    let run = |scene: &str, tag: &str| {
        let out = dir.join(tag);
        let o = polarad(&[
            "solve",
            scene,
            "--method",
            "dense",
            "--set",
            "mesh.divisions=1",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_exit(&o, 0, scene);
        stderr(&o)
    };
    let occluded = run("tests/fixtures/stacked_boxes.toml", "boxes");
    assert!(
        occluded.contains("hide one another") && occluded.contains("--method hierarchical"),
        "{occluded}"
    );
    let open = run("scenes/paper_room.toml", "paper");
    assert!(!open.contains("hide one another"), "{open}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without `--method` the scene chooses (`Method::auto`): the paper room, a convex
/// enclosure, is solved dense, the stacked boxes (parts hiding one another) hierarchical,
/// and stdout says which and why; summary.json records the method that ran. A flag that
/// one method alone takes chooses it.
#[test]
fn the_default_method_is_chosen_for_the_scene() {
    let dir = common::scratch_dir("auto");
    let run = |scene: &str, extra: &[&str], tag: &str| {
        let out = dir.join(tag);
        let mut args = vec!["solve", scene, "--set", "mesh.divisions=1", "--out"];
        let o = out.to_str().unwrap().to_string();
        args.push(&o);
        args.extend(extra);
        let r = polarad(&args);
        assert_exit(&r, 0, scene);
        let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&summary).unwrap();
        (
            stdout(&r),
            v["method"].as_str().unwrap_or("dense").to_string(),
        )
    };
    let (said, method) = run("scenes/paper_room.toml", &[], "paper");
    assert!(
        said.contains("method dense (auto: no part of the scene hides another"),
        "{said}"
    );
    assert_eq!(method, "dense");
    let (said, method) = run("tests/fixtures/stacked_boxes.toml", &[], "boxes");
    assert!(
        said.contains("method hierarchical (auto: parts of the scene hide one another"),
        "{said}"
    );
    assert_eq!(method, "hierarchical");
    let (said, method) = run("scenes/paper_room.toml", &["--eps", "1e-3"], "eps");
    assert!(!said.contains("auto:"), "{said}");
    assert_eq!(method, "hierarchical");
    let (_, method) = run(
        "tests/fixtures/stacked_boxes.toml",
        &["--solver", "lu"],
        "lu",
    );
    assert_eq!(method, "dense");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The memory guard reads the address-space limit (`ulimit -v`), not only MemAvailable:
/// a dense solve whose matrix (3.5 GiB at 30 divisions) exceeds the limit is refused with
/// the memory message and exit 1, where it used to abort in the allocator (SIGABRT,
/// exit 134) on a machine with enough MemAvailable.
#[test]
fn a_dense_solve_over_the_address_space_limit_is_refused_not_aborted() {
    let out = common::scratch_dir("ulimit");
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v 2500000 && exec {} solve scenes/paper_room.toml --method dense --set mesh.divisions=30 -q --out {}",
            env!("CARGO_BIN_EXE_polarad"),
            out.display()
        ))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_exit(&o, 1, "solve under ulimit -v");
    let err = stderr(&o);
    assert!(
        err.contains("needs 3.48 GiB") && err.contains("allowed"),
        "{err}"
    );
    assert!(!out.exists());
}
