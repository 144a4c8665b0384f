//! The three Monte Carlo estimators side by side (docs/model.md §7, §8, eq. 79): the
//! combined one agrees with the forward and adjoint ones in I, Q, U and V; se·√N stays
//! bounded on a wall and in a corner; the combined estimator's per-detector choice is the
//! same for any thread count and any split into shards. Run in release:
//! `cargo test --release --test estimators` (a few seconds).
//!
//! Tolerances. Two runs of different estimators (or seeds) are independent unbiased
//! estimates of the same E, each a mean of N i.i.d. walk scores of finite variance (the
//! adjoint weights are bounded, eq. 55; the forward local estimates are bounded for the
//! detectors compared, none nearer than 0.1 m to a surface it is not coplanar with, and
//! the combined estimator's walks are, per detector, those of one of the two). Their
//! difference is then normal with standard deviation sqrt(se_a² + se_b²), and
//! |diff| ≤ 4.5·sqrt(se_a² + se_b²) fails with two-sided probability 7·10⁻⁶ per
//! component: over the ≤ 1000 comparisons below, under 1%. Seeds are fixed, so outcomes
//! are reproducible.

use polarad::mc::{self, Estimator, McOptions, McResult, Mode};
use polarad::optics::Polarization;
use polarad::scene::Scene;
use std::path::Path;

use crate::common;

fn load(rel: &str, overrides: &[&str]) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::load(&path, &o).expect("scene")
}

fn opts(estimator: Estimator, walks: u64, seed: u64, threads: Option<usize>) -> McOptions {
    McOptions {
        walks,
        seed,
        mode: Mode::Continuous,
        polarization: Polarization::Polarized,
        threads,
        estimator,
    }
}

fn run(s: &Scene, estimator: Estimator, walks: u64, seed: u64) -> McResult {
    mc::run(s, &opts(estimator, walks, seed, None)).expect("mc run")
}

/// |a − b| ≤ 4.5·sqrt(se_a² + se_b²) in every component of the detectors `keep`.
fn check_agree(what: &str, a: &McResult, b: &McResult, keep: &dyn Fn(usize) -> bool) {
    for d in (0..a.irradiance.len()).filter(|&d| keep(d)) {
        for c in 0..4 {
            let diff = (a.irradiance[d][c] - b.irradiance[d][c]).abs();
            let tol = 4.5 * (a.std_error[d][c].powi(2) + b.std_error[d][c].powi(2)).sqrt();
            assert!(
                diff <= tol,
                "{what}: detector {d} component {c}: {} vs {} (diff {diff:.3e} > {tol:.3e})",
                a.irradiance[d][c],
                b.irradiance[d][c]
            );
        }
    }
}

/// Combined against forward and adjoint: the metal room (conductor walls, a 60%
/// linearly polarized panel; Q, U and V all non-zero) and the paper room with Fresnel
/// walls lit by a polarized disk (its floor line). The comparisons with forward runs
/// leave out detectors nearer than 0.1 m to a wall (their forward variance is large, and
/// its estimate from the run unreliable).
#[test]
fn combined_agrees_with_forward_and_adjoint_on_polarized_scenes() {
    let metal = load("scenes/metal_room.toml", &["mesh.divisions=4"]);
    let mut paper = load(
        "scenes/paper_room.toml",
        &[
            "mesh.divisions=4",
            "materials.wall.fresnel_fraction=0.6",
            "luminaires.0.stokes=[1.0, 0.5, 0.3, 0.0]",
        ],
    );
    // Its floor_line only (the first set): 11 detectors, 5 cm or more from the walls.
    let line = paper.detector_sets[0].range.clone();
    assert_eq!(paper.detector_sets[0].name, "floor_line");
    paper.detectors.truncate(line.end);
    paper.detector_sets.truncate(1);
    for (name, s, fwd_walks, adj_walks) in [
        ("metal room", &metal, 100_000u64, 3_000u64),
        ("paper room, polarized lamp", &paper, 100_000, 6_000),
    ] {
        let f = run(s, Estimator::Forward, fwd_walks, 31);
        let a = run(s, Estimator::Adjoint, adj_walks, 32);
        let c = run(s, Estimator::Combined, adj_walks, 33);
        let choice = c.choice.as_ref().expect("combined records its choice");
        assert_eq!(choice.len(), s.detectors.len());
        // Both rooms are boxes: the distance to the faces not coplanar with the detector.
        let (mut lo, mut hi) = (glam::DVec3::splat(f64::MAX), glam::DVec3::splat(f64::MIN));
        for part in &s.parts {
            let (a, b) = part.region.bounds();
            lo = lo.min(a);
            hi = hi.max(b);
        }
        let far = |d: usize| {
            let (p, n) = (s.detectors[d].position, s.detectors[d].normal);
            (0..3)
                .filter(|&k| n[k].abs() < 0.5)
                .all(|k| (p[k] - lo[k]).min(hi[k] - p[k]) >= 0.1)
        };
        check_agree(&format!("{name}: combined vs adjoint"), &c, &a, &|_| true);
        check_agree(&format!("{name}: combined vs forward"), &c, &f, &far);
        // The polarization is resolved, so the comparisons above test Q and U (and V
        // on the conductor): at least a third of the detectors have |Q| > 4 se.
        let seen = (0..c.irradiance.len())
            .filter(|&d| c.irradiance[d][1].abs() > 4.0 * c.std_error[d][1])
            .count();
        assert!(
            3 * seen >= s.detectors.len(),
            "{name}: Q resolved at only {seen}"
        );
    }
}

/// se·√N at 4N against N, on the paper room's probes (tests/fixtures/paper_room_probes.toml:
/// the floor centre, a mid-wall point, a point 1 cm from a floor corner and the low corner
/// of a wall). For a score of finite fourth moment the sample standard deviation has
/// relative standard deviation about sqrt((κ − 1)/(4N)); κ = 100 gives 7.9% at N = 4000
/// and 3.9% at 4N, so ±35% on the ratio is four of their combined deviations. The adjoint
/// and combined scores are bounded at every probe. The forward score is bounded only where
/// no surface comes near the detector (the floor centre and mid-wall, 0.5 m from the
/// nearest other surface); 1 cm from a corner its variance ~ 1/distance² is finite but its
/// fourth moment is not, so ŝ is no estimate to compare there.
#[test]
fn se_sqrt_n_stays_bounded_on_a_wall_and_in_a_corner() {
    let s = load("tests/fixtures/paper_room_probes.toml", &[]);
    let n = 4_000u64;
    let (centre, mid_wall, corner, wall_corner) = (0, 4, 2, 5);
    for (estimator, detectors, scale) in [
        (
            Estimator::Adjoint,
            vec![centre, mid_wall, corner, wall_corner],
            1,
        ),
        (
            Estimator::Combined,
            vec![centre, mid_wall, corner, wall_corner],
            1,
        ),
        (Estimator::Forward, vec![centre, mid_wall], 20),
    ] {
        let w = n * scale;
        let small = run(&s, estimator, w, 41);
        let large = run(&s, estimator, 4 * w, 42);
        for d in detectors {
            let x = small.std_error[d][0] * (w as f64).sqrt();
            let y = large.std_error[d][0] * ((4 * w) as f64).sqrt();
            println!(
                "{} detector {d}: se·√N {x:.4} at N = {w}, {y:.4} at 4N",
                estimator.name()
            );
            assert!(
                x > 0.0 && (y / x - 1.0).abs() <= 0.35,
                "{} detector {d}: se·√N went from {x} to {y}",
                estimator.name()
            );
        }
    }
}

/// The combined estimator's choice, and with it every number, is the same for one and
/// two threads and for the run cut into shards (blocks 0..1 and 1..3, summed in block
/// order as `polarad merge` does): bit for bit. And it is a choice: next to a corner,
/// where the forward variance is over 100× the adjoint's, the pilot picks the adjoint.
#[test]
fn combined_choice_is_the_same_for_any_threads_and_shards() {
    let s = load("tests/fixtures/paper_room_probes.toml", &[]);
    let walks = 3 * mc::BLOCK_WALKS - 100;
    let one = mc::run(&s, &opts(Estimator::Combined, walks, 5, Some(1))).expect("1 thread");
    let two = mc::run(&s, &opts(Estimator::Combined, walks, 5, Some(2))).expect("2 threads");
    assert_eq!(one.choice, two.choice);
    assert_eq!(one.tally, two.tally);
    let o = opts(Estimator::Combined, walks, 5, Some(2));
    let quiet = polarad::progress::Silent;
    let (ra, a) = mc::run_blocks(&s, &o, 0..1, true, &quiet).expect("shard 0..1");
    let (rb, b) = mc::run_blocks(&s, &o, 1..3, true, &quiet).expect("shard 1..3");
    assert_eq!(ra.choice, one.choice);
    assert_eq!(rb.choice, one.choice);
    let all: Vec<_> = a.into_iter().chain(b).collect();
    let (tally, _, _) = mc::sum_blocks(s.detectors.len(), &all).expect("sum");
    assert_eq!(tally, one.tally);
    assert_eq!(
        mc::combined_choice(&s, &o).expect("choice"),
        one.choice,
        "the choice alone is the run's"
    );
    let choice = one.choice.expect("choice");
    assert_eq!(
        choice[2],
        Estimator::Adjoint,
        "1 cm from a corner: {choice:?}"
    );
    assert_eq!(
        choice[5],
        Estimator::Adjoint,
        "a wall's low corner: {choice:?}"
    );
}

/// On the command line: shards of a combined run (blocks 0..1 and 1..3), merged, give
/// the full run's detectors.csv byte for byte; each shard's summary.json and blocks.json
/// record the same per-detector choice as the full run, and a shard whose recorded choice
/// was changed is refused by the merge (exit 2).
#[test]
fn combined_shards_merge_to_the_full_run_and_a_changed_choice_is_refused() {
    let dir = common::empty_dir("combined");
    let path = |n: &str| dir.join(n).display().to_string();
    let scene = "tests/fixtures/paper_room_probes.toml";
    let walks = (3 * mc::BLOCK_WALKS - 100).to_string();
    let base = [
        "mc",
        scene,
        "--estimator",
        "combined",
        "--walks",
        &walks,
        "--seed",
        "7",
    ];
    let run = |extra: &[&str], out: &str| {
        let mut args: Vec<&str> = base.to_vec();
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out]);
        let o = common::polarad(&args);
        common::assert_exit(&o, 0, &args.join(" "));
    };
    let (full, a, b, m) = (path("full"), path("a"), path("b"), path("m"));
    run(&["--threads", "1"], &full);
    run(&["--blocks", "0..1", "--threads", "2"], &a);
    run(&["--blocks", "1..3", "--threads", "2"], &b);
    let o = common::polarad(&["merge", &a, &b, "--out", &m]);
    common::assert_exit(&o, 0, "merge");
    let read = |d: &str, f: &str| std::fs::read_to_string(Path::new(d).join(f)).expect(f);
    assert_eq!(read(&full, "detectors.csv"), read(&m, "detectors.csv"));
    let choice = |d: &str, f: &str| -> serde_json::Value {
        serde_json::from_str::<serde_json::Value>(&read(d, f)).expect("json")["choice"].clone()
    };
    let want = choice(&full, "summary.json");
    assert!(want.as_array().is_some_and(|c| c.len() == 6), "{want}");
    for (d, f) in [
        (&a, "summary.json"),
        (&a, "blocks.json"),
        (&b, "blocks.json"),
    ] {
        assert_eq!(choice(d, f), want, "{d}/{f}");
    }
    assert_eq!(choice(&m, "summary.json"), want);
    // Flip one detector's recorded choice in shard b (both files agree, so only the
    // comparison with shard a can catch it).
    for f in ["summary.json", "blocks.json"] {
        let p = Path::new(&b).join(f);
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).expect("read")).expect("json");
        let flipped = if v["choice"][0] == "adjoint" {
            "forward"
        } else {
            "adjoint"
        };
        v["choice"][0] = serde_json::Value::from(flipped);
        std::fs::write(&p, serde_json::to_string(&v).expect("json")).expect("write");
    }
    let o = common::polarad(&["merge", &a, &b, "--out", &path("m2")]);
    common::assert_exit(&o, 2, "merge of shards whose choices differ");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("chose differently"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
