//! The hierarchical solve's error columns against an independent reference on a family of
//! scenes (docs/validation.md, "The hierarchical family"): generated box rooms from fixed
//! seeds (black, Lambertian, ρ = 0.95, Fresnel and conductor walls; disk and rectangle
//! luminaires, polarized or not, some a few centimetres from a wall; glowing panels;
//! floating and standing blocks casting umbrae), the glowing-wall scene, and a black
//! (ρ = 0) variant of every example scene in scenes/.
//!
//! Each scene is solved as a user would, `polarad solve SCENE --method hierarchical` at
//! the defaults, and run with adjoint Monte Carlo (`polarad mc --estimator adjoint`, which
//! shares the point transfer and nothing of the hierarchy: no elements, links, clusters,
//! gather cut or error estimate). At every detector and Stokes component c the deviation
//! is measured against
//!
//!   t_c(z) = err_c + z·se_c + 1e-5·E_mc,I
//!
//! err_c is the solve's own error column (I_err … V_err, docs/model.md eq. 68), se_c the
//! walks' standard error, and 1e-5·I the accuracy the Gauss rules aim at (the columns do
//! not count it: an unoccluded lamp's direct light is computed to 2e-6 with I_err = 0).
//! A scene passes when no value lies beyond t(5) and at most K of its n values beyond
//! t(3), K the 99.9% quantile of Binomial(n, 0.0027): what a 3-se allowance gives up by
//! chance where the error column is 0 (a scene of 460 values, all with err = 0, expects
//! 1.2 such values; K is then 6). A column that claims less than its error fails either
//! bound as soon as the error exceeds a few se, as the columns did on the glowing wall
//! (I_err = 0 at 6.6% error) before eq. 69.
use crate::common;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One detector row of a detectors.csv: position, the four components, and the four
/// error columns (I_err … or I_se …).
#[derive(Debug)]
struct Row {
    position: [f64; 3],
    value: [f64; 4],
    error: [f64; 4],
}

fn rows(dir: &Path, error_suffix: &str) -> Vec<Row> {
    let mut r = csv::Reader::from_path(dir.join("detectors.csv"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let head = r.headers().unwrap().clone();
    let col = |name: &str| {
        head.iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("{}: no column {name}", dir.display()))
    };
    let pos = ["x", "y", "z"].map(col);
    let val = ["I", "Q", "U", "V"].map(col);
    let err = ["I", "Q", "U", "V"].map(|c| col(&format!("{c}{error_suffix}")));
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            let f = |i: usize| rec[i].parse::<f64>().unwrap();
            Row {
                position: pos.map(f),
                value: val.map(f),
                error: err.map(f),
            }
        })
        .collect()
}

/// Solves `scene` (with `sets`) hierarchically at the defaults and by adjoint Monte Carlo
/// with `walks` paths per detector, and checks the tolerance of the module comment at every
/// detector and component. Returns a one-line account, as the error if the scene fails.
fn check(tag: &str, scene: &Path, sets: &[String], walks: u64) -> Result<String, String> {
    let started = Instant::now();
    let hier = common::scratch_dir(&format!("family-{tag}-hier"));
    let mc = common::scratch_dir(&format!("family-{tag}-mc"));
    let scene = scene.to_str().unwrap();
    let mut args = vec![
        "solve",
        scene,
        "--method",
        "hierarchical",
        "--quiet",
        "--out",
    ];
    args.push(hier.to_str().unwrap());
    let walks_s = walks.to_string();
    let mut mc_args = vec![
        "mc",
        scene,
        "--estimator",
        "adjoint",
        "--walks",
        &walks_s,
        "--seed",
        "7",
        "--quiet",
        "--out",
    ];
    mc_args.push(mc.to_str().unwrap());
    for s in sets {
        args.extend(["--set", s.as_str()]);
        mc_args.extend(["--set", s.as_str()]);
    }
    common::ok(&common::polarad(&args), &format!("{tag}: solve"));
    common::ok(&common::polarad(&mc_args), &format!("{tag}: mc"));
    let (h, m) = (rows(&hier, "_err"), rows(&mc, "_se"));
    assert_eq!(h.len(), m.len(), "{tag}: detector counts");
    let mut worst = (0.0f64, String::new());
    let (mut beyond3, mut beyond5) = (Vec::new(), Vec::new());
    for (k, (a, b)) in h.iter().zip(&m).enumerate() {
        assert_eq!(a.position, b.position, "{tag}: detector {k} order");
        for c in 0..4 {
            let (e, r, err, se) = (a.value[c], b.value[c], a.error[c], b.error[c]);
            assert!(e.is_finite() && r.is_finite() && err.is_finite() && se.is_finite());
            let t = |z: f64| err + z * se + 1e-5 * b.value[0].abs();
            let d = (e - r).abs();
            let line = format!(
                "detector {k} at {:?} {}: hierarchical {e:.6e} ± {err:.2e}, adjoint {r:.6e} ± {se:.2e} ({:.2} of err + 3 se)",
                a.position,
                ["I", "Q", "U", "V"][c],
                d / t(3.0).max(1e-300)
            );
            if d / t(3.0).max(1e-300) > worst.0 {
                worst = (d / t(3.0).max(1e-300), line.clone());
            }
            if d > t(3.0) {
                beyond3.push(line.clone());
            }
            if d > t(5.0) {
                beyond5.push(line);
            }
        }
    }
    let n = 4 * h.len();
    let allowed = chance_exceedances(n);
    let passed = beyond5.is_empty() && beyond3.len() <= allowed;
    let _ = std::fs::remove_dir_all(&hier);
    let _ = std::fs::remove_dir_all(&mc);
    let account = format!(
        "{tag}: {} detectors, {} of {n} values beyond err + 3 se (chance allows {allowed}), {} beyond err + 5 se, {:.1} s; worst {:.2}: {}",
        h.len(),
        beyond3.len(),
        beyond5.len(),
        started.elapsed().as_secs_f64(),
        worst.0,
        worst.1
    );
    if passed {
        Ok(account)
    } else {
        Err(format!("{account}\n  {}", beyond3.join("\n  ")))
    }
}

/// The scenes whose error columns are known to under-cover (docs/validation.md, "The
/// hierarchical family"), kept in the family so that their state is seen on every run:
/// - room3 and room13, Fresnel walls (a = 0.6): the corner detector 1 cm from two walls
///   reads 1.3–1.7% high with I_err 0.6–0.7% (room3: 4.3628e-2 ± 3.0e-4 against adjoint
///   4.3052e-2 ± 2e-5 at 40 000 walks; it converges with ε, 4.3095e-2 ± 6e-5 at ε = 6e-6,
///   and with `--importance 0.25`, 4.3111e-2 ± 1.7e-4, but the two levels of eq. 68 differ
///   by half the error at the defaults).
/// - slit: tests/fixtures/slit_between_blocks.toml, a block floating 0.8 mm above a
///   standing one; behind them, in the floating block's umbra, the floor reads 5.3% and
///   6.9% high (4.970e-3 and 5.091e-3 against adjoint 4.719e-3 ± 1.7e-5 and 4.761e-3 ±
///   1.7e-5; forward 4.743e-3 ± 1.3e-5 and 4.752e-3 ± 1.1e-5) with I_err 1.3%, and
///   neither ε = 6e-6 nor `--max-depth 11` changes it; at a 3 mm gap 4.5% and 5.6% high,
///   at 1 cm within 0.5% (I_err 4%); the dense solve agrees at every gap. The generated
///   rooms keep a standing block 10 cm below a floating one for that reason.
///
/// The test fails if one of them starts to pass (then this list and the docs are out of
/// date), as it fails for any other scene outside its columns.
const KNOWN_UNDER_COVERED: [&str; 3] = ["room3", "room13", "slit"];

/// Prints every scene's account; fails if a scene outside [`KNOWN_UNDER_COVERED`] failed,
/// or one inside it passed.
fn assert_all(results: Vec<(String, Result<String, String>)>) {
    let mut wrong = Vec::new();
    for (tag, r) in &results {
        let known = KNOWN_UNDER_COVERED.contains(&tag.as_str());
        match (r, known) {
            (Ok(a), false) => println!("{a}"),
            (Err(a), true) => println!("known under-coverage: {a}"),
            (Ok(a), true) => wrong.push(format!("listed as known, but passes: {a}")),
            (Err(a), false) => wrong.push(format!("FAILED {a}")),
        }
    }
    assert!(
        wrong.is_empty(),
        "{} of {} scenes:\n{}",
        wrong.len(),
        results.len(),
        wrong.join("\n")
    );
}

/// The 99.9% quantile of Binomial(n, p) with p = 0.0027, the two-sided chance that a
/// normal deviate lies beyond 3σ: how many of n values may exceed err + 3 se by chance.
fn chance_exceedances(n: usize) -> usize {
    let p: f64 = 0.0027;
    let (mut k, mut term) = (0usize, (1.0 - p).powi(n as i32));
    let mut cdf = term;
    while cdf < 0.999 && k < n {
        term *= (n - k) as f64 / (k + 1) as f64 * p / (1.0 - p);
        k += 1;
        cdf += term;
    }
    k
}

/// The materials of a generated room, by case number.
const WALLS: [&str; 5] = [
    "lambert = 0.0",
    "lambert = 0.5",
    "lambert = 0.95",
    "lambert = 0.3\nfresnel_fraction = 0.6\nior = 1.5",
    "lambert = 0.0\nfresnel_fraction = 1.0\nior = [0.2, 3.0]",
];

/// An axis-aligned block inside the room.
struct Block {
    min: [f64; 3],
    max: [f64; 3],
}

impl Block {
    /// Whether `p` lies inside the block or within `margin` of it.
    fn holds(&self, p: [f64; 3], margin: f64) -> bool {
        (0..3).all(|i| p[i] > self.min[i] - margin && p[i] < self.max[i] + margin)
    }
}

fn v3(p: [f64; 3]) -> String {
    format!("[{:.5}, {:.5}, {:.5}]", p[0], p[1], p[2])
}

/// A random Stokes vector of degree of polarization `dop`.
fn polarized(rng: &mut Pcg64, dop: f64) -> [f64; 4] {
    let z: f64 = rng.random_range(-1.0..1.0);
    let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let s = (1.0 - z * z).sqrt();
    [1.0, dop * s * phi.cos(), dop * s * phi.sin(), dop * z]
}

/// Generated case `k`: its TOML text and the walks its reference needs.
fn generated(k: u64) -> (String, u64) {
    let mut rng = Pcg64::seed_from_u64(20_261_225 + k);
    let size = [
        rng.random_range(1.0..2.5),
        rng.random_range(1.0..2.5),
        rng.random_range(1.0..2.0),
    ];
    let walls = WALLS[(k % 5) as usize];
    let mut t = String::new();
    writeln!(t, "[mesh]\ndivisions = 4\n").unwrap();
    writeln!(t, "[materials.wall]\n{walls}\n").unwrap();
    writeln!(
        t,
        "[materials.block]\nlambert = {:.3}\n",
        rng.random_range(0.0..0.6)
    )
    .unwrap();
    writeln!(
        t,
        "[[surfaces]]\nname = \"room\"\ntype = \"box\"\nmin = [0.0, 0.0, 0.0]\nmax = {}\nfacing = \"inside\"\nmaterial = \"wall\"\n",
        v3(size)
    )
    .unwrap();
    // Blocks: the first floats (its umbra on the floor has no contact line), the second,
    // in every other case, stands on the floor (contact lines along its base).
    let mut blocks: Vec<Block> = Vec::new();
    for b in 0..(1 + k % 2) {
        let w = [
            rng.random_range(0.15..0.4) * size[0],
            rng.random_range(0.15..0.4) * size[1],
            rng.random_range(0.1..0.3) * size[2],
        ];
        let x = rng.random_range(0.1..0.9 - w[0] / size[0]) * size[0];
        let y = rng.random_range(0.1..0.9 - w[1] / size[1]) * size[1];
        let z = if b == 0 {
            rng.random_range(0.2..0.5) * size[2]
        } else {
            0.0
        };
        let mut block = Block {
            min: [x, y, z],
            max: [x + w[0], y + w[1], z + w[2]],
        };
        // A standing block under the floating one stays 10 cm below it: slits of a few
        // millimetres between two faces are a known limitation of the hierarchy
        // (docs/validation.md; the `slit` case of KNOWN_UNDER_COVERED).
        if let Some(top) = blocks.first() {
            let overlap = (0..2).all(|i| block.min[i] < top.max[i] && block.max[i] > top.min[i]);
            if overlap {
                block.max[2] = block.max[2].min(top.min[2] - 0.1);
            }
        }
        writeln!(
            t,
            "[[surfaces]]\nname = \"block{b}\"\ntype = \"box\"\nmin = {}\nmax = {}\nfacing = \"outside\"\nmaterial = \"block\"\ndivisions = 2\n",
            v3(block.min),
            v3(block.max)
        )
        .unwrap();
        blocks.push(block);
    }
    // The light: a ceiling disk (polarized in odd cases), a rectangle a few centimetres
    // from a wall, or a glowing panel on a wall (found by the adjoint walks only where
    // they hit it, so it needs more walks).
    let light = (k + k / 5) % 3;
    let mut walks = 4000;
    match light {
        0 => {
            let stokes = if k % 2 == 1 {
                {
                    let dop = rng.random_range(0.5..1.0);
                    polarized(&mut rng, dop)
                }
            } else {
                [1.0, 0.0, 0.0, 0.0]
            };
            writeln!(
                t,
                "[[luminaires]]\ntype = \"disk\"\ncenter = {}\nnormal = [0.0, 0.0, -1.0]\nradius = {:.4}\nflux = 1.0\nstokes = [{:.5}, {:.5}, {:.5}, {:.5}]\n",
                v3([
                    rng.random_range(0.3..0.7) * size[0],
                    rng.random_range(0.3..0.7) * size[1],
                    size[2]
                ]),
                rng.random_range(0.05..0.15),
                stokes[0],
                stokes[1],
                stokes[2],
                stokes[3]
            )
            .unwrap();
        }
        1 => {
            let gap = rng.random_range(0.01..0.04);
            let (a, b) = (rng.random_range(0.1..0.3), rng.random_range(0.1..0.3));
            let stokes = polarized(&mut rng, 0.999);
            writeln!(
                t,
                "[[luminaires]]\ntype = \"rectangle\"\norigin = {}\nedge1 = [0.0, {a:.4}, 0.0]\nedge2 = [{b:.4}, 0.0, 0.0]\nflux = 1.0\nstokes = [{:.5}, {:.5}, {:.5}, {:.5}]\n",
                v3([gap, rng.random_range(0.2..0.6) * size[1], size[2]]),
                stokes[0],
                stokes[1],
                stokes[2],
                stokes[3]
            )
            .unwrap();
        }
        _ => {
            let (a, b) = (
                rng.random_range(0.3..0.6) * size[1],
                rng.random_range(0.2..0.4) * size[2],
            );
            writeln!(
                t,
                "[materials.glow]\nlambert = 0.0\nexitance = 1.0\n\n[[surfaces]]\nname = \"panel\"\ntype = \"quad\"\norigin = {}\nedge1 = [0.0, {a:.4}, 0.0]\nedge2 = [0.0, 0.0, {b:.4}]\nmaterial = \"glow\"\ndivisions = 2\n",
                v3([0.0005 * size[0], 0.2 * size[1], 0.5 * size[2]])
            )
            .unwrap();
            walks = 20_000;
        }
    }
    if k % 5 == 2 {
        // ρ = 0.95: long walks, few of them suffice for the same se.
        walks /= 4;
    }
    // Detectors: the floor (one under the floating block, in its umbra or penumbra), a
    // wall, a corner, 1 mm from a wall, beside the standing block's base, in the air.
    let under = [
        0.5 * (blocks[0].min[0] + blocks[0].max[0]),
        0.5 * (blocks[0].min[1] + blocks[0].max[1]),
        0.0,
    ];
    let mut floor = vec![];
    if blocks.iter().all(|b| !b.holds(under, 0.01)) {
        floor.push(under);
    }
    while floor.len() < 4 {
        let p = [
            rng.random_range(0.05..0.95) * size[0],
            rng.random_range(0.05..0.95) * size[1],
            0.0,
        ];
        if blocks.iter().all(|b| !b.holds(p, 0.01)) {
            floor.push(p);
        }
    }
    floor.push([0.01, 0.01, 0.0]);
    floor.push([0.001, 0.5 * size[1], 0.0]);
    if let Some(b) = blocks.get(1) {
        floor.push([b.max[0] + 0.002, 0.5 * (b.min[1] + b.max[1]), 0.0]);
    }
    let list = |ps: &[[f64; 3]]| ps.iter().map(|&p| v3(p)).collect::<Vec<_>>().join(", ");
    writeln!(
        t,
        "[[detectors]]\nname = \"floor\"\ntype = \"points\"\nnormal = [0.0, 0.0, 1.0]\npoints = [{}]\n",
        list(&floor)
    )
    .unwrap();
    writeln!(
        t,
        "[[detectors]]\nname = \"wall\"\ntype = \"points\"\nnormal = [0.0, 1.0, 0.0]\npoints = [{}]\n",
        list(&[
            [0.5 * size[0], 0.0, 0.3 * size[2]],
            [0.8 * size[0], 0.0, 0.7 * size[2]]
        ])
    )
    .unwrap();
    let mut air = [
        rng.random_range(0.2..0.8) * size[0],
        rng.random_range(0.2..0.8) * size[1],
        rng.random_range(0.6..0.9) * size[2],
    ];
    if blocks.iter().any(|b| b.holds(air, 0.01)) {
        air[2] = 0.95 * size[2];
    }
    let n = [
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    ];
    writeln!(
        t,
        "[[detectors]]\nname = \"air\"\ntype = \"points\"\nnormal = {}\npoints = [{}]\n",
        v3(n),
        v3(air)
    )
    .unwrap();
    (t, walks)
}

/// The generated rooms: five wall materials × three kinds of light, one or two blocks;
/// and the slit of [`KNOWN_UNDER_COVERED`].
#[test]
fn generated_rooms_are_within_their_error_columns() {
    let dir = common::scratch_dir("family-scenes");
    std::fs::create_dir_all(&dir).unwrap();
    let mut report = Vec::new();
    for k in 0..15 {
        let (text, walks) = generated(k);
        let path = dir.join(format!("room{k}.toml"));
        std::fs::write(&path, &text).unwrap();
        let tag = format!("room{k}");
        report.push((tag.clone(), check(&tag, &path, &[], walks)));
    }
    let slit = common::fixture_path("slit_between_blocks.toml");
    report.push(("slit".to_string(), check("slit", &slit, &[], 4000)));
    assert_all(report);
}

/// The glowing wall past a black block (every detector's light is direct, from an
/// emitting surface, past an occluder), and a black (ρ = 0) variant of every example
/// scene: direct light only, where the gather's cut and its visibility are the only
/// approximation.
#[test]
fn black_variants_of_the_example_scenes_are_within_their_error_columns() {
    let glowing = common::fixture_path("glowing_wall.toml");
    let mut report = vec![(
        "glowing_wall".to_string(),
        check("glowing_wall", &glowing, &[], 20_000),
    )];
    for name in [
        "paper_room",
        "metal_room",
        "furniture_room",
        "office",
        "lit_office",
        "boulder_room",
        "mesh_room",
    ] {
        let path: PathBuf = common::bundled(&format!("{name}.toml"));
        let text = std::fs::read_to_string(&path).unwrap();
        let table: toml::Table = toml::from_str(&text).unwrap();
        let mut sets = Vec::new();
        for material in table["materials"].as_table().unwrap().keys() {
            sets.push(format!("materials.{material}.lambert=0"));
            sets.push(format!("materials.{material}.fresnel_fraction=0"));
        }
        let tag = format!("black_{name}");
        report.push((tag.clone(), check(&tag, &path, &sets, 2000)));
    }
    assert_all(report);
}
