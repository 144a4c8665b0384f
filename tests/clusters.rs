//! Clusters (src/radiosity/hierarchy/clusters.rs, docs/model.md §11): the tree's
//! invariants, the two forms of the clustered operator agreeing, determinism, and the
//! clustered solve against the unclustered one.

use polarad::progress::Silent;
use polarad::radiosity::hierarchy::clusters::{ClusterTree, Node};
use polarad::radiosity::hierarchy::{self, ClusterMode, HierOptions, Hierarchy};
use polarad::radiosity::solvers::SolverKind;
use polarad::radiosity::{Operator, Options};
use polarad::scene::Scene;
use std::path::Path;

fn boulder() -> Scene {
    Scene::load(Path::new("tests/fixtures/boulder80_room.toml"), &[]).unwrap()
}

fn opts() -> Options {
    Options {
        solver: SolverKind::Jacobi,
        tol: 1e-9,
        ..Default::default()
    }
}

fn clustered(eps: f64) -> HierOptions {
    HierOptions {
        eps,
        clusters: ClusterMode::On,
        ..Default::default()
    }
}

/// Every part is in exactly one leaf position, members are contiguous, children follow
/// their parent, and a cluster's parts are the union of its children's.
#[test]
fn the_cluster_tree_partitions_the_parts() {
    let s = boulder();
    let h = Hierarchy::new(&s, 7);
    let t = ClusterTree::build(&s, &h);
    let n = s.parts.len();
    let mut order = t.order.clone();
    order.sort();
    assert_eq!(order, (0..n).collect::<Vec<_>>());
    assert_eq!(t.clusters[0].start, 0);
    assert_eq!(t.clusters[0].end, n);
    for (c, cl) in t.clusters.iter().enumerate() {
        let mut covered = Vec::new();
        for &child in &cl.children {
            match child {
                Node::Cluster(k) => {
                    assert!(k > c, "child {k} stored before its parent {c}");
                    assert_eq!(t.clusters[k].parent, Some(c));
                    covered.extend_from_slice(t.members(k));
                }
                Node::Element(e) => {
                    let p = h.elements[e].part;
                    assert_eq!(t.parent_of_part[p], Some(c));
                    covered.push(p);
                }
            }
        }
        covered.sort();
        let mut members = t.members(c).to_vec();
        members.sort();
        assert_eq!(covered, members, "cluster {c}");
        let area: f64 = members.iter().map(|&p| s.parts[p].region.area()).sum();
        assert!((area - cl.area).abs() <= 1e-12 * area);
        // The bounding sphere holds every member's vertices.
        for &p in t.members(c) {
            let (lo, hi) = s.parts[p].region.bounds();
            for q in [lo, hi] {
                assert!(q.distance(cl.center) <= cl.radius * (1.0 + 1e-12));
            }
        }
    }
}

/// The clustered operator's apply (cluster moments pushed down the tree) and its
/// Gauss–Seidel rows (each leaf's ancestors' links evaluated on the fly) are two
/// implementations of eqs. 60–63: they agree to rounding on a random vector.
#[test]
fn clustered_rows_match_the_clustered_apply() {
    let s = boulder();
    let sol = hierarchy::solve(&s, &opts(), &clustered(1e-3), &Silent).unwrap();
    let op = &sol.operator;
    let c = op.clustering.as_ref().expect("clustered");
    assert!(c.links.len() > 100, "{} cluster links", c.links.len());
    let n = op.nrows();
    let mut state = 12345u64;
    let x: Vec<f64> = (0..n)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect();
    let mut y = vec![0.0; n];
    op.apply(&x, &mut y);
    let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for i in (0..op.npatches()).step_by(7) {
        let r = op.block_row_times(i, &x);
        for k in 0..4 {
            // Sums of the same terms in another order: rounding only.
            assert!(
                (r[k] - y[4 * i + k]).abs() <= 1e-10 * scale,
                "leaf {i} component {k}: row {} apply {}",
                r[k],
                y[4 * i + k]
            );
        }
    }
}

/// Cluster links are made in parallel and collected in order: the same links and
/// detector values for 1 and 2 threads.
#[test]
fn same_cluster_links_for_one_and_two_threads() {
    let s = boulder();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| hierarchy::solve(&s, &opts(), &clustered(1e-3), &Silent).unwrap())
    };
    let (a, b) = (run(1), run(2));
    let (ca, cb) = (
        a.operator.clustering.as_ref().unwrap(),
        b.operator.clustering.as_ref().unwrap(),
    );
    assert!(!ca.links.is_empty());
    assert!(ca.links == cb.links, "cluster links differ");
    assert!(a.operator.links == b.operator.links, "element links differ");
    assert_eq!(a.detectors, b.detectors);
}

/// Clustered against unclustered at the same ε (docs/model.md §11 lists what clusters
/// lose). Measured on this room at ε = 1e-3: clustered − unclustered −0.22% on the floor
/// grid's mean (1.6% at most) and −0.46% on the floor line's (1.4% at most, in the
/// boulder's shadow, where against 10⁶ Monte Carlo walks the unclustered solve is up to
/// 8% and the clustered one up to 7% high: README). The bound: each detector within the two solves'
/// error columns plus 3% of its value, and the floor grid's mean within 1%.
#[test]
fn clustered_solve_is_close_to_the_unclustered_one() {
    let s = boulder();
    let on = hierarchy::solve_with_error(&s, &opts(), &clustered(1e-3), &Silent).unwrap();
    let off = hierarchy::solve_with_error(
        &s,
        &opts(),
        &HierOptions {
            clusters: ClusterMode::Off,
            ..clustered(1e-3)
        },
        &Silent,
    )
    .unwrap();
    let (mut sum, mut count) = (0.0, 0);
    for (d, det) in s.detectors.iter().enumerate() {
        let (a, b) = (on.0.detectors[d][0], off.0.detectors[d][0]);
        let bound = on.1[d][0] + off.1[d][0] + 0.03 * b.abs();
        let set = &s.detector_sets[det.set].name;
        assert!((a - b).abs() <= bound, "detector {d} ({set}): {a} vs {b}");
        if set == "floor_grid" {
            sum += a / b - 1.0;
            count += 1;
        }
    }
    assert!(count > 0);
    assert!(
        (sum / count as f64).abs() <= 0.01,
        "floor grid mean {}",
        sum / count as f64
    );
}
