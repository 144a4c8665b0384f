//! `polarad compare` (statistics on hand-made inputs with known z, frames, the wrong-sign
//! candidate on a conductor room) and shards + `polarad merge` (bit-identical to one run;
//! refusals). Run in release: `cargo test --release --test integration compare::`.

use crate::common::{self, assert_exit, polarad, text};
use polarad::report::compare::{self, chi2_sf, CompareOptions, Frame};
use polarad::report::records::{from_json, to_json, BlockRange, BlocksRecord, McSummary};
use std::path::Path;
use std::process::Output;

const ROOM: &str = "scenes/metal_room.toml";
const SMALL: &str = "mesh.divisions=3";

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `polarad -q mc` on the small metal room, 20000 walks (5 blocks), extra arguments.
fn mc(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["-q", "mc", ROOM, "--set", SMALL, "--walks", "20000"];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--out", s(out)]);
    let o = polarad(&args);
    assert_exit(&o, 0, "mc");
    o
}

// ---------------------------------------------------------------------------------------
// Statistics
// ---------------------------------------------------------------------------------------

#[test]
fn chi_square_survival_matches_known_values() {
    for &(x, k, p) in &[
        (3.841458820694124, 1.0, 0.05),
        (18.307038053275146, 10.0, 0.05),
        (124.34211340400407, 100.0, 0.05),
        (1.0, 1.0, 0.31731050786291415),
        (0.0, 3.0, 1.0),
    ] {
        let got = chi2_sf(x, k);
        assert!(
            (got - p).abs() < 1e-9 * p.max(1e-3),
            "chi2_sf({x}, {k}) = {got}, expected {p}"
        );
    }
    // Closed forms: k = 2: e^{-x/2}; k = 4: e^{-x/2} (1 + x/2); both sides of x = a + 1.
    for &x in &[0.1, 1.0, 2.5, 3.0, 7.0, 40.0, 300.0] {
        let e = (-x / 2.0f64).exp();
        assert!((chi2_sf(x, 2.0) - e).abs() <= 1e-13 * e.max(1e-300) + 1e-300);
        let e4 = e * (1.0 + x / 2.0);
        assert!(
            (chi2_sf(x, 4.0) - e4).abs() <= 1e-12 * e4 + 1e-300,
            "k=4 x={x}"
        );
    }
}

const REF_CSV: &str = "\
x,y,z,I,Q,U,V,I_se,Q_se,U_se,V_se
0,0,0,1.0,0.1,0.2,0.01,0.1,0.1,0.1,0.1
1,0,0,2.0,0.2,-0.1,0.0,0.1,0.1,0.1,0.1
2,0,0,3.0,0.3,0.1,-0.01,0.1,0.1,0.1,0.1
5,5,5,1.0,0,0,0,0.1,0.1,0.1,0.1
";

/// Rows in another order, positions within 1e-7, one reference row missing (5,5,5) and
/// one extra (9,9,9); no standard errors. I differs by +0.2, 0, −0.1; Q, U by 0; V by
/// +0.02 on the first row.
const CAND_CSV: &str = "\
# a comment line
X, Y, Z, I, Q, U, V, nx, ny, nz
2,0,1e-7,2.9,0.3,0.1,-0.01,0,0,1
0,0,0,1.2,0.1,0.2,0.03,0,0,1
9,9,9,1.0,0,0,0,0,0,1
1,0,0,2.0,0.2,-0.1,0.0,0,0,1
";

#[test]
fn compare_statistics_on_hand_made_tables() {
    let r = compare::read_table_str(REF_CSV, "ref.csv").unwrap();
    let c = compare::read_table_str(CAND_CSV, "cand.csv").unwrap();
    assert!(r.has_se && !c.has_se && !r.has_err);
    let cmp = compare::compare(&r, &c, &CompareOptions::default()).unwrap();
    assert_eq!(cmp.pairs.len(), 3);
    assert_eq!(cmp.unmatched_reference, vec![3]);
    assert_eq!(cmp.unmatched_candidate, vec![2]);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
    // Pairs in reference order: rows 0, 1, 2 with candidate rows 1, 3, 0.
    let cand: Vec<usize> = cmp.pairs.iter().map(|p| p.candidate).collect();
    assert_eq!(cand, vec![1, 3, 0]);
    // z = diff / sqrt(0.1² + 0²): I: 2, 0, −1; V: 0.2, 0, 0.
    let zi: Vec<f64> = cmp.pairs.iter().map(|p| p.z[0]).collect();
    assert!(
        close(zi[0], 2.0) && close(zi[1], 0.0) && close(zi[2], -1.0),
        "{zi:?}"
    );
    assert!(close(cmp.pairs[0].z[3], 0.2));
    let i = &cmp.components[0];
    assert!(close(i.max_abs_z, 2.0) && i.max_at == 0);
    assert!(close(i.chi2, 5.0));
    assert!(close(i.p_value, chi2_sf(5.0, 3.0)));
    assert!(close(i.within_2sigma, 1.0)); // |z| = 2 counts as within
                                          // RMS diff: sqrt((0.04 + 0 + 0.01)/3) / mean|I_ref| (= 2) in %.
    assert!(close(i.rms_diff_pct, 100.0 * (0.05f64 / 3.0).sqrt() / 2.0));
    assert!(close(i.mean_abs_ref, 2.0) && close(i.mean_abs_cand, 6.1 / 3.0));
    assert!(close(cmp.components[1].max_abs_z, 0.0));
    assert_eq!(cmp.components[1].floored, 0);
    // Frames: flip-v negates the candidate's V (0.03 → −0.03: z = −0.4 on row 0).
    let o = CompareOptions {
        frame: Frame::FlipV,
        ..Default::default()
    };
    let f = compare::compare(&r, &c, &o).unwrap();
    assert!(close(f.pairs[0].z[3], -0.4));
    assert!(close(f.pairs[2].z[3], 0.2)); // −0.01 → +0.01 against −0.01
    assert!(matches!(Frame::parse("axis:0,0,1"), Ok(Frame::Axis(a)) if a == glam::DVec3::Z));
    assert!(Frame::parse("axis:0,0").is_err() && Frame::parse("axis:0,0,0").is_err());
    assert_eq!(Frame::parse("flip-u").unwrap(), Frame::FlipU);
    // A tighter position tolerance drops the row at z = 1e-7, and says so.
    let tight = CompareOptions {
        pos_tol: 1e-8,
        ..Default::default()
    };
    let t = compare::compare(&r, &c, &tight).unwrap();
    assert_eq!(t.unmatched_reference, vec![2, 3]);
    // Two deterministic inputs: σ = 0, the floor is used and flagged.
    let d = compare::read_table_str("x,y,z,I,Q,U,V\n0,0,0,1,0,0,0\n", "d").unwrap();
    let e = compare::read_table_str("x,y,z,I,Q,U,V\n0,0,0,1.000000001,0,0,0\n", "e").unwrap();
    let de = compare::compare(&d, &e, &CompareOptions::default()).unwrap();
    assert!(de.pairs[0].floored[0] && (de.pairs[0].z[0] - 1.0).abs() < 1e-3);
    assert_eq!(de.components[0].floored, 1);
}

#[test]
fn compare_command_on_csvs_exit_codes_and_outputs() {
    let d = common::empty_dir("cmp-csv");
    std::fs::write(d.join("ref.csv"), REF_CSV).unwrap();
    std::fs::write(d.join("cand.csv"), CAND_CSV).unwrap();
    let out = d.join("out");
    let (rf, cf) = (d.join("ref.csv"), d.join("cand.csv"));
    let o = polarad(&["compare", s(&rf), s(&cf), "--out", s(&out)]);
    assert_exit(&o, 0, "compare, max |z| 2 < 5");
    let so = text(&o.stdout);
    assert!(
        so.contains("unmatched reference rows: 1") && so.contains("row 4"),
        "{so}"
    );
    assert!(so.contains("unmatched candidate rows: 1"), "{so}");
    assert!(so.contains("AGREE: max |z| = 2.000"), "{so}");
    let csv = std::fs::read_to_string(out.join("compare.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3 + 2);
    assert!(csv.contains("reference_only") && csv.contains("candidate_only"));
    assert!(out.join("compare.svg").exists() && out.join("compare.png").exists());
    let o = polarad(&["compare", s(&rf), s(&cf), "--max-z", "1.5"]);
    assert_exit(&o, 3, "compare, max |z| 2 > 1.5");
    assert!(text(&o.stdout).contains("DIFFERENT"));
    let o = polarad(&["compare", s(&rf), s(&cf), "--frame", "axis:0,0,1"]);
    assert_exit(&o, 2, "axis frame refused");
    assert!(text(&o.stderr).contains("cannot be converted after the fact"));
    let o = polarad(&["compare", s(&rf), s(&d.join("missing.csv"))]);
    assert_exit(&o, 1, "missing file");
    for bad in ["-1", "nan", "inf"] {
        let o = polarad(&["compare", s(&rf), s(&cf), &format!("--pos-tol={bad}")]);
        assert_exit(&o, 2, &format!("--pos-tol {bad}"));
        assert!(text(&o.stderr).contains("--pos-tol must be a distance"));
    }
}

/// The wrong-sign candidate: U negated in an independent run (seed 2) on a conductor
/// room lit by a linearly polarized lamp (U is 10–30% of I). Caught with exit 3;
/// `--frame flip-u` undoes it.
#[test]
fn wrong_u_sign_on_a_conductor_room_is_caught() {
    let d = common::empty_dir("cmp-sign");
    let (a, b) = (d.join("a"), d.join("b"));
    mc(&a, &["--seed", "1"]);
    mc(&b, &["--seed", "2"]);
    let o = polarad(&["compare", s(&a), s(&b)]);
    assert_exit(&o, 0, "two seeds agree");
    let src = std::fs::read_to_string(b.join("detectors.csv")).unwrap();
    let mut lines = src.lines();
    let header = lines.next().unwrap();
    let u = header.split(',').position(|h| h == "U").unwrap();
    let mut flipped = format!("{header}\n");
    for l in lines {
        let mut f: Vec<String> = l.split(',').map(|x| x.to_string()).collect();
        f[u] = format!("{}", -f[u].parse::<f64>().unwrap());
        flipped.push_str(&f.join(","));
        flipped.push('\n');
    }
    let bad = d.join("flipped.csv");
    std::fs::write(&bad, flipped).unwrap();
    let o = polarad(&["compare", s(&a), s(&bad)]);
    assert_exit(&o, 3, "U sign flipped");
    let so = text(&o.stdout);
    let urow = so.lines().find(|l| l.starts_with("U ")).unwrap();
    let max_z: f64 = urow.split_whitespace().nth(4).unwrap().parse().unwrap();
    assert!(max_z > 50.0, "{so}");
    let o = polarad(&["compare", s(&a), s(&bad), "--frame", "flip-u"]);
    assert_exit(&o, 0, "flip-u undoes the flip");
}

// ---------------------------------------------------------------------------------------
// Shards and merge
// ---------------------------------------------------------------------------------------

#[test]
fn json_round_trips_f64_exactly() {
    let mut x: u64 = 0x1234_5678_9abc_def1;
    let mut v = vec![
        0.1,
        1.0 / 3.0,
        f64::MIN_POSITIVE,
        5e-324,
        f64::MAX,
        -2.2250738585072014e-308,
        0.30000000000000004,
        123456789.12345679,
    ];
    for _ in 0..20000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let f = f64::from_bits(x);
        if f.is_finite() {
            v.push(f);
        }
    }
    let json = to_json(&v).unwrap();
    let back: Vec<f64> = serde_json::from_slice(&json).unwrap();
    assert_eq!(v.len(), back.len());
    for (a, b) in v.iter().zip(&back) {
        assert_eq!(a.to_bits(), b.to_bits(), "{a:e} came back as {b:e}");
    }
}

#[test]
fn shards_merged_are_bit_identical_to_one_run() {
    let d = common::empty_dir("cmp-shards");
    let (full, s0, s1, m) = (d.join("full"), d.join("s0"), d.join("s1"), d.join("m"));
    // A whole run into a directory that held a shard: the stale blocks.json goes.
    mc(&full, &["--seed", "7", "--blocks", "0..1"]);
    assert!(full.join("blocks.json").exists());
    mc(&full, &["--seed", "7"]);
    assert!(!full.join("blocks.json").exists());
    let o = mc(&s0, &["--seed", "7", "--blocks", "0..2", "--threads", "1"]);
    assert!(text(&o.stdout).contains("shard: blocks 0..2 of 5"));
    mc(&s1, &["--seed", "7", "--blocks", "2..5", "--threads", "2"]);
    let blocks: BlocksRecord = from_json(&s1.join("blocks.json")).unwrap();
    assert_eq!(
        blocks.blocks.iter().map(|b| b.index).collect::<Vec<_>>(),
        vec![2, 3, 4]
    );
    assert_eq!(blocks.blocks[2].count, 20000 - 4 * 4096); // the short last block
                                                          // Given in reverse order: merge sorts the blocks.
    let o = polarad(&["-q", "merge", s(&s1), s(&s0), "--out", s(&m)]);
    assert_exit(&o, 0, "merge");
    assert!(text(&o.stdout).contains("bit for bit the single run"));
    assert!(text(&o.stderr).is_empty(), "{}", text(&o.stderr));
    let a = std::fs::read(full.join("detectors.csv")).unwrap();
    let b = std::fs::read(m.join("detectors.csv")).unwrap();
    assert!(a == b, "merged detectors.csv differs from the single run's");
    let fa: McSummary = from_json(&full.join("summary.json")).unwrap();
    let fb: McSummary = from_json(&m.join("summary.json")).unwrap();
    let (ta, tb) = (
        fa.tallies.to_tally().unwrap(),
        fb.tallies.to_tally().unwrap(),
    );
    assert_eq!(ta.count, tb.count);
    for i in 0..ta.sum.len() {
        for c in 0..4 {
            assert_eq!(ta.sum[i][c].to_bits(), tb.sum[i][c].to_bits());
            assert_eq!(ta.sum_sq[i][c].to_bits(), tb.sum_sq[i][c].to_bits());
        }
    }
    assert_eq!(
        (fa.collisions, fa.local_estimates),
        (fb.collisions, fb.local_estimates)
    );
    assert_eq!(fa.fingerprint, fb.fingerprint);
    assert_eq!(fb.block_range(), fa.block_range());
    assert!(fb.merge.as_ref().unwrap().identical_to_single_run);
    // Old summaries without `blocks` read as the full range.
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(full.join("summary.json")).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("blocks");
    let old = d.join("old.json");
    std::fs::write(&old, serde_json::to_vec(&v).unwrap()).unwrap();
    let old: McSummary = from_json(&old).unwrap();
    assert_eq!(
        old.block_range(),
        BlockRange {
            start: 0,
            end: 5,
            total: 5,
            run_walks: 20000
        }
    );

    // Refusals, naming both directories.
    let o = polarad(&["-q", "merge", s(&s0), s(&full), "--out", s(&d.join("x"))]);
    assert_exit(&o, 2, "overlap with the full run");
    let e = text(&o.stderr);
    assert!(
        e.contains("overlap") && e.contains(s(&s0)) && e.contains(s(&full)),
        "{e}"
    );
    let s0b = d.join("s0b");
    mc(&s0b, &["--seed", "7", "--blocks", "1..3"]);
    let o = polarad(&["-q", "merge", s(&s0), s(&s0b), "--out", s(&d.join("x"))]);
    assert_exit(&o, 2, "overlapping shards");
    assert!(text(&o.stderr).contains("both have blocks 1..2 of seed 7"));
    let other = d.join("other");
    let o = polarad(&[
        "-q",
        "mc",
        ROOM,
        "--set",
        "mesh.divisions=4",
        "--walks",
        "20000",
        "--seed",
        "7",
        "--blocks",
        "2..5",
        "--out",
        s(&other),
    ]);
    assert_exit(&o, 0, "mc other scene");
    let o = polarad(&["-q", "merge", s(&s0), s(&other), "--out", s(&d.join("x"))]);
    assert_exit(&o, 2, "mismatched scene");
    let e = text(&o.stderr);
    assert!(
        e.contains("different scenes or options") && e.contains(s(&other)),
        "{e}"
    );
    let o = polarad(&["-q", "merge", s(&s0), "--out", s(&d.join("x"))]);
    assert_exit(&o, 0, "missing blocks: a warning");
    assert!(text(&o.stderr).contains("warning: missing blocks seed 7: 2..5"));
    let o = polarad(&["-q", "merge", s(&s0), "--partial", "--out", s(&d.join("y"))]);
    assert_exit(&o, 0, "--partial");
    assert!(text(&o.stderr).is_empty() && text(&o.stdout).contains("partial merge"));
    let o = polarad(&[
        "-q", "mc", ROOM, "--set", SMALL, "--walks", "20000", "--blocks", "4..6",
    ]);
    assert_exit(&o, 2, "--blocks past the end");

    // Another seed: independent samples, said so.
    let seed8 = d.join("seed8");
    mc(&seed8, &["--seed", "8"]);
    let o = polarad(&["-q", "merge", s(&full), s(&seed8), "--out", s(&d.join("z"))]);
    assert_exit(&o, 0, "merge of two seeds");
    assert!(text(&o.stdout).contains("independent samples"));
    let z: McSummary = from_json(&d.join("z").join("summary.json")).unwrap();
    assert_eq!(z.walks, 40000);
    assert!(!z.merge.unwrap().identical_to_single_run);
}

/// Inputs that made a comparison pass or mislead without a word: an infinite standard
/// error (every z 0: "AGREE", exit 0, whatever the values), NaN values ("max |z| = inf"),
/// a negative se (squared silently), a column given twice (the first one read), a zero
/// normal. Each is now refused with the file, the row and the column.
#[test]
fn tables_with_non_finite_or_negative_spreads_or_twice_given_columns_are_refused() {
    let head = "x,y,z,I,Q,U,V,I_se,Q_se,U_se,V_se";
    let cases = [
        (
            format!("{head}\n0.3,0.5,0,123,-50,7,9,inf,inf,inf,inf\n"),
            "column 'i_se' is inf",
        ),
        (
            format!("{head}\n0.3,0.5,0,NaN,0,0,0,0.1,0,0,0\n"),
            "column 'i' is NaN",
        ),
        (
            format!("{head}\n0.3,0.5,0,0.4,0,0,0,-0.001,0,0,0\n"),
            "column 'i_se' is -0.001",
        ),
        (
            "x,y,z,I,I,Q,U,V\n0.3,0.5,0,999,0.4,0,0,0\n".to_string(),
            "column 'i' appears twice",
        ),
        (
            "x,y,z,nx,ny,nz,I,Q,U,V\n0.3,0.5,0,0,0,0,0.4,0,0,0\n".to_string(),
            "the normal (nx, ny, nz) is zero",
        ),
    ];
    for (text, want) in cases {
        match compare::read_table_str(&text, "cand.csv") {
            Err(e) => {
                let msg = e.to_string();
                assert!(
                    e.is_input() && msg.contains("cand.csv") && msg.contains(want),
                    "{msg}"
                );
            }
            Ok(_) => panic!("accepted:\n{text}"),
        }
    }
    // A plain table with finite values and spreads still reads.
    let ok = compare::read_table_str(&format!("{head}\n0.3,0.5,0,0.4,0,0,0,0.1,0,0,0\n"), "c")
        .expect("a valid table");
    assert_eq!(ok.rows.len(), 1);
}

// ---------------------------------------------------------------------------------------
// Matching rows by position
// ---------------------------------------------------------------------------------------

fn row(k: usize, pos: [f64; 3], normal: Option<[f64; 3]>) -> compare::Row {
    compare::Row {
        row: k + 1,
        label: String::new(),
        pos,
        normal,
        s: [k as f64, 0.0, 0.0, 0.0],
        se: [0.0; 4],
        err: [0.0; 4],
        direction: None,
    }
}

fn table(rows: Vec<compare::Row>) -> compare::Table {
    compare::Table {
        source: "virtual".into(),
        rows,
        has_se: false,
        has_err: false,
        frame: None,
    }
}

/// The matching of every pair of rows, as `compare` made it before the grid: each
/// reference row takes the nearest unused candidate within the tolerance (normals
/// agreeing), the lowest index among equally near ones.
fn brute(r: &compare::Table, c: &compare::Table, tol: f64) -> Vec<(usize, usize)> {
    let agree = |a: Option<[f64; 3]>, b: Option<[f64; 3]>| match (a, b) {
        (Some(a), Some(b)) => {
            let dot: f64 = (0..3).map(|k| a[k] * b[k]).sum();
            let n = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
            dot > 0.999 * n(a) * n(b)
        }
        _ => true,
    };
    let mut used = vec![false; c.rows.len()];
    let mut out = Vec::new();
    for (i, rr) in r.rows.iter().enumerate() {
        let mut best: Option<(f64, usize)> = None;
        for (j, cr) in c.rows.iter().enumerate() {
            let d: f64 = (0..3).map(|k| (rr.pos[k] - cr.pos[k]).powi(2)).sum();
            let open = !used[j] && agree(rr.normal, cr.normal) && d <= tol * tol;
            if open && best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, j));
            }
        }
        if let Some((_, j)) = best {
            used[j] = true;
            out.push((i, j));
        }
    }
    out
}

/// A small deterministic generator (SplitMix64), so that the test needs no seed file.
struct Mix(u64);
impl Mix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `compare` matched rows in quadratic time (160 000 detectors against themselves: 48 s).
/// The grid gives the matching of every pair on crowded, tied and repeated positions, at
/// cell edges, with normals and tolerance 0; and on 50 000 well separated rows it makes
/// about one distance test per row (every pair: 2.5e9).
#[test]
fn rows_are_matched_as_by_every_pair_in_about_linear_work() {
    let mut g = Mix(11);
    for &tol in &[1e-5, 0.05, 0.0, 0.3] {
        // Points on a coarse lattice (so that ties and cell edges occur), jittered ones,
        // repeated ones with opposite normals.
        let mut rp = Vec::new();
        let mut cp = Vec::new();
        for k in 0..1500 {
            let lat = |g: &mut Mix| (g.next() * 8.0).floor() * 0.05;
            let p = [lat(&mut g), lat(&mut g), lat(&mut g)];
            let n = if g.next() < 0.3 {
                Some([0.0, 0.0, if g.next() < 0.5 { 1.0 } else { -1.0 }])
            } else {
                None
            };
            rp.push(row(k, p, n));
            let jitter = if g.next() < 0.5 {
                0.0
            } else {
                0.03 * (g.next() - 0.5)
            };
            let q = [p[0] + jitter, p[1], p[2] - jitter];
            cp.push(row(
                k,
                q,
                n.map(|v| [v[0], v[1], -v[2]]).filter(|_| g.next() < 0.5),
            ));
        }
        let (r, c) = (table(rp), table(cp));
        let m = compare::match_rows(&r, &c, tol);
        let want = brute(&r, &c, tol);
        assert_eq!(m.pairs, want, "tol {tol}");
        let matched_c: std::collections::BTreeSet<usize> = want.iter().map(|p| p.1).collect();
        let unmatched: Vec<usize> = (0..c.rows.len())
            .filter(|j| !matched_c.contains(j))
            .collect();
        assert_eq!(m.unmatched_candidate, unmatched);
        assert_eq!(m.pairs.len() + m.unmatched_reference.len(), r.rows.len());
    }

    // 50 000 detectors 0.01 apart, the candidate shuffled and moved by up to 2e-6.
    let n = 50_000usize;
    let side = 37usize; // 37³ > 50 000
    let rp: Vec<_> = (0..n)
        .map(|k| {
            let p = [
                (k % side) as f64 * 0.01,
                (k / side % side) as f64 * 0.01,
                (k / side / side) as f64 * 0.01,
            ];
            row(k, p, None)
        })
        .collect();
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = (g.next() * (i + 1) as f64) as usize;
        order.swap(i, j);
    }
    let cp: Vec<_> = order
        .iter()
        .map(|&k| {
            let p = rp[k].pos;
            let d = 2e-6 * (g.next() - 0.5);
            row(k, [p[0] + d, p[1] - d, p[2] + d], None)
        })
        .collect();
    let (r, c) = (table(rp), table(cp));
    let m = compare::match_rows(&r, &c, 1e-5);
    assert!(m.unmatched_reference.is_empty() && m.unmatched_candidate.is_empty());
    for &(i, j) in &m.pairs {
        assert_eq!(order[j], i, "reference row {i} matched candidate {j}");
    }
    // Each reference row sees its own cell neighbourhood only: its one candidate (rows
    // 0.01 apart, cells ~1e-5 wide).
    assert_eq!(m.distance_tests, n as u64);
}

/// A candidate whose standard errors are 1e300 (finite, so read) cannot agree: every row's
/// σ is far above the mean |I_ref|, no difference would show, and compare says so with
/// exit 3 instead of "AGREE" (it agreed with values of 123 against 0.4).
#[test]
fn a_candidate_with_huge_standard_errors_is_not_shown_to_agree() {
    let d = common::empty_dir("cmp-huge-se");
    let (rf, cf) = (d.join("ref.csv"), d.join("cand.csv"));
    std::fs::write(
        &rf,
        "x,y,z,I,Q,U,V,I_se,Q_se,U_se,V_se\n0.3,0.5,0,0.39,0.09,0.06,0,4e-4,2e-5,2e-5,0\n0.5,0.5,0,0.41,0.10,0.06,0,4e-4,1e-5,1e-5,0\n",
    )
    .unwrap();
    std::fs::write(
        &cf,
        "x,y,z,I,Q,U,V,I_se,Q_se,U_se,V_se\n0.3,0.5,0,123,-50,7,9,1e300,1e300,1e300,1e300\n0.5,0.5,0,123,-50,7,9,1e300,1e300,1e300,1e300\n",
    )
    .unwrap();
    let o = polarad(&["compare", s(&rf), s(&cf)]);
    assert_exit(&o, 3, "se 1e300");
    let so = text(&o.stdout);
    assert!(
        so.contains("NOT SHOWN: 2 matched rows have a σ above the mean |I_ref|"),
        "{so}"
    );
    assert!(!so.contains("AGREE"), "{so}");
    // The same candidate with honest errors is simply different.
    std::fs::write(
        &cf,
        "x,y,z,I,Q,U,V,I_se,Q_se,U_se,V_se\n0.3,0.5,0,0.3901,0.09,0.06,0,4e-4,2e-5,2e-5,0\n0.5,0.5,0,0.4101,0.10,0.06,0,4e-4,1e-5,1e-5,0\n",
    )
    .unwrap();
    let o = polarad(&["compare", s(&rf), s(&cf)]);
    assert_exit(&o, 0, "honest errors");
}
