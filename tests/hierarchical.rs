//! Hierarchical radiosity (src/radiosity/hierarchy/): agreement with the dense solve,
//! push–pull conservation, deterministic links, error columns.

use polarad::optics::stokes::Stokes;
use polarad::progress::Silent;
use polarad::radiosity::hierarchy::{self, HierOptions, Hierarchy};
use polarad::radiosity::solvers::SolverKind;
use polarad::radiosity::{self, Options};
use polarad::scene::Scene;
use std::path::Path;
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
    let t = Instant::now();
    let h = hierarchy::solve(
        &s,
        &opts(),
        &HierOptions {
            eps,
            ..Default::default()
        },
        &Silent,
    )
    .unwrap();
    println!("hier {:.2}s {:?}", t.elapsed().as_secs_f64(), h.stats);
    if std::env::var("DENSE").is_ok() {
        let t = Instant::now();
        let d = radiosity::solve(&s, &Options::default()).unwrap();
        println!(
            "dense {} patches {:.2}s",
            s.patches.len(),
            t.elapsed().as_secs_f64()
        );
        for (k, (x, y)) in h.detectors.iter().zip(&d.detectors).enumerate().take(11) {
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
        for (k, x) in h.detectors.iter().enumerate().take(11) {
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
