//! `polarad solve --target-err` (src/radiosity/hierarchy/target.rs, docs/model.md §18):
//! the levels it walks through, what it reaches, and the command line's refusals.

use polarad::progress::Silent;
use polarad::radiosity::hierarchy::{self, ErrorTarget, HierOptions, TargetStop};
use polarad::radiosity::solvers::SolverKind;
use polarad::radiosity::Options;
use polarad::scene::Scene;
use std::path::Path;

use crate::common;
use common::polarad;

fn opts() -> Options {
    Options {
        solver: SolverKind::Jacobi,
        ..Default::default()
    }
}

fn glowing_wall() -> Scene {
    Scene::load(Path::new("tests/fixtures/glowing_wall.toml"), &[]).unwrap()
}

/// A target the default solve already meets ends after its two levels (4ε, ε), with the
/// default solve's detectors and error columns to the bit: the target walk starts as the
/// default solve does. The glowing wall's default error columns are 0.09–0.64% of E
/// (tests/hierarchical.rs), so 1% is met at the second level.
#[test]
fn a_target_met_by_the_default_solve_stops_at_its_two_levels() {
    let s = glowing_wall();
    let h = HierOptions::default();
    let t = hierarchy::solve_to_target(&s, &opts(), &h, ErrorTarget::new(1e-2).unwrap(), &Silent)
        .unwrap();
    assert_eq!(t.stop, TargetStop::Reached);
    assert_eq!(t.levels.len(), 2);
    let (fine, err, _) = hierarchy::solve_with_error(&s, &opts(), &h, &Silent).unwrap();
    assert!(t.fine.detectors == fine.detectors, "detectors differ");
    assert!(t.err == err, "error columns differ");
    assert!(t.worst.relative <= 1e-2 && t.worst.relative > 0.0);
}

/// The glowing wall to 1e-3: every detector's light comes past the block's edge, so the
/// gather's penumbra (eq. 69) is the error, and the walk must resolve it deeper (the
/// default solve's shadow-edge depth leaves 0.64%). At the end: reached, the levels'
/// ε quartered, every error column at most 1e-3 · I, and the exact configuration factors
/// within the error columns plus 1e-5 · exact (the Gauss rules of the cells that see the
/// wall whole, as in tests/hierarchical.rs). Measured: reached at the fourth level
/// (ε = 6.25e-6), worst I_err/I 9.7e-4, the floor point y = 0.4 within 1e-5 of exact.
/// Fails if the gather's shadow edges stay at the default depth (the walk then ends at
/// the smallest ε with 1.3e-3, not reached), or without the budget that grows with them
/// (the integrals then run out of cells and land 1.7% off).
#[test]
fn the_glowing_wall_is_refined_to_its_target_and_covers_the_exact_values() {
    let s = glowing_wall();
    let target = 1e-3;
    let t = hierarchy::solve_to_target(
        &s,
        &opts(),
        &HierOptions::default(),
        ErrorTarget::new(target).unwrap(),
        &Silent,
    )
    .unwrap();
    for l in &t.levels {
        println!("{l:?}");
    }
    assert_eq!(t.stop, TargetStop::Reached, "{:?}", t.worst);
    assert!(t.levels.len() > 2, "the default levels do not reach 1e-3");
    for w in t.levels.windows(2) {
        if w[0].worst_relative_err.is_some() {
            assert!((w[0].eps / w[1].eps - 4.0).abs() < 1e-12);
        }
    }
    let mut lit = 0;
    for (k, d) in s.detectors.iter().enumerate() {
        let exact = common::glowing_wall_exact(d.position, d.normal);
        let (e, ie) = (t.fine.detectors[k][0], t.err[k][0]);
        println!("detector {k}: {e:.7} exact {exact:.7} I_err {ie:.2e}");
        assert!(ie <= target * e, "detector {k}: I_err {ie:e} at E = {e}");
        assert!(
            (e - exact).abs() <= ie + 1e-5 * exact,
            "detector {k}: {e} vs exact {exact}, I_err {ie:e}"
        );
        lit += usize::from(exact > 0.0);
    }
    assert_eq!(lit, 6);
}

/// A time limit the first levels already pass ends the walk after the two levels every
/// solve makes, not reached, with what it has (a target far below what two levels give).
#[test]
fn a_time_limit_ends_the_walk_with_the_levels_it_has() {
    let s = glowing_wall();
    let target = ErrorTarget::new(1e-9)
        .unwrap()
        .with_max_seconds(Some(1e-6))
        .unwrap();
    let t =
        hierarchy::solve_to_target(&s, &opts(), &HierOptions::default(), target, &Silent).unwrap();
    assert_eq!(t.stop, TargetStop::MaxSeconds);
    assert!(!t.reached());
    assert_eq!(t.levels.len(), 2);
    assert!(t.worst.relative > 1e-9);
}

/// The command line: --target-err implies the hierarchical method and records what it
/// reached in summary.json; a dense solve, --max-seconds alone and a bad R are refused
/// (exit 2) with the flags spelled as typed.
#[test]
fn the_command_line_reports_the_target_and_refuses_what_cannot_be_done() {
    let out = common::scratch_dir("target-err");
    let o = polarad(&[
        "solve",
        "tests/fixtures/glowing_wall.toml",
        "--target-err",
        "1e-2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{text}");
    assert!(text.contains("target-err 1e-2: reached"), "{text}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let t = &summary["error_target"];
    assert_eq!(t["reached"], true);
    assert_eq!(t["stopped_by"], "reached");
    assert_eq!(t["levels"].as_array().unwrap().len(), 2);
    assert_eq!(summary["method"], "hierarchical");
    std::fs::remove_dir_all(&out).unwrap();

    for (args, says) in [
        (
            vec!["--target-err", "1e-3", "--method", "dense"],
            "--target-err refines a hierarchical solve",
        ),
        (
            vec!["--max-seconds", "10"],
            "--max-seconds limits a --target-err solve",
        ),
        (vec!["--target-err", "0"], "--target-err must lie in (0, 1)"),
        (
            vec!["--target-err", "1e-3", "--max-seconds", "0"],
            "--max-seconds must be a positive number",
        ),
    ] {
        let mut all = vec![
            "solve",
            "tests/fixtures/glowing_wall.toml",
            "--out",
            "/nonexistent/x",
        ];
        all.extend(&args);
        let o = polarad(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
