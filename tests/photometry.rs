//! Photometric luminaires (docs/model.md §19): the IES and EULUMDAT readers, the point
//! source in every solver, and `polarad luminaire`.

use glam::DVec3;
use polarad::error::Error;
use polarad::mc::{self, Estimator, McOptions, Mode};
use polarad::optics::photometry::{ies, ldt, Photometry};
use polarad::optics::stokes::Stokes;
use polarad::optics::Polarization;
use polarad::progress::Silent;
use polarad::radiosity::hierarchy::{self, HierOptions};
use polarad::radiosity::solvers::SolverKind;
use polarad::radiosity::{self, Options};
use polarad::scene::Scene;
use std::path::{Path, PathBuf};

use crate::common;

/// The hierarchical method's options as `polarad solve --method hierarchical` sets them
/// (its default solver, Jacobi).
fn hier_opts() -> Options {
    Options {
        solver: SolverKind::Jacobi,
        ..Default::default()
    }
}

fn luminaire(name: &str) -> PathBuf {
    common::bundled("luminaires").join(name)
}

/// A scene whose relative `file` paths resolve in scenes/.
fn scene_in_scenes(text: &str) -> Scene {
    Scene::from_str(text, &common::bundled("test.toml"), &[]).unwrap_or_else(|e| panic!("{e}"))
}

/// The IES and EULUMDAT files of each example luminaire hold the same table
/// (scenes/tools/make_luminaires.py writes the same numbers, the EULUMDAT ones in cd/klm
/// of a lamp flux of 1000·2^k lm), so both readers must give the same candela values to
/// the bit, after unfolding each file's own way of stating its symmetry.
#[test]
fn ies_and_ldt_of_one_distribution_give_the_same_table() {
    for name in ["downlight", "panel", "washer"] {
        let a = Photometry::load(&luminaire(&format!("{name}.ies"))).unwrap();
        let b = Photometry::load(&luminaire(&format!("{name}.ldt"))).unwrap();
        assert_eq!(a.distribution, b.distribution, "{name}");
        assert_eq!(a.symmetry, b.symmetry, "{name}");
        assert_eq!(a.flux(), b.flux(), "{name}");
    }
}

const OPEN_BLACK: &str = r#"
[materials.black]
lambert = 0.0

[[surfaces]]
name = "floor"
type = "quad"
origin = [-3.0, -3.0, 0.0]
edge1 = [6.0, 0.0, 0.0]
edge2 = [0.0, 6.0, 0.0]
material = "black"

[[detectors]]
name = "floor_grid"
type = "grid"
origin = [-2.5, -2.5, 0.0]
edge1 = [5.0, 0.0, 0.0]
edge2 = [0.0, 5.0, 0.0]
counts = [7, 7]
"#;

/// The wall-washer (no symmetry, light thrown towards C0) at 1.5 m, tilted 20° about y
/// and turned so that C0 lies along (1, 1, ·), partly linearly and circularly polarized.
fn washer_over_black(file: &str) -> Scene {
    scene_in_scenes(&format!(
        "{OPEN_BLACK}
[[luminaires]]
name = \"washer\"
type = \"photometric\"
file = \"luminaires/{file}\"
position = [0.2, -0.1, 1.5]
aim = [0.342020143325669, 0.0, -0.939692620785908]
c0 = [1.0, 1.0, 0.0]
flux = 2000
stokes = [1.0, 0.4, -0.3, 0.2]
"
    ))
}

/// E = I(ω) cos θ / d² at the floor grid, written out here: the frame of the scene's aim
/// and c0 (c0 made perpendicular to the aim, C90 = c0 × aim), C and γ from the direction,
/// I from the file's table scaled to the scene's flux.
fn washer_exact(scene: &Scene) -> Vec<f64> {
    let p = Photometry::load(&luminaire("washer.ldt")).unwrap();
    let scale = 2000.0 / p.flux();
    let pos = DVec3::new(0.2, -0.1, 1.5);
    let aim = DVec3::new(0.342020143325669, 0.0, -0.939692620785908).normalize();
    let c0 = DVec3::new(1.0, 1.0, 0.0);
    let c0 = (c0 - aim * c0.dot(aim)).normalize();
    let c90 = c0.cross(aim);
    scene
        .detectors
        .iter()
        .map(|d| {
            let v = d.position - pos;
            let dist = v.length();
            let w = v / dist;
            let c = w.dot(c90).atan2(w.dot(c0)).to_degrees().rem_euclid(360.0);
            let g = w.dot(aim).clamp(-1.0, 1.0).acos().to_degrees();
            let cos = -d.normal.dot(w);
            scale * p.distribution.intensity(c, g) * cos / (dist * dist)
        })
        .collect()
}

/// Over a black plane (nothing reflected) every solver gives the point source's E of
/// eq. 78 exactly: the dense and hierarchical direct terms evaluate it at the detector;
/// a forward walk's first local estimate is it (one luminaire: Φ_total/Φ = 1) and its
/// flight ends on the black floor or escapes; an adjoint walk's direct term is it and
/// its paths from the floor escape into the open scene. So the Monte Carlo standard
/// errors are 0 here (up to rounding) and all four agree with the exact value to rounding; 0.1% is the
/// bound asked, 1e-9 is what rounding leaves. The polarization: R(φ) rotates Q and U but
/// keeps √(Q² + U²) = 0.5·I and V = 0.2·I.
#[test]
fn a_point_source_over_a_black_plane_gives_i_cos_over_d2_in_every_solver() {
    let scene = washer_over_black("washer.ldt");
    let exact = washer_exact(&scene);
    assert!(exact.iter().filter(|&&e| e > 0.0).count() >= 40);
    let opts = Options::default();
    let dense = radiosity::solve(&scene, &opts).unwrap().detectors;
    let hier = hierarchy::solve(&scene, &hier_opts(), &HierOptions::default(), &Silent)
        .unwrap()
        .detectors;
    let run = |estimator| {
        mc::run(
            &scene,
            &McOptions {
                walks: 2000,
                seed: 7,
                estimator,
                mode: Mode::Continuous,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let fwd = run(Estimator::Forward);
    let adj = run(Estimator::Adjoint);
    for (name, got, se) in [
        ("dense", &dense, None),
        ("hierarchical", &hier, None),
        ("forward", &fwd.irradiance, Some(&fwd.std_error)),
        ("adjoint", &adj.irradiance, Some(&adj.std_error)),
    ] {
        for (d, (e, g)) in exact.iter().zip(got).enumerate() {
            let tol = 1e-9 * e.abs().max(1e-300);
            assert!(
                (g[0] - e).abs() <= tol.max(1e-3 * e),
                "{name} detector {d}: {} vs {e}",
                g[0]
            );
            assert!(
                (g[0] - e).abs() <= tol + 1e-12,
                "{name} detector {d}: {} vs {e} (beyond rounding)",
                g[0]
            );
            let lin = (g[1] * g[1] + g[2] * g[2]).sqrt();
            assert!(
                (lin - 0.5 * e).abs() <= 1e-9 * e + 1e-12,
                "{name} detector {d}: |QU| {lin} vs {}",
                0.5 * e
            );
            assert!(
                (g[3] - 0.2 * e).abs() <= 1e-9 * e + 1e-12,
                "{name} detector {d}: V {}",
                g[3]
            );
            // Every walk scores the same value, so se is what the rounding of the
            // sum of squares leaves (~1e-8 of E), not statistics.
            if let Some(se) = se {
                assert!(
                    se[d][0] <= 1e-6 * e + 1e-12,
                    "{name} detector {d}: se {}",
                    se[d][0]
                );
            }
        }
    }
}

/// The same scene read from the IES file and from the EULUMDAT file solves to the same
/// detectors, bit for bit (the tables are identical, and so is everything after).
#[test]
fn ies_and_ldt_scenes_solve_identically() {
    let a = washer_over_black("washer.ies");
    let b = washer_over_black("washer.ldt");
    let opts = Options::default();
    let da = radiosity::solve(&a, &opts).unwrap().detectors;
    let db = radiosity::solve(&b, &opts).unwrap().detectors;
    assert_eq!(da, db);
}

/// An IES file of I = I0 cos γ (γ in 1° steps, rotationally symmetric).
fn lambertian_ies(i0: f64) -> String {
    let g: Vec<String> = (0..=90).map(|k| k.to_string()).collect();
    let c: Vec<String> = (0..=90)
        .map(|k| format!("{:.9}", i0 * (k as f64).to_radians().cos()))
        .collect();
    format!(
        "IESNA:LM-63-2002\n[TEST] cosine\nTILT=NONE\n1 -1 1 91 1 1 2 0 0 0\n1 1 0\n{}\n0\n{}\n",
        g.join(" "),
        c.join(" ")
    )
}

/// A photometric I = I0 cos γ file and the built-in disk luminaire of the same flux
/// (radius r = 5 cm) agree in the far field: at distance D the disk's irradiance differs
/// from its point limit by O((r/D)²) (on the axis exactly Φ/(π(D² + r²)) against
/// Φ/(πD²), a relative r²/D²), and the table's linear interpolation of cos γ in 1° steps
/// is low by at most h²/8 = 3.8e-5 of I0 (h = 1° in radians). At D ≥ 1.5 m, r²/D² ≤
/// 1.1e-3; the tolerance 2 r²/D² + 1e-4 covers both with the solve's own quadrature
/// error (~1e-5).
#[test]
fn a_lambertian_table_matches_the_disk_luminaire_in_the_far_field() {
    let dir = common::empty_dir("photometry-lambert");
    let flux = 1000.0;
    let file = dir.join("cosine.ies");
    std::fs::write(&file, lambertian_ies(flux / std::f64::consts::PI)).unwrap();
    let h = 1.5;
    let make = |lum: String| {
        Scene::from_str(&format!("{OPEN_BLACK}{lum}"), &dir.join("s.toml"), &[])
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let point = make(format!(
        "[[luminaires]]\ntype = \"photometric\"\nfile = \"{}\"\nposition = [0, 0, {h}]\naim = [0, 0, -1]\nc0 = [1, 0, 0]\nflux = {flux}\n",
        file.display()
    ));
    let disk = make(format!(
        "[[luminaires]]\ntype = \"disk\"\ncenter = [0, 0, {h}]\nnormal = [0, 0, -1]\nradius = 0.05\nflux = {flux}\n"
    ));
    let opts = Options::default();
    let ep = radiosity::solve(&point, &opts).unwrap().detectors;
    let ed = radiosity::solve(&disk, &opts).unwrap().detectors;
    for (k, (p, d)) in ep.iter().zip(&ed).enumerate() {
        let dist = (point.detectors[k].position - DVec3::new(0.0, 0.0, h)).length();
        let tol = 2.0 * (0.05f64 / dist).powi(2) + 1e-4;
        assert!(
            (p[0] / d[0] - 1.0).abs() <= tol,
            "detector {k} at {dist:.2} m: point {} disk {}",
            p[0],
            d[0]
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Malformed files are refused with the file, the line and what is wrong.
#[test]
fn malformed_files_are_refused_at_their_line() {
    let path = Path::new("bad.ies");
    let head = "IESNA:LM-63-2002\n[TEST] bad\nTILT=NONE\n1 1000 1 3 1 1 2 0 0 0\n1 1 10\n";
    let cases: Vec<(String, usize, &str)> = vec![
        (format!("{head}0 45 90\n0\n100 -5 20\n"), 8, "not negative"),
        (format!("{head}0 45 nan\n0\n100 50 20\n"), 6, "must lie in"),
        (
            format!("{head}0 90 45\n0\n100 50 20\n"),
            6,
            "increase strictly",
        ),
        (format!("{head}0 45 90\n0\n100 50\n"), 8, "ends before"),
        (
            format!("{head}0 45 90\n0\n100 50 20 7\n"),
            8,
            "counts do not match",
        ),
        (
            "IESNA:LM-63-2002\n[TEST] no tilt\n1 1000 1\n".to_string(),
            3,
            "no TILT",
        ),
        (
            "IESNA:LM-63-2002\nTILT=lamp.tlt\n".to_string(),
            2,
            "TILT=lamp.tlt",
        ),
        (
            "IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 3 1 4 2 0 0 0\n".to_string(),
            3,
            "photometric type",
        ),
    ];
    for (text, line, what) in &cases {
        match ies::parse(text, path) {
            Err(Error::Parse {
                file,
                line: l,
                message,
                ..
            }) => {
                assert_eq!(file, path);
                assert_eq!(l, *line, "{message}");
                assert!(message.contains(what), "{message}");
            }
            other => panic!("expected a parse error for {what}, got {other:?}"),
        }
    }
    // EULUMDAT: the downlight with its fields broken one at a time.
    let good = std::fs::read_to_string(luminaire("downlight.ldt")).unwrap();
    let lines: Vec<&str> = good.lines().collect();
    let with = |k: usize, v: &str| {
        let mut l = lines.clone();
        l[k - 1] = v;
        l.join("\n")
    };
    let n = lines.len();
    let ldt_cases: Vec<(String, usize, &str)> = vec![
        (with(3, "5"), 3, "symmetry indicator"),
        (with(n, "-1.5"), n, "not negative"),
        // The third gamma angle (of 37, before the 37 intensities) set below the second.
        (with(n - 73 + 2, "1"), n - 73 + 2, "increase strictly"),
        (lines[..n - 3].join("\n"), n - 3, "ends before"),
        (with(23, "120"), 23, "LORL"),
    ];
    for (text, line, what) in &ldt_cases {
        match ldt::parse(text, Path::new("bad.ldt")) {
            Err(Error::Parse {
                line: l, message, ..
            }) => {
                assert_eq!(l, *line, "{what}: {message}");
                assert!(message.contains(what), "{message}");
            }
            other => panic!("expected a parse error for {what}, got {other:?}"),
        }
    }
}

/// Type B and type A files: the beam axis H = V = 0 lies along the aim, and a table
/// given for H ≥ 0 is mirrored.
#[test]
fn type_a_and_b_tables_are_read_and_mirrored() {
    for ptype in [2, 3] {
        let text = format!(
            "IESNA:LM-63-1995\nTILT=NONE\n1 -1 2 3 3 {ptype} 2 0 0 0\n1 1 0\n-90 0 90\n0 45 90\n0 100 0\n0 50 0\n0 0 0\n"
        );
        let p = ies::parse(&text, Path::new("b.ies")).unwrap();
        let d = &p.distribution;
        // The multiplier 2 applied; H mirrored: I(−45, 0) = I(45, 0).
        assert_eq!(d.intensity(0.0, 0.0), 200.0);
        assert_eq!(d.intensity(-45.0, 0.0), 100.0);
        assert_eq!(d.intensity(45.0, 0.0), 100.0);
        assert!(p.flux() > 0.0);
    }
}

/// A small room (a batwing panel emitting partly polarized light and the wall-washer)
/// solved by the dense and hierarchical methods and by adjoint walks. Patch-mode walks
/// estimate the dense method's patch system (docs/model.md eq. 35), continuous-mode
/// walks the exact equation, which the hierarchical method's finer elements approach; so
/// dense is compared with the first and hierarchical with the second, on I, Q, U and V,
/// within 4.5 se + 2e-3 I. The 4.5 se: two-sided 7e-6 per component for the 2 × 4 × 9
/// comparisons; 2e-3 I: the deterministic side's own error (the patch source terms'
/// receiver-side Gauss rule, eq. 78, and the hierarchical ε = 1e-4 of the flux), which
/// is not statistical. The dense and hierarchical I differ by about 1.5% here (the 1 m
/// patches against the hierarchy's finer elements), so each is compared with its own.
#[test]
fn small_room_agrees_across_solvers_on_iquv() {
    let text = r#"
[mesh]
patch_size = 1.0

[materials.wall]
lambert = 0.6

[[surfaces]]
name = "room"
type = "box"
min = [0.0, 0.0, 0.0]
max = [3.0, 3.0, 2.5]
material = "wall"

[[luminaires]]
name = "panel_pol"
type = "photometric"
file = "luminaires/panel.ldt"
position = [1.0, 1.5, 2.4]
aim = [0, 0, -1]
c0 = [1, 0, 0]
flux = 2000
stokes = [1.0, 0.6, 0.3, 0.1]

[[luminaires]]
name = "washer"
type = "photometric"
file = "luminaires/washer.ies"
position = [2.4, 1.5, 2.4]
aim = [0, 0, -1]
c0 = [1, 0, 0]

[[detectors]]
name = "work"
type = "grid"
origin = [0.0, 0.0, 0.8]
edge1 = [3.0, 0.0, 0.0]
edge2 = [0.0, 3.0, 0.0]
counts = [3, 3]
"#;
    let scene = scene_in_scenes(text);
    let opts = Options::default();
    let dense = radiosity::solve(&scene, &opts).unwrap().detectors;
    let hier = hierarchy::solve(&scene, &hier_opts(), &HierOptions::default(), &Silent)
        .unwrap()
        .detectors;
    let adjoint = |mode| {
        mc::run(
            &scene,
            &McOptions {
                walks: 5_000,
                seed: 3,
                estimator: Estimator::Adjoint,
                mode,
                polarization: Polarization::Polarized,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let mut worst: f64 = 0.0;
    for (name, det, mode) in [
        ("dense", &dense, Mode::Patches),
        ("hierarchical", &hier, Mode::Continuous),
    ] {
        let r = adjoint(mode);
        for (d, (e, (m, se))) in det
            .iter()
            .zip(r.irradiance.iter().zip(&r.std_error))
            .enumerate()
        {
            for c in 0..4 {
                let diff = (m[c] - e[c]).abs();
                if se[c] > 0.0 {
                    worst = worst.max(diff / se[c]);
                }
                let tol = 4.5 * se[c] + 2e-3 * e[0];
                assert!(
                    diff <= tol,
                    "{name} detector {d} component {c}: mc {:.6e} ± {:.2e}, {name} {:.6e}",
                    m[c],
                    se[c],
                    e[c]
                );
            }
        }
    }
    // Q and U are not zero: the polarized panel shows through.
    assert!(dense.iter().any(|e: &Stokes| e[1].abs() > 1e-2 * e[0]));
    assert!(dense.iter().any(|e: &Stokes| e[2].abs() > 1e-2 * e[0]));
    println!("largest |diff|/se {worst:.2}");
}

/// `polarad luminaire` prints the summary and writes both figures; a bad file exits 2
/// with its file and line.
#[test]
fn the_luminaire_command_prints_and_draws() {
    let dir = common::empty_dir("photometry-cli");
    let out = dir.join("fig");
    let o = common::polarad(&[
        "luminaire",
        "scenes/luminaires/panel.ldt",
        "--out",
        out.to_str().unwrap(),
    ]);
    common::assert_exit(&o, 0, "polarad luminaire");
    let s = String::from_utf8_lossy(&o.stdout);
    for want in [
        "EULUMDAT",
        "type C",
        "quadrature flux",
        "beam angle",
        "field angle",
        "max intensity",
    ] {
        assert!(s.contains(want), "{want} missing from:\n{s}");
    }
    for f in ["intensity.svg", "intensity.png"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 1000, "{f}");
    }
    let bad = dir.join("bad.ies");
    std::fs::write(
        &bad,
        "IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 2 1 1 2 0 0 0\n1 1 0\n0 90\n0\n-3 1\n",
    )
    .unwrap();
    let o = common::polarad(&["luminaire", bad.to_str().unwrap()]);
    common::assert_exit(&o, 2, "a negative intensity");
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("bad.ies:7:") && e.contains("not negative"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `polarad check` on the bundled lit office lists every photometric luminaire with its
/// quadrature flux and the flux its file states.
#[test]
fn check_lists_quadrature_and_stated_flux() {
    let o = common::polarad(&["check", "scenes/lit_office.toml"]);
    common::assert_exit(&o, 0, "polarad check scenes/lit_office.toml");
    let s = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = s.lines().filter(|l| l.contains("photometric")).collect();
    assert_eq!(lines.len(), 6, "{s}");
    for l in lines {
        assert!(
            l.contains("quadrature flux") && l.contains("file states"),
            "{l}"
        );
    }
}

/// The neutral JSON description has no photometric luminaire: `export --format json` of a
/// scene with one is refused (exit 2) naming it, instead of describing it as a disk.
#[test]
fn json_export_refuses_a_photometric_luminaire() {
    let o = common::polarad(&["export", "--format", "json", "scenes/lit_office.toml"]);
    common::assert_exit(&o, 2, "export --format json of lit_office");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("is photometric"), "{err}");
    assert!(o.stdout.is_empty(), "nothing on stdout");
}

/// The example office (six photometric luminaires, one partly polarized; desks and a
/// cabinet): the default solve (hierarchical, with its error columns I_err..V_err) and
/// adjoint and forward walks agree on I, Q, U and V at every work-plane and wall point,
/// as `polarad compare` judges it: |z| ≤ 4.5 with σ² = err² + se² (docs/reference/
/// output.md); 4.5: two-sided 7e-6 per component, for 2 × 4 × 50 comparisons.
#[test]
fn the_example_office_agrees_across_solvers_on_iquv() {
    let d = common::empty_dir("photometry-lit-office");
    let path = |t: &str| d.join(t).to_str().unwrap().to_string();
    let solve = common::polarad(&[
        "solve",
        "scenes/lit_office.toml",
        "-q",
        "--out",
        &path("solve"),
    ]);
    common::assert_exit(&solve, 0, "solve lit_office");
    for (tag, estimator, walks) in [
        ("adjoint", "adjoint", "4000"),
        ("forward", "forward", "200000"),
    ] {
        let mc = common::polarad(&[
            "mc",
            "scenes/lit_office.toml",
            "--estimator",
            estimator,
            "--walks",
            walks,
            "--seed",
            "5",
            "-q",
            "--out",
            &path(tag),
        ]);
        common::assert_exit(&mc, 0, &format!("mc {tag}"));
        let cmp = common::polarad(&["compare", &path("solve"), &path(tag), "--max-z", "4.5"]);
        common::assert_exit(&cmp, 0, &format!("compare solve with {tag}"));
        let text = String::from_utf8_lossy(&cmp.stdout);
        assert!(text.contains("AGREE"), "{text}");
        // Q and U are resolved (the polarized panel), so the agreement tests them.
        assert!(!text.contains("does not test the sign of Q, U"), "{text}");
    }
    let _ = std::fs::remove_dir_all(&d);
}
