//! The tabulated Fresnel entries (docs/model.md eq. 56) against the exact formula
//! (eq. 14): within 1e-9 everywhere on (0, 1], for dielectrics, conductors and extreme
//! indices, and the check can fail (a coarse table is caught).

use polarad::optics::fresnel::{self, FresnelTable};
use polarad::optics::material::Material;

/// The indices tested: glass and water, a dielectric barely above 1, n = 1e3 (its
/// Brewster zero at cos θi ≈ 1e-3), metals (aluminium-like n = 0.2 k = 3.5, silver-like,
/// a lossy dielectric), n < 1 with k = 0 (a branch point of cos θt at c = sqrt(1 − n²)
/// inside (0, 1): the pieces there fall back to the exact formula) and the limits the
/// scene parser allows (1e-6, 1e6).
const INDICES: [(f64, f64); 12] = [
    (1.5, 0.0),
    (1.33, 0.0),
    (1.01, 0.0),
    (1e3, 0.0),
    (0.2, 3.5),
    (0.05, 4.0),
    (2.5, 0.5),
    (1.5, 1e-3),
    (0.5, 0.0),
    (0.9, 1e-4),
    (1e-6, 0.0),
    (1e6, 1e6),
];

/// Sample points of (0, 1]: a uniform grid that does not line up with the table's
/// dyadic breakpoints, a geometric grid down to 1e-15 (grazing incidence), a fine grid
/// about the Brewster cosine 1/sqrt(1 + n²) and about the branch point sqrt(1 − n²),
/// and the breakpoints k·2^-14 themselves with their neighbours.
fn samples(n: f64) -> Vec<f64> {
    let mut c: Vec<f64> = (1..=200_000)
        .map(|i| i as f64 / 200_000.0 - 1.3e-7)
        .collect();
    c.extend((0..=1500).map(|i| 10f64.powf(-15.0 * i as f64 / 1500.0)));
    for centre in [1.0 / (1.0 + n * n).sqrt(), (1.0 - n * n).max(0.0).sqrt()] {
        c.extend((-2000..=2000).map(|i| centre * (1.0 + i as f64 * 1e-4)));
    }
    for i in 0..=16384 {
        let b = i as f64 / 16384.0;
        c.extend([b, b * (1.0 - f64::EPSILON), b * (1.0 + f64::EPSILON)]);
    }
    c.retain(|&x| x > 0.0 && x <= 1.0);
    c
}

/// The larger of two errors, NaN if either is (f64::max would drop a NaN).
fn worse(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// max over the samples and the four entries of |table − exact| (NaN if any is NaN), and
/// where it is largest.
fn max_error(t: &FresnelTable, n: f64, k: f64) -> (f64, f64) {
    let mut worst = (0.0, 0.0);
    for c in samples(n) {
        let (x, y) = (t.entries(c), fresnel::entries(c, n, k));
        let e = [
            x.a - y.a,
            x.b - y.b,
            x.c - y.c,
            x.s - y.s,
            t.reflectance(c) - y.a,
        ]
        .iter()
        .fold(0.0f64, |m, d| worse(m, d.abs()));
        if e.is_nan() || e > worst.0 {
            worst = (e, c);
            if e.is_nan() {
                break;
            }
        }
    }
    worst
}

/// The table promises 1e-9 (eq. 56): each piece is accepted at 1e-10 on 33 check points,
/// and between them the error of a degree-7 interpolant that met 1e-10 at a spacing of
/// width/32 is of the same order (it is a smooth function of the same degree); the
/// rounding of the evaluation is ~1e-15.
#[test]
fn table_matches_the_exact_entries_to_1e_9() {
    for (n, k) in INDICES {
        let t = FresnelTable::new(n, k);
        let (e, c) = max_error(&t, n, k);
        let (pieces, exact) = t.pieces();
        println!(
            "n = {n:e}, k = {k:e}: {pieces} pieces ({exact} exact), {} bytes, max error {e:.2e} at cos {c:e}",
            t.bytes()
        );
        assert!(e < 1e-9, "n = {n}, k = {k}: error {e:e} at cos θi = {c}");
        assert!(t.bytes() < 100_000, "n = {n}, k = {k}: {} bytes", t.bytes());
    }
}

/// The common materials need no exact fallback: the table is what is evaluated.
#[test]
fn common_materials_are_wholly_tabulated() {
    for (n, k) in [
        (1.5, 0.0),
        (1.33, 0.0),
        (1e3, 0.0),
        (0.2, 3.5),
        (0.05, 4.0),
        (2.5, 0.5),
    ] {
        let (pieces, exact) = FresnelTable::new(n, k).pieces();
        assert_eq!(
            exact, 0,
            "n = {n}, k = {k}: {exact} of {pieces} pieces exact"
        );
        assert!(pieces <= 200, "n = {n}, k = {k}: {pieces} pieces");
    }
}

/// The same samples catch a coarse table (accepted at 1e-4 per piece): so the test
/// above can fail.
#[test]
fn a_coarse_table_is_caught() {
    for (n, k) in [(1.5, 0.0), (1e3, 0.0), (0.2, 3.5)] {
        let t = FresnelTable::with(n, k, 1e-4, 12);
        let (e, _) = max_error(&t, n, k);
        assert!(e > 1e-9, "n = {n}, k = {k}: coarse table error only {e:e}");
    }
}

/// The material uses its table, within 1e-9 of eq. 16 formed from the exact entries, and
/// the exact formula once its index no longer matches the table's.
#[test]
fn material_reflection_uses_the_table() {
    let mut m = Material::new("m", 0.3, 0.6, 0.2, 3.5);
    for i in 0..=1000 {
        let c = i as f64 / 1000.0;
        let want = fresnel::mueller(c, 0.2, 3.5) * 0.6;
        let mut got = m.reflection_matrix(c);
        got[(0, 0)] -= 0.4 * 0.3;
        assert!((got - want).abs().max() < 1e-9, "cos {c}");
        let s = m.reflectance_scalar(c) - 0.4 * 0.3;
        assert!((s - want[(0, 0)]).abs() < 1e-9, "cos {c}");
    }
    let _ = m.fresnel_table();
    m.ior_n = 1.5;
    m.ior_k = 0.0;
    let exact = |c: f64| {
        let (w_f, w_l) = m.mix_weights();
        let mut e = fresnel::mueller(c, 1.5, 0.0) * w_f;
        e[(0, 0)] += w_l;
        e
    };
    // Bit for bit: the same operations on the same exact entries.
    for c in [0.01, 0.3, 0.9] {
        assert_eq!(m.reflection_matrix(c), exact(c));
    }
    // Grazing incidence and NaN as the exact formula.
    assert_eq!(m.reflection_matrix(0.0), exact(0.0));
    let t = FresnelTable::new(0.2, 3.5);
    for c in [0.0, -0.5, f64::NAN] {
        let (x, y) = (t.entries(c), fresnel::entries(c, 0.2, 3.5));
        assert_eq!([x.a, x.b, x.c, x.s], [y.a, y.b, y.c, y.s], "cos {c}");
    }
    // Above 1: normal incidence, as the exact formula clamps.
    let (x, y) = (t.entries(1.5), fresnel::entries(1.0, 0.2, 3.5));
    assert!((x.a - y.a).abs().max((x.c - y.c).abs()) < 1e-9);
}

/// The written-out ρ(θi)·R(φ) of `transport::reflection_block` is the product it replaces,
/// R(φ) right-multiplied into the material matrix, entry for entry (the same products,
/// without the zero ones: equal to rounding, 1e-15).
#[test]
fn reflection_block_is_the_rotated_material_matrix() {
    use glam::DVec3;
    use polarad::optics::Polarization;
    use polarad::transport::{link, reflection_block, Direction, SurfacePoint};
    let recv = SurfacePoint {
        position: DVec3::new(0.3, 0.6, 0.0),
        normal: DVec3::Z,
        tangent: DVec3::X,
        on: &[],
    };
    let mut tested = 0;
    for m in [
        Material::new("glass", 0.5, 0.6, 1.5, 0.0),
        Material::new("metal", 0.1, 1.0, 0.2, 3.5),
        Material::new("lambert", 0.7, 0.0, 1.5, 0.0),
    ] {
        for i in 0..100 {
            let t = i as f64 / 100.0;
            let src = SurfacePoint {
                position: DVec3::new(0.0, t, 0.05 + 0.9 * (1.0 - t)),
                normal: DVec3::new(1.0, 0.1 * t, 0.0).normalize(),
                tangent: DVec3::Y,
                on: &[],
            };
            let Some(l) = link(&recv, &src) else { continue };
            let want = l
                .rotation
                .right_multiply(&m.reflection_matrix(l.cos_incidence));
            for dir in [Direction::Forward, Direction::Adjoint] {
                let got = reflection_block(&m, Polarization::Polarized, dir, &l);
                let want = if dir == Direction::Forward {
                    want
                } else {
                    want.transpose()
                };
                assert!((got - want).abs().max() <= 1e-15, "{} at t = {t}", m.name);
            }
            // A polarizing material mixes Q and U, so the comparison can fail.
            if m.fresnel_fraction > 0.0 && l.rotation.sin2.abs() > 0.1 {
                assert!(want[(1, 2)].abs() > 1e-4);
            }
            tested += 1;
        }
    }
    assert!(tested > 200);
}
