//! Materials: the seed paper's diffuse-direction reflection (MODEL.md §4).
//!
//! ρ(θi) = a · M_F(θi; η) + (1 − a) · ρ_d · E11,
//! applied to the Stokes vector of an incident ray in its incidence meridian frame; the
//! result is the Stokes radiosity contribution in the exit meridian frame of whatever
//! direction the light leaves in.

use crate::optics::fresnel;
use crate::optics::stokes::{Mueller, Stokes};

#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    /// Lambertian reflectance ρ_d ∈ [0, 1].
    pub lambert: f64,
    /// Fresnel fraction a ∈ [0, 1].
    pub fresnel_fraction: f64,
    /// Complex index of refraction η = n + ik (n > 0, k ≥ 0).
    pub ior_n: f64,
    pub ior_k: f64,
    /// Own Lambertian Stokes exitance B_e (flux per area, in the exit frames); zero if none.
    pub exitance: Stokes,
}

impl Material {
    pub fn new(name: &str, lambert: f64, fresnel_fraction: f64, ior_n: f64, ior_k: f64) -> Self {
        Material {
            name: name.to_string(),
            lambert,
            fresnel_fraction,
            ior_n,
            ior_k,
            exitance: Stokes::zeros(),
        }
    }

    /// The reflection matrix ρ(θi) at cos θi = `cos_i`.
    pub fn reflection_matrix(&self, cos_i: f64) -> Mueller {
        let a = self.fresnel_fraction;
        let mut m = if a > 0.0 {
            fresnel::mueller(cos_i, self.ior_n, self.ior_k) * a
        } else {
            Mueller::zeros()
        };
        m[(0, 0)] += (1.0 - a) * self.lambert;
        m
    }

    /// The polarization-blind variant: ρ11 = a·A(θi) + (1 − a)·ρ_d.
    pub fn reflectance_scalar(&self, cos_i: f64) -> f64 {
        let a = self.fresnel_fraction;
        let f = if a > 0.0 {
            fresnel::reflectance(cos_i, self.ior_n, self.ior_k)
        } else {
            0.0
        };
        a * f + (1.0 - a) * self.lambert
    }

    /// ρ(θi) in the chosen mode: the full matrix, or ρ11·E11 when `scalar`.
    #[inline]
    pub fn reflection(&self, cos_i: f64, scalar: bool) -> Mueller {
        if scalar {
            let mut m = Mueller::zeros();
            m[(0, 0)] = self.reflectance_scalar(cos_i);
            m
        } else {
            self.reflection_matrix(cos_i)
        }
    }

    pub fn is_emissive(&self) -> bool {
        self.exitance[0] > 0.0
    }
}
