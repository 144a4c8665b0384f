//! The example scenes of scenes/: `check`, `solve` and `mc --mode patches` through the
//! command line for the metal room, and through the library (at lower shadow depths, with
//! an error estimate) for the occluded furniture and mesh rooms.
//! Run in release: `cargo test --release --test integration example_scenes::`.

use std::path::Path;

use crate::common;

/// The stdout of `polarad args`, which must succeed.
fn polarad(args: &[&str]) -> String {
    common::ok(&common::polarad(args), &format!("polarad {args:?}"))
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
        common::scratch_dir(&format!("example-{tag}-solve")),
        common::scratch_dir(&format!("example-{tag}-mc")),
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
    // The default-accuracy solve takes minutes here (shadow refinement, see
    // docs/guide/scenes.md); the agreement test below runs at lower shadow depths.
    let out = polarad(&["check", "scenes/furniture_room.toml"]);
    assert!(out.lines().any(|l| l.trim() == "ok"), "{out}");
}

#[test]
fn mesh_room_checks() {
    // The obelisk occludes: the default-accuracy solve takes minutes here too; the
    // agreement test below runs at lower shadow depths.
    let out = polarad(&["check", "scenes/mesh_room.toml"]);
    assert!(out.lines().any(|l| l.trim() == "ok"), "{out}");
    assert!(out.contains("72 patches"), "{out}");
}

/// The office (270 planar parts, 4 luminaires, steel cabinets) and the boulder room (a
/// 20 480-triangle OBJ) load and check; the boulder's 20 486 parts are more than the
/// hierarchical method takes with `--clusters off`, which it says (exit 1) instead of
/// starting 4·10⁸ part pairs (clustered, the default there, it takes about a minute: docs/performance.md); Monte Carlo runs on it (its BVH), and the granite's Fresnel
/// share polarizes the floor's light (Q at more than 4 se somewhere on the floor line).
#[test]
fn office_and_boulder_rooms() {
    let out = polarad(&["check", "scenes/office.toml"]);
    assert!(out.contains("270 planar parts"), "{out}");
    assert!(out.lines().any(|l| l.trim() == "ok"), "{out}");
    let out = polarad(&["check", "scenes/boulder_room.toml"]);
    assert!(out.contains("20486 planar parts"), "{out}");
    let dir = common::scratch_dir("example-boulder");
    let h = dir.join("h");
    let o = common::polarad(&[
        "solve",
        "scenes/boulder_room.toml",
        "--method",
        "hierarchical",
        "--clusters",
        "off",
        "--out",
        h.to_str().unwrap(),
    ]);
    common::assert_exit(&o, 1, "hierarchical --clusters off on the boulder room");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("without clustering") && err.contains("--clusters auto or on"),
        "{err}"
    );
    assert!(!dir.join("h").exists());
    let mc = dir.join("mc");
    polarad(&[
        "mc",
        "scenes/boulder_room.toml",
        "--walks",
        "20000",
        "--set",
        "detectors.1.counts=[1, 1]",
        "-q",
        "--out",
        mc.to_str().unwrap(),
    ]);
    let rows = read_detectors(&mc);
    assert_eq!(rows.len(), 11);
    assert!(rows.iter().all(|(_, e, _)| e[0] > 0.0), "{rows:?}");
    assert!(
        rows.iter().any(|(_, e, se)| e[1].abs() > 4.0 * se[1]),
        "no Q seen: {rows:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The occluded example scenes through the library: the dense solve's shadow refinement
/// (depth 9 by default) takes minutes on them, so the deterministic side runs at two
/// lower shadow depths d and d + 1 (`depths`) and its quadrature error is estimated from
/// the pair. A shadow edge crossing a cell leaves an error of the order of the cell's
/// share of the edge, which halves with each level: err(d + 1) ≈ |E(d + 1) − E(d)|; twice
/// that is allowed. Patch-mode walks estimate the exact patch system (eq. 35), so
///   |E_mc − E(d + 1)| ≤ 4·se + 2·|E(d + 1) − E(d)| + 1e-4·|E.I|
/// per component (4·se: two-sided probability 6·10⁻⁵ per comparison, fixed seeds).
fn occluded_agreement(
    tag: &str,
    scene: &str,
    sets: &[&str],
    walks: u64,
    depths: (u32, u32),
) -> f64 {
    use polarad::mc::{self, McOptions, Mode};
    use polarad::radiosity::{self, assembly::Accuracy};
    use polarad::scene::Scene;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(scene);
    let o: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let s = Scene::load(&path, &o).unwrap_or_else(|e| panic!("{e}"));
    let at_depth = |d: u32| {
        let opts = radiosity::Options {
            accuracy: Accuracy {
                max_shadow_depth: d,
                ..Accuracy::default()
            },
            ..Default::default()
        };
        radiosity::solve(&s, &opts)
            .unwrap_or_else(|e| panic!("{e}"))
            .detectors
    };
    let t0 = std::time::Instant::now();
    let (lo, hi) = (at_depth(depths.0), at_depth(depths.1));
    let t_solve = t0.elapsed().as_secs_f64();
    let r = mc::run(
        &s,
        &McOptions {
            walks,
            seed: 11,
            mode: Mode::Patches,
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut worst: f64 = 0.0;
    let mut failures = Vec::new();
    for k in 0..s.detectors.len() {
        for c in 0..4 {
            let (e, m, se) = (hi[k][c], r.irradiance[k][c], r.std_error[k][c]);
            let quad = 2.0 * (hi[k][c] - lo[k][c]).abs() + 1e-4 * hi[k][0].abs();
            let diff = (m - e).abs();
            if se > 0.0 {
                worst = worst.max((diff - quad).max(0.0) / se);
            }
            if diff > 4.0 * se + quad {
                failures.push(format!(
                    "detector {k} component {c}: solve {e:.6e} (depth {}: {:.6e}), mc {m:.6e} ± {se:.2e}",
                    depths.0,
                    lo[k][c]
                ));
            }
        }
    }
    println!(
        "{tag}: {} patches, {} detectors, solves {t_solve:.1} s, largest (|diff| − quadrature)/se = {worst:.2}",
        s.patches.len(),
        s.detectors.len()
    );
    assert!(
        failures.is_empty(),
        "{tag}: solve and mc --mode patches disagree:\n{}",
        failures.join("\n")
    );
    worst
}

/// The furnished room's umbra under the table. This used to fail (the solve 1.2–2.5%
/// above patch-mode Monte Carlo there, e.g. floor_line x = 0.9: 29.52 against
/// 28.79 ± 0.08) through two quadrature faults of the solve: a table leg's shadow falling
/// between the points where a distant source's visibility is tested was missed (fixed by
/// `Accuracy::shadow_probe`; tests/radiosity.rs `a_narrow_shadow_between_the_test_points_is_found`),
/// and the floor under a box standing on it was counted by whichever Gauss points fell
/// there (fixed by integrating over the exposed part, eq. 52;
/// `closure_of_partly_covered_patches_is_their_exposed_fraction`). For CI time the scene
/// is reduced by overrides that keep the umbra (the table, its legs, the boxes and the
/// umbra detectors): Lambertian floor and wood (the shadow rays, not the Fresnel
/// matrices, are the cost), a 4 × 3 work plane, and shadow depths 3 and 4 instead of 4 and
/// 5 — the same error estimate 2·|E(4) − E(3)|, one level coarser. At depths 4–5 with the
/// polarizing materials and all detectors it also passes (largest excess 2.41 se), in
/// about three times the time.
#[test]
fn furniture_room_solve_and_mc_agree() {
    occluded_agreement(
        "furniture",
        "scenes/furniture_room.toml",
        &[
            "mesh.patch_size=1.0",
            "materials.floor.fresnel_fraction=0",
            "materials.wood.fresnel_fraction=0",
            "detectors.2.counts=[4, 3]",
        ],
        200_000,
        (3, 4),
    );
}

#[test]
fn mesh_room_solve_and_mc_agree() {
    occluded_agreement(
        "mesh",
        "scenes/mesh_room.toml",
        &["mesh.divisions=2", "surfaces.1.divisions=1"],
        200_000,
        (4, 5),
    );
}

/// detectors.csv's I_err..V_err columns (the hierarchical method's error estimate).
fn read_errors(dir: &Path) -> Vec<[f64; 4]> {
    let text = std::fs::read_to_string(dir.join("detectors.csv")).expect("detectors.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let cols = ["I_err", "Q_err", "U_err", "V_err"]
        .map(|n| header.iter().position(|h| *h == n).expect("error columns"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            cols.map(|i| f[i].parse::<f64>().expect("number"))
        })
        .collect()
}

/// `solve --method hierarchical` (default ε) against continuous Monte Carlo
/// (`mc`, forward walks, no patches) on the metal room (conductor walls: Q, U, V) and the
/// furniture room (umbra under the table), in I, Q, U and V.
///
/// Tolerance: the error columns estimate the discretization error (2·|E(ε) − E(4ε)|, not
/// a bound), so the criterion is coverage: |E_h − E_mc| ≤ X_err + 2·se at ≥ 90%
/// of the detectors in every component (2·se alone covers 95% of pure noise). Measured
/// (1e6 and 2e6 walks): metal room I 57/61, Q, U, V 61/61; furniture room I 182/189,
/// Q, U, V 189/189; the largest |diff|/(err + 2 se) 1.64. Fewer walks here (for CI time)
/// only widen the se. Also no detector may be off by more than 3·(err + 2 se) + 1e-9·I.
#[test]
fn hierarchical_agrees_with_continuous_mc_on_the_metal_and_furniture_rooms() {
    for (tag, scene, walks) in [
        ("metal", "scenes/metal_room.toml", "1000000"),
        ("furniture", "scenes/furniture_room.toml", "300000"),
    ] {
        let (d1, d2) = (
            common::scratch_dir(&format!("example-{tag}-hier")),
            common::scratch_dir(&format!("example-{tag}-hier-mc")),
        );
        let (o1, o2) = (d1.to_str().unwrap(), d2.to_str().unwrap());
        polarad(&[
            "solve",
            scene,
            "--method",
            "hierarchical",
            "--out",
            o1,
            "-q",
        ]);
        polarad(&[
            "mc", scene, "--walks", walks, "--seed", "1", "--out", o2, "-q",
        ]);
        let (h, err, mc) = (read_detectors(&d1), read_errors(&d1), read_detectors(&d2));
        assert_eq!(h.len(), mc.len());
        assert_eq!(h.len(), err.len());
        for c in 0..4 {
            let mut covered = 0;
            for (k, (((name, e, _), (_, m, se)), x)) in h.iter().zip(&mc).zip(&err).enumerate() {
                let diff = (e[c] - m[c]).abs();
                let tol = x[c] + 2.0 * se[c];
                covered += usize::from(diff <= tol);
                assert!(
                    diff <= 3.0 * tol + 1e-9 * e[0].abs(),
                    "{tag} detector {k} ({name}) component {c}: hierarchical {:.6e} ± {:.2e}, mc {:.6e} ± {:.2e}",
                    e[c], x[c], m[c], se[c]
                );
            }
            println!("{tag} component {c}: covered at {covered}/{}", h.len());
            assert!(
                10 * covered >= 9 * h.len(),
                "{tag} component {c}: covered at only {covered}/{}",
                h.len()
            );
        }
        let _ = std::fs::remove_dir_all(&d1);
        let _ = std::fs::remove_dir_all(&d2);
    }
}
