//! Clusters (src/radiosity/hierarchy/clusters.rs, docs/model.md §11): the tree's
//! invariants, the two forms of the clustered operator agreeing, determinism, and the
//! clustered solve against the unclustered one.

use polarad::optics::stokes::Stokes;
use polarad::progress::Silent;
use polarad::radiosity::hierarchy::clusters::{ClusterTree, Clustering, Node};
use polarad::radiosity::hierarchy::operator::HierarchicalOperator;
use polarad::radiosity::hierarchy::{self, ClusterMode, HierOptions, Hierarchy};
use polarad::radiosity::solvers::SolverKind;
use polarad::radiosity::{Operator, Options};
use polarad::scene::Scene;
use std::path::Path;
use std::sync::OnceLock;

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

/// The factor table (clusters.rs `FactorTable`) holds the terms the application would
/// compute, in its order: the operator applied from the table gives the same vector to
/// the bit as the operator that computes the factors (the solution's own, whose table was
/// dropped after the solve), and the table fits the bound the memory check uses.
#[test]
fn the_factor_table_applies_the_links_to_the_bit() {
    let s = boulder();
    let sol = hierarchy::solve(&s, &opts(), &clustered(1e-3), &Silent).unwrap();
    let op = &sol.operator;
    let c = op.clustering.as_ref().expect("clustered");
    assert_eq!(c.table_bytes_used(), 0, "the solution keeps no table");
    let tabled = Clustering::new(c.tree.clone(), c.links.clone(), &op.hierarchy, u64::MAX);
    let used = tabled.table_bytes_used();
    assert!(
        used > 0 && used <= tabled.table_bytes(),
        "{used} > {}",
        tabled.table_bytes()
    );
    // No budget, no table.
    let untabled = Clustering::new(c.tree.clone(), c.links.clone(), &op.hierarchy, 0);
    assert_eq!(untabled.table_bytes_used(), 0);
    let with =
        HierarchicalOperator::with_clusters(op.hierarchy.clone(), op.links.clone(), Some(tabled));
    let n = op.nrows();
    let x: Vec<f64> = (0..n)
        .map(|i| 1.0 + ((i * 7919) % 101) as f64 / 101.0)
        .collect();
    let (mut y0, mut y1) = (vec![0.0; n], vec![0.0; n]);
    op.apply(&x, &mut y0);
    with.apply(&x, &mut y1);
    assert!(y0 == y1, "the table changes the application");
    // The cluster links do carry something here (the comparison is not of zeros).
    let without_clusters =
        HierarchicalOperator::with_clusters(op.hierarchy.clone(), op.links.clone(), None);
    let mut y2 = vec![0.0; n];
    without_clusters.apply(&x, &mut y2);
    assert!(y2 != y0);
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

/// Clustered against continuous Monte Carlo (docs/model.md §11 lists what clusters
/// lose). Measured on this room (back to back, 10⁶ walks, seed 1): clustered at ε = 1e-4
/// −0.19% on the floor line's mean (0.93% at most) and −0.18% on the floor grid's (0.74%);
/// the unclustered solve at the same ε +0.50% (1.9%) and +0.04% (2.0%), at ε = 1e-3 up to
/// 8% high in the boulder's shadow (docs/hierarchical-log.md, "Clusters"). With 2·10⁵ walks (relative se about 0.1–0.5%)
/// the bound is |E_h − E_mc| ≤ I_err + 3 se + 0.5% of E at ≥ 90% of the detectors (0.5%:
/// the clustered solve's largest measured deviation is 0.93%, half of it inside the error
/// columns), and the floor grid's mean within 0.5%.
#[test]
fn clustered_solve_agrees_with_monte_carlo() {
    use polarad::mc::{self, McOptions};
    let s = boulder();
    let (sol, err, _) =
        hierarchy::solve_with_error(&s, &opts(), &clustered(1e-4), &Silent).unwrap();
    assert!(
        sol.stats.cluster_links > 100,
        "{} cluster links",
        sol.stats.cluster_links
    );
    let r = mc::run(
        &s,
        &McOptions {
            walks: 200_000,
            seed: 7,
            ..Default::default()
        },
    )
    .unwrap();
    let (mut covered, mut sum, mut count) = (0, 0.0, 0);
    for (d, det) in s.detectors.iter().enumerate() {
        let (a, m, se) = (sol.detectors[d][0], r.irradiance[d][0], r.std_error[d][0]);
        if (a - m).abs() <= err[d][0] + 3.0 * se + 0.005 * m.abs() {
            covered += 1;
        }
        if s.detector_sets[det.set].name == "floor_grid" {
            sum += a / m - 1.0;
            count += 1;
        }
    }
    let n = s.detectors.len();
    assert!(10 * covered >= 9 * n, "{covered} of {n} detectors covered");
    assert!(count > 0);
    assert!(
        (sum / count as f64).abs() <= 0.005,
        "floor grid mean {}",
        sum / count as f64
    );
}

/// Monte Carlo on the boulder room, shared by the tests against it (2·10⁵ walks, seed 7).
fn boulder_mc() -> &'static polarad::mc::McResult {
    static MC: OnceLock<polarad::mc::McResult> = OnceLock::new();
    MC.get_or_init(|| {
        polarad::mc::run(
            &boulder(),
            &polarad::mc::McOptions {
                walks: 200_000,
                seed: 7,
                ..Default::default()
            },
        )
        .unwrap()
    })
}

/// Per detector, how far |E_h − E_mc| exceeds I_err + 3 se, relative to E_mc.
fn excess(s: &Scene, e: &[Stokes], err: &[Stokes], mc: &polarad::mc::McResult) -> Vec<f64> {
    (0..s.detectors.len())
        .map(|d| {
            let (a, m, se) = (e[d][0], mc.irradiance[d][0], mc.std_error[d][0]);
            ((a - m).abs() - err[d][0] - 3.0 * se) / m.abs()
        })
        .collect()
}

/// The detector test of docs/model.md eq. 64, unclustered at ε = 1e-3. Without it the
/// boulder's lowest triangles take the floor's mean radiosity from coarse floor elements
/// (each link's whole transfer is below ε·Φ) and the floor in the boulder's shadow comes
/// out 6–8% above Monte Carlo, 3.5% beyond I_err + 3 se (10⁶ walks, back to back; the ε and
/// 4ε solves link those triangles alike). With c = 4 the floor line was within 1.05% of
/// Monte Carlo and 45 of 46 detectors within I_err + 3 se. Asserted: with the default c
/// the clustered test's bound (I_err + 3 se + 0.5% at ≥ 90% of the detectors), and with
/// c = 0 some detector more than 1.5% beyond I_err + 3 se (so this room shows the failure
/// the factor mends).
#[test]
fn the_detector_test_refines_what_the_shadow_sees() {
    let s = boulder();
    let mc = boulder_mc();
    let run = |importance: f64| {
        let h = HierOptions {
            eps: 1e-3,
            clusters: ClusterMode::Off,
            importance,
            ..Default::default()
        };
        let (sol, err, _) = hierarchy::solve_with_error(&s, &opts(), &h, &Silent).unwrap();
        excess(&s, &sol.detectors, &err, mc)
    };
    let with = run(HierOptions::default().importance);
    let n = s.detectors.len();
    let covered = with.iter().filter(|&&x| x <= 0.005).count();
    assert!(10 * covered >= 9 * n, "{covered} of {n} detectors covered");
    let without = run(0.0);
    let worst = without.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    assert!(
        worst > 0.015,
        "without the detector test: worst excess {worst}"
    );
}
