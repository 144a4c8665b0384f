//! Geometry: planar regions and their quadrature, the stored mesh layout of each part,
//! and the ray-tracing acceleration structure with its visibility queries.
//! Knows nothing of scene files or materials.

pub mod bvh;
pub mod cover;
pub mod mesh;
pub mod quadrature;
pub mod region;
