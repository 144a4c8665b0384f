//! `polarad export` and `polarad bench-solvers`: the exported MatrixMarket system reads
//! back and is solved by the exported x, x matches `polarad solve`'s patches.csv, the
//! hierarchical method is refused, and the benchmark's files parse with a row per solver.

use polarad::radiosity::export::{coo_to_vector, load_mtx, SystemInfo};
use polarad::radiosity::solvers::SolverKind;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn polarad(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_polarad"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cannot run the polarad binary")
}

fn ok(o: &Output, what: &str) -> String {
    assert_eq!(
        o.status.code(),
        Some(0),
        "{what}\nstdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("polarad-export-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

const SCENE: &str = "scenes/paper_room.toml";
const MESH: &str = "mesh.divisions=3";
const FRESNEL: &str = "materials.wall.fresnel_fraction=0.5";

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[test]
fn the_exported_system_reads_back_and_matches_polarad_solve() {
    let out = tmp("readback");
    let o = out.to_str().unwrap();
    let text = ok(
        &polarad(&[
            "export", SCENE, "--set", MESH, "--set", FRESNEL, "--out", o, "-q",
        ]),
        "export",
    );
    assert!(text.contains("exact zeros dropped"), "{text}");
    let text_a = std::fs::read_to_string(out.join("A.mtx")).unwrap();
    assert!(
        text_a.starts_with("%%MatrixMarket matrix coordinate real general\n"),
        "{}",
        &text_a[..80]
    );
    let a = load_mtx(&out.join("A.mtx")).unwrap();
    let b = coo_to_vector(&load_mtx(&out.join("b.mtx")).unwrap());
    let x = coo_to_vector(&load_mtx(&out.join("x.mtx")).unwrap());
    let info: SystemInfo = polarad::report::records::from_json(&out.join("system.json")).unwrap();
    let n = info.n;
    assert_eq!((a.nrows(), a.ncols()), (n, n));
    assert_eq!((b.len(), x.len()), (n, n));
    assert_eq!(n, 4 * info.patches);
    assert_eq!(a.nnz(), info.nnz);
    assert_eq!(info.nnz + info.dropped_zeros, n * n);
    assert!(text.contains(&format!("{} exact zeros dropped", info.dropped_zeros)));
    assert!(a.triplet_iter().all(|(_, _, v)| *v != 0.0));
    assert_eq!(info.patch_areas.len(), info.patches);
    assert_eq!(info.block_structure.block_size, 4);
    let rho = info.spectral_radius_k.estimate;
    assert!(rho > 0.0 && rho < 1.0, "{rho}");
    // ‖A x − b‖ / ‖b‖ from the files alone.
    let mut ax = vec![0.0; n];
    for (r, c, v) in a.triplet_iter() {
        ax[r] += v * x[c];
    }
    let res = norm(&ax.iter().zip(&b).map(|(p, q)| p - q).collect::<Vec<_>>()) / norm(&b);
    println!(
        "n = {n}, nnz = {}, ρ = {rho:.6}, residual {res:.2e}",
        info.nnz
    );
    assert!(res <= 1e-10, "{res}");
    // The diagonal blocks are the identity (a flat patch does not see itself).
    let mut diag = vec![vec![0.0; 16]; info.patches];
    for (r, c, v) in a.triplet_iter() {
        if r / 4 == c / 4 {
            diag[r / 4][4 * (r % 4) + c % 4] = *v;
        }
    }
    for d in &diag {
        for (k, v) in d.iter().enumerate() {
            assert_eq!(*v, if k % 5 == 0 { 1.0 } else { 0.0 });
        }
    }
    // x against patches.csv of `polarad solve` on the same mesh.
    let sol = tmp("solve");
    ok(
        &polarad(&[
            "solve",
            SCENE,
            "--set",
            MESH,
            "--set",
            FRESNEL,
            "--out",
            sol.to_str().unwrap(),
            "-q",
        ]),
        "solve",
    );
    let mut rd = csv::Reader::from_path(sol.join("patches.csv")).unwrap();
    let h = rd.headers().unwrap().clone();
    let cols: Vec<usize> = ["B_I", "B_Q", "B_U", "B_V"]
        .iter()
        .map(|c| h.iter().position(|x| x == *c).unwrap())
        .collect();
    let mut from_csv = Vec::new();
    for rec in rd.records() {
        let rec = rec.unwrap();
        for &c in &cols {
            from_csv.push(rec[c].parse::<f64>().unwrap());
        }
    }
    assert_eq!(from_csv.len(), n);
    let d = polarad::radiosity::bench::max_rel_diff(&x, &from_csv);
    println!("x vs patches.csv: {d:.2e}");
    assert!(d <= 1e-9, "{d}");
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&sol);
}

#[test]
fn hierarchical_export_is_not_available_yet() {
    let out = tmp("hier");
    let o = polarad(&[
        "export",
        SCENE,
        "--method",
        "hierarchical",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not implemented"));
    assert!(!out.exists());
}

fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut rd = csv::Reader::from_path(path).unwrap();
    let h = rd.headers().unwrap().iter().map(String::from).collect();
    let rows = rd
        .records()
        .map(|r| r.unwrap().iter().map(String::from).collect())
        .collect();
    (h, rows)
}

#[test]
fn bench_solvers_writes_parseable_files_with_every_solver() {
    let out = tmp("bench");
    let text = ok(
        &polarad(&[
            "bench-solvers",
            SCENE,
            "--set",
            MESH,
            "--repeat",
            "2",
            "--out",
            out.to_str().unwrap(),
            "-q",
        ]),
        "bench-solvers",
    );
    println!("{text}");
    let (h, rows) = read_csv(&out.join("bench.csv"));
    assert_eq!(h, polarad::radiosity::bench::BENCH_COLUMNS);
    let names: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
    let all: Vec<&str> = SolverKind::ALL.iter().map(|k| k.name()).collect();
    assert_eq!(names, all);
    for r in &rows {
        assert_eq!(r[1], "ok", "{r:?}");
        let it: usize = r[2].parse().unwrap();
        assert!(it >= 1);
        assert_eq!(r[3], "2");
        let (med, lo, hi): (f64, f64, f64) = (
            r[4].parse().unwrap(),
            r[5].parse().unwrap(),
            r[6].parse().unwrap(),
        );
        assert!(lo <= med && med <= hi, "{r:?}");
        let res: f64 = r[7].parse().unwrap();
        assert!(res <= 1e-10);
        let d: f64 = r[8].parse().unwrap();
        assert!(d < 1e-9, "{r:?}");
        let _: u64 = r[9].parse().unwrap();
        assert!(text.contains(&r[0]));
    }
    let (h, hist) = read_csv(&out.join("history.csv"));
    assert_eq!(h, ["solver", "iteration", "seconds", "residual"]);
    for name in &all {
        let mine: Vec<&Vec<String>> = hist.iter().filter(|r| r[0] == *name).collect();
        assert!(!mine.is_empty(), "{name}");
        for (k, r) in mine.iter().enumerate() {
            assert_eq!(r[1].parse::<usize>().unwrap(), k);
            let _: f64 = r[2].parse().unwrap();
            let _: f64 = r[3].parse().unwrap();
        }
    }
    for f in ["convergence.svg", "convergence.png", "bench.json"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 0, "{f}");
    }
    let svg = std::fs::read_to_string(out.join("convergence.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("gmres"));
    // A subset and a bad name.
    let sub = tmp("bench-sub");
    ok(
        &polarad(&[
            "bench-solvers",
            SCENE,
            "--set",
            MESH,
            "--solvers",
            "lu,sor",
            "--sor-omega",
            "1.0",
            "--repeat",
            "1",
            "--out",
            sub.to_str().unwrap(),
            "-q",
        ]),
        "subset",
    );
    let (_, rows) = read_csv(&sub.join("bench.csv"));
    assert_eq!(rows.len(), 2);
    let bad = polarad(&[
        "bench-solvers",
        SCENE,
        "--solvers",
        "cg",
        "--out",
        sub.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&sub);
}

#[test]
fn the_bench_family_loads_at_every_size() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bench");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 8);
    for f in &files {
        let open = f.file_name().unwrap().to_str().unwrap().starts_with("open");
        for d in [2usize, 3, 5] {
            let s = polarad::scene::Scene::load(f, &[format!("mesh.divisions={d}")])
                .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert_eq!(s.patches.len(), if open { 5 } else { 6 } * d * d);
        }
    }
}
