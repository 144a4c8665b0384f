//! Patches: the pieces of the deterministic scheme (docs/model.md §6, eq. 24).
//!
//! Each patch is a [`Region`] of one part (planar primitive) of one surface, with a
//! centroid, unit normal, tangent, area and a Gauss integration rule on itself.

use crate::geom::region::Region;
use glam::DVec3;

/// Order of the Gauss rule stored on each patch (n × n points).
pub const PATCH_RULE_ORDER: usize = 3;

#[derive(Clone, Debug)]
pub struct Patch {
    pub region: Region,
    /// Index of the surface (in file order) this patch belongs to.
    pub surface: usize,
    /// Index of the planar part (scene primitive) the patch lies on.
    pub part: usize,
    /// Index of the surface's material.
    pub material: usize,
    pub centroid: DVec3,
    pub normal: DVec3,
    pub tangent: DVec3,
    pub area: f64,
    /// Integration rule on the patch: points and weights (weights sum to `area`).
    pub rule: Vec<(DVec3, f64)>,
}

impl Patch {
    pub fn new(
        region: Region,
        surface: usize,
        part: usize,
        material: usize,
        tangent: DVec3,
    ) -> Self {
        Patch {
            region,
            surface,
            part,
            material,
            centroid: region.centroid(),
            normal: region.normal(),
            tangent,
            area: region.area(),
            rule: region.gauss_rule(PATCH_RULE_ORDER),
        }
    }
}
