//! polarad — polarized radiosity.
//!
//! Light transport with full Stokes vectors between diffusely-reflecting surfaces whose
//! reflection mixes Lambertian and Fresnel terms, solved two independent ways: a
//! deterministic 4×4-block patch system and a Monte Carlo local-estimate scheme. The
//! physics is specified in `docs/model.md`; ARCHITECTURE.md maps the modules.

pub mod assembly;
pub mod error;
pub mod frames;
pub mod fresnel;
pub mod geometry;
pub mod material;
pub mod montecarlo;
pub mod output;
pub mod paper;
pub mod patches;
pub mod plot;
pub mod quadrature;
pub mod radiosity;
pub mod scene;
pub mod shapes;
pub mod solvers;
pub mod stokes;
pub mod sweep;
pub mod transport;

pub use error::Error;
