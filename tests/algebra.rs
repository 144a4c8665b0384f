//! Polarization algebra against ORACLES.md (Mitsuba 3.9's `mueller.specular_reflection`)
//! and the laws of docs/model.md §2–4 (eqs. 3–17).

use approx::assert_relative_eq;
use glam::DVec3;
use polarad::optics::frames::{meridian_s, rotation_between};
use polarad::optics::fresnel;
use polarad::optics::material::Material;
use polarad::optics::stokes::{degree_of_polarization, Mueller, Rotator, Stokes};
use proptest::prelude::*;

/// ORACLES.md "Fresnel Mueller matrices (Mitsuba 3.9)": (n, k, cos θi, A, B, C, S).
const ORACLE: [(f64, f64, f64, f64, f64, f64, f64); 8] = [
    (1.5, 0.0, 1.0, 0.040000, 0.0, -0.040000, 0.0),
    (1.5, 0.0, 0.8, 0.043895, 0.025955, -0.035399, 0.0),
    (1.5, 0.0, 0.5, 0.089187, 0.087385, 0.017837, 0.0),
    (1.5, 0.0, 0.554700, 0.073964, 0.073964, 0.0, 0.0),
    (1.5, 0.0, 0.1, 0.571592, 0.127973, 0.557082, 0.0),
    (0.2, 3.0, 1.0, 0.923372, 0.0, -0.923372, 0.0),
    (0.2, 3.0, 0.8, 0.922403, 0.016962, -0.883487, 0.264557),
    (0.2, 3.0, 0.5, 0.918411, 0.044002, -0.574976, 0.714804),
];

#[test]
fn oracle_mueller_table() {
    for &(n, k, c, a, b, cc, s) in &ORACLE {
        let m = fresnel::mueller(c, n, k);
        let want = Mueller::new(
            a, b, 0.0, 0.0, b, a, 0.0, 0.0, 0.0, 0.0, cc, -s, 0.0, 0.0, s, cc,
        );
        // The oracle is printed to 6 decimals: 1e-6 is its rounding (5e-7) plus margin.
        for i in 0..4 {
            for j in 0..4 {
                assert!(
                    (m[(i, j)] - want[(i, j)]).abs() <= 1e-6,
                    "η = {n}+{k}i, cos = {c}: m{i}{j} = {} vs {}",
                    m[(i, j)],
                    want[(i, j)]
                );
            }
        }
    }
}

#[test]
fn unpolarized_input_gives_scalar_reflectance() {
    for &c in &[1.0, 0.9, 0.6, 0.3, 0.05] {
        for &(n, k) in &[(1.5, 0.0), (0.2, 3.0), (2.4, 0.1)] {
            let (rs, rp) = fresnel::amplitudes(c, n, k);
            let r = 0.5 * (rs.norm_sqr() + rp.norm_sqr());
            let out = fresnel::mueller(c, n, k) * Stokes::new(1.0, 0.0, 0.0, 0.0);
            assert_relative_eq!(out[0], r, max_relative = 1e-14);
            assert_relative_eq!(fresnel::reflectance(c, n, k), r, max_relative = 1e-14);
        }
    }
}

#[test]
fn brewster_angle_gives_s_polarized_output() {
    // tan θB = n: cos θB = 1/sqrt(1 + n²).
    let n: f64 = 1.5;
    let c = 1.0 / (1.0 + n * n).sqrt();
    let out = fresnel::mueller(c, n, 0.0) * Stokes::new(1.0, 0.0, 0.0, 0.0);
    // Fully polarized along s (Q = +I in the frame x = s), Rp = 0.
    assert_relative_eq!(out[1], out[0], max_relative = 1e-12);
    assert_relative_eq!(degree_of_polarization(&out), 1.0, max_relative = 1e-12);
}

#[test]
fn grazing_incidence_gives_identity() {
    assert_relative_eq!(
        fresnel::mueller(0.0, 1.5, 0.0),
        Mueller::identity(),
        epsilon = 1e-15
    );
    assert_relative_eq!(
        fresnel::mueller(0.0, 0.2, 3.0),
        Mueller::identity(),
        epsilon = 1e-15
    );
    // and continuously so: at cos = 1e-7 the matrix is within ~1e-6 of the identity.
    assert_relative_eq!(
        fresnel::mueller(1e-7, 1.5, 0.0),
        Mueller::identity(),
        epsilon = 1e-5
    );
}

#[test]
fn normal_incidence_and_fallback_rotation() {
    for &(n, k) in &[(1.5, 0.0), (0.2, 3.0)] {
        let m = fresnel::mueller(1.0, n, k);
        let r = m[(0, 0)];
        let want = Mueller::from_diagonal(&nalgebra::Vector4::new(r, r, -r, -r));
        assert_relative_eq!(m, want, epsilon = 1e-15);
        // Turning the shared fallback tangent by ψ about N turns the incidence frame by
        // −ψ about d_in = −N and the exit frame by +ψ about d_out = N, so the matrix in
        // the new frames is R(ψ)·M·R(ψ); with M = R·diag(1,1,−1,−1) that is M again.
        for &psi in &[0.3, 1.1, 2.5] {
            let rot = Rotator::from_angle(psi).matrix();
            assert_relative_eq!(rot * m * rot, m, epsilon = 1e-14);
        }
    }
}

#[test]
fn conjugate_index_gives_same_matrix_and_k_to_zero_is_continuous() {
    for &c in &[1.0, 0.7, 0.3, 0.01] {
        assert_relative_eq!(
            fresnel::mueller(c, 0.2, 3.0),
            fresnel::mueller(c, 0.2, -3.0),
            epsilon = 1e-15
        );
        let m0 = fresnel::mueller(c, 1.5, 0.0);
        let m1 = fresnel::mueller(c, 1.5, 1e-9);
        assert_relative_eq!(m0, m1, epsilon = 1e-8);
        // Also below critical-angle behaviour for n < 1 (total internal reflection side).
        let t0 = fresnel::mueller(c, 0.7, 0.0);
        let t1 = fresnel::mueller(c, 0.7, 1e-9);
        assert_relative_eq!(t0, t1, epsilon = 1e-6);
    }
}

#[test]
fn rotator_laws() {
    for &(a, b) in &[(0.3, 0.5), (1.2, -2.0), (3.0, 3.0)] {
        let ab = Rotator::from_angle(a).matrix() * Rotator::from_angle(b).matrix();
        assert_relative_eq!(ab, Rotator::from_angle(a + b).matrix(), epsilon = 1e-14);
        let c = Rotator::from_angle(a).compose(&Rotator::from_angle(b));
        assert_relative_eq!(
            c.matrix(),
            Rotator::from_angle(a + b).matrix(),
            epsilon = 1e-14
        );
    }
    assert_relative_eq!(
        Rotator::from_angle(std::f64::consts::PI).matrix(),
        Mueller::identity(),
        epsilon = 1e-15
    );
    // Replacing s by −s (a rotation by π) changes nothing.
    let d = DVec3::new(0.2, 0.3, -0.9).normalize();
    let x1 = meridian_s(DVec3::Z, d, DVec3::X);
    let x2 = meridian_s(DVec3::new(0.0, 1.0, 1.0).normalize(), d, DVec3::X);
    let r = rotation_between(x1, x2, d);
    let r_neg = rotation_between(-x1, x2, d);
    let r_neg2 = rotation_between(x1, -x2, d);
    assert_relative_eq!(r.cos2, r_neg.cos2, epsilon = 1e-14);
    assert_relative_eq!(r.sin2, r_neg.sin2, epsilon = 1e-14);
    assert_relative_eq!(r.cos2, r_neg2.cos2, epsilon = 1e-14);
    assert_relative_eq!(r.sin2, r_neg2.sin2, epsilon = 1e-14);
}

#[test]
fn material_matrix_mixes_fresnel_and_lambert() {
    let m = Material::new("w", 0.5, 0.3, 1.5, 0.0);
    for &c in &[1.0, 0.5, 0.1] {
        let want =
            fresnel::mueller(c, 1.5, 0.0) * 0.3 + polarad::optics::stokes::e11() * (0.7 * 0.5);
        // The material reads its Fresnel entries from its table (docs/model.md eq. 56),
        // within 1e-9 of eq. 14: times a = 0.3, 3e-10.
        assert_relative_eq!(m.reflection_matrix(c), want, epsilon = 3e-10);
        assert_relative_eq!(m.reflectance_scalar(c), want[(0, 0)], epsilon = 3e-10);
    }
}

/// A physical Stokes vector: I ≥ sqrt(Q² + U² + V²).
fn physical_stokes() -> impl Strategy<Value = Stokes> {
    (
        0.0..1.0f64,
        -1.0..1.0f64,
        -1.0..1.0f64,
        -1.0..1.0f64,
        0.01..10.0f64,
    )
        .prop_map(|(p, x, y, z, i)| {
            let v = DVec3::new(x, y, z);
            let v = if v.length() > 1e-9 {
                v.normalize() * p * i
            } else {
                DVec3::ZERO
            };
            Stokes::new(i, v.x, v.y, v.z)
        })
}

proptest! {
    #[test]
    fn material_output_is_physical_and_not_brighter(
        cos in 0.0..=1.0f64,
        n in 0.1..4.0f64,
        k in 0.0..5.0f64,
        a in 0.0..=1.0f64,
        rho in 0.0..=1.0f64,
        s in physical_stokes(),
        phi in -3.2..3.2f64,
    ) {
        let m = Material::new("p", rho, a, n, k);
        let out = m.reflection_matrix(cos) * Rotator::from_angle(phi).apply(&s);
        // Rounding of a few operations on O(1) numbers: 1e-12 relative; plus the Fresnel
        // table (docs/model.md eq. 56): each entry within 1e-9 of eq. 14, and each output
        // component takes two entries times components ≤ I, so 2e-9·I on I and on each of
        // Q, U, V (≤ 2e-9·sqrt(3)·I on their norm): 6e-9 relative in all.
        let tol = 1e-12 + 6e-9;
        prop_assert!(out[0] <= s[0] * (1.0 + tol), "brighter: {} > {}", out[0], s[0]);
        prop_assert!(out[0] >= -tol * s[0]);
        let pol = (out[1] * out[1] + out[2] * out[2] + out[3] * out[3]).sqrt();
        prop_assert!(pol <= out[0] + tol * s[0], "DoP > 1: {pol} > {}", out[0]);
    }
}
