//! The example scenes of scenes/ through the command line only (`check`, `solve`,
//! `mc --mode patches`), so that the test does not depend on library paths.
//! Run in release: `cargo test --release --test example_scenes`.

use std::path::{Path, PathBuf};
use std::process::Command;

fn polarad(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_polarad"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cannot run the polarad binary");
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "polarad {args:?} failed:\n{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

/// detectors.csv as rows of (name, [I, Q, U, V], [se of each] or zeros).
fn read_detectors(dir: &Path) -> Vec<(String, [f64; 4], [f64; 4])> {
    let text = std::fs::read_to_string(dir.join("detectors.csv")).expect("detectors.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n);
    let (ci, cse) = (
        ["I", "Q", "U", "V"].map(|n| col(n).expect("I,Q,U,V columns")),
        ["I_se", "Q_se", "U_se", "V_se"].map(col),
    );
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().expect("number");
            (
                f[col("name").unwrap()].to_string(),
                ci.map(num),
                cse.map(|c| c.map(num).unwrap_or(0.0)),
            )
        })
        .collect()
}

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("polarad-example-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// check, solve and patches-mode mc on `scene` with the `--set` overrides `sets`; returns
/// (deterministic rows, mc rows, largest |diff|/se).
///
/// Tolerance: |E_mc − E_det| ≤ 4·se + 1e-4·|E_det.I| per component, as in
/// tests/montecarlo.rs (`check_patches`, MODEL.md §8). In patches mode the walks estimate
/// exactly the patch system that `solve` solves, so the difference is the Monte Carlo
/// error (normal by the central limit theorem with the reported se; bounded scores,
/// geometric walk lengths) plus the deterministic quadrature error. 4·se is exceeded with
/// probability 6·10⁻⁵ per component (seeds are fixed, so the outcome is reproducible);
/// 1e-4·|E.I| allows for the quadrature, which is not statistical. These scenes have no
/// detector in a penumbra of the lamp, where the Gauss rules are known to be poorer.
fn run(tag: &str, scene: &str, sets: &[&str], walks: u64) -> (Vec<[f64; 4]>, Vec<[f64; 4]>, f64) {
    let mut set_args = Vec::new();
    for s in sets {
        set_args.push("--set");
        set_args.push(s);
    }
    let mut args = vec!["check", scene];
    args.extend(&set_args);
    let check = polarad(&args);
    assert!(check.lines().any(|l| l.trim() == "ok"), "{check}");

    let (d1, d2) = (
        out_dir(&format!("{tag}-solve")),
        out_dir(&format!("{tag}-mc")),
    );
    let (o1, o2) = (d1.to_str().unwrap(), d2.to_str().unwrap());
    let mut args = vec!["solve", scene, "--out", o1];
    args.extend(&set_args);
    polarad(&args);
    let w = walks.to_string();
    let mut args = vec![
        "mc", scene, "--mode", "patches", "--walks", &w, "--seed", "7", "--out", o2,
    ];
    args.extend(&set_args);
    polarad(&args);

    let det = read_detectors(&d1);
    let mc = read_detectors(&d2);
    assert_eq!(det.len(), mc.len());
    let mut worst: f64 = 0.0;
    let mut failures = Vec::new();
    for (k, ((name, e, _), (_, m, se))) in det.iter().zip(&mc).enumerate() {
        for c in 0..4 {
            let diff = (m[c] - e[c]).abs();
            let tol = 4.0 * se[c] + 1e-4 * e[0].abs();
            if se[c] > 0.0 {
                worst = worst.max(diff / se[c]);
            }
            if diff > tol {
                failures.push(format!(
                    "detector {k} ({name}) component {c}: solve {:.6e}, mc {:.6e} ± {:.2e}, |diff| {:.2e} > {:.2e}",
                    e[c], m[c], se[c], diff, tol
                ));
            }
        }
    }
    println!(
        "{tag}: {} detectors, largest |diff|/se = {worst:.2}",
        det.len()
    );
    assert!(
        failures.is_empty(),
        "{tag}: solve and mc --mode patches disagree:\n{}",
        failures.join("\n")
    );
    let _ = std::fs::remove_dir_all(&d1);
    let _ = std::fs::remove_dir_all(&d2);
    (
        det.into_iter().map(|r| r.1).collect(),
        mc.into_iter().map(|r| r.1).collect(),
        worst,
    )
}

#[test]
fn metal_room_agrees_and_is_polarized() {
    let (det, _, _) = run(
        "metal",
        "scenes/metal_room.toml",
        &["mesh.divisions=3"],
        200_000,
    );
    // A linearly polarized lamp and gold walls: Q, U and V all non-zero somewhere.
    for c in 1..4 {
        let largest = det.iter().map(|e| (e[c] / e[0]).abs()).fold(0.0, f64::max);
        assert!(
            largest > 1e-3,
            "component {c}: largest |S_c/I| = {largest:.2e}"
        );
    }
}

#[test]
fn furniture_room_checks() {
    // solve at any mesh takes minutes here (shadow refinement, see README "Example
    // scenes"), so only the file is checked.
    let out = polarad(&["check", "scenes/furniture_room.toml"]);
    assert!(out.lines().any(|l| l.trim() == "ok"), "{out}");
}

#[test]
fn mesh_room_checks() {
    // The obelisk occludes: solve takes minutes here too, so only the file (and its OBJ)
    // is checked.
    let out = polarad(&["check", "scenes/mesh_room.toml"]);
    assert!(out.lines().any(|l| l.trim() == "ok"), "{out}");
    assert!(out.contains("72 patches"), "{out}");
}
