//! polarad — polarized radiosity.
//!
//! Light transport with full Stokes vectors between diffusely-reflecting surfaces whose
//! reflection mixes Lambertian and Fresnel terms, solved two independent ways: a
//! deterministic 4×4-block patch system ([`radiosity`]) and a Monte Carlo local-estimate
//! scheme ([`mc`]). The physics, with numbered equations, is `docs/model.md`;
//! ARCHITECTURE.md maps the folders and the rules between them.

pub mod apps;
pub mod error;
pub mod geom;
pub mod mc;
pub mod optics;
pub mod progress;
pub mod radiosity;
pub mod report;
pub mod scene;
pub mod transport;

pub use error::Error;
