//! Hierarchical radiosity (src/radiosity/hierarchy/): agreement with the dense solve,
//! push–pull conservation, deterministic links, error columns.

use polarad::optics::stokes::Stokes;
use polarad::progress::Silent;
use polarad::radiosity::hierarchy::{self, HierOptions, Hierarchy};
use polarad::radiosity::solvers::SolverKind;
use polarad::radiosity::{self, Options};
use polarad::scene::Scene;
use std::path::Path;

use crate::common;
use std::time::Instant;

fn paper(overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::load(Path::new("scenes/paper_room.toml"), &o).unwrap()
}

fn opts() -> Options {
    Options {
        solver: SolverKind::Jacobi,
        tol: 1e-9,
        ..Default::default()
    }
}

#[test]
#[ignore]
fn explore() {
    let a = std::env::var("A").unwrap_or("0.6".into());
    let eps: f64 = std::env::var("EPS")
        .map(|s| s.parse().unwrap())
        .unwrap_or(1e-4);
    let div = std::env::var("DIV").unwrap_or("4".into());
    let fa = format!("materials.wall.fresnel_fraction={a}");
    let md = format!("mesh.divisions={div}");
    let s = paper(&[&fa, &md]);
    let max_depth: u32 = std::env::var("MAXD")
        .map(|s| s.parse().unwrap())
        .unwrap_or(7);
    let t = Instant::now();
    // The min depth follows a MAXD below the default 3 (as `--max-depth` does).
    let h = hierarchy::solve(&s, &opts(), &with_depth(eps, max_depth), &Silent)
        .unwrap_or_else(|e| panic!("{e}"));
    println!("hier {:.2}s {:?}", t.elapsed().as_secs_f64(), h.stats);
    if std::env::var("DENSE").is_ok() {
        let t = Instant::now();
        let d = radiosity::solve(&s, &Options::default()).unwrap();
        println!(
            "dense {} patches {:.2}s",
            s.patches.len(),
            t.elapsed().as_secs_f64()
        );
        for (k, (x, y)) in h
            .detectors
            .iter()
            .zip(&d.detectors)
            .enumerate()
            .skip(4)
            .take(7)
            .step_by(6)
        {
            println!(
                "{k} h {:.6} {:.3e} {:.3e}  d {:.6} {:.3e} {:.3e}  rel {:.2e}",
                x[0],
                x[1],
                x[2],
                y[0],
                y[1],
                y[2],
                (x[0] - y[0]) / y[0]
            );
        }
    } else {
        for (k, x) in h.detectors.iter().enumerate().skip(4).take(7).step_by(6) {
            println!("{k} h {:.6} {:.3e} {:.3e}", x[0], x[1], x[2]);
        }
    }
}

/// Pull (eq. 44) and push (eq. 45) conserve flux: Σ A·B over the leaves equals A·B of the
/// root after a pull, and what a root gathered, pushed to its leaves, carries the same
/// flux. No rotation is involved: elements share their part's frames.
#[test]
fn push_pull_conserves_flux() {
    let s = paper(&["mesh.divisions=2"]);
    let mut h = Hierarchy::new(&s, 6);
    // An uneven tree: split some elements several times.
    for step in 0..40usize {
        let e = (step * 7919) % h.len();
        if h.can_split(e) {
            h.split(e);
        }
    }
    let leaves = h.leaves();
    let values: Vec<Stokes> = leaves
        .iter()
        .enumerate()
        .map(|(k, _)| {
            let t = k as f64;
            Stokes::new(
                1.0 + (t * 0.37).sin(),
                0.1 * t.cos(),
                -0.05 * t.sin(),
                0.01 * t,
            )
        })
        .collect();
    let b = h.pull(&leaves, &values);
    let mut gathered = vec![Stokes::zeros(); h.len()];
    for &r in &h.roots {
        let flux_leaves: Stokes = leaves
            .iter()
            .zip(&values)
            .filter(|(&e, _)| h.elements[e].part == h.elements[r].part)
            .map(|(&e, v)| v * h.elements[e].area)
            .sum();
        let flux_root = b[r] * h.elements[r].area;
        assert!(
            (flux_leaves - flux_root).abs().max() <= 1e-12 * flux_root.abs().max().max(1.0),
            "pull: {flux_leaves:?} vs {flux_root:?}"
        );
        gathered[r] = Stokes::new(0.3, -0.2, 0.1, 0.05);
    }
    h.push(&mut gathered);
    for &r in &h.roots {
        let pushed: Stokes = leaves
            .iter()
            .filter(|&&e| h.elements[e].part == h.elements[r].part)
            .map(|&e| gathered[e] * h.elements[e].area)
            .sum();
        let want = gathered[r] * h.elements[r].area;
        assert!((pushed - want).abs().max() <= 1e-12 * want.abs().max());
    }

    // The push with slopes (eq. 66): every element gathers a mean and an in-plane slope;
    // the leaves carry the gathered flux (a slope integrates to zero over its element),
    // and each leaf holds the sum of its ancestors' linear fields at its centroid.
    let n = h.len();
    let mean = |e: usize| Stokes::new(0.3 + 0.01 * e as f64, -0.2, 0.1, 0.05);
    let slope = |e: usize| {
        let t = h.tangent(e);
        let u = h.normal(e).cross(t);
        let (a, b) = (0.4 * (e as f64 * 0.7).sin(), -0.3 * (e as f64 * 0.3).cos());
        let g = t * a + u * b;
        [
            Stokes::new(g.x, 0.1 * g.x, 0.0, 0.0),
            Stokes::new(g.y, 0.1 * g.y, 0.0, 0.0),
            Stokes::new(g.z, 0.1 * g.z, 0.0, 0.0),
        ]
    };
    let mut g: Vec<Stokes> = (0..n).map(mean).collect();
    let mut slopes: Vec<_> = (0..n).map(slope).collect();
    h.push_with_slopes(&mut g, &mut slopes);
    for &r in &h.roots {
        let part = h.elements[r].part;
        let pushed: Stokes = leaves
            .iter()
            .filter(|&&e| h.elements[e].part == part)
            .map(|&e| g[e] * h.elements[e].area)
            .sum();
        let want: Stokes = (0..n)
            .filter(|&e| h.elements[e].part == part)
            .map(|e| mean(e) * h.elements[e].area)
            .sum();
        assert!(
            (pushed - want).abs().max() <= 1e-12 * want.abs().max(),
            "push with slopes: {pushed:?} vs {want:?}"
        );
    }
    for &leaf in &leaves {
        let x = h.elements[leaf].region.centroid();
        let (mut want, mut e) = (Stokes::zeros(), Some(leaf));
        while let Some(a) = e {
            let d = x - h.elements[a].region.centroid();
            let s = slope(a);
            want += mean(a) + s[0] * d.x + s[1] * d.y + s[2] * d.z;
            e = h.elements[a].parent;
        }
        assert!((g[leaf] - want).abs().max() <= 1e-12 * want.abs().max());
    }
}

/// Receiver slopes (eq. 66) make the hierarchy more accurate at the same ε: on the
/// 8-division paper room at a = 0.6, ε = 1e-4, the mean |ΔI|/I over the 411 detectors
/// against the all-leaf solve (every link at depth 3, where slopes have no effect; the
/// truth of `coverage`) must fall with them. Measured: 4.08e-4 without, 1.16e-4 with
/// (a factor 3.5); the factor 2 asked leaves room for the rules' own changes.
#[test]
fn receiver_slopes_bring_the_hierarchy_closer_to_the_all_leaf_solve() {
    let s = paper(&["mesh.divisions=8", "materials.wall.fresnel_fraction=0.6"]);
    let truth = hierarchy::solve(&s, &opts(), &with_depth(1e-12, 3), &Silent).unwrap();
    let mean_err = |slopes: bool| {
        let h = HierOptions {
            receiver_slopes: slopes,
            ..with_depth(1e-4, 3)
        };
        let sol = hierarchy::solve(&s, &opts(), &h, &Silent).unwrap();
        let n = s.detectors.len();
        (0..n)
            .map(|k| (sol.detectors[k][0] / truth.detectors[k][0] - 1.0).abs())
            .sum::<f64>()
            / n as f64
    };
    let (without, with) = (mean_err(false), mean_err(true));
    println!(
        "mean |dI|/I against the all-leaf solve: {without:.3e} without slopes, {with:.3e} with"
    );
    assert!(with * 2.0 <= without, "{with:e} vs {without:e}");
}

/// An occluder must not slow the hierarchy's convergence to its own all-leaf solve: the
/// paper room at 8 divisions with a 0.2 m cube floating in it (0.55–0.75 m on each axis,
/// 0.35–0.55 m high), against the same room without it, at ε = 1e-4 (mean |ΔI|/I over
/// the 375 detectors outside the cube's column against the all-leaf solve, every link at
/// depth 3). Measured: 2.5e-5 with the cube, 1.6e-5 without (1.6 ×). At 92329a4, when a
/// link whose 16 rays all passed was integrated as unoccluded and links between parts
/// that might hide each other got no receiver slope, 5.4e-4 with the cube (35 ×).
/// Asserted: at most 2 × the room without the cube (the cube adds shadow edges, refined
/// to the same ε, and the slopes of eq. 66 there fit shadowed fields).
#[test]
fn an_occluder_keeps_the_convergence_to_the_all_leaf_solve() {
    let text = std::fs::read_to_string("scenes/paper_room.toml").unwrap();
    let text = text.replace(
        "[[luminaires]]",
        "[[surfaces]]\nname = \"cube\"\ntype = \"box\"\nmin = [0.55, 0.55, 0.35]\n\
         max = [0.75, 0.75, 0.55]\nfacing = \"outside\"\nmaterial = \"wall\"\n\n[[luminaires]]",
    );
    let dir = common::empty_dir("hier-cube");
    let path = dir.join("cube.toml");
    std::fs::write(&path, text).unwrap();
    let o = ["mesh.divisions=8".to_string()];
    let mean_err = |s: &Scene| {
        let truth = hierarchy::solve(s, &opts(), &with_depth(1e-12, 3), &Silent).unwrap();
        let sol = hierarchy::solve(s, &opts(), &with_depth(1e-4, 3), &Silent).unwrap();
        let keep: Vec<usize> = (0..s.detectors.len())
            .filter(|&k| {
                let p = s.detectors[k].position;
                !(p.x > 0.5 && p.x < 0.8 && p.y > 0.5 && p.y < 0.8)
            })
            .collect();
        let sum: f64 = keep
            .iter()
            .map(|&k| (sol.detectors[k][0] / truth.detectors[k][0] - 1.0).abs())
            .sum();
        (sum / keep.len() as f64, keep.len())
    };
    let (with_cube, n) = mean_err(&Scene::load(&path, &o).unwrap());
    let (without, _) = mean_err(&Scene::load(Path::new("scenes/paper_room.toml"), &o).unwrap());
    println!(
        "mean |dI|/I against the all-leaf solve over {n} detectors: {with_cube:.3e} with the \
         cube, {without:.3e} without"
    );
    assert!(with_cube <= 2.0 * without, "{with_cube:e} vs {without:e}");
}

/// Link creation is parallel but collected in a fixed order: the same elements and links
/// (bit for bit) with 1 and 2 threads.
#[test]
fn same_links_for_one_and_two_threads() {
    let s = paper(&["materials.wall.fresnel_fraction=0.6"]);
    let h = HierOptions {
        eps: 4e-4,
        ..Default::default()
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| hierarchy::solve(&s, &opts(), &h, &Silent).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert!(a.stats.links > 100);
    assert_eq!(a.operator.leaves, b.operator.leaves);
    assert_eq!(a.operator.links.len(), b.operator.links.len());
    assert!(a.operator.links == b.operator.links, "links differ");
    assert_eq!(a.detectors, b.detectors);
}

fn with_depth(eps: f64, max_depth: u32) -> HierOptions {
    HierOptions {
        eps,
        max_depth,
        min_depth: max_depth.min(3),
        ..Default::default()
    }
}

/// With every link at the leaves (ε tiny, depth capped at 3 = 8 × 8 per wall) the
/// hierarchy is the dense system of the 8-division mesh: same floor values to 1e-6
/// (the link blocks use cheaper rules than the dense assembly; measured 1e-7).
#[test]
fn uniform_hierarchy_is_the_dense_system() {
    let s = paper(&["mesh.divisions=8"]);
    let d = radiosity::solve(&s, &Options::default()).unwrap();
    let h = hierarchy::solve(&s, &opts(), &with_depth(1e-12, 3), &Silent).unwrap();
    assert_eq!(h.stats.leaves, s.patches.len());
    for (x, y) in h.detectors.iter().zip(&d.detectors) {
        assert!((x[0] - y[0]).abs() <= 1e-6 * y[0], "{} vs {}", x[0], y[0]);
    }
    // patches.csv values: the leaves are the patches here.
    for (x, y) in h.patch_radiosity.iter().zip(&d.radiosity) {
        assert!((x[0] - y[0]).abs() <= 1e-5 * y[0]);
    }
}

/// Hierarchical at ε = 1e-4 against dense on the same finest mesh, on the agreement
/// scenes (those whose dense solve is checked against Monte Carlo elsewhere; the
/// furniture room, cut by patch size, has no mesh a quadtree reproduces, and its
/// hierarchical solve is checked against Monte Carlo in tests/example_scenes.rs), in
/// I, Q, U, V. Each scene is cut 2^d × 2^d per part (d = 3; the mesh room's obelisk
/// and walls d = 2), so that the hierarchy's leaves are the dense patches (asserted),
/// and three solves are compared: dense, the all-leaf hierarchy (ε = 1e-12: every link
/// joins two leaves) and the hierarchy at ε = 1e-4 with its error columns. By the
/// triangle inequality
///
///   |E_h − E_dense| ≤ |E_h − E_leaf| + |E_leaf − E_dense| ≈ X_err + q,
///
/// X_err the error columns' estimate (docs/model.md eq. 68) of the hierarchy's
/// discretization error against its own all-leaf solve, and q = |E_leaf − E_dense| the
/// difference between the hierarchy's leaf system and the dense assembly, measured here
/// (not assumed). Asserted, per Stokes component:
/// - no detector off by more than 2 (X_err + q): eq. 68 is an estimate, not a bound
///   (measured at most 0.73 × on the mesh room and 0.72 × on the boxed room since every
///   link whose shaft holds an occluder integrates its visibility, docs/hierarchical-log.md
///   (15f999a); 1.07 × and 1.38 × before, when a link whose 16 rays all passed was
///   integrated as unoccluded);
/// - X_err + q covering ≥ 90% of the detectors (the bar for the error columns) on
///   every scene, the boxed room's 13 detectors on the floor around the box and on its
///   top included (measured 13/13; 9/13 at 92329a4, before the change above);
/// - q ≤ 1e-5·I where nothing hides anything (measured 1.2e-6·I: the link rules against
///   the dense ones), and ≤ 2e-2·I in the occluded rooms (measured 7.3e-4·I on the mesh
///   room; on the boxed room 1e-3·I over most of the floor and 1.0e-2·I 5 cm from the
///   box, where the bottom row of the box's sides is 11% brighter in the all-leaf solve
///   than dense). The boxed room's q is the two systems' treatment of the floor elements
///   the box partly covers, not an error of either: dense follows reading (a) of eq. 52
///   (a patch's mean radiosity, its covered part counted 0, leaves from its exposed part,
///   so the covered share of the light is lost), the hierarchy eq. 57 (an element's
///   whole flux leaves from its exposed part). Without eq. 57's factor the all-leaf
///   solve is within 1.6e-4·I of dense at all 13 detectors (a variant, not kept;
///   docs/hierarchical-log.md, "The boxed room with 13 detectors").
#[test]
fn agrees_with_dense_on_the_same_finest_mesh() {
    let load = |f: &str, o: &[&str]| {
        let o: Vec<String> = o.iter().map(|s| s.to_string()).collect();
        Scene::load(Path::new(f), &o).unwrap()
    };
    // Around the box (0.3–0.7 in x and y, 0.3 high) on the floor, in and out of its
    // shadow, and on its top.
    let ring = "detectors.0.points=[[0.9, 0.9, 0.0], [0.1, 0.1, 0.0], [0.1, 0.5, 0.0], \
                [0.1, 0.9, 0.0], [0.2, 0.3, 0.0], [0.2, 0.7, 0.0], [0.5, 0.1, 0.0], \
                [0.5, 0.25, 0.0], [0.5, 0.8, 0.0], [0.75, 0.5, 0.0], [0.9, 0.1, 0.0], \
                [0.85, 0.65, 0.0], [0.5, 0.5, 0.3]]";
    let boxed = room_with_box_at(true, &["mesh.divisions=8", ring]);
    assert_eq!(boxed.detectors.len(), 13);
    // (name, scene, depth)
    let scenes: Vec<(&str, Scene, u32)> = vec![
        ("paper room a = 0", paper(&["mesh.divisions=8"]), 3),
        (
            "paper room a = 0.6",
            paper(&["mesh.divisions=8", "materials.wall.fresnel_fraction=0.6"]),
            3,
        ),
        (
            "metal room",
            load("scenes/metal_room.toml", &["mesh.divisions=8"]),
            3,
        ),
        (
            "mesh room",
            load(
                "scenes/mesh_room.toml",
                &["mesh.divisions=4", "surfaces.1.divisions=4"],
            ),
            2,
        ),
        ("boxed room", boxed, 3),
    ];
    for (name, s, depth) in &scenes {
        let occluded = !s.geometry.is_convex_enclosure();
        let q_bound = if occluded { 2e-2 } else { 1e-5 };
        let d = radiosity::solve(s, &Options::default()).unwrap();
        let leaf = hierarchy::solve(s, &opts(), &with_depth(1e-12, *depth), &Silent).unwrap();
        assert_eq!(
            leaf.stats.leaves,
            s.patches.len(),
            "{name}: leaves are not the patches"
        );
        let (h, err, _) =
            hierarchy::solve_with_error(s, &opts(), &with_depth(1e-4, *depth), &Silent).unwrap();
        assert!(
            h.stats.links < leaf.stats.links,
            "{name}: nothing was coarsened"
        );
        let mut covered = [0usize; 4];
        let mut worst = [0.0f64; 4];
        let mut worst_q = 0.0f64;
        for (k, (((x, y), u), e)) in h
            .detectors
            .iter()
            .zip(&d.detectors)
            .zip(&leaf.detectors)
            .zip(&err)
            .enumerate()
        {
            let i = y[0].abs();
            for c in 0..4 {
                let q = (u[c] - y[c]).abs();
                worst_q = worst_q.max(q / i);
                assert!(
                    q <= q_bound * i + 1e-12,
                    "{name}, detector {k}, component {c}: all-leaf {} vs dense {}",
                    u[c],
                    y[c]
                );
                let off = (x[c] - y[c]).abs();
                let estimate = e[c] + q + 1e-12;
                if off <= estimate {
                    covered[c] += 1;
                }
                worst[c] = worst[c].max(off / estimate);
                assert!(
                    off <= 2.0 * estimate,
                    "{name}, detector {k}, component {c}: {} vs dense {} (err {:e}, q {q:e})",
                    x[c],
                    y[c],
                    e[c]
                );
            }
        }
        let n = h.detectors.len();
        println!(
            "{name}: {} links (all-leaf {}), q ≤ {worst_q:.1e}·I; covered by X_err + q: \
             I {}/{n}, Q {}/{n}, U {}/{n}, V {}/{n}; largest off/(X_err + q) {:.2}, {:.2}, \
             {:.2}, {:.2}",
            h.stats.links,
            leaf.stats.links,
            covered[0],
            covered[1],
            covered[2],
            covered[3],
            worst[0],
            worst[1],
            worst[2],
            worst[3]
        );
        for (c, &k) in covered.iter().enumerate() {
            assert!(
                10 * k >= 9 * n,
                "{name}: component {c} covered at {k}/{n} only"
            );
        }
    }
}

/// The error columns cover the true error of E(ε) (against the solve with every link
/// at the finest level, depth 3 = the dense 8-division system, see
/// `uniform_hierarchy_is_the_dense_system`) at ≥ 90% of the detectors, at a = 0, in I
/// and Q.
#[test]
fn error_columns_cover_the_true_error() {
    coverage("0");
}

/// The same at a = 0.6, in I and Q. Measured: 411/411 detectors in I and in Q (true/err
/// ratio median 0.34, 90th percentile 0.40; 3.5 s) at d26f6ee; 411/411 in I and 375/411
/// in Q (median 0.30, 90th percentile 0.35) at 8159fba; 411/411 and 383/411 with Q_err
/// the length of the polarized difference (eq. 68). It was kept ignored while
/// it covered 371/411 in I (the bar is 370; measured before the detector test of eq. 64
/// and the two refinement levels landed), 201/411 before split links read their
/// source's children (eqs. 58–59), and 124/411 before the oracle weighed ρ(θi).
#[test]
fn error_columns_cover_the_true_error_at_a06() {
    coverage("0.6");
}

fn coverage(a: &str) {
    {
        let fa = format!("materials.wall.fresnel_fraction={a}");
        let s = paper(&["mesh.divisions=8", &fa]);
        let truth = hierarchy::solve(&s, &opts(), &with_depth(1e-12, 3), &Silent).unwrap();
        let (h, err, _) =
            hierarchy::solve_with_error(&s, &opts(), &with_depth(EPS_COVER, 3), &Silent).unwrap();
        let n = s.detectors.len();
        let covered_i = (0..n)
            .filter(|&k| (h.detectors[k][0] - truth.detectors[k][0]).abs() <= err[k][0] + 1e-12)
            .count();
        let covered_q = (0..n)
            .filter(|&k| (h.detectors[k][1] - truth.detectors[k][1]).abs() <= err[k][1] + 1e-9)
            .count();
        let mut ratio: Vec<f64> = (0..n)
            .map(|k| (h.detectors[k][0] - truth.detectors[k][0]).abs() / (err[k][0] + 1e-15))
            .collect();
        ratio.sort_by(|x, y| x.total_cmp(y));
        let rel: Vec<f64> = (0..n)
            .map(|k| (h.detectors[k][0] - truth.detectors[k][0]) / truth.detectors[k][0])
            .collect();
        println!(
            "a = {a}: true/err ratio median {:.2} p90 {:.2}; rel err I min {:.2e} max {:.2e}",
            ratio[n / 2],
            ratio[9 * n / 10],
            rel.iter().cloned().fold(f64::INFINITY, f64::min),
            rel.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        );
        println!("a = {a}: I covered at {covered_i}/{n}, Q at {covered_q}/{n}");
        assert!(
            covered_i * 10 >= 9 * n,
            "a = {a}: I covered at {covered_i}/{n}"
        );
        assert!(
            covered_q * 10 >= 9 * n,
            "a = {a}: Q covered at {covered_q}/{n}"
        );
    }
}
const EPS_COVER: f64 = 1e-4;

/// `polarad solve --method hierarchical` writes the three files: detectors.csv with the
/// error columns, patches.csv with the dense columns (one row per scene patch), and
/// summary.json with the method and the hierarchy's counts; bad values are refused.
#[test]
fn cli_writes_the_three_files_and_refuses_bad_values() {
    let out = common::scratch_dir("hier-cli");
    let o = common::polarad(&[
        "solve",
        "scenes/paper_room.toml",
        "--method",
        "hierarchical",
        "--eps",
        "4e-4",
        "--set",
        "mesh.divisions=4",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    common::assert_exit(&o, 0, "solve --method hierarchical");
    let det = std::fs::read_to_string(out.join("detectors.csv")).unwrap();
    assert!(det
        .lines()
        .next()
        .unwrap()
        .ends_with("I,Q,U,V,I_err,Q_err,U_err,V_err"));
    let patches = std::fs::read_to_string(out.join("patches.csv")).unwrap();
    assert_eq!(patches.lines().count(), 1 + 96);
    assert!(patches.starts_with("patch,surface,part,"));
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"method\": \"hierarchical\""));
    assert!(summary.contains("\"links\""));
    for bad in [
        vec!["--method", "sparse"],
        vec!["--method", "hierarchical", "--eps", "0"],
        vec!["--method", "hierarchical", "--eps", "nan"],
        vec!["--method", "dense", "--eps", "1e-3"],
        vec!["--method", "hierarchical", "--solver", "lu"],
    ] {
        let mut args = vec!["solve", "scenes/paper_room.toml", "-q", "--out"];
        args.push(out.to_str().unwrap());
        args.extend(&bad);
        common::assert_exit(&common::polarad(&args), 2, &format!("{bad:?}"));
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// `--scalar` transports ρ11 alone, so Q = U = V = 0 at both levels and their error
/// columns are 0 (eq. 68), while I_err is the polarized rule's 2|ΔI| + g. Before, the
/// gather bound g (over all four components) stood in Q_err..V_err next to Q = 0.
#[test]
fn scalar_error_columns_are_intensity_only() {
    use polarad::optics::Polarization;
    let s = paper(&["materials.wall.fresnel_fraction=0.6"]);
    let o = Options {
        polarization: Polarization::Scalar,
        ..opts()
    };
    let (fine, err, _) =
        hierarchy::solve_with_error(&s, &o, &with_depth(1e-3, 4), &Silent).unwrap();
    assert!(err
        .iter()
        .all(|e| e[0] > 0.0 && e[1] == 0.0 && e[2] == 0.0 && e[3] == 0.0));
    assert!(fine
        .detectors
        .iter()
        .all(|d| d[1] == 0.0 && d[2] == 0.0 && d[3] == 0.0));
}

/// The detector gather over a cut of the element trees (docs/model.md eq. 53) against the
/// gather from every leaf, on the same solve (the links do not depend on the gather):
/// every component within the bound it reports (the bound is rigorous for the
/// mean-radiosity substitution; 1e-12·I allows for the different summation order), and
/// with fewer element transfers than there are (detector, leaf) pairs.
#[test]
fn a_cut_gather_stays_within_its_bound() {
    let s = paper(&["materials.wall.fresnel_fraction=0.6"]);
    let h = |gather_factor: f64| {
        hierarchy::solve(
            &s,
            &opts(),
            &HierOptions {
                eps: 1e-4,
                gather_factor,
                ..Default::default()
            },
            &Silent,
        )
        .unwrap()
    };
    let leaf = h(0.0);
    let cut = h(1.0);
    assert_eq!(leaf.operator.leaves, cut.operator.leaves);
    assert!(leaf.gather_bound.iter().all(|&b| b == 0.0));
    let mut worst = 0.0f64;
    for k in 0..s.detectors.len() {
        let (x, y, b) = (cut.detectors[k], leaf.detectors[k], cut.gather_bound[k]);
        for c in 0..4 {
            let d = (x[c] - y[c]).abs();
            assert!(
                d <= b + 1e-12 * y[0],
                "detector {k}, component {c}: cut {} vs leaves {} (bound {b:e})",
                x[c],
                y[c]
            );
        }
        worst = worst.max((x[0] - y[0]).abs() / y[0]);
    }
    println!(
        "transfers: cut {} vs leaves {}; largest |ΔI|/I {worst:.2e}; largest bound/I {:.2e}",
        cut.gather_transfers,
        leaf.gather_transfers,
        (0..s.detectors.len())
            .map(|k| cut.gather_bound[k] / leaf.detectors[k][0])
            .fold(0.0, f64::max)
    );
    assert!(cut.gather_transfers < leaf.gather_transfers);
}

/// The paper room (boxed = false) or the same room with a 0.4 × 0.4 × 0.3 box standing
/// on its floor, every surface Lambertian ρ = 0.5, one detector beside the box.
fn room_with_box(boxed: bool) -> Scene {
    room_with_box_at(boxed, &[])
}

/// [`room_with_box`] with further overrides.
fn room_with_box_at(boxed: bool, overrides: &[&str]) -> Scene {
    let text = std::fs::read_to_string("scenes/paper_room.toml").unwrap();
    // One detector beside the box instead of the floor sets (some lie under it).
    let mut text = format!(
        "{}[[detectors]]\nname = \"corner\"\ntype = \"points\"\nnormal = [0.0, 0.0, 1.0]\n\
         points = [[0.9, 0.9, 0.0]]\n",
        &text[..text.find("[[detectors]]").unwrap()]
    );
    if boxed {
        text = text.replace(
            "[[luminaires]]",
            "[[surfaces]]\nname = \"chest\"\ntype = \"box\"\nmin = [0.3, 0.3, 0.0]\n\
             max = [0.7, 0.7, 0.3]\nfacing = \"outside\"\nmaterial = \"wall\"\n\n[[luminaires]]",
        );
    }
    // Created, not emptied: the tests that build these rooms run in parallel.
    let dir = std::env::temp_dir().join(format!("polarad-hier-box-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(if boxed { "box.toml" } else { "room.toml" });
    std::fs::write(&path, text).unwrap();
    let mut o = vec!["materials.wall.fresnel_fraction=0".to_string()];
    o.extend(overrides.iter().map(|s| s.to_string()));
    Scene::load(&path, &o).unwrap()
}

/// Eq. 57's factor A_e / A_e^exp: 1 / (1 − 0.16) for the whole floor under the 0.4 × 0.4
/// box, 0.25 / 0.21 for each floor quarter (0.04 of its 0.25 m² covered), exactly 1 for
/// a corner cell the box misses and for a wall, 0 for a cell wholly under the box. Exact
/// area arithmetic: 1e-12.
#[test]
fn uncover_factor_is_the_whole_over_the_exposed_area() {
    use polarad::radiosity::hierarchy::links::uncover_factor;
    let s = room_with_box(true);
    let floor = s
        .parts
        .iter()
        .position(|p| p.normal.z > 0.5 && p.region.centroid().z.abs() < 1e-12)
        .expect("a floor part");
    let wall = s
        .parts
        .iter()
        .position(|p| p.normal.x > 0.5)
        .expect("a wall part");
    let g = &s.geometry;
    let region = s.parts[floor].region;
    let f = |r: &polarad::geom::region::Region| uncover_factor(g, &[floor], r, r.area());
    assert!((f(&region) - 1.0 / 0.84).abs() < 1e-12, "{}", f(&region));
    let quarters = region.split4();
    let first = quarters[0];
    let want = first.area() / (first.area() - 0.04);
    for q in quarters {
        assert!((f(&q) - want).abs() < 1e-12, "{} vs {want}", f(&q));
    }
    // Depth-2 and depth-3 cells of the floor, searched by centroid.
    let cells2: Vec<_> = quarters.iter().flat_map(|q| q.split4()).collect();
    let cells3: Vec<_> = cells2.iter().flat_map(|c| c.split4()).collect();
    let at = |cells: &[polarad::geom::region::Region], x: f64, y: f64| {
        *cells
            .iter()
            .find(|c| (c.centroid().x - x).abs() < 1e-9 && (c.centroid().y - y).abs() < 1e-9)
            .expect("a cell with that centroid")
    };
    assert_eq!(f(&at(&cells2, 0.125, 0.125)), 1.0); // [0, 0.25]²: clear of the box
    assert_eq!(f(&at(&cells3, 0.4375, 0.4375)), 0.0); // [0.375, 0.5]²: under it
    let w = s.parts[wall].region;
    assert_eq!(uncover_factor(g, &[wall], &w, w.area()), 1.0);
}

/// The flux budget of a solved closed room (ρ = 0.5 Lambertian everywhere): the direct
/// flux Φ_d = Σ A·B_lum/ρ onto the leaves, the flux Σ A·B leaving the surfaces, and the
/// flux of K_h B with the links as solved (eq. 59), with their slopes G set to zero
/// (the shares β_c only) and with no split at all (each source's mean, eq. 46).
struct FluxBudget {
    direct: f64,
    leaving: f64,
    kb: f64,
    kb_shares: f64,
    kb_mean: f64,
    leaves: usize,
    links: usize,
}

/// The hierarchical solve at ε with the default options.
fn solve_at(s: &Scene, eps: f64) -> hierarchy::HierSolution {
    hierarchy::solve(
        s,
        &opts(),
        &HierOptions {
            eps,
            ..Default::default()
        },
        &Silent,
    )
    .unwrap()
}

fn flux_budget_of(s: &Scene, eps: f64) -> FluxBudget {
    budget_of(&solve_at(s, eps))
}

fn budget_of(h: &hierarchy::HierSolution) -> FluxBudget {
    use polarad::radiosity::hierarchy::HierarchicalOperator;
    use polarad::radiosity::Operator;
    let op = &h.operator;
    let area = |k: usize| op.hierarchy.elements[op.leaves[k]].area;
    let n = op.leaves.len();
    let x: Vec<f64> = h
        .leaf_radiosity
        .iter()
        .flat_map(|b| b.iter().copied())
        .collect();
    let flux_of = |o: &HierarchicalOperator| {
        let mut y = vec![0.0; x.len()];
        o.apply(&x, &mut y);
        (0..n).map(|k| area(k) * (x[4 * k] - y[4 * k])).sum::<f64>()
    };
    let variant = |keep_shares: bool| {
        let links = op
            .links
            .iter()
            .map(|l| {
                let mut l = *l;
                l.slope = [0.0; 3];
                if !keep_shares {
                    l.split = None;
                }
                l
            })
            .collect();
        HierarchicalOperator::new(op.hierarchy.clone(), links)
    };
    FluxBudget {
        direct: (0..n).map(|k| area(k) * h.rhs[4 * k]).sum::<f64>() / 0.5,
        leaving: (0..n).map(|k| area(k) * h.leaf_radiosity[k][0]).sum(),
        kb: flux_of(op),
        kb_shares: flux_of(&variant(true)),
        kb_mean: flux_of(&variant(false)),
        leaves: n,
        links: op.links.len(),
    }
}

/// In the closed paper room with ρ = 0.5 everywhere the flux leaving all
/// surfaces is ρ Φ_d/(1 − ρ) = Φ_d, Φ_d the direct flux the leaves receive (itself 1 to
/// the source terms' integration error). With each link handing its
/// receiver the source's mean (eq. 46) the solve gave 0.99350 at ε = 1e-4: a leaf whose
/// flux leaves through links at its ancestors sends its ancestors' form factors, and the
/// bright floor under the lamp lost. Eqs. 58–59 (the children's shares and the slope)
/// make each link first order in the kernel's variation across its source.
///
/// Tolerance: the remaining error of eq. 59 is estimated by the change from the
/// next-lower-order model (the shares β_c alone, slopes zero) to eq. 59, as an embedded
/// pair estimates the higher-order result by the lower-order one: per bounce the flux of
/// K_h B moves by δ, and over all bounces the flux leaving moves by δ/(1 − ρ). Measured
/// remainder / estimate: 0.17, 0.05, 0.23 at ε = 1e-3, 4e-4, 1e-4. Plus the link
/// integrals' own error, 1e-5 (the dense assembly's rules give the same six digits).
/// Before eqs. 58–59 the estimate is 0 and the test fails by 6.5e-3.
#[test]
fn the_closed_room_keeps_the_flux_balance() {
    let s = room_with_box(false);
    let f = flux_budget_of(&s, 1e-4);
    let estimate = (f.kb - f.kb_shares).abs() / (1.0 - 0.5) + 1e-5;
    println!(
        "flux leaving {:.6}, direct {:.6}, estimate {estimate:.2e}",
        f.leaving, f.direct
    );
    assert!(
        (f.leaving - f.direct).abs() <= estimate,
        "leaving {} vs direct {} (estimate {estimate:.2e})",
        f.leaving,
        f.direct
    );
}

/// The same closed room with a 0.4 × 0.4 × 0.3 box on its floor. Here the eq. 59 estimate
/// of `the_closed_room_keeps_the_flux_balance` does not cover the error: at ε = 1e-4 the
/// room leaves 0.998919 against a direct flux of 1.000260, −1.34e-3 against an estimate
/// of 1.32e-3 (before 15f999a, +1.26e-3 against 1.17e-3; 0.98966 before eqs. 58–59),
/// because the box's shadows add the visibility's refinement error, which that estimate
/// (the link model's order) does not see. That error is what the error columns estimate
/// (docs/model.md eq. 68) from the two levels of one solve (`solve_with_error`: 4ε, then
/// refined on to ε): so the test asks the room's one exactly known quantity, the balance
/// e = leaving − direct, to lie within ERR_FACTOR · |e(ε) − e(4ε)|, the error columns'
/// rule, plus the eq. 59 estimate for the order error both levels share and the link
/// integrals' 1e-5. Measured: −1.34e-3 against an estimate of 4.20e-3 (e(4ε) = −2.78e-3,
/// eq. 59's part 1.31e-3). A bias that refinement does not shrink is the same at both
/// levels and fails it; 92329a4's (+1.26e-3, growing from +0.84e-3 at 4ε) passes too
/// (estimate 1.42e-3), so the test does not tell the two visibility rules apart.
#[test]
fn the_closed_room_with_a_box_keeps_the_flux_balance() {
    let s = room_with_box(true);
    let (fine, _, coarse) = hierarchy::solve_with_error(
        &s,
        &opts(),
        &HierOptions {
            eps: 1e-4,
            ..Default::default()
        },
        &Silent,
    )
    .unwrap();
    let (f, c) = (budget_of(&fine), budget_of(&coarse));
    let (e_fine, e_coarse) = (f.leaving - f.direct, c.leaving - c.direct);
    let order = (f.kb - f.kb_shares).abs() / (1.0 - 0.5);
    let estimate = hierarchy::solve::ERR_FACTOR * (e_fine - e_coarse).abs() + order + 1e-5;
    println!(
        "boxed: flux leaving {:.6}, direct {:.6} (4ε: {:.6}, {:.6}); estimate {estimate:.2e} \
         (of which eq. 59 {order:.2e})",
        f.leaving, f.direct, c.leaving, c.direct
    );
    assert!(
        e_fine.abs() <= estimate,
        "leaving {} vs direct {} (estimate {estimate:.2e})",
        f.leaving,
        f.direct
    );
}

/// Diagnosis of the closed room's flux budget, printed: the direct flux onto the
/// leaves, the flux leaving, and the flux of one application of K_h to the solved B
/// against ρ × the flux leaving, with the links as solved (eq. 59), with the shares β_c
/// only, and with each source's mean (eq. 46). `EPS` (default 1e-4), `BOXED` set for the
/// box. With `PER_PART` set, also per source part: the flux K_h sends from a unit
/// radiosity on that part's leaves (those not wholly under a solid, which send nothing),
/// over ρ × their area (1 for an exact closed-room operator), and with `FURNITURE` set all
/// this for scenes/furniture_room.toml with every material at ρ = 0.5, Lambertian (a
/// closed room too); with `LEAVES` set, the floor's leaves one at a time. docs/hierarchical-log.md, "Where
/// the occluded scenes' agreement with Monte Carlo comes from".
#[test]
#[ignore]
fn flux_budget() {
    let eps: f64 = std::env::var("EPS")
        .map(|s| s.parse().unwrap())
        .unwrap_or(1e-4);
    let s = if std::env::var("FURNITURE").is_ok() {
        let grey: Vec<String> = ["wall", "ceiling", "floor", "wood"]
            .iter()
            .flat_map(|m| {
                [
                    format!("materials.{m}.lambert=0.5"),
                    format!("materials.{m}.fresnel_fraction=0"),
                ]
            })
            .collect();
        Scene::load(Path::new("scenes/furniture_room.toml"), &grey).unwrap()
    } else {
        room_with_box(std::env::var("BOXED").is_ok())
    };
    let h = solve_at(&s, eps);
    if std::env::var("PER_PART").is_ok() {
        per_part_flux(&s, &h);
    }
    let f = budget_of(&h);
    let want = 0.5 * f.leaving;
    println!(
        "eps {eps:e}: {} leaves {} links; direct flux {:.6}, leaving {:.6}; flux of K B / \
         (rho x leaving): eq. 59 {:.6}, shares only {:.6}, source means {:.6}",
        f.leaves,
        f.links,
        f.direct,
        f.leaving,
        f.kb / want,
        f.kb_shares / want,
        f.kb_mean / want
    );
}

/// [`flux_budget`]'s table per source part: K_h applied to a unit radiosity on the part's
/// leaves, the flux it sends over ρ = 0.5 × the part's area, and where it goes.
fn per_part_flux(s: &Scene, h: &hierarchy::HierSolution) {
    use polarad::radiosity::hierarchy::links::uncover_factor;
    use polarad::radiosity::Operator;
    let op = &h.operator;
    let n = op.leaves.len();
    let leaf = |k: usize| &op.hierarchy.elements[op.leaves[k]];
    if std::env::var("LEAVES").is_ok() {
        // Part 0 (the floor) one leaf at a time: what each sends over ρ × its area.
        let mut rows = Vec::new();
        for k0 in 0..n {
            let e = leaf(k0);
            if e.part != 0 || uncover_factor(&s.geometry, &[0], &e.region, e.area) == 0.0 {
                continue;
            }
            let mut x = vec![0.0; 4 * n];
            x[4 * k0] = 1.0;
            let mut y = vec![0.0; 4 * n];
            op.apply(&x, &mut y);
            let sent = (0..n)
                .map(|k| leaf(k).area * (x[4 * k] - y[4 * k]))
                .sum::<f64>()
                / (0.5 * e.area);
            rows.push((sent, e.region.centroid(), e.area));
        }
        let loss = |keep: &dyn Fn(f64) -> bool| -> f64 {
            rows.iter()
                .filter(|r| keep(r.0))
                .map(|r| (1.0 - r.0) * r.2)
                .sum()
        };
        println!(
            "floor: {} leaves; area-weighted loss {:.5}: leaves sending < 0.95 {:.5} ({} of them), 0.95-1 {:.5}, > 1 {:.5}",
            rows.len(),
            loss(&|_| true),
            loss(&|v| v < 0.95),
            rows.iter().filter(|r| r.0 < 0.95).count(),
            loss(&|v| (0.95..=1.0).contains(&v)),
            loss(&|v| v > 1.0)
        );
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
        for r in rows.iter().take(10) {
            println!(
                "  sends {:.4} at ({:.3}, {:.3}), area {:.5}",
                r.0, r.1.x, r.1.y, r.2
            );
        }
    }
    for src in 0..s.parts.len() {
        let mut x = vec![0.0; 4 * n];
        let mut area = 0.0;
        for k in 0..n {
            let e = leaf(k);
            // A leaf wholly under a solid sends nothing (eq. 57): left out.
            if e.part == src && uncover_factor(&s.geometry, &[src], &e.region, e.area) > 0.0 {
                x[4 * k] = 1.0;
                area += e.area;
            }
        }
        let mut y = vec![0.0; 4 * n];
        op.apply(&x, &mut y);
        let mut to = vec![0.0; s.parts.len()];
        for k in 0..n {
            to[leaf(k).part] += leaf(k).area * (x[4 * k] - y[4 * k]) / (0.5 * area);
        }
        let main: Vec<String> = (0..s.parts.len())
            .filter(|&p| to[p] > 1e-3)
            .map(|p| format!("{p}: {:.4}", to[p]))
            .collect();
        println!(
            "part {src:2} {:<12} area {area:.4}: sent / (rho A) {:.6}; to {}",
            s.surfaces[s.parts[src].surface].name,
            to.iter().sum::<f64>(),
            main.join(", ")
        );
    }
}

/// The slow block-row path (`block_row_times`, gauss-seidel's) reads split links as
/// `apply` does (eq. 59: the children's shares and the moment within them): on the paper
/// room at a = 0.6 (full 4×4 blocks), ε = 1e-3, for a pseudo-random x, every leaf's row
/// agrees with `apply` to 1e-12 of the largest entry (the two sum the same terms in a
/// different order: some hundred terms of rounding 1e-16 each).
#[test]
fn block_rows_read_split_links_as_apply_does() {
    use polarad::radiosity::Operator;
    let s = paper(&["materials.wall.fresnel_fraction=0.6"]);
    let h = hierarchy::solve(
        &s,
        &opts(),
        &HierOptions {
            eps: 1e-3,
            ..Default::default()
        },
        &Silent,
    )
    .unwrap();
    let op = &h.operator;
    let split = op.links.iter().filter(|l| l.split.is_some()).count();
    let sloped = op.links.iter().filter(|l| l.slope != [0.0; 3]).count();
    println!(
        "{} links, {split} split, {sloped} with a slope",
        op.links.len()
    );
    assert!(sloped > 0 && split >= sloped);
    let n = op.nrows();
    let x: Vec<f64> = (0..n)
        .map(|i| ((i * 7919) % 1000) as f64 / 1000.0 - 0.3)
        .collect();
    let mut y = vec![0.0; n];
    op.apply(&x, &mut y);
    let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for i in 0..op.leaves.len() {
        let r = op.block_row_times(i, &x);
        for c in 0..4 {
            let d = (r[c] - y[4 * i + c]).abs();
            assert!(d <= 1e-12 * scale, "leaf {i} component {c}: {d:e}");
        }
    }
}

/// Faint links (links.rs `FAINT`): a link the oracle estimates below FAINT of its
/// threshold is integrated by one Gauss rule per end. The documented claim is that its
/// error stays below FAINT·ε·Φ of transferred flux. Every faint link of a clustered solve
/// is integrated again by the link rules, and its flux error A_r·|ΔK₀₀|·B_s,I (B_s the
/// solved radiosity) must stay within that budget. The fraction is raised so that these
/// small scenes have faint links (at FAINT = 1e-5 their parts are too far apart or too
/// bright); the claim is the same for any fraction. The budget is not met by construction
/// (the oracle estimates ρF at 25 point pairs), so the test can fail: on the furniture
/// room, the pairs whose 25 estimates are all 0, if made faint, err by up to 7·10⁴ times
/// their budget.
#[test]
fn faint_links_err_by_less_than_their_budget() {
    use polarad::radiosity::hierarchy::links::{split_block, Context, FAINT};
    let check = |path: &str, faint: f64, at_least: usize| {
        let s = Scene::load(Path::new(path), &[]).unwrap();
        let eps = 1e-4;
        let h = HierOptions {
            eps,
            clusters: hierarchy::ClusterMode::On,
            faint,
            ..Default::default()
        };
        assert!(FAINT < h.faint);
        let sol = hierarchy::solve(&s, &opts(), &h, &Silent).unwrap();
        let op = &sol.operator;
        let hier = &op.hierarchy;
        let b = hier.pull(&op.leaves, &sol.leaf_radiosity);
        let ctx = Context::new(&s, opts().polarization, &h.link_accuracy, h.importance).clustered();
        let budget = h.faint * eps * s.total_flux();
        let (mut n, mut worst) = (0, 0.0f64);
        for l in op.links.iter().filter(|l| l.faint) {
            let full = split_block(&ctx, hier, l.recv, l.src, l.visibility, false).block;
            let err = hier.elements[l.recv].area
                * (full.intensity() - l.block.intensity()).abs()
                * b[l.src][0].abs();
            worst = worst.max(err / budget);
            n += 1;
        }
        assert!(n >= at_least, "{path}: {n} faint links");
        assert!(
            worst <= 1.0,
            "{path}: a faint link errs by {worst} of its budget"
        );
    };
    // Measured: 156 faint links, the worst at 0.072 of its budget.
    check("tests/fixtures/boulder80_room.toml", 1e-2, 100);
    // Measured: 6 faint links, the worst at 0.0015.
    check("scenes/furniture_room.toml", 1e-3, 1);
}

/// A glowing wall (exitance 1, nothing reflects) on the plane y = 2, x ∈ [0, 2],
/// z ∈ [0, 1.5], behind a black block [0, 2] × [1.2, 1.3] × [0, 0.6] as wide as the
/// wall (tests/fixtures/glowing_wall.toml). A detector at (1, y₀, z₀) sees the wall above
/// a horizontal line z_min, where its rays graze the block's top edge (the front edge
/// y = 1.2 for z₀ < 0.6, the back edge y = 1.3 above), so the exact irradiance is the
/// point-to-rectangle form factor of x ∈ [0, 2], z ∈ [z_min, 1.5]; 0 at the two floor
/// points whose line lies above the wall's top. Every detector's light comes from the
/// emitting wall past the block, gathered with no reflected radiosity at all: the
/// gather's penumbra (eq. 69) is the only approximation, and the error columns must see it.
///
/// Tolerance: |E − exact| ≤ I_err + 1e-5·exact, 1e-5 for the Gauss rules of the cells
/// that see the wall whole (the dense rules aim for ~1e-5; the dense solve of this scene
/// is within 2.6e-4 of exact, at the floor point y₀ = 0.4, from its shadow-edge cells);
/// I_err > 0 wherever some of the wall is in view, and at most 2% of E there, so the
/// columns say something (measured: E within 0.10% of exact, I_err 0.09–0.64% of E).
/// Fails before eq. 69: the gather read the whole wall as one element with its shadow
/// edge resolved to 1/16 of the wall: E at y₀ = 0.1 was 1.1% high, at y₀ = 0.4 6.6% low
/// (0.017490 against 0.018724), and I_err was 0 at every detector (nothing was refined
/// between ε and 4ε).
#[test]
fn an_emitting_wall_behind_a_block_is_gathered_within_its_error_columns() {
    let s = Scene::load(Path::new("tests/fixtures/glowing_wall.toml"), &[]).unwrap();
    let o = Options {
        solver: SolverKind::Jacobi,
        ..Default::default()
    };
    let (fine, err, _) =
        hierarchy::solve_with_error(&s, &o, &HierOptions::default(), &Silent).unwrap();
    let mut lit = 0;
    for (k, d) in s.detectors.iter().enumerate() {
        let exact = common::glowing_wall_exact(d.position, d.normal);
        let (e, ie) = (fine.detectors[k][0], err[k][0]);
        println!(
            "detector {k} at {:?}: hierarchical {e:.6} exact {exact:.6} ({:+.2e}) I_err {ie:.2e}",
            d.position,
            (e - exact) / exact.max(1e-300)
        );
        assert!(
            (e - exact).abs() <= ie + 1e-5 * exact,
            "detector {k}: {e} vs exact {exact}, I_err {ie:e}"
        );
        if exact > 0.0 {
            lit += 1;
            assert!(ie > 0.0, "detector {k}: I_err is 0 at E = {e}");
            assert!(ie <= 2e-2 * exact, "detector {k}: I_err {ie:e} at E = {e}");
        }
    }
    assert_eq!(lit, 6);
}

/// A depth cap that stops the refinement leaves the two levels of eq. 68 with the same
/// links, so E(ε) − E(4ε) cannot see their error (a unit box with a polarized lamp read
/// 1.2% low with I_err = 0 at max_depth 0, 1.6% low with I_err = 2e-18 at 1, against
/// Monte Carlo). The links the oracle would still refine are now counted and reported
/// (`HierStats::capped_links`, a warning, summary.json); on the paper room at 4
/// divisions every link is capped at depths 0 and 1, and none at the default depth.
#[test]
fn links_capped_by_the_largest_depth_are_counted_and_reported() {
    let s = paper(&["mesh.divisions=4", "materials.wall.fresnel_fraction=0.3"]);
    for max_depth in [0, 1] {
        let h = HierOptions {
            max_depth,
            min_depth: 0,
            ..HierOptions::default()
        };
        let sol = hierarchy::solve(&s, &opts(), &h, &Silent).unwrap();
        println!(
            "max_depth {max_depth}: {} of {} links capped",
            sol.stats.capped_links, sol.stats.links
        );
        assert!(sol.stats.capped_links > 0, "max_depth {max_depth}");
        let w = sol.stats.depth_warning(max_depth).expect("a warning");
        assert!(
            w.contains("largest depth") && w.contains("capped_links"),
            "{w}"
        );
    }
    let sol = hierarchy::solve(&s, &opts(), &HierOptions::default(), &Silent).unwrap();
    assert_eq!(sol.stats.capped_links, 0);
    assert!(sol
        .stats
        .depth_warning(HierOptions::default().max_depth)
        .is_none());
}
