//! `[materials.NAME]`: Lambertian reflectance, Fresnel fraction, index of refraction and
//! exitance.

use super::Builder;
use crate::error::Result;
use crate::optics::material::Material;
use crate::optics::stokes::Stokes;
use crate::scene::limits::{DEFAULT_IOR, MAX_FLUX, MAX_IOR, MAX_IOR_K, MIN_IOR};
use crate::scene::schema::{Exact, IorDef, MaterialDef};
use std::collections::BTreeMap;
use toml::Spanned;

/// The validated materials, in name order, and the index of each name.
pub(super) struct Materials {
    pub(super) list: Vec<Material>,
    pub(super) index: BTreeMap<String, usize>,
}

impl Builder<'_> {
    pub(super) fn materials(
        &self,
        defs: &BTreeMap<String, Spanned<MaterialDef>>,
    ) -> Result<Materials> {
        let mut materials = Vec::new();
        let mut material_index = BTreeMap::new();
        for (name, def) in defs {
            let m = def.get_ref();
            let lambert = self.fraction(
                &m.lambert,
                &format!("materials.{name}.lambert (Lambertian reflectance)"),
            )?;
            let a = match &m.fresnel_fraction {
                Some(f) => self.fraction(f, &format!("materials.{name}.fresnel_fraction"))?,
                None => 0.0,
            };
            let (n, k) = match &m.ior {
                None => (DEFAULT_IOR, 0.0),
                Some(ior) => {
                    let (n, k) = match ior.get_ref() {
                        IorDef::Real(n) => (*n, 0.0),
                        IorDef::Complex(Exact([n, k])) => (*n, *k),
                    };
                    if !(MIN_IOR..=MAX_IOR).contains(&n) {
                        return self.err(
                            ior.span(),
                            format!("materials.{name}.ior: n must be > 0, from {MIN_IOR:e} to {MAX_IOR:e} (MIN_IOR, MAX_IOR), got {n:e}"),
                        );
                    }
                    if !(0.0..=MAX_IOR_K).contains(&k) {
                        return self.err(
                            ior.span(),
                            format!("materials.{name}.ior: k must be >= 0 and at most {MAX_IOR_K:e} (η = n + ik; MAX_IOR_K), got {k:e}"),
                        );
                    }
                    (n, k)
                }
            };
            let mut mat = Material::new(name, lambert, a, n, k);
            let state = match &m.exitance_stokes {
                Some(s) => self.stokes_state(s, &format!("materials.{name}.exitance_stokes"))?,
                None => Stokes::new(1.0, 0.0, 0.0, 0.0),
            };
            if let Some(e) = &m.exitance {
                let x = *e.get_ref();
                if !(0.0..=MAX_FLUX).contains(&x) {
                    return self.err(
                        e.span(),
                        format!("materials.{name}.exitance must be >= 0 (flux per area) and at most {MAX_FLUX:e} (MAX_FLUX), got {x:e}"),
                    );
                }
                mat.exitance = state * x;
            } else if let Some(s) = &m.exitance_stokes {
                return self.err(
                    s.span(),
                    format!("materials.{name}.exitance_stokes is given without 'exitance'"),
                );
            }
            material_index.insert(name.clone(), materials.len());
            materials.push(mat);
        }
        Ok(Materials {
            list: materials,
            index: material_index,
        })
    }
}
