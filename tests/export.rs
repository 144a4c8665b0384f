//! `polarad export` and `polarad bench-solvers`: the exported MatrixMarket system reads
//! back and is solved by the exported x, x matches `polarad solve`'s patches.csv, the
//! hierarchical export (leaf-level A and its factors) reads back too, and the benchmark's files parse with a row per solver.

use crate::common::{self, ok, polarad};
use polarad::radiosity::export::{coo_to_vector, load_mtx, SystemInfo};
use polarad::radiosity::solvers::SolverKind;
use std::path::{Path, PathBuf};

const SCENE: &str = "scenes/paper_room.toml";
const MESH: &str = "mesh.divisions=3";
const FRESNEL: &str = "materials.wall.fresnel_fraction=0.5";

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[test]
fn the_exported_system_reads_back_and_matches_polarad_solve() {
    let out = common::scratch_dir("export-readback");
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
    let sol = common::scratch_dir("export-solve");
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

/// y = A v from a coordinate matrix.
fn mul(a: &nalgebra_sparse::CooMatrix<f64>, v: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; a.nrows()];
    for (r, c, x) in a.triplet_iter() {
        y[r] += x * v[c];
    }
    y
}

/// `export --method hierarchical`: A.mtx is the leaf-level equivalent of the hierarchy
/// and solves with the exported x (‖A x − b‖/‖b‖ ≤ 1e-10: x is solved to 1e-12, and A
/// differs from the operator the solver saw only in the order of its sums, ~1e-16 per
/// term); A = I − P·L·R from the three factor files (the two sides differ only by
/// rounding: 1e-12 of ‖A v‖ allows 1e4 ulps); x, averaged over each scene patch as `solve
/// --method hierarchical` does, is its patches.csv (the same deterministic solve, so to
/// rounding: 1e-9).
#[test]
fn the_hierarchical_export_reads_back_and_factors() {
    const EPS: &str = "4e-4";
    let out = common::scratch_dir("export-hier");
    let o = out.to_str().unwrap();
    let text = ok(
        &polarad(&[
            "export",
            SCENE,
            "--method",
            "hierarchical",
            "--eps",
            EPS,
            "--set",
            FRESNEL,
            "--out",
            o,
            "-q",
        ]),
        "export --method hierarchical",
    );
    assert!(text.contains("the unknowns are the leaves"), "{text}");
    let a = load_mtx(&out.join("A.mtx")).unwrap();
    let b = coo_to_vector(&load_mtx(&out.join("b.mtx")).unwrap());
    let x = coo_to_vector(&load_mtx(&out.join("x.mtx")).unwrap());
    let info: SystemInfo = polarad::report::records::from_json(&out.join("system.json")).unwrap();
    let h = info
        .hierarchical
        .as_ref()
        .expect("system.json has the hierarchy");
    let n = info.n;
    assert_eq!(info.method, "hierarchical");
    assert_eq!(
        (n, info.patches, h.leaves),
        (4 * h.leaves, h.leaves, h.leaves)
    );
    assert_eq!((a.nrows(), a.ncols(), b.len(), x.len()), (n, n, n, n));
    assert_eq!(info.nnz + info.dropped_zeros, n * n);
    assert_eq!(info.patch_areas.len(), h.leaves);
    assert_eq!(h.leaf_elements.len(), h.leaves);
    let res = norm(
        &mul(&a, &x)
            .iter()
            .zip(&b)
            .map(|(p, q)| p - q)
            .collect::<Vec<_>>(),
    ) / norm(&b);
    println!(
        "hierarchical: n = {n}, nnz = {}, residual {res:.2e}",
        info.nnz
    );
    assert!(res <= 1e-10, "{res}");

    // A = I − P L R, checked on x and on a pseudo-random vector.
    let p = load_mtx(&out.join("push.mtx")).unwrap();
    let l = load_mtx(&out.join("links.mtx")).unwrap();
    let r = load_mtx(&out.join("pull.mtx")).unwrap();
    let ne = 4 * h.elements;
    assert_eq!((p.nrows(), p.ncols()), (n, ne));
    assert_eq!((l.nrows(), l.ncols()), (ne, ne));
    assert_eq!((r.nrows(), r.ncols()), (ne, n));
    let v: Vec<f64> = (0..n)
        .map(|i| ((i * 7919) % 1000) as f64 / 1000.0 - 0.3)
        .collect();
    for w in [&x, &v] {
        let av = mul(&a, w);
        let kw = mul(&p, &mul(&l, &mul(&r, w)));
        let diff: Vec<f64> = av
            .iter()
            .zip(w.iter().zip(&kw))
            .map(|(y, (wi, k))| y - (wi - k))
            .collect();
        let d = norm(&diff) / norm(&av);
        println!("‖A v − (v − P L R v)‖/‖A v‖ = {d:.2e}");
        assert!(d <= 1e-12, "{d}");
    }

    // x against patches.csv of `solve --method hierarchical` with the same options
    // (`--importance 0`, which export always uses).
    let sol = common::scratch_dir("export-hier-solve");
    ok(
        &polarad(&[
            "solve",
            SCENE,
            "--method",
            "hierarchical",
            "--eps",
            EPS,
            "--importance",
            "0",
            "--set",
            FRESNEL,
            "--solver",
            "jacobi",
            "--tol",
            "1e-12",
            "--out",
            sol.to_str().unwrap(),
            "-q",
        ]),
        "solve --method hierarchical",
    );
    let scene = polarad::scene::Scene::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join(SCENE),
        &[FRESNEL.to_string()],
    )
    .unwrap();
    let hs = polarad::radiosity::hierarchy::solve(
        &scene,
        &polarad::radiosity::Options {
            solver: SolverKind::Jacobi,
            tol: 1e-12,
            ..Default::default()
        },
        &polarad::radiosity::hierarchy::HierOptions {
            eps: EPS.parse().unwrap(),
            importance: 0.0,
            ..Default::default()
        },
        &polarad::progress::Silent,
    )
    .unwrap();
    assert_eq!(hs.operator.leaves, h.leaf_elements);
    let leaf: Vec<_> = x
        .chunks_exact(4)
        .map(polarad::optics::stokes::Stokes::from_column_slice)
        .collect();
    let means = polarad::radiosity::hierarchy::solve::patch_means(&scene, &hs.operator, &leaf);
    let from_x: Vec<f64> = means
        .iter()
        .flat_map(|s| s.iter().copied().collect::<Vec<_>>())
        .collect();
    let (hdr, rows) = read_csv(&sol.join("patches.csv"));
    let cols: Vec<usize> = ["B_I", "B_Q", "B_U", "B_V"]
        .iter()
        .map(|c| hdr.iter().position(|x| x == c).unwrap())
        .collect();
    let from_csv: Vec<f64> = rows
        .iter()
        .flat_map(|row| {
            cols.iter()
                .map(|&c| row[c].parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .collect();
    let d = polarad::radiosity::bench::max_rel_diff(&from_x, &from_csv);
    println!("patch means of x vs patches.csv: {d:.2e}");
    assert!(d <= 1e-9, "{d}");
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&sol);
}

/// `export --method hierarchical --min-depth D --max-depth D` splits every part into
/// exactly 4^D leaves (the leaves are the unknowns: 4 rows of b each): D = 2 has 4 times
/// the rows of D = 1.
#[test]
fn the_hierarchical_export_takes_the_depth_flags() {
    let rows = |d: &str| {
        let out = common::scratch_dir(&format!("export-depth{d}"));
        ok(
            &polarad(&[
                "export",
                SCENE,
                "--method",
                "hierarchical",
                "--eps",
                "1e-2",
                "--min-depth",
                d,
                "--max-depth",
                d,
                "--out",
                out.to_str().unwrap(),
                "-q",
            ]),
            "export --method hierarchical with depths",
        );
        coo_to_vector(&load_mtx(&out.join("b.mtx")).unwrap()).len()
    };
    let (one, two) = (rows("1"), rows("2"));
    assert!(one > 0);
    assert_eq!(two, 4 * one);
}

/// Bad combinations are refused before any work.
#[test]
fn export_refuses_bad_options() {
    for (args, needle) in [
        (
            vec!["--method", "hierarchical", "--solver", "lu"],
            "lu needs a dense matrix",
        ),
        (
            vec!["--method", "dense", "--eps", "1e-3"],
            "--eps applies only",
        ),
        (vec!["--method", "sparse"], "unknown method"),
        (
            vec!["--method", "dense", "--max-depth", "2"],
            "apply only to --method hierarchical",
        ),
        (
            vec![
                "--method",
                "hierarchical",
                "--min-depth",
                "5",
                "--max-depth",
                "3",
            ],
            "deeper than --max-depth",
        ),
    ] {
        let out = common::scratch_dir("export-refuse");
        let mut full = vec!["export", SCENE, "--out", out.to_str().unwrap()];
        full.extend(args);
        let o = polarad(&full);
        assert_eq!(o.status.code(), Some(2), "{full:?}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(needle),
            "{full:?}"
        );
        assert!(!out.exists());
    }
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
    let out = common::scratch_dir("export-bench");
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
    let sub = common::scratch_dir("export-bench-sub");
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

/// Every solver failing (Jacobi in a lossless room: ρ(K) → 1, no convergence in its
/// iteration limit) ends in exit 1 with each solver's reason, after the tables are
/// written; it ended in "nothing to plot".
#[test]
fn bench_solvers_says_why_when_every_solver_failed() {
    let out = common::scratch_dir("export-bench-all-failed");
    let o = polarad(&[
        "bench-solvers",
        SCENE,
        "--set",
        "mesh.divisions=2",
        "--set",
        "materials.wall.lambert=1",
        "--set",
        "materials.wall.fresnel_fraction=0",
        "--solvers",
        "jacobi",
        "--repeat",
        "1",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("every solver failed (jacobi: failed:"),
        "{stderr}"
    );
    assert!(!stderr.contains("nothing to plot"), "{stderr}");
    let (_, rows) = read_csv(&out.join("bench.csv"));
    assert_eq!(rows.len(), 1);
    assert!(rows[0][1].starts_with("failed"), "{:?}", rows[0]);
}
