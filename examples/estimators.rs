//! Forward vs adjoint vs combined on the paper room's 11 floor_line points (docs/performance.md,
//! "Estimators to 10⁻³"): se·√N at x = 0.05 and at the centre, and the wall-clock time to
//! bring every point to a relative standard error (on I) of `target`.
//!
//!   cargo run --release --example estimators -- [fresnel_fraction] [target] [estimators]
//!
//! defaults 0.0, 1e-3 and forward,adjoint,combined. A pilot run of each estimator gives
//! se·√N per point; then `mc::run_to_target` (what `polarad mc --target-se` runs) walks
//! until every point reaches the target, timed from start to stop (all cores).

use polarad::mc::{self, Estimator, McOptions, Mode};
use polarad::optics::Polarization;
use polarad::scene::Scene;
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let a: f64 = args
        .get(1)
        .map_or(0.0, |s| s.parse().expect("fresnel fraction"));
    let target: f64 = args.get(2).map_or(1e-3, |s| s.parse().expect("target"));
    let which: Vec<Estimator> = args
        .get(3)
        .map_or("forward,adjoint,combined", |s| s.as_str())
        .split(',')
        .map(|e| Estimator::parse(e).expect("forward, adjoint or combined"))
        .collect();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper_room.toml");
    let mut s =
        Scene::load(&path, &[format!("materials.wall.fresnel_fraction={a}")]).expect("paper room");
    let line = s
        .detector_sets
        .iter()
        .find(|d| d.name == "floor_line")
        .expect("floor_line")
        .range
        .clone();
    s.detectors.truncate(line.end);
    s.detectors.drain(..line.start);
    s.detector_sets.retain(|d| d.name == "floor_line");
    s.detector_sets[0].range = 0..s.detectors.len();
    let (edge, centre) = (0, 10); // x = 0.05 and x = 0.5
    println!("paper room, a = {a}, floor_line (11 points), target relative se {target:.0e}");
    println!(
        "| estimator | se·√N at x = 0.05 | se·√N at the centre | walks to the target | time to the target |"
    );
    println!("|---|---|---|---|---|");
    for (estimator, pilot) in [
        (Estimator::Forward, 2_000_000u64),
        (Estimator::Adjoint, 100_000),
        (Estimator::Combined, 200_000),
    ] {
        if !which.contains(&estimator) {
            continue;
        }
        let opts = |walks, seed| McOptions {
            walks,
            seed,
            mode: Mode::Continuous,
            polarization: Polarization::Polarized,
            threads: None,
            estimator,
        };
        let p = mc::run(&s, &opts(pilot, 1)).expect("pilot run");
        let sq = (pilot as f64).sqrt();
        let (r, o) = mc::run_to_target(
            &s,
            &opts(1 << 40, 2),
            mc::Target {
                rel_se: Some(target),
                max_seconds: None,
            },
            &polarad::progress::Silent,
        )
        .expect("target run");
        let (need, worst) = (r.walks, o.worst_rel_se);
        // Adjoint target runs stop each detector's paths at the target: its own count.
        let per_detector: u64 = r.tally.counts.iter().sum::<u64>() / r.tally.counts.len() as u64;
        println!(
            "| {} | {:.3} | {:.3} | {:.2e} (mean per detector {:.2e}) | {:.2} s (worst relative se {:.2e}) |",
            estimator.name(),
            p.std_error[edge][0] * sq,
            p.std_error[centre][0] * sq,
            need as f64,
            per_detector as f64,
            r.seconds,
            worst
        );
    }
}
