//! The benchmark cases of scenes/benchmark/ (docs/reference/benchmark-format.md): every
//! case's reference.csv parses with the agreed header, its deterministic and Monte Carlo
//! columns agree within their bars, the precision its provenance.txt states is the one
//! the file holds, its scene loads with the detectors of reference.csv, and its committed
//! scene.json is what `polarad export --format json` writes today (counts round-trip);
//! plus one cheap recomputation of a reference (a coarse dense solve) and the JSON-only
//! reader python/examples/read_benchmark.py against polarad on the black-walled paper
//! room.

use crate::common::{self, ok, polarad};
use polarad::optics::Polarization;
use polarad::report::scene_json::SceneJson;
use polarad::scene::Scene;
use std::path::{Path, PathBuf};
use std::process::Command;

const HEADER: &str = "name,index,x,y,z,nx,ny,nz,I,Q,U,V,I_err,Q_err,U_err,V_err,I_mc,Q_mc,U_mc,V_mc,I_se,Q_se,U_se,V_se";

/// |det − mc| ≤ err + K_SE·se per component: err is an estimate of the deterministic
/// error (eq. 68), se the Monte Carlo standard error; 4.5 se leaves a chance of about
/// 7e-6 per row-component for an honest pair (about 300 of them over the cases).
const K_SE: f64 = 4.5;

/// The cases a polarization-blind (`--scalar`) reference belongs to.
const SCALAR_CASES: [&str; 1] = ["paper_room_a06_blind"];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn cases() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(root().join("scenes/benchmark"))
        .expect("scenes/benchmark exists")
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("scene.toml").is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

struct Row {
    name: String,
    index: usize,
    pos: [f64; 3],
    normal: [f64; 3],
    det: [f64; 4],
    err: [f64; 4],
    mc: [f64; 4],
    se: [f64; 4],
}

fn reference(case: &str) -> Vec<Row> {
    let path = root().join(format!("scenes/benchmark/{case}/reference.csv"));
    let mut r = csv::Reader::from_path(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(header.join(","), HEADER, "{case}: reference.csv header");
    r.records()
        .map(|rec| {
            let rec = rec.unwrap_or_else(|e| panic!("{case}: {e}"));
            let f = |i: usize| -> f64 {
                rec[i]
                    .parse()
                    .unwrap_or_else(|e| panic!("{case}: column {}: {e}", header[i]))
            };
            let four = |i: usize| [f(i), f(i + 1), f(i + 2), f(i + 3)];
            Row {
                name: rec[0].to_string(),
                index: rec[1].parse().unwrap(),
                pos: [f(2), f(3), f(4)],
                normal: [f(5), f(6), f(7)],
                det: four(8),
                err: four(12),
                mc: four(16),
                se: four(20),
            }
        })
        .collect()
}

/// Column `col` of a polarad detectors.csv, in row order.
fn column(dir: &Path, col: &str) -> Vec<f64> {
    let mut r = csv::Reader::from_path(dir.join("detectors.csv")).unwrap();
    let i = r.headers().unwrap().iter().position(|h| h == col).unwrap();
    r.records()
        .map(|rec| rec.unwrap()[i].parse().unwrap())
        .collect()
}

#[test]
fn there_are_about_ten_cases() {
    let c = cases();
    assert!(c.len() >= 10, "{} cases: {c:?}", c.len());
}

#[test]
fn references_agree_within_their_bars() {
    for case in cases() {
        let rows = reference(&case);
        assert!(
            (5..=12).contains(&rows.len()),
            "{case}: {} detectors",
            rows.len()
        );
        for (k, r) in rows.iter().enumerate() {
            assert_eq!(r.index, k, "{case}: index column");
            for c in 0..4 {
                let d = (r.det[c] - r.mc[c]).abs();
                let bar = r.err[c] + K_SE * r.se[c];
                assert!(
                    d <= bar,
                    "{case}, detector {k} ({}), component {c}: det {} mc {} differ by {d:e} > err {:e} + {K_SE} se {:e}",
                    r.name, r.det[c], r.mc[c], r.err[c], r.se[c]
                );
                assert!(r.err[c] >= 0.0 && r.se[c] >= 0.0, "{case}: negative bar");
            }
            if SCALAR_CASES.contains(&case.as_str()) {
                for c in 1..4 {
                    assert_eq!(r.det[c], 0.0, "{case}: scalar transport has Q = U = V = 0");
                    assert_eq!(r.mc[c], 0.0, "{case}: scalar transport has Q = U = V = 0");
                }
            }
        }
    }
}

/// The "reached" line of provenance.txt states the largest I_err/I and I_se/I of the
/// file, rounded to 3 digits: it must be the file's.
#[test]
fn stated_precision_is_the_files() {
    for case in cases() {
        let rows = reference(&case);
        let err = rows
            .iter()
            .map(|r| r.err[0] / r.det[0].abs())
            .fold(0.0, f64::max);
        let se = rows
            .iter()
            .map(|r| r.se[0] / r.det[0].abs())
            .fold(0.0, f64::max);
        let prov =
            std::fs::read_to_string(root().join(format!("scenes/benchmark/{case}/provenance.txt")))
                .unwrap_or_else(|e| panic!("{case}: provenance.txt: {e}"));
        let line = prov
            .lines()
            .find(|l| l.starts_with("reached"))
            .unwrap_or_else(|| panic!("{case}: provenance.txt has no 'reached' line"));
        let after = |key: &str| -> f64 {
            let s = line
                .split(key)
                .nth(1)
                .unwrap_or_else(|| panic!("{case}: no {key}"));
            s.trim_start()
                .split([',', ' '])
                .next()
                .unwrap()
                .parse()
                .unwrap()
        };
        let (e, s) = (after("largest I_err/I"), after("largest I_se/I"));
        assert!(
            (e - err).abs() <= 5e-3 * err,
            "{case}: stated I_err/I {e}, file {err}"
        );
        assert!(
            (s - se).abs() <= 5e-3 * se,
            "{case}: stated I_se/I {s}, file {se}"
        );
        let readme =
            std::fs::read_to_string(root().join(format!("scenes/benchmark/{case}/README.md")))
                .unwrap_or_else(|e| panic!("{case}: README.md: {e}"));
        assert!(
            readme.contains(&format!("{e:.1e}")) && readme.contains(&format!("{s:.1e}")),
            "{case}: README.md does not state the precision reached ({e:.1e}, {s:.1e})"
        );
    }
}

#[test]
fn scenes_load_with_the_references_detectors() {
    for case in cases() {
        let path = root().join(format!("scenes/benchmark/{case}/scene.toml"));
        let scene = Scene::load(&path, &[]).unwrap_or_else(|e| panic!("{case}: {e}"));
        let rows = reference(&case);
        assert_eq!(scene.detectors.len(), rows.len(), "{case}: detector count");
        for (d, r) in scene.detectors.iter().zip(&rows) {
            assert_eq!(scene.detector_sets[d.set].name, r.name, "{case}: set name");
            for i in 0..3 {
                assert!(
                    (d.position[i] - r.pos[i]).abs() <= 1e-12,
                    "{case}: position"
                );
                assert!((d.normal[i] - r.normal[i]).abs() <= 1e-12, "{case}: normal");
            }
        }
    }
}

/// The committed scene.json is the export of today's scene (library and command line),
/// and its arrays have the counts of the loaded scene.
#[test]
fn scene_json_is_the_export_and_round_trips_counts() {
    for case in cases() {
        let rel = format!("scenes/benchmark/{case}/scene.toml");
        let scalar = SCALAR_CASES.contains(&case.as_str());
        let scene = Scene::load(Path::new(&rel), &[]).unwrap();
        let fresh = SceneJson::from_scene(&scene, &[], Polarization::from_scalar_flag(scalar));
        let text =
            std::fs::read_to_string(root().join(format!("scenes/benchmark/{case}/scene.json")))
                .unwrap_or_else(|e| panic!("{case}: scene.json: {e}"));
        let committed: SceneJson =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("{case}: scene.json: {e}"));
        // The path as the library was given it here (relative to the package root, as
        // make_references.sh runs the export).
        let mut fresh_rel = fresh.clone();
        fresh_rel.scene = committed.scene.clone();
        assert_eq!(
            committed, fresh_rel,
            "{case}: scene.json differs from the export"
        );
        assert_eq!(committed.scene, rel, "{case}: scene path");
        let c = &committed.counts;
        assert_eq!(c.surfaces, scene.surfaces.len());
        assert_eq!(committed.surfaces.len(), c.surfaces);
        assert_eq!(c.parts, scene.parts.len());
        assert_eq!(committed.parts.len(), c.parts);
        assert_eq!(c.luminaires, scene.luminaires.len());
        assert_eq!(committed.luminaires.len(), c.luminaires);
        assert_eq!(c.detectors, scene.detectors.len());
        assert_eq!(committed.detectors.len(), c.detectors);
        assert_eq!(
            committed.transport,
            if scalar { "scalar" } else { "polarized" }
        );
        // Every part's area from its explicit geometry.
        for p in &committed.parts {
            let area = match p.shape.as_str() {
                "quad" | "triangle" => {
                    let v = p.vertices.as_ref().unwrap();
                    let d = |a: [f64; 3], b: [f64; 3]| [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                    let cr = |a: [f64; 3], b: [f64; 3]| {
                        [
                            a[1] * b[2] - a[2] * b[1],
                            a[2] * b[0] - a[0] * b[2],
                            a[0] * b[1] - a[1] * b[0],
                        ]
                    };
                    let mut s = [0.0; 3];
                    for k in 1..v.len() - 1 {
                        let c = cr(d(v[0], v[k]), d(v[0], v[k + 1]));
                        for i in 0..3 {
                            s[i] += 0.5 * c[i];
                        }
                    }
                    // The corners turn counter-clockwise about the normal.
                    s[0] * p.normal[0] + s[1] * p.normal[1] + s[2] * p.normal[2]
                }
                "disk" => std::f64::consts::PI * p.radius.unwrap().powi(2),
                other => panic!("{case}: unexpected shape {other}"),
            };
            assert!(
                (area - p.area).abs() <= 1e-12 * p.area.max(1.0),
                "{case}: part {} area {} from its corners {area}",
                p.name,
                p.area
            );
        }
    }
    // The command line writes the same (one case).
    let out = polarad(&[
        "export",
        "--format",
        "json",
        "scenes/benchmark/metal_room/scene.toml",
    ]);
    let stdout = ok(&out, "export --format json");
    let cli: SceneJson = serde_json::from_str(&stdout).unwrap();
    let text =
        std::fs::read_to_string(root().join("scenes/benchmark/metal_room/scene.json")).unwrap();
    let committed: SceneJson = serde_json::from_str(&text).unwrap();
    assert_eq!(cli, committed);
}

/// One cheap recomputation: a dense solve of paper_room_a0 at 4 divisions per edge (96
/// patches) lands within tol = 2·I_err(coarse) + I_err(ref) + K_SE·I_se(ref) of the
/// reference, I_err(coarse) the coarse solve's own error column (eq. 73, an estimate that
/// covered the difference to twice the divisions at 94–100% of the detectors of the
/// paper and metal rooms, docs/reference/output.md; the factor 2 for the estimate's
/// misses).
#[test]
fn a_coarse_solve_lands_near_the_reference() {
    let out = common::scratch_dir("bench-coarse");
    let o = polarad(&[
        "solve",
        "scenes/benchmark/paper_room_a0/scene.toml",
        "--method",
        "dense",
        "--set",
        "mesh.divisions=4",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    ok(&o, "coarse solve");
    let (i, err) = (column(&out, "I"), column(&out, "I_err"));
    let rows = reference("paper_room_a0");
    for (k, r) in rows.iter().enumerate() {
        let tol = 2.0 * err[k] + r.err[0] + K_SE * r.se[0];
        let d = (i[k] - r.det[0]).abs();
        assert!(
            d <= tol,
            "detector {k}: coarse {} reference {} differ by {d:e} > {tol:e}",
            i[k],
            r.det[0]
        );
        // The coarse mesh is visibly coarser than the reference: the check can fail.
        assert!(
            err[k] > 10.0 * r.err[0],
            "detector {k}: coarse err {} ref err {}",
            err[k],
            r.err[0]
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// python/examples/read_benchmark.py computes, from the JSON alone, the direct
/// illuminance of the black-walled paper room (lambert = 0: the whole irradiance).
///
/// The reader is exact to about 1e-12 (Lambert's polygon formula, the disk as a
/// Richardson-extrapolated polygon): on the floor, parallel to the lamp, it must equal
/// the closed form of docs/model.md eq. 51 within 1e-10. polarad's solve of the same
/// scene must match it within 1e-6 relative on the floor; on the wall detectors, which
/// see the disk obliquely, polarad's adaptive Gauss rule for a luminaire (resolved to
/// within 1e-4 of M, docs/model.md §15) was measured at 1.0e-6 (x = 0, y = z = 0.5) and
/// 5.5e-6 (x = 0, y = 0.3, z = 0.8) from the exact value at 982d234, so they are held
/// to 1e-5.
#[test]
fn the_json_reader_matches_polarad_on_the_black_room() {
    let dir = common::scratch_dir("bench-black");
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("black.json");
    let scene = "scenes/benchmark/paper_room_a0/scene.toml";
    let black = "materials.wall.lambert=0";
    ok(
        &polarad(&[
            "export",
            "--format",
            "json",
            scene,
            "--set",
            black,
            "--out",
            json.to_str().unwrap(),
        ]),
        "export",
    );
    let py = Command::new(std::env::var("PYTHON").unwrap_or_else(|_| "python3".into()))
        .arg(root().join("python/examples/read_benchmark.py"))
        .arg(&json)
        .output()
        .expect("python3 is needed by this test (set PYTHON to another interpreter)");
    let text = ok(&py, "read_benchmark.py");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("index,name,x,y,z,nx,ny,nz,I"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').skip(2).map(|x| x.parse().unwrap()).collect())
        .collect();
    let out = dir.join("solve");
    ok(
        &polarad(&[
            "solve",
            scene,
            "--set",
            black,
            "--set",
            "mesh.divisions=1",
            "--method",
            "dense",
            "-q",
            "--out",
            out.to_str().unwrap(),
        ]),
        "solve",
    );
    let solved = column(&out, "I");
    assert_eq!(rows.len(), solved.len());
    assert_eq!(rows.len(), 8);
    let (radius, height, m) = (0.05f64, 1.0f64, 1.0 / (std::f64::consts::PI * 0.05 * 0.05));
    let mut floor = 0;
    for (k, (row, b)) in rows.iter().zip(&solved).enumerate() {
        let (x, y, z, nz, e) = (row[0], row[1], row[2], row[5], row[6]);
        assert!(e > 0.0, "detector {k}: no direct light");
        let tol = if nz == 1.0 {
            // Eq. 51 for the floor points (z = 0, parallel to the lamp at height 1).
            floor += 1;
            let a2 = (x - 0.5).powi(2) + (y - 0.5).powi(2);
            let h2 = (height - z).powi(2);
            let r2 = radius * radius;
            let exact =
                0.5 * m * (1.0 - (a2 + h2 - r2) / ((a2 + h2 + r2).powi(2) - 4.0 * a2 * r2).sqrt());
            assert!(
                (e - exact).abs() <= 1e-10 * exact,
                "detector {k}: reader {e} eq. 51 {exact}"
            );
            1e-6
        } else {
            1e-5
        };
        assert!(
            (e - b).abs() <= tol * b,
            "detector {k}: reader {e} polarad {b}: relative {:e} > {tol:e}",
            (e - b).abs() / b
        );
    }
    assert_eq!(floor, 6);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `export --format json` refuses what belongs to the system export, an unknown format,
/// and an --out that is a directory or the scene itself, with exit 2 and a message naming
/// the flag; nothing is written.
#[test]
fn export_json_refuses_bad_flags() {
    let scene = "scenes/benchmark/paper_room_a0/scene.toml";
    let dir = common::scratch_dir("bench-refuse");
    std::fs::create_dir_all(&dir).unwrap();
    let d = dir.to_str().unwrap();
    for (args, says) in [
        (
            vec!["--method", "hierarchical"],
            "--method applies to --format mtx",
        ),
        (vec!["--eps", "1e-3"], "--eps applies to --format mtx"),
        (
            vec!["--solver", "jacobi"],
            "--solver applies to --format mtx",
        ),
        (vec!["--out", d], "is a directory"),
        (vec!["--out", scene], "is the scene file"),
    ] {
        let mut a = vec!["export", "--format", "json", scene];
        a.extend(&args);
        let o = polarad(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    let o = polarad(&["export", "--format", "xml", scene]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--format xml: allowed are mtx"));
    // The scene file is untouched.
    assert!(std::fs::read_to_string(root().join(scene))
        .unwrap()
        .contains("[[luminaires]]"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `polarad suite` on polarad's own adjoint Monte Carlo (seed 7, independent of the
/// references' seed 1; 20 000 walks, so the candidate's se dominates σ) passes every
/// case at the default --max-z 5; the same metal-room candidate with U negated is
/// named a U sign, and with Q and U negated a frame turned by 90°, each failing (exit 3).
#[test]
fn suite_passes_polarads_own_monte_carlo_and_names_wrong_conventions() {
    let d = common::scratch_dir("bench-suite-own");
    let cand = d.join("candidate");
    std::fs::create_dir_all(&cand).unwrap();
    for case in cases() {
        let run = d.join("runs").join(&case);
        let scene = format!("scenes/benchmark/{case}/scene.toml");
        let mut args = vec![
            "mc",
            &scene,
            "--estimator",
            "adjoint",
            "--walks",
            "20000",
            "--seed",
            "7",
            "-q",
        ];
        if SCALAR_CASES.contains(&case.as_str()) {
            args.push("--scalar");
        }
        let out = run.to_str().unwrap().to_string();
        args.extend(["--out", &out]);
        ok(&polarad(&args), &format!("mc {case}"));
        std::fs::copy(run.join("detectors.csv"), cand.join(format!("{case}.csv"))).unwrap();
    }
    let text = ok(
        &polarad(&["suite", cand.to_str().unwrap()]),
        "suite on polarad's own Monte Carlo",
    );
    let n = cases().len();
    assert!(
        text.contains(&format!(
            "summary: {n} pass, 0 FAIL, 0 missing, 0 error (of {n} cases)"
        )),
        "{text}"
    );
    // Wrong conventions on the metal room (conductor walls: Q, U and V all resolved).
    let rows: Vec<Vec<String>> = {
        let mut r = csv::Reader::from_path(cand.join("metal_room.csv")).unwrap();
        let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        std::iter::once(h)
            .chain(
                r.records()
                    .map(|x| x.unwrap().iter().map(String::from).collect()),
            )
            .collect()
    };
    let (iq, iu) = (
        rows[0].iter().position(|h| h == "Q").unwrap(),
        rows[0].iter().position(|h| h == "U").unwrap(),
    );
    for (tag, negate, words) in [
        ("u-sign", vec![iu], "your U has the opposite sign to ours"),
        ("turned", vec![iq, iu], "your frame is ours turned by 90°"),
    ] {
        let dir = d.join(tag);
        std::fs::create_dir_all(&dir).unwrap();
        let mut w = csv::Writer::from_path(dir.join("metal_room.csv")).unwrap();
        for (k, r) in rows.iter().enumerate() {
            let mut r = r.clone();
            if k > 0 {
                for &i in &negate {
                    r[i] = format!("{:e}", -r[i].parse::<f64>().unwrap());
                }
            }
            w.write_record(&r).unwrap();
        }
        w.flush().unwrap();
        let o = polarad(&["suite", dir.to_str().unwrap(), "--cases", "metal_room"]);
        let so = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(3), "{tag}: {so}");
        assert!(so.contains(words), "{tag}: {so}");
    }
    let _ = std::fs::remove_dir_all(&d);
}
