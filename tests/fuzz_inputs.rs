//! A mutation fuzzer over the inputs of `compare` and `merge`, with the mutations of
//! tests/fuzz_scene.rs (byte flips, truncations, insertions, duplicated and deleted lines,
//! numbers replaced by extreme values such as nan, inf, -0, 1e308).
//!
//! - compare: a table either reads, and then every value is finite, every standard error
//!   and error bound finite and ≥ 0, every position finite and every normal finite and
//!   non-zero; or it is refused with an input error that names the file. Two tables that
//!   read compare to z-scores that are numbers (infinite only for a difference beyond the
//!   float range), or are refused the same way. Never a panic.
//! - merge: two shards of one run, one of them edited, merge (exit 0, and then every
//!   merged value is finite) or are refused (exit 1 or 2) with one message that names a
//!   file, and the refused merge writes nothing. Never a panic or a signal.
//!
//! `cargo test --release --test integration fuzz_inputs::` runs 2 000 table cases and 48
//! merges; `PROPTEST_CASES=N` sets the number of table cases.

use crate::common::{self, polarad};
use crate::fuzz_scene::{apply, mutation};
use polarad::report::compare::{compare, read_table_str, CompareOptions, Table};
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Tables in the layouts compare reads: polarad's detectors.csv of mc (standard errors),
/// of solve (error bounds and normals), and a bare candidate.
fn table_corpus() -> Vec<(&'static str, String)> {
    let mut mc = String::from("detector,name,x,y,z,I,Q,U,V,I_se,Q_se,U_se,V_se\n");
    let mut solve =
        String::from("# polarad solve\nname,x,y,z,nx,ny,nz,I,Q,U,V,I_err,Q_err,U_err,V_err\n");
    let mut bare = String::from("x,y,z,I,Q,U,V\n");
    for i in 0..6 {
        let (x, y) = (0.1 + 0.15 * i as f64, 0.5);
        let e = 0.4 - 0.02 * i as f64;
        mc += &format!(
            "{i},d,{x},{y},0,{e},{},{},0,{},{},{},0\n",
            0.2 * e,
            0.1 * e,
            1e-3 * e,
            2e-5,
            1e-5
        );
        solve += &format!(
            "d,{x},{y},0,0,0,1,{e},{},{},1e-9,{},{},{},0\n",
            0.2 * e,
            0.1 * e,
            1e-6,
            1e-7,
            1e-7
        );
        bare += &format!("{x},{y},0,{},{},{},0\n", e * 1.001, 0.2 * e, 0.1 * e);
    }
    vec![("mc.csv", mc), ("solve.csv", solve), ("bare.csv", bare)]
}

fn finite3(v: [f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// The property of one table that read.
fn check_table(t: &Table) -> Result<(), TestCaseError> {
    for r in &t.rows {
        prop_assert!(finite3(r.pos), "row {}: position {:?}", r.row, r.pos);
        prop_assert!(
            r.s.iter().all(|x| x.is_finite()),
            "row {}: {:?}",
            r.row,
            r.s
        );
        for (what, v) in [("se", r.se), ("err", r.err)] {
            prop_assert!(
                v.iter().all(|x| x.is_finite() && *x >= 0.0),
                "row {}: {what} {:?}",
                r.row,
                v
            );
        }
        if let Some(n) = r.normal {
            prop_assert!(
                finite3(n) && n.iter().any(|x| *x != 0.0),
                "row {}: normal {:?}",
                r.row,
                n
            );
        }
    }
    Ok(())
}

fn read(source: &str, bytes: &[u8]) -> Result<Option<Table>, TestCaseError> {
    let text = String::from_utf8_lossy(bytes);
    match read_table_str(&text, source) {
        Ok(t) => {
            check_table(&t)?;
            Ok(Some(t))
        }
        Err(e) => {
            prop_assert!(e.is_input(), "not an input error: {e:?}\non:\n{text}");
            prop_assert!(
                e.to_string().starts_with(source),
                "the message does not name the file: {e}\non:\n{text}"
            );
            Ok(None)
        }
    }
}

fn table_cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: table_cases(), ..ProptestConfig::default() })]

    #[test]
    fn compare_reads_or_refuses_every_mutated_table(
        which in 0usize..3,
        against in 0usize..3,
        muts in prop::collection::vec(mutation(), 1..5),
    ) {
        let corpus = table_corpus();
        let (name, text) = &corpus[which];
        let mut bytes = text.clone().into_bytes();
        for m in &muts {
            apply(&mut bytes, m);
        }
        let cand = read(name, &bytes)?;
        let (rname, rtext) = &corpus[against];
        let reference = read(rname, rtext.as_bytes())?.expect("the corpus reads");
        if let Some(c) = cand {
            match compare(&reference, &c, &CompareOptions::default()) {
                Ok(cmp) => {
                    // A z is a number; it is infinite only where the difference itself
                    // is beyond the float range against σ (a value of 1e308 against 0.4):
                    // a difference, reported as one.
                    for p in &cmp.pairs {
                        for k in 0..4 {
                            prop_assert!(!p.z[k].is_nan(), "z {:?} of {:?}", p.z, p);
                            prop_assert!(
                                p.z[k].is_finite() || p.diff[k].abs() / p.sigma[k] > 1e300,
                                "z {:?} of {:?}",
                                p.z,
                                p
                            );
                        }
                    }
                    prop_assert!(!cmp.max_abs_z().is_nan());
                }
                Err(e) => prop_assert!(e.is_input(), "compare failed: {e:?}"),
            }
        }
    }
}

/// Two shards (blocks 0..2 and 2..4) of one 16 384-walk run of the unit room with the
/// detectors of tests/fixtures/detectors_mc.toml, made once.
fn shards() -> &'static (PathBuf, PathBuf) {
    static SHARDS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    SHARDS.get_or_init(|| {
        let root = common::empty_dir("fuzz-merge");
        let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
        let text = ["unit_room.toml", "detectors_mc.toml"]
            .map(|f| std::fs::read_to_string(fixtures.join(f)).unwrap())
            .join("\n");
        let scene = root.join("room.toml");
        std::fs::write(&scene, text).unwrap();
        let mut out = Vec::new();
        for (tag, blocks) in [("a", "0..2"), ("b", "2..4")] {
            let dir = root.join(tag);
            let o = polarad(&[
                "mc",
                scene.to_str().unwrap(),
                "--walks",
                "16384",
                "--blocks",
                blocks,
                "-q",
                "--out",
                dir.to_str().unwrap(),
            ]);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            out.push(dir);
        }
        (out[0].clone(), out[1].clone())
    })
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn merge_merges_or_refuses_every_edited_shard(
        file in prop_oneof![Just("blocks.json"), Just("summary.json")],
        muts in prop::collection::vec(mutation(), 1..4),
        case in any::<u64>(),
    ) {
        let (a, b) = shards();
        let work = a.parent().unwrap().join(format!("case-{case:016x}"));
        let _ = std::fs::remove_dir_all(&work);
        let edited = work.join("b");
        copy_dir(b, &edited);
        let path = edited.join(file);
        let mut bytes = std::fs::read(&path).unwrap();
        for m in &muts {
            apply(&mut bytes, m);
        }
        std::fs::write(&path, &bytes).unwrap();
        let out = work.join("merged");
        let o = polarad(&["merge", a.to_str().unwrap(), edited.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        let code = o.status.code();
        prop_assert!(
            matches!(code, Some(0..=2)),
            "exit {code:?} (a panic is 101, a signal None)\n{stderr}\nmutations {muts:?}"
        );
        if code == Some(0) {
            let t = std::fs::read_to_string(out.join("detectors.csv")).unwrap();
            let table = read_table_str(&t, "merged detectors.csv");
            prop_assert!(table.is_ok(), "merged output does not read: {:?}", table.err());
        } else {
            prop_assert!(!out.exists(), "a refused merge wrote {}", out.display());
            prop_assert!(
                stderr.starts_with("error: ") && stderr.contains('/'),
                "the message names no file: {stderr}"
            );
        }
        let _ = std::fs::remove_dir_all(&work);
    }
}
