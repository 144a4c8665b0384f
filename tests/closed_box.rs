//! Light cannot get into a closed box (tests/fixtures/adjoint_closed_box.toml: a box of
//! six inward-facing walls inside a lit room). Every estimator must give exactly 0 at
//! the three detectors strictly inside; the fourth, on the inner box's corner, sees the
//! room and must see light. Before rays started behind their origin for the BVH, the
//! BVH skipped walls within 1e-4 of a ray's origin, and the adjoint and combined paths
//! from vertices beside the inner box's edges left through its walls (5–8e-6, 6 se).

use glam::DVec3;
use polarad::mc::{self, Estimator, McOptions};
use polarad::scene::Scene;
use std::path::Path;

fn scene() -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/adjoint_closed_box.toml");
    Scene::load(&path, &[]).expect("tests/fixtures/adjoint_closed_box.toml")
}

/// No light inside, for each estimator and two seeds. 20 000 walks: the leak gave some
/// twenty leaking paths per 20 000 walks at the inside detectors, so a leak shows as a
/// non-zero estimate with near certainty; a closed box gives exactly 0, not 0 within
/// an error.
#[test]
fn no_estimator_sees_light_inside_a_closed_box() {
    let s = scene();
    for estimator in [Estimator::Forward, Estimator::Adjoint, Estimator::Combined] {
        for seed in [1, 2] {
            let r = mc::run(
                &s,
                &McOptions {
                    walks: 20_000,
                    seed,
                    estimator,
                    threads: Some(2),
                    ..Default::default()
                },
            )
            .unwrap();
            for d in [0, 1, 3] {
                assert_eq!(
                    (r.irradiance[d][0], r.std_error[d][0]),
                    (0.0, 0.0),
                    "{estimator:?} seed {seed}: detector {d} inside the closed box is lit"
                );
            }
            assert!(
                r.irradiance[2][0] > 10.0 * r.std_error[2][0],
                "{estimator:?} seed {seed}: the corner detector sees the room"
            );
        }
    }
}

/// The ray itself: from a point of the inner box's floor 3.5e-5 from its wall at
/// x = 0.5 (a box of 12 parts: the BVH is walked), towards that wall, the wall is the
/// first part hit, at the distance the plane gives.
#[test]
fn a_ray_beside_an_edge_hits_the_near_wall() {
    let s = scene();
    let floor = s
        .parts
        .iter()
        .position(|p| p.normal == DVec3::Z && p.region.anchor().z == 0.5)
        .expect("the inner box's floor");
    for gap in [3.5e-5, 1e-6, 1e-9] {
        let origin = DVec3::new(0.5 + gap, 1.2, 0.5);
        let dir = DVec3::new(-0.6, 0.3, 0.5).normalize();
        let hit = s
            .geometry
            .closest_hit(origin, dir, &[floor])
            .expect("a hit");
        let want = gap / 0.6 * DVec3::new(-0.6, 0.3, 0.5).length();
        assert!(
            (hit.point.x - 0.5).abs() < 1e-12 && (hit.t - want).abs() < 1e-12,
            "gap {gap}: hit {hit:?}, want the wall x = 0.5 at t = {want}"
        );
        // And the wall blocks the segment out to the room beyond it.
        let beyond = origin + dir * 0.5;
        assert!(
            !s.geometry.visible(origin, &[floor], beyond, &[]),
            "gap {gap}"
        );
    }
}
