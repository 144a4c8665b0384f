//! Materials: the seed paper's diffuse-direction reflection (docs/model.md §4, eqs. 16–17).
//!
//! ρ(θi) = a · M_F(θi; η) + (1 − a) · ρ_d · E11,
//! applied to the Stokes vector of an incident ray in its incidence meridian frame; the
//! result is the Stokes radiosity contribution in the exit meridian frame of whatever
//! direction the light leaves in.

use crate::optics::fresnel::{self, FresnelEntries, FresnelTable};
use crate::optics::stokes::{Mueller, Rotator, Stokes};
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

    /// The table, if it is still this material's (the fields may have been changed
    /// after it was built; then the exact formula is used).
    #[inline]
    fn current_table(&self) -> Option<&FresnelTable> {
        let t = self.fresnel_table();
        (t.ior() == (self.ior_n, self.ior_k.abs())).then_some(t)
    }

    /// The Fresnel entries (A, B, C, S) at cos θi = `cos_i`: from the table (eq. 56,
    /// within 1e-9 of eq. 14), or exactly if the table was built for another η.
    #[inline]
    pub fn fresnel_entries(&self, cos_i: f64) -> FresnelEntries {
        match self.current_table() {
            Some(t) => t.entries(cos_i),
            None => fresnel::entries(cos_i, self.ior_n, self.ior_k),
        }
    }

    /// The unpolarized Fresnel reflectance A(θi), as [`Material::fresnel_entries`].
    #[inline]
    pub fn fresnel_reflectance(&self, cos_i: f64) -> f64 {
        match self.current_table() {
            Some(t) => t.reflectance(cos_i),
            None => fresnel::reflectance(cos_i, self.ior_n, self.ior_k),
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

    /// The reflection matrix ρ(θi) at cos θi = `cos_i` (eq. 16): [`Material::reflection_rotated`]
    /// with no rotation.
    pub fn reflection_matrix(&self, cos_i: f64) -> Mueller {
        self.reflection_rotated(cos_i, &Rotator::IDENTITY)
    }

    /// ρ(θi)·R(φ) written out (eqs. 14, 16 and 7), the one place the Fresnel and
    /// Lambertian parts are mixed into a matrix: with the Fresnel entries (A, B, C, S),
    /// w_F = a, w_L = (1 − a)ρ_d and R(φ) = (cos 2φ, sin 2φ) = (c, s),
    ///
    ///   [[w_F A + w_L, w_F B c, w_F B s, 0],
    ///    [w_F B,       w_F A c, w_F A s, 0],
    ///    [0,          −w_F C s, w_F C c, −w_F S],
    ///    [0,          −w_F S s, w_F S c,  w_F C]],
    ///
    /// the numbers of `rotation.right_multiply(&(w_F M_F + w_L E11))` without the zero
    /// products.
    #[inline]
    #[rustfmt::skip]
    pub fn reflection_rotated(&self, cos_i: f64, rotation: &Rotator) -> Mueller {
        let Some((a, b, c, s, w_l)) = self.mixed_entries(cos_i) else {
            // ρ_d·E11·R(φ) = ρ_d·E11.
            let mut m = Mueller::zeros();
            m[(0, 0)] = self.mix_weights().1;
            return m;
        };
        let (rc, rs) = (rotation.cos2, rotation.sin2);
        Mueller::new(
            a + w_l, b * rc, b * rs, 0.0, //
            b, a * rc, a * rs, 0.0, //
            0.0, -c * rs, c * rc, -s, //
            0.0, -s * rs, s * rc, c,
        )
    }

    /// ρ(θi)·R(φ)·(1, 0, 0, 0)ᵀ for any rotation R(φ): what the material reflects of
    /// unpolarized light arriving at cos θi = `cos_i`, the first column of
    /// [`Material::reflection_rotated`], (w_F A + w_L, w_F B, 0, 0) (docs/model.md eq. 65:
    /// R(φ) leaves (1, 0, 0, 0) alone, so no frame is needed).
    #[inline]
    pub fn reflection_of_unpolarized(&self, cos_i: f64) -> Stokes {
        match self.mixed_entries(cos_i) {
            Some((a, b, _, _, w_l)) => Stokes::new(a + w_l, b, 0.0, 0.0),
            None => Stokes::new(self.mix_weights().1, 0.0, 0.0, 0.0),
        }
    }

    /// The Fresnel entries weighted by w_F, (w_F A, w_F B, w_F C, w_F S), and w_L, at cos θi
    /// = `cos_i` (eq. 16 with eq. 14); `None` without a Fresnel part (w_F = 0).
    #[inline]
    fn mixed_entries(&self, cos_i: f64) -> Option<(f64, f64, f64, f64, f64)> {
        let (w_f, w_l) = self.mix_weights();
        if w_f <= 0.0 {
            return None;
        }
        let e = self.fresnel_entries(cos_i);
        Some((e.a * w_f, e.b * w_f, e.c * w_f, e.s * w_f, w_l))
    }

    /// Whether the light this material sends out is always unpolarized: it depolarizes
    /// what it reflects ([`Material::is_depolarizing`]) and emits Q = U = V = 0. A source
    /// of such a material radiates (I, 0, 0, 0), so only the first column of a transfer
    /// from it ever acts (docs/model.md eq. 65).
    #[inline]
    pub fn radiates_unpolarized(&self) -> bool {
        self.is_depolarizing() && self.exitance.iter().skip(1).all(|&x| x == 0.0)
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

    /// Whether the material reflects any light (w_F > 0 or w_L > 0, eq. 16).
    pub fn reflects(&self) -> bool {
        let (w_f, w_l) = self.mix_weights();
        w_f > 0.0 || w_l > 0.0
    }

    pub fn is_emissive(&self) -> bool {
        self.exitance[0] > 0.0
    }
}
