//! Sweeps and the paper experiment.

use polarad::apps::paper::{self, PaperOptions};
use polarad::optics::Polarization;
use polarad::progress::Silent;
use polarad::radiosity::solvers::SolverKind;
use polarad::radiosity::{solve, Options};
use polarad::report::sweep::{sweep_solve, SweepSpec};
use polarad::scene::Scene;
use std::path::{Path, PathBuf};

use crate::common;

fn paper_scene() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_room.toml")
}

#[test]
fn sweep_spec_parsing() {
    let s = SweepSpec::parse("materials.wall.fresnel_fraction=0:1:0.1").unwrap();
    assert_eq!(s.path, "materials.wall.fresnel_fraction");
    assert_eq!(s.values.len(), 11);
    assert_eq!(s.values[3], 0.3);
    assert_eq!(*s.values.last().unwrap(), 1.0);
    for bad in [
        "x=0:1",
        "x=1:0:0.1",
        "x=0:1:0",
        "x=0:1:-1",
        "x=a:1:0.1",
        "=0:1:0.5",
        "x=0:1:1e-9",
        // More values than any integer holds (these once panicked in main.rs).
        "x=0:1:1e-20",
        "x=0:1e300:1",
        "x=0:1e308:1e-308",
    ] {
        assert!(SweepSpec::parse(bad).is_err(), "{bad} should be rejected");
    }
}

#[test]
fn sweep_values_equal_separate_solves() {
    // Sweeping lambert and fresnel_fraction reuses one material basis; each value must
    // give what a separate solve of that scene gives. Both use LU, so they differ only by
    // rounding in forming the matrix (~1e-15 relative) times the condition number (~2).
    let base = vec![
        "mesh.divisions=4".to_string(),
        "materials.wall.ior=1.7".to_string(),
    ];
    let opts = Options {
        solver: SolverKind::Lu,
        ..Default::default()
    };
    for spec in [
        "materials.wall.fresnel_fraction=0:1:0.5",
        "materials.wall.lambert=0.2:0.8:0.3",
    ] {
        let spec = SweepSpec::parse(spec).unwrap();
        let pts = sweep_solve(
            &paper_scene(),
            &base,
            &spec,
            &Polarization::ALL,
            &opts,
            &Silent,
        )
        .unwrap();
        assert_eq!(pts.len(), 2 * spec.values.len());
        for p in &pts {
            let mut o = base.clone();
            o.push(spec.override_at(p.value));
            let scene = Scene::load(&paper_scene(), &o).unwrap();
            let sol = solve(
                &scene,
                &Options {
                    polarization: p.polarization,
                    ..opts.clone()
                },
            )
            .unwrap();
            for (a, b) in p.irradiance.iter().zip(&sol.detectors) {
                for c in 0..4 {
                    assert!(
                        (a[c] - b[c]).abs() <= 1e-11 * b[0],
                        "{} = {} ({}): {a:?} vs {b:?}",
                        spec.path,
                        p.value,
                        p.polarization.name()
                    );
                }
            }
        }
    }
}

#[test]
fn sweep_over_geometry_reassembles() {
    // A geometric parameter cannot use the basis; the values must still match solves.
    let spec = SweepSpec::parse("luminaires.0.radius=0.05:0.15:0.1").unwrap();
    let base = vec![
        "mesh.divisions=3".to_string(),
        "materials.wall.fresnel_fraction=0.5".to_string(),
    ];
    let opts = Options {
        solver: SolverKind::Lu,
        ..Default::default()
    };
    let pts = sweep_solve(
        &paper_scene(),
        &base,
        &spec,
        &[Polarization::Polarized],
        &opts,
        &Silent,
    )
    .unwrap();
    assert_eq!(pts.len(), 2);
    assert!(pts[0].irradiance[10][0] != pts[1].irradiance[10][0]);
    let mut o = base.clone();
    o.push(spec.override_at(0.15));
    let sol = solve(&Scene::load(&paper_scene(), &o).unwrap(), &opts).unwrap();
    assert!(
        (pts[1].irradiance[10][0] - sol.detectors[10][0]).abs() <= 1e-12 * sol.detectors[10][0]
    );
}

#[test]
fn paper_experiment_files_and_claims() {
    let out = common::scratch_dir("paper");
    let report = paper::run(
        &PaperOptions {
            scene: paper_scene(),
            out: out.clone(),
            walks: 300_000,
            seed: 7,
        },
        &Silent,
    )
    .unwrap();
    // Files exist and parse.
    let text = std::fs::read_to_string(out.join("paper.csv")).unwrap();
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(
        &header[..12],
        &["method", "value", "mode", "detector", "name", "x", "y", "z", "I", "Q", "U", "V"]
    );
    let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    let scene = Scene::load(&paper_scene(), &[]).unwrap();
    let line = scene
        .detector_sets
        .iter()
        .find(|s| s.name == "floor_line")
        .unwrap()
        .range
        .len();
    assert_eq!(rows.len(), 11 * 2 * scene.detectors.len() + 4 * line);
    for f in &report.files {
        let bytes = std::fs::read(f).unwrap();
        match f.extension().and_then(|e| e.to_str()) {
            Some("png") => assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", f.display()),
            Some("svg") => assert!(
                String::from_utf8_lossy(&bytes).contains("<svg"),
                "{}",
                f.display()
            ),
            _ => {}
        }
    }
    assert!(report.files.len() >= 9);
    // The a = 0.2 and a = 0.6 differences against a = 0: deterministic and Monte Carlo must
    // agree within their error estimates: 4 standard errors of the MC ratio plus the
    // deterministic discretization error of a relative difference (the default mesh is
    // 0.08% low at a = 0, docs/validation.md; the difference of two such errors is below 1e-3).
    let r0 = &report.rows[0];
    let (m0, s0) = r0.mc.unwrap();
    for a in [0.2, 0.6] {
        let r = report.rows.iter().find(|r| (r.a - a).abs() < 1e-9).unwrap();
        let (m, s) = r.mc.unwrap();
        let d_det = r.polarized / r0.polarized - 1.0;
        let d_mc = m / m0 - 1.0;
        let se = (m / m0) * ((s / m).powi(2) + (s0 / m0).powi(2)).sqrt();
        println!(
            "a = {a}: deterministic {:.3}%, Monte Carlo {:.3}% ± {:.3}%",
            100.0 * d_det,
            100.0 * d_mc,
            100.0 * se
        );
        assert!(
            (d_det - d_mc).abs() < 4.0 * se + 1e-3,
            "a = {a}: {d_det} vs {d_mc} ± {se}"
        );
        // Polarization itself changes the result far less than the Fresnel reflectance.
        assert!((r.polarized / r.scalar - 1.0).abs() < 0.05 * d_det.abs());
    }
    // docs/model.md §9 (the seed paper's claims): about 10% below a = 0 at a = 0.2, more than 20% below at a = 0.6.
    let d = |a: f64| {
        report
            .rows
            .iter()
            .find(|r| (r.a - a).abs() < 1e-9)
            .unwrap()
            .polarized
            / r0.polarized
            - 1.0
    };
    assert!(d(0.2) < -0.07 && d(0.2) > -0.13, "{}", d(0.2));
    assert!(d(0.6) < -0.20, "{}", d(0.6));
    let _ = std::fs::remove_dir_all(&out);
}

/// `sweep --method mc` runs Monte Carlo at every value and agrees with `--method solve`
/// within the standard errors. Patch mode estimates the deterministic patch system
/// exactly (docs/model.md eq. 35), so at each value and component the difference is
/// normal with the reported se; 4·se bounds it with two-sided probability 6e-5 per
/// comparison (about 0.8% for the 132 compared here, with fixed seeds: reproducible). The
/// 1e-4·|E.I| term is the deterministic quadrature allowance, as in tests/montecarlo.rs.
#[test]
fn sweep_mc_agrees_with_sweep_solve_within_standard_errors() {
    let dir = common::scratch_dir("sweep-mc");
    let run = |method: &str, extra: &[&str]| {
        let out = dir.join(method);
        let mut args = vec![
            "sweep",
            "scenes/paper_room.toml",
            "--set",
            "materials.wall.fresnel_fraction=0:1:0.5",
            "--set",
            "mesh.divisions=3",
            "--method",
            method,
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        common::ok(&common::polarad(&args), &format!("sweep --method {method}"));
        assert!(out.join("sweep.svg").exists());
        let text = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
        let mut rd = csv::Reader::from_reader(text.as_bytes());
        let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
        let rows: Vec<Vec<String>> = rd
            .records()
            .map(|r| r.unwrap().iter().map(String::from).collect())
            .collect();
        (header, rows)
    };
    let (hs, solve) = run("solve", &[]);
    let (hm, mc) = run(
        "mc",
        &["--walks", "200000", "--mode", "patches", "--seed", "3"],
    );
    assert!(!hs.contains(&"I_se".to_string()));
    assert_eq!(&hm[..hs.len()], &hs[..], "mc extends the solve columns");
    assert_eq!(&hm[hs.len()..], ["I_se", "Q_se", "U_se", "V_se"]);
    assert_eq!(solve.len(), mc.len());
    assert_eq!(solve.len(), 3 * 411, "3 values × 411 detectors");
    let col = |h: &[String], n: &str| h.iter().position(|c| c == n).unwrap();
    let mut compared = 0;
    for (s, m) in solve.iter().zip(&mc) {
        assert_eq!(
            s[..7],
            m[..7],
            "same value, mode and detector in the same order"
        );
        if m[3] != "floor_line" {
            continue;
        }
        let e_i: f64 = s[col(&hs, "I")].parse().unwrap();
        for c in ["I", "Q", "U", "V"] {
            let a: f64 = s[col(&hs, c)].parse().unwrap();
            let b: f64 = m[col(&hm, c)].parse().unwrap();
            let se: f64 = m[col(&hm, &format!("{c}_se"))].parse().unwrap();
            assert!(se.is_finite() && se >= 0.0);
            let tol = 4.0 * se + 1e-4 * e_i.abs();
            assert!(
                (a - b).abs() <= tol,
                "value {} detector {} {c}: solve {a} mc {b} ± {se}",
                s[0],
                s[2]
            );
            compared += 1;
        }
    }
    assert_eq!(compared, 3 * 11 * 4);
    let _ = std::fs::remove_dir_all(&dir);
}
