//! Optics of one interaction: Stokes vectors and Mueller matrices, meridian frames and
//! their rotations, Fresnel reflection and the material model (docs/model.md §1–4).
//! Depends on nalgebra and glam only.

pub mod frames;
pub mod fresnel;
pub mod material;
pub mod stokes;
