//! `[[luminaires]]`: Lambertian disk and rectangle emitters (they neither reflect nor
//! block light), with the parts each lies on.

use super::Builder;
use crate::error::Result;
use crate::geom::region::{disk, Region};
use crate::optics::frames::any_perpendicular;
use crate::optics::stokes::Stokes;
use crate::scene::limits::MAX_FLUX;
use crate::scene::schema::LuminaireDef;
use crate::scene::{Luminaire, Part};
use toml::Spanned;

impl Builder<'_> {
    pub(super) fn luminaires(
        &self,
        defs: &[Spanned<LuminaireDef>],
        parts: &[Part],
    ) -> Result<Vec<Luminaire>> {
        let mut luminaires = Vec::new();
        for (li, ldef) in defs.iter().enumerate() {
            let span = ldef.span();
            let l = ldef.get_ref();
            let name = l.name.clone().unwrap_or_else(|| format!("luminaire{li}"));
            let flux = self.positive(&l.flux, &format!("luminaire '{name}': flux"))?;
            if flux > MAX_FLUX {
                return self.err(
                    l.flux.span(),
                    format!("luminaire '{name}': flux must be at most {MAX_FLUX:e} (MAX_FLUX), got {flux:e}"),
                );
            }
            let stokes = match &l.stokes {
                Some(s) => self.stokes_state(s, &format!("luminaire '{name}': stokes"))?,
                None => Stokes::new(1.0, 0.0, 0.0, 0.0),
            };
            let kind = l.kind.get_ref().as_str();
            let region = match kind {
                "disk" => {
                    for (k, present) in [
                        ("origin", l.origin.is_some()),
                        ("edge1", l.edge1.is_some()),
                        ("edge2", l.edge2.is_some()),
                    ] {
                        if present {
                            return self.err(span.clone(), format!("a disk luminaire does not take '{k}' (it takes center, normal, radius)"));
                        }
                    }
                    let c = self.vec3(
                        self.need(&l.center, &span, "center", "disk luminaire")?,
                        "center",
                    )?;
                    let n = self.unit(
                        self.need(&l.normal, &span, "normal", "disk luminaire")?,
                        "normal",
                    )?;
                    let r = self.radius(
                        self.need(&l.radius, &span, "radius", "disk luminaire")?,
                        &format!("luminaire '{name}': radius"),
                    )?;
                    disk(c, n, r, any_perpendicular(n))
                }
                "rectangle" | "quad" => {
                    for (k, present) in [
                        ("center", l.center.is_some()),
                        ("normal", l.normal.is_some()),
                        ("radius", l.radius.is_some()),
                    ] {
                        if present {
                            return self.err(span.clone(), format!("a rectangle luminaire does not take '{k}' (it takes origin, edge1, edge2; its normal is edge1 × edge2)"));
                        }
                    }
                    let o = self.vec3(
                        self.need(&l.origin, &span, "origin", "rectangle luminaire")?,
                        "origin",
                    )?;
                    let e1 = self.vec3(
                        self.need(&l.edge1, &span, "edge1", "rectangle luminaire")?,
                        "edge1",
                    )?;
                    let e2 = self.vec3(
                        self.need(&l.edge2, &span, "edge2", "rectangle luminaire")?,
                        "edge2",
                    )?;
                    self.check_parallelogram(e1, e2, &span, &name)?;
                    Region::Parallelogram { origin: o, e1, e2 }
                }
                other => {
                    return self.err(
                        l.kind.span(),
                        format!("unknown luminaire type \"{other}\"; allowed: disk, rectangle"),
                    )
                }
            };
            luminaires.push(Luminaire {
                name,
                normal: region.normal(),
                tangent: region.tangent(),
                area: region.area(),
                region,
                flux,
                stokes,
                on_parts: parts
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| {
                        let c = region.centroid();
                        p.normal.dot(region.normal()) > 1.0 - 1e-9
                            && p.region.plane_distance(c).abs() <= 1e-9 * p.region.diameter()
                            && p.region.contains_planar(c, 1e-9)
                    })
                    .map(|(i, _)| i)
                    .collect(),
            });
        }
        Ok(luminaires)
    }
}
