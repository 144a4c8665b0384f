//! The second property test: small valid random scenes, solved by the dense
//! deterministic scheme and by patch-mode Monte Carlo through the library API; both must
//! give finite outputs, and they must agree within error estimates (docs/model.md §9).
//!
//! A case is a box room (each side 0.5–2 m, 2–3 divisions) of one material (lambert
//! 0–0.8, Fresnel fraction 0–0.6, index 1.2–2.5, optionally absorbing), lit by a disk or
//! a rectangle luminaire set in the ceiling (polarized or not), with three detectors on
//! the floor. The room is convex, so Θ = 1 everywhere and no shadow refinement is
//! involved. The cases come from a fixed seed (the same every run); six of them run in a
//! few seconds in --release. More: `PROPTEST_CASES=200 cargo test --release --test
//! fuzz_agreement` (the seed stays fixed; set PROPTEST_RNG_SEED to change it).
//!
//! The second family adds the geometry where a Gauss rule over the whole source fails
//! (docs/model.md eq. 70): a wall lamp seen by tilted detectors in the air, whose
//! horizons cut it. (A shelf standing across a patch, eq. 72, has its own test in
//! tests/attached_occluders.rs: in random rooms its coarse patches exhaust the
//! refinement budget, and the reported unresolved share then swamps the tolerance.)

use polarad::mc::{self, McOptions, Mode};
use polarad::radiosity;
use polarad::scene::Scene;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use proptest::test_runner::TestCaseError;
use std::path::Path;

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(6)
}

fn seed() -> RngSeed {
    std::env::var("PROPTEST_RNG_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .map_or(RngSeed::Fixed(20_251_217), RngSeed::Fixed)
}

#[derive(Clone, Debug)]
struct Case {
    size: [f64; 3],
    divisions: usize,
    lambert: f64,
    fresnel: f64,
    ior: (f64, f64),
    /// Disk (radius as a fraction of the smaller ceiling side) or rectangle (sides as
    /// fractions).
    disk: bool,
    lamp: (f64, f64),
    stokes: [f64; 3],
    /// Detector positions as fractions of the floor.
    points: [(f64, f64); 3],
}

fn case() -> impl Strategy<Value = Case> {
    (
        (
            [0.5f64..2.0, 0.5f64..2.0, 0.5f64..2.0],
            2usize..=3,
            0.0f64..0.8,
            prop_oneof![Just(0.0), 0.0f64..0.6],
            (1.2f64..2.5, prop_oneof![Just(0.0), 0.0f64..3.0]),
        ),
        (
            any::<bool>(),
            (0.05f64..0.3, 0.05f64..0.3),
            prop_oneof![
                Just([0.0, 0.0, 0.0]),
                // A state of degree of polarization ≤ 0.9.
                ([-0.5f64..0.5, -0.5f64..0.5, -0.5f64..0.5])
            ],
            [
                (0.05f64..0.95, 0.05f64..0.95),
                (0.05f64..0.95, 0.05f64..0.95),
                (0.05f64..0.95, 0.05f64..0.95),
            ],
        ),
    )
        .prop_map(
            |((size, divisions, lambert, fresnel, ior), (disk, lamp, stokes, points))| Case {
                size,
                divisions,
                lambert,
                fresnel,
                ior,
                disk,
                lamp,
                stokes,
                points,
            },
        )
}

fn scene_text(c: &Case) -> String {
    let [x, y, z] = c.size;
    let (cx, cy) = (0.5 * x, 0.5 * y);
    let lamp = if c.disk {
        let r = c.lamp.0 * x.min(y);
        format!(
            "type = \"disk\"\ncenter = [{cx:?}, {cy:?}, {z:?}]\nnormal = [0.0, 0.0, -1.0]\nradius = {r:?}"
        )
    } else {
        // edge1 × edge2 = −z: facing down into the room.
        let (a, b) = (c.lamp.0 * x, c.lamp.1 * y);
        format!(
            "type = \"rectangle\"\norigin = [{:?}, {:?}, {z:?}]\nedge1 = [0.0, {b:?}, 0.0]\nedge2 = [{a:?}, 0.0, 0.0]",
            cx - 0.5 * a,
            cy - 0.5 * b
        )
    };
    let pts: Vec<String> = c
        .points
        .iter()
        .map(|(u, v)| format!("[{:?}, {:?}, 0.0]", u * x, v * y))
        .collect();
    format!(
        r#"[mesh]
divisions = {}

[materials.wall]
lambert = {:?}
fresnel_fraction = {:?}
ior = [{:?}, {:?}]

[[surfaces]]
name = "room"
type = "box"
min = [0.0, 0.0, 0.0]
max = [{x:?}, {y:?}, {z:?}]
material = "wall"

[[luminaires]]
name = "lamp"
{lamp}
flux = 1.0
stokes = [1.0, {:?}, {:?}, {:?}]

[[detectors]]
name = "floor"
type = "points"
points = [{}]
normal = [0.0, 0.0, 1.0]
"#,
        c.divisions,
        c.lambert,
        c.fresnel,
        c.ior.0,
        c.ior.1,
        c.stokes[0],
        c.stokes[1],
        c.stokes[2],
        pts.join(", ")
    )
}

/// |E_mc,c − E_det,c| ≤ z·se_c + (1e-4 + u)·|E_det.I| at every detector and component,
/// u the solve's reported unresolved share (see the first property's tolerance).
fn agree(
    det: &radiosity::Solution,
    res: &mc::McResult,
    z: f64,
    text: &str,
) -> Result<(), TestCaseError> {
    let u = det.integration.worst_unresolved;
    for (i, (e, (m, se))) in det
        .detectors
        .iter()
        .zip(res.irradiance.iter().zip(&res.std_error))
        .enumerate()
    {
        for k in 0..4 {
            prop_assert!(e[k].is_finite() && m[k].is_finite() && se[k].is_finite());
            let tol = z * se[k] + (1e-4 + u) * e[0].abs();
            prop_assert!(
                (m[k] - e[k]).abs() <= tol,
                "detector {i} component {k}: solve {}, mc {} ± {} (tol {tol})\n{text}",
                e[k],
                m[k],
                se[k]
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(),
        rng_seed: seed(),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Tolerance per detector and Stokes component c (docs/model.md eq. 43):
    /// |E_mc,c − E_det,c| ≤ 4·se_c + (1e-4 + u)·|E_det.I|. 4·se is the statistical
    /// allowance (two-sided 6e-5 per component); 1e-4·|E.I| is the deterministic
    /// quadrature's (its rules aim at ~1e-5; closure in the unit cube is within 6e-6,
    /// docs/validation.md), and u the solve's reported unresolved share when a refinement budget ran
    /// out (0 in these convex rooms).
    #[test]
    fn random_rooms_solve_and_patch_mode_mc_agree(c in case()) {
        let text = scene_text(&c);
        let scene = Scene::from_str(&text, Path::new("virtual/random.toml"), &[])
            .unwrap_or_else(|e| panic!("a generated scene must be valid: {e}\n{text}"));
        let det = radiosity::solve(&scene, &radiosity::Options::default())
            .unwrap_or_else(|e| panic!("solve: {e}\n{text}"));
        let res = mc::run(&scene, &McOptions {
            walks: 40_000,
            seed: 3,
            mode: Mode::Patches,
            ..Default::default()
        }).unwrap_or_else(|e| panic!("mc: {e}\n{text}"));
        agree(&det, &res, 4.0, &text)?;
        prop_assert!(det.radiosity.iter().all(|b| b.iter().all(|x| x.is_finite())));
    }
}

#[derive(Clone, Debug)]
struct Cut {
    size: [f64; 3],
    divisions: usize,
    lambert: f64,
    /// Wall lamp on x = 0: centre (y, z) and sides as fractions of the wall.
    lamp: (f64, f64, f64, f64),
    stokes: [f64; 3],
    /// Detectors in the air above the lamp's height: position fractions, and the tilt
    /// of the normal from +z towards the lamp's wall (−x) beyond the one whose horizon
    /// passes through the lamp's centre, in degrees (so the horizon cuts the lamp).
    points: [(f64, f64, f64, f64); 3],
}

fn cut_case() -> impl Strategy<Value = Cut> {
    (
        (
            [0.8f64..2.0, 0.8f64..2.0, 0.8f64..2.0],
            2usize..=4,
            0.2f64..0.8,
            (0.3f64..0.7, 0.2f64..0.45, 0.1f64..0.3, 0.1f64..0.3),
            prop_oneof![
                Just([0.0, 0.0, 0.0]),
                ([-0.5f64..0.5, -0.5f64..0.5, -0.5f64..0.5])
            ],
        ),
        ([
            (0.3f64..0.8, 0.2f64..0.8, 0.6f64..0.9, -8.0f64..8.0),
            (0.3f64..0.8, 0.2f64..0.8, 0.6f64..0.9, -8.0f64..8.0),
            (0.3f64..0.8, 0.2f64..0.8, 0.6f64..0.9, -8.0f64..8.0),
        ],),
    )
        .prop_map(
            |((size, divisions, lambert, lamp, stokes), (points,))| Cut {
                size,
                divisions,
                lambert,
                lamp,
                stokes,
                points,
            },
        )
}

fn cut_scene_text(c: &Cut) -> String {
    let [x, y, z] = c.size;
    let (ly, lz, wy, wz) = c.lamp;
    let (a, b) = (wy * y, wz * z);
    let pts: Vec<String> = c
        .points
        .iter()
        .map(|(u, v, w, _)| format!("[{:?}, {:?}, {:?}]", u * x, v * y, w * z))
        .collect();
    // One detector set per point: each has its own tilted normal.
    let dets: Vec<String> = c
        .points
        .iter()
        .zip(&pts)
        .enumerate()
        .map(|(i, ((u, _, w, dt), p))| {
            // n = (−sin t, 0, cos t) has the lamp's centre (0, ·, lz·z) on its horizon
            // at tan t = (w·z − lz·z)/(u·x).
            let t = ((w - lz) * z).atan2(u * x) + dt.to_radians();
            format!(
                "[[detectors]]\nname = \"d{i}\"\ntype = \"points\"\npoints = [{p}]\nnormal = [{:?}, 0.0, {:?}]\n",
                -t.sin(),
                t.cos()
            )
        })
        .collect();
    format!(
        r#"[mesh]
divisions = {}

[materials.wall]
lambert = {:?}

[[surfaces]]
name = "room"
type = "box"
min = [0.0, 0.0, 0.0]
max = [{x:?}, {y:?}, {z:?}]
material = "wall"

[[luminaires]]
name = "lamp"
type = "rectangle"
origin = [0.0, {:?}, {:?}]
edge1 = [0.0, {a:?}, 0.0]
edge2 = [0.0, 0.0, {b:?}]
flux = 1.0
stokes = [1.0, {:?}, {:?}, {:?}]

{}"#,
        c.divisions,
        c.lambert,
        ly * y - 0.5 * a,
        lz * z - 0.5 * b,
        c.stokes[0],
        c.stokes[1],
        c.stokes[2],
        dets.join("\n")
    )
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(),
        rng_seed: seed(),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// The same tolerance as the convex rooms' (u is 0 here: nothing occludes), with
    /// 4.5 se. Before the horizon cut (eq. 70) the tilted detectors' direct term was off
    /// by up to 100%.
    #[test]
    fn cut_lamps_and_shelves_solve_and_patch_mode_mc_agree(c in cut_case()) {
        let text = cut_scene_text(&c);
        let scene = Scene::from_str(&text, Path::new("virtual/cut.toml"), &[])
            .unwrap_or_else(|e| panic!("a generated scene must be valid: {e}\n{text}"));
        let det = radiosity::solve(&scene, &radiosity::Options::default())
            .unwrap_or_else(|e| panic!("solve: {e}\n{text}"));
        let res = mc::run(&scene, &McOptions {
            walks: 100_000,
            seed: 4,
            mode: Mode::Patches,
            ..Default::default()
        }).unwrap_or_else(|e| panic!("mc: {e}\n{text}"));
        agree(&det, &res, 4.5, &text)?;
    }
}
