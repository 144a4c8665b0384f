//! `--target-se` and detectors that see no light (I = se = 0): their 0 has no relative
//! standard error, so they are not counted as having reached the target; the run stops
//! once every lit detector has, and names the unlit ones (TargetOutcome::unlit).

use polarad::mc::{self, Estimator, McOptions, StoppedBy, Target};
use polarad::progress::Silent;
use polarad::scene::Scene;
use std::path::Path;

fn scene(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    Scene::load(&path, &[]).expect(name)
}

fn to_target(s: &Scene, estimator: Estimator) -> (mc::McResult, mc::TargetOutcome) {
    let opts = McOptions {
        // The cap: a run that never stops by the target ends here and fails the test.
        walks: 1 << 20,
        estimator,
        threads: Some(2),
        ..Default::default()
    };
    let target = Target {
        rel_se: Some(0.01),
        max_seconds: None,
    };
    mc::run_to_target(s, &opts, target, &Silent).unwrap()
}

/// Detectors in a closed box: every estimator stops at the first checkpoint
/// (2 blocks), with both detectors named unlit (adjoint ran until the cap before the
/// closed box stopped leaking light, since the leak's tiny noisy values never reached
/// a relative target).
#[test]
fn a_dark_enclosure_stops_at_the_first_checkpoint_and_is_named() {
    let s = scene("dark_enclosure.toml");
    for estimator in [Estimator::Forward, Estimator::Adjoint, Estimator::Combined] {
        let (r, o) = to_target(&s, estimator);
        assert_eq!(o.stopped_by, StoppedBy::Target, "{estimator:?}");
        assert_eq!(
            r.walks,
            mc::FIRST_CHECKPOINT_BLOCKS * mc::BLOCK_WALKS,
            "{estimator:?}"
        );
        assert_eq!(o.unlit, vec![0, 1], "{estimator:?}");
    }
}

/// The grazing detector (2) is lit but adjoint paths from it do not find the quad in
/// the first blocks: it is 0 ± 0 and must be listed as unlit, not as at the target;
/// the lit detectors reach the target. Forward sees it lit: nothing is unlit there.
#[test]
fn a_zero_estimate_is_unlit_not_at_the_target() {
    let s = scene("grazing_detector.toml");
    let (r, o) = to_target(&s, Estimator::Adjoint);
    assert_eq!(o.stopped_by, StoppedBy::Target);
    assert!(o.worst_rel_se <= 0.01);
    assert_eq!(o.unlit, vec![2], "{:?}", r.irradiance);
    for d in [0, 1] {
        assert!(
            r.std_error[d][0] <= 0.01 * r.irradiance[d][0],
            "detector {d}"
        );
    }
    let (rf, of) = to_target(&s, Estimator::Forward);
    assert!(of.unlit.is_empty(), "forward: {:?}", rf.irradiance);
    assert!(rf.irradiance[2][0] > 0.0);
}
