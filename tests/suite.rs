//! `polarad suite` and the convention detection of `compare` and `suite`, on the fixture
//! benchmark tests/fixtures/suite/ (two small cases made by its make.sh from polarad runs:
//! a deterministic solve and an adjoint Monte Carlo run as the reference, an independent
//! forward Monte Carlo run as the passing candidate). Every variant of the candidate is
//! made here from the committed one. Run in release: `cargo test --release --test integration suite::`.

use crate::common::{self, assert_exit, polarad, text};
use polarad::report::compare::{self, Frame};
use polarad::report::suite::{self, Layout, SuiteRecord, Verdict};
use std::path::{Path, PathBuf};
use std::process::Output;

const BENCH: &str = "tests/fixtures/suite/benchmark";
const CAND: &str = "tests/fixtures/suite/candidate";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The committed metal-room candidate (detectors.csv layout) with each data line changed
/// by `f` (the fields of a row).
fn metal_candidate(dir: &Path, f: &dyn Fn(&mut Vec<String>)) {
    let src = std::fs::read_to_string(root().join(CAND).join("metal_room.csv")).unwrap();
    let mut lines = src.lines();
    let mut out = format!("{}\n", lines.next().unwrap());
    for l in lines {
        let mut v: Vec<String> = l.split(',').map(|x| x.to_string()).collect();
        f(&mut v);
        out.push_str(&v.join(","));
        out.push('\n');
    }
    std::fs::write(dir.join("metal_room.csv"), out).unwrap();
}

/// Columns of detectors.csv: detector,name,x,y,z,I,Q,U,V,…
const Q: usize = 6;
const U: usize = 7;
const V: usize = 8;

fn negate(v: &mut [String], cols: &[usize]) {
    for &c in cols {
        let x: f64 = v[c].parse().unwrap();
        v[c] = format!("{}", -x);
    }
}

/// `polarad suite DIR --benchmark BENCH --out OUT` plus `extra`; suite.json read back.
fn run_suite(dir: &Path, extra: &[&str], code: i32) -> (Output, SuiteRecord) {
    let out = dir.join("out");
    let mut args = vec!["suite", s(dir), "--benchmark", BENCH, "--out", s(&out)];
    args.extend_from_slice(extra);
    let o = polarad(&args);
    assert_exit(&o, code, "polarad suite");
    let rec: SuiteRecord =
        serde_json::from_slice(&std::fs::read(out.join("suite.json")).unwrap()).unwrap();
    (o, rec)
}

fn case<'a>(rec: &'a SuiteRecord, name: &str) -> &'a suite::CaseScore {
    rec.cases.iter().find(|c| c.case == name).unwrap()
}

#[test]
fn polarads_own_monte_carlo_passes_every_case() {
    let d = common::empty_dir("suite-pass");
    for f in ["metal_room.csv", "paper_polarized.dat"] {
        std::fs::copy(root().join(CAND).join(f), d.join(f)).unwrap();
    }
    let (o, rec) = run_suite(&d, &[], 0);
    let out = text(&o.stdout);
    assert!(
        out.contains("summary: 2 pass, 0 FAIL, 0 missing, 0 error"),
        "{out}"
    );
    for c in &rec.cases {
        assert_eq!(c.verdict, Verdict::Pass, "{c:?}");
        assert_eq!(c.matched, c.reference_rows);
        assert!(c.convention.is_none() && !c.reordered);
        // Δ_RMS / Δm = ‖I‖₂ / (sqrt(N)·mean|I|) ≥ 1 (Cauchy–Schwarz).
        for k in &c.components {
            assert!(k.delta_m_pct.is_finite() && k.delta_m_pct >= 0.0);
            assert!(k.delta_rms_pct >= k.delta_m_pct * (1.0 - 1e-12), "{k:?}");
            assert!(k.q_2sigma > 0.9, "{k:?}");
        }
    }
    assert_eq!(case(&rec, "paper_polarized").layout, Some(Layout::Iprt));
    // Dielectric walls: V = 0 in both, so the case cannot test the sign of V, and says so.
    assert_eq!(
        case(&rec, "paper_polarized").untested_signs,
        vec!["V".to_string()]
    );
    assert!(out.contains("does not test the sign of V"), "{out}");
    assert_eq!(case(&rec, "metal_room").layout, Some(Layout::Csv));
    for f in ["suite.csv", "suite.svg", "suite.png"] {
        assert!(d.join("out").join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(d.join("out/suite.csv")).unwrap();
    assert!(csv.starts_with("case,verdict,candidate,layout,frame,"));
    assert_eq!(csv.lines().count(), 3);
}

#[test]
fn delta_m_is_the_iprt_norm_ratio() {
    // Recomputed by hand from the two tables (every detector matches, in order).
    let r = suite::read_reference(
        &root().join(BENCH).join("metal_room/reference.csv"),
        suite::ReferenceValues::Deterministic,
    )
    .unwrap();
    let (c, _) = suite::read_any(&root().join(CAND).join("metal_room.csv")).unwrap();
    let cmp = compare::compare(&r, &c, &Default::default()).unwrap();
    let sc = suite::component_scores(&r, &cmp);
    let ni: f64 = r.rows.iter().map(|x| x.s[0] * x.s[0]).sum::<f64>().sqrt();
    for (k, score) in sc.iter().enumerate() {
        let d: f64 = r
            .rows
            .iter()
            .zip(&c.rows)
            .map(|(a, b)| (b.s[k] - a.s[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        let want = 100.0 * d / ni;
        assert!(
            (score.delta_m_pct - want).abs() <= 1e-12 * want.max(1e-300),
            "{k}: {} vs {want}",
            score.delta_m_pct
        );
    }
    // The deterministic reference is read with its error columns, not the Monte Carlo
    // columns' standard errors.
    assert!(r.has_err && !r.has_se);
    let m = suite::read_reference(
        &root().join(BENCH).join("metal_room/reference.csv"),
        suite::ReferenceValues::Mc,
    )
    .unwrap();
    assert!(m.has_se && !m.has_err);
    assert_ne!(m.rows[0].s, r.rows[0].s);
}

#[test]
fn u_negated_is_reported_as_u_sign_and_fails_with_exit_3() {
    let d = common::empty_dir("suite-u");
    metal_candidate(&d, &|v| negate(v, &[U]));
    let (o, rec) = run_suite(&d, &["--cases", "metal_room"], 3);
    let out = text(&o.stdout);
    let c = case(&rec, "metal_room");
    assert_eq!(c.verdict, Verdict::Fail);
    let conv = c.convention.as_ref().expect("a convention found");
    assert_eq!(conv.change, "U sign");
    assert_eq!(conv.frame.as_deref(), Some("flip-u"));
    assert!(
        out.contains("your U has the opposite sign to ours"),
        "{out}"
    );
    assert!(out.contains("pass `--frame flip-u` to confirm"), "{out}");
    assert!(out.contains("FAIL: metal_room"), "{out}");
    // Confirmed: with --frame flip-u it passes.
    let (_, rec) = run_suite(&d, &["--cases", "metal_room", "--frame", "flip-u"], 0);
    assert_eq!(case(&rec, "metal_room").verdict, Verdict::Pass);
}

#[test]
fn q_and_u_negated_is_reported_as_the_frame_turned_by_90_degrees() {
    let d = common::empty_dir("suite-turn");
    metal_candidate(&d, &|v| negate(v, &[Q, U]));
    let (o, rec) = run_suite(&d, &["--cases", "metal_room"], 3);
    let conv = case(&rec, "metal_room").convention.clone().unwrap();
    assert_eq!(conv.change, "frame turned by 90°");
    assert_eq!(conv.frame.as_deref(), Some("turn-90"));
    assert!(text(&o.stdout).contains("turned by 90°"));
    run_suite(&d, &["--cases", "metal_room", "--frame", "turn-90"], 0);
}

#[test]
fn q_negated_is_reported_as_q_sign() {
    let d = common::empty_dir("suite-q");
    metal_candidate(&d, &|v| negate(v, &[Q]));
    let (_, rec) = run_suite(&d, &["--cases", "metal_room"], 3);
    let conv = case(&rec, "metal_room").convention.clone().unwrap();
    assert_eq!(conv.change, "Q sign");
    assert_eq!(conv.frame.as_deref(), Some("flip-q"));
}

#[test]
fn v_negated_is_reported_as_v_sign_against_the_monte_carlo_reference() {
    // V is about 1e-3 here: the coarse deterministic solve's error columns (2‖ΔQUV‖,
    // a few 1e-3) barely resolve its sign (max |z| 5.4 with V negated), the adjoint run's
    // standard errors (about 1e-4) clearly do (max |z| over 40). The detection says which sign is not tested instead of guessing.
    let d = common::empty_dir("suite-v");
    metal_candidate(&d, &|v| negate(v, &[V]));
    let (_, rec) = run_suite(
        &d,
        &["--cases", "metal_room", "--reference-values", "mc"],
        3,
    );
    let c = case(&rec, "metal_room");
    let conv = c.convention.clone().unwrap();
    assert_eq!(conv.change, "V sign");
    assert_eq!(conv.frame.as_deref(), Some("flip-v"));
}

#[test]
fn u_and_v_negated_together_are_found_together() {
    let d = common::empty_dir("suite-uv");
    metal_candidate(&d, &|v| negate(v, &[U, V]));
    let (_, rec) = run_suite(
        &d,
        &["--cases", "metal_room", "--reference-values", "mc"],
        3,
    );
    let conv = case(&rec, "metal_room").convention.clone().unwrap();
    assert_eq!(conv.change, "U sign + V sign");
    assert_eq!(conv.frame.as_deref(), Some("flip-u+flip-v"));
}

#[test]
fn permuted_rows_are_matched_by_position_and_reported() {
    let d = common::empty_dir("suite-perm");
    let src = std::fs::read_to_string(root().join(CAND).join("metal_room.csv")).unwrap();
    let mut lines: Vec<&str> = src.lines().collect();
    let header = lines.remove(0);
    lines.reverse();
    std::fs::write(
        d.join("metal_room.csv"),
        format!("{header}\n{}\n", lines.join("\n")),
    )
    .unwrap();
    let (o, rec) = run_suite(&d, &["--cases", "metal_room"], 0);
    let c = case(&rec, "metal_room");
    assert!(c.reordered);
    assert_eq!(c.verdict, Verdict::Pass);
    assert!(text(&o.stdout).contains("order: your rows are in another order"));
    // The scores are those of the candidate in order.
    let (_, inorder) = run_suite(
        &{
            let e = common::empty_dir("suite-perm-ref");
            std::fs::copy(
                root().join(CAND).join("metal_room.csv"),
                e.join("metal_room.csv"),
            )
            .unwrap();
            e
        },
        &["--cases", "metal_room"],
        0,
    );
    let a = &case(&inorder, "metal_room").components;
    for (x, y) in a.iter().zip(&c.components) {
        assert!((x.delta_m_pct - y.delta_m_pct).abs() <= 1e-12 * x.delta_m_pct.max(1e-300));
        assert_eq!(x.max_abs_z, y.max_abs_z);
    }
}

#[test]
fn iprt_layout_round_trips_and_scores_as_the_csv_does() {
    let d = common::empty_dir("suite-iprt");
    let refs = d.join("refs");
    let o = polarad(&["suite", "--benchmark", BENCH, "--write-iprt", s(&refs)]);
    assert_exit(&o, 0, "suite --write-iprt");
    let r = suite::read_reference(
        &root().join(BENCH).join("metal_room/reference.csv"),
        suite::ReferenceValues::Deterministic,
    )
    .unwrap();
    let dat = refs.join("metal_room.dat");
    let t = std::fs::read_to_string(&dat).unwrap();
    assert_eq!(t.lines().filter(|l| l.starts_with('#')).count(), 3);
    assert!(t
        .lines()
        .nth(2)
        .unwrap()
        .ends_with("I Q U V Istd Qstd Ustd Vstd"));
    let (back, layout) = suite::read_any(&dat).unwrap();
    assert_eq!(layout, Layout::Iprt);
    assert_eq!(back.rows.len(), r.rows.len());
    for (a, b) in r.rows.iter().zip(&back.rows) {
        assert_eq!(a.pos, b.pos);
        assert_eq!(a.normal, b.normal);
        assert_eq!(a.s, b.s, "values round-trip exactly (shortest repr)");
        for k in 0..4 {
            // Istd = the error column (no standard errors in the deterministic values).
            assert_eq!(b.se[k], a.err[k]);
        }
    }
    // The passing candidate written in the IPRT layout scores as its CSV does.
    let (c, _) = suite::read_any(&root().join(CAND).join("metal_room.csv")).unwrap();
    let cd = d.join("cand");
    std::fs::create_dir_all(&cd).unwrap();
    std::fs::write(
        cd.join("metal_room.dat"),
        suite::iprt_bytes(&c, "candidate", "polarad mc"),
    )
    .unwrap();
    let (_, rec) = run_suite(&cd, &["--cases", "metal_room"], 0);
    let cs = case(&rec, "metal_room");
    assert_eq!(cs.layout, Some(Layout::Iprt));
    let cmp = compare::compare(&r, &c, &Default::default()).unwrap();
    let want = suite::component_scores(&r, &cmp);
    for (x, y) in want.iter().zip(&cs.components) {
        assert_eq!(x.delta_m_pct, y.delta_m_pct);
        assert_eq!(x.max_abs_z, y.max_abs_z);
    }
    // compare reads the IPRT layout too.
    let o = polarad(&[
        "compare",
        &format!("{BENCH}/metal_room/reference.csv"),
        s(&cd.join("metal_room.dat")),
    ]);
    assert_exit(&o, 0, "compare on an IPRT candidate");
    assert!(text(&o.stdout).contains("IPRT layout"));
}

#[test]
fn a_missing_case_file_is_reported_and_nothing_to_score_is_refused() {
    let d = common::empty_dir("suite-missing");
    std::fs::copy(
        root().join(CAND).join("metal_room.csv"),
        d.join("metal_room.csv"),
    )
    .unwrap();
    let (o, rec) = run_suite(&d, &[], 0);
    let out = text(&o.stdout);
    assert_eq!(case(&rec, "paper_polarized").verdict, Verdict::Missing);
    assert_eq!(case(&rec, "metal_room").verdict, Verdict::Pass);
    assert!(out.contains("case paper_polarized: missing"), "{out}");
    assert!(out.contains("1 missing"), "{out}");
    // An unreadable file is an error of that case, not of the run.
    std::fs::write(d.join("paper_polarized.csv"), "x,y\n1,2\n").unwrap();
    let (o, rec) = run_suite(&d, &[], 3);
    assert_eq!(case(&rec, "paper_polarized").verdict, Verdict::Error);
    assert!(
        text(&o.stdout).contains("no column 'z'"),
        "{}",
        text(&o.stdout)
    );
    // No file for any case: nothing to score (exit 2); an unknown case is refused.
    let e = common::empty_dir("suite-empty");
    let o = polarad(&["suite", s(&e), "--benchmark", BENCH]);
    assert_exit(&o, 2, "suite on an empty folder");
    let o = polarad(&["suite", s(&e), "--benchmark", BENCH, "--cases", "nope"]);
    assert_exit(&o, 2, "suite --cases nope");
    assert!(text(&o.stderr).contains("metal_room, paper_polarized"));
}

#[test]
fn compare_reports_the_convention_too() {
    let d = common::empty_dir("suite-cmp");
    metal_candidate(&d, &|v| negate(v, &[U]));
    let o = polarad(&[
        "compare",
        &format!("{BENCH}/metal_room/reference.csv"),
        s(&d.join("metal_room.csv")),
    ]);
    assert_exit(&o, 3, "compare on U negated");
    let out = text(&o.stdout);
    assert!(
        out.contains("convention: your U has the opposite sign to ours"),
        "{out}"
    );
    assert!(out.contains("pass `--frame flip-u` to confirm"), "{out}");
    // Confirmed: with --frame flip-u it agrees.
    let o = polarad(&[
        "compare",
        &format!("{BENCH}/metal_room/reference.csv"),
        s(&d.join("metal_room.csv")),
        "--frame",
        "flip-u",
    ]);
    assert_exit(&o, 0, "compare --frame flip-u");
}

#[test]
fn frame_names_parse_and_combine() {
    assert_eq!(Frame::parse("turn-90").unwrap(), Frame::Turn90);
    assert_eq!(
        Frame::parse("flip-u+flip-v").unwrap().name(),
        "flip-u+flip-v"
    );
    assert_eq!(
        Frame::parse("turn-90+flip-v").unwrap().name(),
        "turn-90+flip-v"
    );
    // Two U flips cancel; a turn and a Q flip give the U flip.
    assert_eq!(Frame::parse("flip-u+flip-u").unwrap(), Frame::Meridian);
    assert_eq!(Frame::parse("turn-90+flip-q").unwrap(), Frame::FlipU);
    assert!(Frame::parse("axis:0,0,1+flip-v").is_err());
    assert!(Frame::parse("flip-w").is_err());
    let s4 = [1.0, 0.2, 0.3, 0.01];
    assert_eq!(Frame::Turn90.apply(s4), [1.0, -0.2, -0.3, 0.01]);
    for name in ["flip-q+flip-v", "turn-90+flip-v", "flip-u+flip-v"] {
        let f = Frame::parse(name).unwrap();
        assert_eq!(Frame::parse(&f.name()).unwrap(), f);
    }
}

#[test]
fn iprt_detection_by_content() {
    assert!(suite::is_iprt(
        "# IPRT case A1\n# RT model: X\n# depol altitude I Q U V Istd Qstd Ustd Vstd\n0 1 2 3 4 5 6 7 8 9\n"
    ));
    assert!(!suite::is_iprt("x,y,z,I,Q,U,V\n0,0,0,1,0,0,0\n"));
    assert!(!suite::is_iprt(
        "# a comment\nx,y,z,I,Q,U,V\n0,0,0,1,0,0,0\n"
    ));
    // A row with the wrong number of values names its line.
    let e = suite::iprt_to_csv("# t\n# m\n# x y z I Q U V\n0 0 0 1 0 0\n", "f.dat").unwrap_err();
    assert!(e.to_string().contains("f.dat: line 4: 6 values"), "{e}");
}

#[test]
fn no_sign_change_explains_a_wrong_q_and_none_a_wrong_i() {
    // Q halved: no sign pattern helps; the fixed-axis test is pointed at, with the scene.
    let d = common::empty_dir("suite-qhalf");
    metal_candidate(&d, &|v| {
        let x: f64 = v[Q].parse().unwrap();
        v[Q] = format!("{}", 0.5 * x);
    });
    let (o, rec) = run_suite(&d, &["--cases", "metal_room"], 3);
    let c = case(&rec, "metal_room");
    assert!(c.convention.is_none());
    let out = text(&o.stdout);
    assert!(out.contains("no change of sign or frame"), "{out}");
    assert!(
        out.contains("--frame axis:X,Y,Z") && out.contains("metal_room/scene.toml"),
        "{out}"
    );
    // I 10% high: no convention changes I, and the line says so.
    let d = common::empty_dir("suite-ihigh");
    metal_candidate(&d, &|v| {
        let x: f64 = v[5].parse().unwrap();
        v[5] = format!("{}", 1.1 * x);
    });
    let (o, rec) = run_suite(&d, &["--cases", "metal_room"], 3);
    assert!(case(&rec, "metal_room").convention.is_none());
    assert!(text(&o.stdout).contains("I itself disagrees"));
}

#[test]
fn a_fixed_axis_frame_is_found_with_the_cases_scene() {
    // polarad's own Monte Carlo in the frame of the y axis (docs/model.md eq. 10), written
    // without its `frame` column, as a code with one reference axis would write it.
    let d = common::empty_dir("suite-axis");
    let run = d.join("run");
    let o = polarad(&[
        "-q",
        "mc",
        &format!("{BENCH}/metal_room/scene.toml"),
        "--frame",
        "axis:0,1,0",
        "--walks",
        "50000",
        "--seed",
        "7",
        "--out",
        s(&run),
    ]);
    assert_exit(&o, 0, "mc --frame axis:0,1,0");
    let t = std::fs::read_to_string(run.join("detectors.csv")).unwrap();
    let stripped: String = t
        .lines()
        .map(|l| {
            let kept = l
                .strip_suffix(",frame")
                .or_else(|| l.strip_suffix(",\"axis:0,1,0\""))
                .unwrap_or_else(|| panic!("no frame column in '{l}'"));
            format!("{kept}\n")
        })
        .collect();
    let cd = d.join("cand");
    std::fs::create_dir_all(&cd).unwrap();
    std::fs::write(cd.join("metal_room.csv"), stripped).unwrap();
    let (o, rec) = run_suite(&cd, &["--cases", "metal_room", "--axis-walks", "20000"], 3);
    let conv = case(&rec, "metal_room").convention.clone().unwrap();
    assert_eq!(
        conv.frame.as_deref(),
        Some("axis:0,1,0"),
        "{}",
        text(&o.stdout)
    );
    assert_eq!(conv.change, "frame against the fixed axis 0,1,0");
    // Off: only the pointer to the commands.
    let (o, rec) = run_suite(&cd, &["--cases", "metal_room", "--axis-walks", "0"], 3);
    assert!(case(&rec, "metal_room").convention.is_none());
    assert!(text(&o.stdout).contains("to test a frame against a fixed axis"));
}
