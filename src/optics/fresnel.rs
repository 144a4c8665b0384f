//! Fresnel reflection for a complex index η = n + ik (docs/model.md §3, eqs. 11–15; Mitsuba 3 `mueller.h` `specular_reflection`).

use crate::optics::stokes::Mueller;
use nalgebra::Complex;

/// Complex amplitudes (r_s, r_p) for cos θi = `cos_i` ∈ (0, 1] and η = n + i|k|:
///
/// r_s = (c − η cos θt)/(c + η cos θt),  r_p = (η c − cos θt)/(η c + cos θt),
/// η sin θt = sin θi, with the principal square root for cos θt (continuous in k ≥ 0).
/// The sign of k is ignored: n + ik and n − ik describe the same material.
pub fn amplitudes(cos_i: f64, n: f64, k: f64) -> (Complex<f64>, Complex<f64>) {
    let eta = Complex::new(n, k.abs());
    let c = Complex::new(cos_i, 0.0);
    let sin2_i = (1.0 - cos_i * cos_i).max(0.0);
    // cos² θt = 1 − sin² θi / η²
    let cos_t = (Complex::new(1.0, 0.0) - sin2_i / (eta * eta)).sqrt();
    let rs = (c - eta * cos_t) / (c + eta * cos_t);
    let rp = (eta * c - cos_t) / (eta * c + cos_t);
    (rs, rp)
}

/// The Fresnel entries (A, B, C, S) of docs/model.md eq. 14 at cos θi = `cos_i`.
///
/// A = (Rs + Rp)/2, B = (Rs − Rp)/2, C + iS = r_p conj(r_s) = sqrt(Rs Rp) e^{iΔ},
/// Δ = arg r_p − arg r_s (so C = S = 0 where Rs Rp = 0, with no trigonometry).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FresnelEntries {
    pub a: f64,
    pub b: f64,
    pub c: f64,
    pub s: f64,
}

pub fn entries(cos_i: f64, n: f64, k: f64) -> FresnelEntries {
    if cos_i <= 0.0 {
        // Grazing incidence: the identity.
        return FresnelEntries {
            a: 1.0,
            b: 0.0,
            c: 1.0,
            s: 0.0,
        };
    }
    let (rs, rp) = amplitudes(cos_i.min(1.0), n, k);
    let big_rs = rs.norm_sqr();
    let big_rp = rp.norm_sqr();
    let z = rp * rs.conj();
    FresnelEntries {
        a: 0.5 * (big_rs + big_rp),
        b: 0.5 * (big_rs - big_rp),
        c: z.re,
        // The physical phase difference with e^{+iωt} is that of η = n − ik
        // (Mitsuba's internal convention): conjugating η flips the sign of Δ.
        s: -z.im,
    }
}

impl FresnelEntries {
    /// M_F = [[A, B, 0, 0], [B, A, 0, 0], [0, 0, C, −S], [0, 0, S, C]] in the incoming
    /// and outgoing meridian frames.
    pub fn matrix(&self) -> Mueller {
        let FresnelEntries { a, b, c, s } = *self;
        Mueller::new(
            a, b, 0.0, 0.0, //
            b, a, 0.0, 0.0, //
            0.0, 0.0, c, -s, //
            0.0, 0.0, s, c,
        )
    }
}

/// The Fresnel Mueller matrix M_F(θi; η).
pub fn mueller(cos_i: f64, n: f64, k: f64) -> Mueller {
    entries(cos_i, n, k).matrix()
}

/// Unpolarized Fresnel reflectance (Rs + Rp)/2.
pub fn reflectance(cos_i: f64, n: f64, k: f64) -> f64 {
    entries(cos_i, n, k).a
}
