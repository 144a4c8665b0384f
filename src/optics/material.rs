//! Materials: the seed paper's diffuse-direction reflection (docs/model.md §4, eqs. 16–17).
//!
//! ρ(θi) = a · M_F(θi; η) + (1 − a) · ρ_d · E11,
//! applied to the Stokes vector of an incident ray in its incidence meridian frame; the
//! result is the Stokes radiosity contribution in the exit meridian frame of whatever
//! direction the light leaves in.

use crate::optics::fresnel::{self, FresnelEntries, FresnelTable};
use crate::optics::stokes::{Mueller, Stokes};
use crate::optics::Polarization;
use std::sync::{Arc, OnceLock};

/// The [`FresnelTable`] of a material, built on first use (eq. 56). Derived data: it
/// compares equal whatever it holds, and a table whose (n, k) is no longer the
/// material's (the fields were changed after it was built) is not used.
#[derive(Clone, Default)]
pub struct FresnelCache(OnceLock<Arc<FresnelTable>>);

impl PartialEq for FresnelCache {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for FresnelCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0.get() {
            Some(t) => write!(f, "FresnelCache({} pieces)", t.pieces().0),
            None => write!(f, "FresnelCache(not built)"),
        }
    }
}

#[derive(Clone, PartialEq)]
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
    /// The tabulated Fresnel entries of (ior_n, ior_k) (eq. 56); `Default::default()`.
    pub fresnel: FresnelCache,
}

/// The derived format without the table: scene fingerprints (`report::records`) hash
/// this, and must not depend on whether a table has been built yet, nor differ from those
/// of runs made before the table existed.
impl std::fmt::Debug for Material {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Material")
            .field("name", &self.name)
            .field("lambert", &self.lambert)
            .field("fresnel_fraction", &self.fresnel_fraction)
            .field("ior_n", &self.ior_n)
            .field("ior_k", &self.ior_k)
            .field("exitance", &self.exitance)
            .finish()
    }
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
            fresnel: FresnelCache::default(),
        }
    }

    /// The Fresnel table of this material's η, built on first use.
    pub fn fresnel_table(&self) -> &FresnelTable {
        self.fresnel
            .0
            .get_or_init(|| Arc::new(FresnelTable::new(self.ior_n, self.ior_k)))
    }

    /// The Fresnel entries (A, B, C, S) at cos θi = `cos_i`: from the table (eq. 56,
    /// within 1e-9 of eq. 14), or exactly if the table was built for another η.
    #[inline]
    pub fn fresnel_entries(&self, cos_i: f64) -> FresnelEntries {
        let t = self.fresnel_table();
        if t.ior() == (self.ior_n, self.ior_k.abs()) {
            t.entries(cos_i)
        } else {
            fresnel::entries(cos_i, self.ior_n, self.ior_k)
        }
    }

    /// The unpolarized Fresnel reflectance A(θi), as [`Material::fresnel_entries`].
    #[inline]
    pub fn fresnel_reflectance(&self, cos_i: f64) -> f64 {
        let t = self.fresnel_table();
        if t.ior() == (self.ior_n, self.ior_k.abs()) {
            t.reflectance(cos_i)
        } else {
            fresnel::reflectance(cos_i, self.ior_n, self.ior_k)
        }
    }

    /// The weights (w_F, w_L) of the two terms of ρ(θi) = w_F·M_F(θi) + w_L·E11
    /// (docs/model.md eq. 16): w_F = a, w_L = (1 − a)·ρ_d. Everything that mixes the
    /// Fresnel and Lambertian parts (the reflection itself, the sweep basis) uses these.
    #[inline]
    pub fn mix_weights(&self) -> (f64, f64) {
        let a = self.fresnel_fraction;
        (a, (1.0 - a) * self.lambert)
    }

    /// The reflection matrix ρ(θi) at cos θi = `cos_i` (eq. 16).
    pub fn reflection_matrix(&self, cos_i: f64) -> Mueller {
        let (w_f, w_l) = self.mix_weights();
        let mut m = if w_f > 0.0 {
            self.fresnel_entries(cos_i).matrix() * w_f
        } else {
            Mueller::zeros()
        };
        m[(0, 0)] += w_l;
        m
    }

    /// The polarization-blind variant: ρ11 = a·A(θi) + (1 − a)·ρ_d (eq. 17).
    pub fn reflectance_scalar(&self, cos_i: f64) -> f64 {
        let (w_f, w_l) = self.mix_weights();
        let f = if w_f > 0.0 {
            self.fresnel_reflectance(cos_i)
        } else {
            0.0
        };
        w_f * f + w_l
    }

    /// Whether only the intensity leaves this material whatever arrives: no Fresnel
    /// part, so ρ = ρ_d·E11 and ρ·R(φ) = ρ_d·E11 (frames are irrelevant).
    #[inline]
    pub fn is_depolarizing(&self) -> bool {
        self.fresnel_fraction == 0.0
    }

    /// ρ(θi) for the chosen transport: the full matrix, or ρ11·E11 when scalar.
    #[inline]
    pub fn reflection(&self, cos_i: f64, polarization: Polarization) -> Mueller {
        match polarization {
            Polarization::Scalar => {
                let mut m = Mueller::zeros();
                m[(0, 0)] = self.reflectance_scalar(cos_i);
                m
            }
            Polarization::Polarized => self.reflection_matrix(cos_i),
        }
    }

    pub fn is_emissive(&self) -> bool {
        self.exitance[0] > 0.0
    }
}
