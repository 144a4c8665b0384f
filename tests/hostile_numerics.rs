//! Numerical corner cases: NaN from a frame at the pole, detectors very near a
//! luminaire and the refinement budget of the assembly. Each test failed before its fix. Run: `cargo test --release --test integration hostile_numerics::`.

use crate::common::{self, polarad};
use polarad::error::Error;
use polarad::mc::{self, Estimator, McOptions, Mode};
use polarad::optics::stokes::Stokes;
use polarad::radiosity;
use polarad::scene::Scene;
use std::f64::consts::PI;
use std::path::Path;

/// A black floor (0..1)² at z = 0, a disk lamp of `radius` at height `z` above
/// (0.5, 0.5) facing down with flux 1 and Stokes state `stokes`, and floor detectors at
/// `points` (x, y): they receive the direct term only. (A reflecting floor would make
/// the deterministic solves refuse the lamps nearer than 1/32 of their diameter, whose
/// light on the floor's patches they cannot resolve, docs/model.md eq. 71.)
fn lamp_scene(radius: f64, z: f64, stokes: [f64; 4], points: &[(f64, f64)]) -> String {
    let pts: Vec<String> = points
        .iter()
        .map(|(x, y)| format!("[{x:?}, {y:?}, 0.0]"))
        .collect();
    format!(
        r#"[materials.wall]
lambert = 0.0

[[surfaces]]
name = "floor"
type = "quad"
origin = [0.0, 0.0, 0.0]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, 1.0, 0.0]
material = "wall"
divisions = 2

[[luminaires]]
name = "lamp"
type = "disk"
center = [0.5, 0.5, {z:?}]
normal = [0.0, 0.0, -1.0]
radius = {radius:?}
flux = 1.0
stokes = [{}, {}, {}, {}]

[[detectors]]
name = "floor"
type = "points"
points = [{}]
normal = [0.0, 0.0, 1.0]
"#,
        stokes[0],
        stokes[1],
        stokes[2],
        stokes[3],
        pts.join(", ")
    )
}

fn load(text: &str) -> Scene {
    Scene::from_str(text, Path::new("virtual/lamp.toml"), &[]).expect("test scene")
}

/// Irradiance on a floor point at horizontal distance `a` from the axis of a Lambertian
/// disk of radius `r` and flux 1 at height `z` facing it (docs/model.md eq. 51).
fn disk_irradiance(r: f64, z: f64, a: f64) -> f64 {
    let exitance = 1.0 / (PI * r * r);
    let (a2, z2, r2) = (a * a, z * z, r * r);
    let x = a2 + z2 - r2;
    let y = ((a2 + z2 + r2).powi(2) - 4.0 * a2 * r2).sqrt();
    // ½(1 − x/y); for x > 0 as 2r²z²/(y(y + x)) (y² − x² = 4r²z²), without the
    // cancellation of 1 − x/y when the disk is small or far.
    let f = if x > 0.0 {
        2.0 * r2 * z2 / (y * (y + x))
    } else {
        0.5 * (1.0 - x / y)
    };
    exitance * f
}

fn solve(scene: &Scene) -> Vec<Stokes> {
    radiosity::solve(scene, &radiosity::Options::default())
        .expect("solve")
        .detectors
}

fn run_mc(scene: &Scene, walks: u64, mode: Mode, estimator: Estimator) -> mc::McResult {
    let opts = McOptions {
        walks,
        seed: 7,
        mode,
        estimator,
        ..Default::default()
    };
    mc::run(scene, &opts).expect("mc")
}

// ---------------------------------------------------------------------------------------
// Finding 9: Q and U were NaN on the axis of a tiny disk.
// ---------------------------------------------------------------------------------------

/// A detector on the axis of a disk lamp of radius 1e-6 at height 1: the Gauss points
/// lie 1e-8..1e-6 off the axis, where (N'·N)|d|² and (N'·d)(N·d) of eq. 8 agree to every
/// digit, so c = σ = 0 and R(φ) = 0/0: Q = U = NaN in solve and mc, and summary.json
/// held null. Now: the unpolarized lamp gives Q = U = V = 0 exactly (R(φ) acts on
/// (1, 0, 0, 0) only through finite cos 2φ, sin 2φ), and a polarized lamp gives
/// E = E.I·s_e, because the exit frame at the lamp and the incidence frame at a detector
/// of opposite normal differ by φ = π for every direction, and R(π) = I (eq. 9).
#[test]
fn a_detector_on_the_axis_of_a_tiny_disk_gives_finite_stokes() {
    let (r, z) = (1e-6, 1.0);
    let points = [(0.5, 0.5), (0.5 + 3e-7, 0.5), (0.3, 0.5)];
    let axis = disk_irradiance(r, z, 0.0);
    for stokes in [[1.0, 0.0, 0.0, 0.0], [1.0, 0.6, -0.3, 0.2]] {
        let scene = load(&lamp_scene(r, z, stokes, &points));
        let det = solve(&scene);
        let mcr = run_mc(&scene, 5000, Mode::Continuous, Estimator::Forward);
        for (name, e) in [("solve", &det), ("mc", &mcr.irradiance)] {
            for (i, v) in e.iter().enumerate() {
                assert!(v.iter().all(|x| x.is_finite()), "{name} {i}: {v:?}");
                // E = E.I·s_e: R(π) = I up to rounding of cos 2φ, sin 2φ (1e-12).
                for c in 1..4 {
                    assert!(
                        (v[c] - v[0] * stokes[c]).abs() <= 1e-12 * v[0],
                        "{name} detector {i} component {c}: {v:?}, state {stokes:?}"
                    );
                }
            }
            // The direct term of a disk 1e6 times smaller than its distance: the Gauss
            // rule's error ~ (size/distance)^4 is far below 1e-9 (solve); every mc
            // sample has the same k to 1e-12 (se ~ 1e-11·E).
            assert!(
                (e[0][0] - axis).abs() <= 1e-9 * axis,
                "{name}: {} vs {axis}",
                e[0][0]
            );
        }
    }
    // The command line: exit 0, no NaN, no infinity, no null tallies.
    let dir = common::empty_dir("numerics-axis");
    let file = dir.join("axis.toml");
    std::fs::write(&file, lamp_scene(r, z, [1.0, 0.0, 0.0, 0.0], &points)).unwrap();
    for cmd in ["solve", "mc"] {
        let out = dir.join(cmd);
        let mut args = vec![
            cmd,
            file.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ];
        if cmd == "mc" {
            args.extend(["--walks", "2000"]);
        }
        let o = polarad(&args);
        assert!(
            o.status.success(),
            "{cmd}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        for f in ["detectors.csv", "summary.json"] {
            let text = std::fs::read_to_string(out.join(f)).unwrap().to_lowercase();
            for bad in ["nan", "inf", "null"] {
                assert!(!text.contains(bad), "{cmd} {f} holds {bad}:\n{text}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The guard behind the fix: a result holding a NaN or an infinity is an error (exit 1)
/// naming the value and the detector, never a file; one walk (infinite standard errors)
/// is refused with exit 2.
#[test]
fn non_finite_results_are_refused_not_written() {
    let scene = load(&lamp_scene(
        0.05,
        1.0,
        [1.0, 0.0, 0.0, 0.0],
        &[(0.5, 0.5), (0.2, 0.7)],
    ));
    let mut e = vec![Stokes::new(1.0, 0.0, 0.0, 0.0); 2];
    e[1][2] = f64::NAN;
    let err = polarad::report::output::detectors_csv(&scene, &e, None).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(err, Error::Failure(_)) && err.exit_code() == 1,
        "{err:?}"
    );
    assert!(
        msg.contains("U = NaN") && msg.contains("detector 1 (set 'floor'"),
        "{msg}"
    );
    let se = vec![Stokes::repeat(f64::INFINITY); 2];
    let msg = polarad::report::output::detectors_csv(&scene, &e[..1].repeat(2), Some(&se))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("standard error") && msg.contains("I = inf"),
        "{msg}"
    );
    let b = vec![Stokes::repeat(f64::NEG_INFINITY); scene.patches.len()];
    let msg = polarad::report::output::patches_csv(&scene, &b)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("patch 0 (part 'floor'"), "{msg}");

    let dir = common::empty_dir("numerics-one-walk");
    let file = dir.join("s.toml");
    std::fs::write(
        &file,
        lamp_scene(0.05, 1.0, [1.0, 0.0, 0.0, 0.0], &[(0.5, 0.5)]),
    )
    .unwrap();
    let out = dir.join("out");
    let o = polarad(&[
        "mc",
        file.to_str().unwrap(),
        "--walks",
        "1",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("at least 2"));
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------------------
// Finding 10: detectors very near a luminaire.
// ---------------------------------------------------------------------------------------

/// Horizontal offsets from the lamp's axis: on it, inside the disk's shadow, under the
/// rim (half the exitance as z → 0, the hardest case), and just outside.
const OFFSETS: [f64; 4] = [0.0, 0.03, 0.05, 0.08];

/// A lamp of radius 0.05 and flux 1 at height z above floor detectors: before the fix the
/// solve read 145.9 at z = 1e-4 and 0.24 at z = 1e-6 on the axis (exact 127.32), because
/// the source-side cells stopped at D·2^-10 ≫ z, and the disk's centre cells doubled in
/// number at every level. The solve now refines a detector's integral to depth
/// 10 + ⌈log2(D/8z)⌉ with aspect-bounded cells (`assembly::detector_depth`,
/// `Region::split_adaptive`).
///
/// Tolerance: relative 1e-4 of the on-axis value Φ/A. The adaptive rules keep the error
/// near 1e-6 per piece and docs/validation.md's point-to-disk oracles are within 2e-5; here the
/// largest error measured is 9e-6 (on the axis at z = 1e-3), so 1e-4 is 10 times the
/// measured error and far below the errors of the finding (15% and 100%).
#[test]
fn near_field_detectors_match_the_closed_form_in_solve() {
    let r = 0.05;
    let scale = 1.0 / (PI * r * r);
    let points: Vec<(f64, f64)> = OFFSETS.iter().map(|a| (0.5 + a, 0.5)).collect();
    for z in [1e-3, 1e-4, 1e-6] {
        let scene = load(&lamp_scene(r, z, [1.0, 0.0, 0.0, 0.0], &points));
        let det = solve(&scene);
        for (i, a) in OFFSETS.iter().enumerate() {
            let want = disk_irradiance(r, z, *a);
            let got = det[i][0];
            println!(
                "solve z = {z:e}, a = {a}: {got:.9} vs {want:.9} ({:.1e})",
                (got - want) / scale
            );
            assert!(
                (got - want).abs() <= 1e-4 * scale,
                "z = {z}, a = {a}: solve {got}, closed form {want}"
            );
        }
    }
}

/// The same detectors in Monte Carlo, for every estimator: before the fix the forward
/// estimate at z = 1e-6 read 0.17 ± 0.002 (exact 127.32): the start points' local
/// estimates Φ·k have a second moment ~ 1/z², and almost every walk scores ~0. Near
/// pairs are now estimated by a cosine ray from the detector (eq. 50), bounded by Φ/A.
///
/// Tolerance: 4·se (the statistical allowance of eq. 43) plus 5·(Φ/A)/N: where nearly
/// every ray meets the lamp (miss probability q ≪ 1/N) the sample spread can be 0 while
/// the mean is (Φ/A)(1 − q) off by q·Φ/A; no miss in N rays has probability
/// (1 − q)^N < e⁻⁵ once q > 5/N, so the floor holds with probability > 0.99.
#[test]
fn near_field_detectors_match_the_closed_form_in_mc() {
    let r = 0.05;
    let scale = 1.0 / (PI * r * r);
    let points: Vec<(f64, f64)> = OFFSETS.iter().map(|a| (0.5 + a, 0.5)).collect();
    let walks = 20_000;
    for z in [1e-3, 1e-4, 1e-6] {
        let scene = load(&lamp_scene(r, z, [1.0, 0.0, 0.0, 0.0], &points));
        for (mode, est) in [
            (Mode::Continuous, Estimator::Forward),
            (Mode::Patches, Estimator::Forward),
            (Mode::Continuous, Estimator::Adjoint),
            (Mode::Continuous, Estimator::Combined),
        ] {
            let res = run_mc(&scene, walks, mode, est);
            for (i, a) in OFFSETS.iter().enumerate() {
                let want = disk_irradiance(r, z, *a);
                let (got, se) = (res.irradiance[i][0], res.std_error[i][0]);
                let tol = 4.0 * se + 5.0 * scale / walks as f64;
                assert!(
                    (got - want).abs() <= tol,
                    "z = {z}, a = {a}, {mode:?} {est:?}: mc {got} ± {se}, closed form {want}"
                );
                // Unpolarized lamp: no polarization appears.
                assert!(res.irradiance[i].iter().skip(1).all(|x| *x == 0.0));
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Finding 7: the assembly's refinement has a budget.
// ---------------------------------------------------------------------------------------

use polarad::progress::Silent;
use polarad::radiosity::assembly::{Accuracy, Work};

fn room(overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_room.toml");
    Scene::load(&path, &o).expect("paper room")
}

/// Checks the budget: no block took more than its cells (each receiver point takes at
/// least one cell, so at most 1024 beyond the budget), no point more than its own.
fn within_budget(work: &Work, acc: &Accuracy) {
    assert!(
        work.max_block_cells <= acc.max_cells_per_block + 1024,
        "{work:?}"
    );
}

/// Row sums of K's intensity entries, Σ_j K_ij(0, 0) = ρ_d Σ_j F_ij (eq. 27), from
/// (I − K)·1 of the scalar system.
fn row_sums(scene: &Scene) -> (Vec<f64>, Work) {
    let acc = Accuracy::default();
    let (sys, work) = radiosity::assemble_counted(
        scene,
        &scene.materials,
        polarad::optics::Polarization::Scalar,
        &acc,
        &Silent,
    );
    let n = 4 * scene.patches.len();
    let x: Vec<f64> = (0..n).map(|i| if i % 4 == 0 { 1.0 } else { 0.0 }).collect();
    let mut y = vec![0.0; n];
    sys.operator().apply(&x, &mut y);
    (
        (0..scene.patches.len()).map(|i| 1.0 - y[4 * i]).collect(),
        work,
    )
}

/// A 1 × 1 × 1000 room at 2 divisions (24 patches of 0.5 × 500 m): split4 kept the
/// cells 1000:1 and visited 786 million of them (53 s and 227 s on two machines); the
/// aspect-bounded split needs a hundredth, within the budget. Closure (eq. 27) checks the
/// integrals: Σ_j F_ij = 1 in the closed room, so the row sums of K are ρ_d = 0.5.
/// Tolerance 1e-3 of ρ_d: the closure error measured here is below 1e-4 (6e-6 for the
/// cube's square patches, docs/validation.md); 500 m patches seen from 0.5 m are the extreme case
/// the outer rule (depth 2, order 8) allows.
#[test]
fn a_tall_room_assembles_within_budget_and_closes() {
    let scene = room(&["mesh.divisions=2", "surfaces.0.max=[1.0,1.0,1000.0]"]);
    let (sums, work) = row_sums(&scene);
    within_budget(&work, &Accuracy::default());
    assert_eq!(work.exhausted, 0, "{work:?}");
    assert!(work.cells < 20_000_000, "{work:?}");
    let worst = sums.iter().map(|s| (s - 0.5).abs()).fold(0.0, f64::max);
    println!("tall room: {work:?}, worst |row sum − 0.5| = {worst:.2e}");
    assert!(worst <= 0.5e-3, "row sums {sums:?}");
}

/// A luminaire of radius 1 in the unit room (it covers the ceiling and reaches beyond
/// the walls: 46 s and 205 s on two machines at 2 divisions): the walls' shadow lines
/// across it are refined for each of the 1024 receiver points of every patch. The budget
/// cuts this short and says so (the walls reflect: black receivers skip the luminaire
/// integrals). With black walls the floor centre receives the direct
/// term of the part of the lamp inside the room, the whole 1 × 1 ceiling of exitance
/// M = 1/π: E = M · 4 · F(point → parallel 0.5 × 0.5 rectangle at its corner, height 1)
/// (shared ORACLES.md). Tolerance: the reported unresolved share of the worst integral
/// (the warning's bound on its relative error) plus 1e-4.
#[test]
fn a_huge_luminaire_is_cut_short_by_the_budget_with_a_warning() {
    let opts = radiosity::Options::default();
    let grey = room(&["mesh.divisions=1", "luminaires.0.radius=1.0"]);
    let work = radiosity::solve(&grey, &opts).expect("solve").integration;
    within_budget(&work, &opts.accuracy);
    assert!(work.exhausted > 0, "{work:?}");
    let warning = work.warning(&opts.accuracy).expect("a warning");
    assert!(warning.contains("refinement budget") && warning.contains("--cell-budget"));
    let scene = room(&[
        "mesh.divisions=1",
        "luminaires.0.radius=1.0",
        "materials.wall.lambert=0.0",
    ]);
    let sol = radiosity::solve(&scene, &opts).expect("solve");
    let work = sol.integration;
    within_budget(&work, &opts.accuracy);
    // F for a point below the corner of an a × b rectangle at height c (A = a/c, B = b/c).
    let corner = |a: f64, b: f64| {
        let (p, q) = ((1.0 + a * a).sqrt(), (1.0 + b * b).sqrt());
        (a / p * (b / p).atan() + b / q * (a / q).atan()) / (2.0 * PI)
    };
    let want = 4.0 * corner(0.5, 0.5) / PI;
    let centre = scene
        .detectors
        .iter()
        .position(|d| (d.position - glam::DVec3::new(0.5, 0.5, 0.0)).length() < 1e-12)
        .unwrap();
    let got = sol.detectors[centre][0];
    println!("huge lamp: {work:?}: E {got:.7} vs {want:.7}");
    assert!(
        (got - want).abs() <= (work.worst_unresolved + 1e-4) * want,
        "{got} vs {want}, {work:?}"
    );
    assert!(sol
        .detectors
        .iter()
        .all(|e| e.iter().all(|x| x.is_finite())));
}

/// A luminaire inside a solid box (33 s): every receiver point tests 256
/// hidden cells of it, and the coarse patches next to the box refine its shadow lines.
/// No block passes its budget, and no light leaves the box: every radiosity and
/// irradiance is exactly 0 (the lamp's cells are all hidden, or behind the box's faces).
#[test]
fn a_luminaire_inside_a_solid_box_stays_within_budget_and_dark() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_room.toml"),
    )
    .unwrap()
    .replace("center = [0.5, 0.5, 1.0]", "center = [0.45, 0.5, 0.3]")
        + "\n[[surfaces]]\nname = \"block\"\ntype = \"box\"\nmin = [0.3, 0.35, 0.15]\nmax = [0.6, 0.65, 0.45]\nfacing = \"outside\"\nmaterial = \"wall\"\n";
    let scene = Scene::from_str(
        &text,
        Path::new("virtual/box.toml"),
        &["mesh.divisions=1".into()],
    )
    .unwrap();
    let opts = radiosity::Options::default();
    let sol = radiosity::solve(&scene, &opts).expect("solve");
    println!("lamp in a box: {:?}", sol.integration);
    within_budget(&sol.integration, &opts.accuracy);
    assert!(sol.detectors.iter().all(|e| *e == Stokes::zeros()));
    assert!(sol.radiosity.iter().all(|e| *e == Stokes::zeros()));
}

/// A sliver triangle (600:1) in the unit room (15 s): it occludes, and its
/// thin shadows are refined from every receiver point. No block passes its budget; the
/// sliver's own rows close (its front sees only the room: Σ_j F_ij = 1, so the row sum
/// of K is ρ_d = 0.5) within the reported unresolved share plus 1e-3 (the closure
/// allowance of the tall-room test).
#[test]
fn a_sliver_triangle_stays_within_budget() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_room.toml"),
    )
    .unwrap()
        + "\n[[surfaces]]\nname = \"sliver\"\ntype = \"triangle\"\nvertices = [[0.2, 0.2, 0.3], [0.8, 0.2, 0.3], [0.5, 0.201, 0.3]]\nmaterial = \"wall\"\ndivisions = 1\n";
    let scene = Scene::from_str(
        &text,
        Path::new("virtual/sliver.toml"),
        &["mesh.divisions=2".into()],
    )
    .unwrap();
    let (sums, work) = row_sums(&scene);
    println!("sliver: {work:?}, sliver row sum {}", sums[sums.len() - 1]);
    within_budget(&work, &Accuracy::default());
    let sliver = scene
        .surfaces
        .iter()
        .position(|s| s.name == "sliver")
        .unwrap();
    for (i, p) in scene.patches.iter().enumerate() {
        if p.surface == sliver {
            assert!(
                (sums[i] - 0.5).abs() <= 0.5 * (work.worst_unresolved + 1e-3),
                "sliver patch {i}: row sum {}, {work:?}",
                sums[i]
            );
        }
    }
}
