//! `[[detectors]]`: sets of points (listed, or a grid on a parallelogram) with their
//! normals and tangents, checked against the surfaces they lie on or behind.

use super::Builder;
use crate::error::Result;
use crate::optics::frames::any_perpendicular;
use crate::scene::limits::{memory_allowed, MAX_COORDINATE, MAX_DETECTORS, MAX_GRID_COUNT};
use crate::scene::schema::DetectorDef;
use crate::scene::{Detector, DetectorSet, Part, Surface};
use glam::DVec3;
use std::ops::Range;
use toml::Spanned;

impl Builder<'_> {
    pub(super) fn detectors(
        &self,
        defs: &[Spanned<DetectorDef>],
        parts: &[Part],
        surfaces: &[Surface],
    ) -> Result<(Vec<Detector>, Vec<DetectorSet>)> {
        let mut detectors = Vec::new();
        let mut detector_sets: Vec<DetectorSet> = Vec::new();
        for ddef in defs {
            let span = ddef.span();
            let d = ddef.get_ref();
            let name = d.name.get_ref().clone();
            if detector_sets.iter().any(|s| s.name == name) {
                return self.err(
                    d.name.span(),
                    format!("detector set name '{name}' is used twice"),
                );
            }
            let set = detector_sets.len();
            let first = detectors.len();
            let (points, default_normal, default_tangent): (
                Vec<DVec3>,
                Option<DVec3>,
                Option<DVec3>,
            ) = match d.kind.get_ref().as_str() {
                "points" => {
                    let p = self.need(&d.points, &span, "points", "points detector")?;
                    if p.get_ref().is_empty() {
                        return self.err(
                            p.span(),
                            format!("detector set '{name}' has an empty point list"),
                        );
                    }
                    self.check_detector_count(
                        detectors.len(),
                        p.get_ref().len() as u64,
                        p.span(),
                        &name,
                    )?;
                    let pts: Vec<DVec3> =
                        p.get_ref().iter().map(|a| DVec3::from_array(*a)).collect();
                    if pts
                        .iter()
                        .any(|x| !x.is_finite() || x.abs().max_element() > MAX_COORDINATE)
                    {
                        return self.err(
                            p.span(),
                            format!("detector set '{name}': points must be finite numbers of magnitude at most {MAX_COORDINATE:e}"),
                        );
                    }
                    (pts, None, None)
                }
                "grid" => {
                    let o = self.vec3(
                        self.need(&d.origin, &span, "origin", "grid detector")?,
                        "origin",
                    )?;
                    let e1 = self.vec3(
                        self.need(&d.edge1, &span, "edge1", "grid detector")?,
                        "edge1",
                    )?;
                    let e2 = self.vec3(
                        self.need(&d.edge2, &span, "edge2", "grid detector")?,
                        "edge2",
                    )?;
                    self.check_parallelogram(e1, e2, &span, &name)?;
                    let c = self.need(&d.counts, &span, "counts", "grid detector")?;
                    let [n1, n2] = *c.get_ref();
                    if !(1..=MAX_GRID_COUNT).contains(&n1) || !(1..=MAX_GRID_COUNT).contains(&n2) {
                        return self.err(
                            c.span(),
                            format!(
                                "counts must be two integers from 1 to {MAX_GRID_COUNT}, got [{n1}, {n2}]"
                            ),
                        );
                    }
                    self.check_detector_count(detectors.len(), (n1 * n2) as u64, c.span(), &name)?;
                    let mut pts = Vec::with_capacity((n1 * n2) as usize);
                    for j in 0..n2 {
                        for i in 0..n1 {
                            pts.push(
                                o + e1 * ((i as f64 + 0.5) / n1 as f64)
                                    + e2 * ((j as f64 + 0.5) / n2 as f64),
                            );
                        }
                    }
                    (pts, Some(e1.cross(e2).normalize()), Some(e1.normalize()))
                }
                other => {
                    return self.err(
                        d.kind.span(),
                        format!("unknown detector type \"{other}\"; allowed: points, grid"),
                    )
                }
            };
            let normal = match (&d.normal, default_normal) {
                (Some(n), _) => self.unit(n, "normal")?,
                (None, Some(n)) => n,
                (None, None) => {
                    return self.err(
                        span.clone(),
                        format!("detector set '{name}' needs a 'normal'"),
                    )
                }
            };
            let tangent = match (&d.tangent, default_tangent) {
                (Some(t), _) => {
                    let t = self.unit(t, "tangent")?;
                    let tp = t - normal * t.dot(normal);
                    if tp.length() < 1e-9 {
                        return self.err(
                            d.tangent.as_ref().unwrap().span(),
                            "tangent must not be parallel to the normal",
                        );
                    }
                    tp.normalize()
                }
                (None, Some(t)) if (t - normal * t.dot(normal)).length() > 1e-9 => {
                    (t - normal * t.dot(normal)).normalize()
                }
                _ => any_perpendicular(normal),
            };
            for p in points {
                let on_parts = self.check_detector(p, normal, &name, &span, parts, surfaces)?;
                detectors.push(Detector {
                    set,
                    position: p,
                    normal,
                    tangent,
                    on_parts,
                });
            }
            detector_sets.push(DetectorSet {
                name,
                range: first..detectors.len(),
            });
        }
        Ok((detectors, detector_sets))
    }

    /// Refuses, before the points are made, a set that would take the scene past
    /// [`MAX_DETECTORS`] points or past the memory allowed.
    fn check_detector_count(
        &self,
        before: usize,
        count: u64,
        span: Range<usize>,
        name: &str,
    ) -> Result<()> {
        let total = before as u64 + count;
        if total > MAX_DETECTORS {
            return self.err(
                span,
                format!("detector set '{name}' has {count} points, and the scene would have {total}, more than the limit of {MAX_DETECTORS} detector points (MAX_DETECTORS)"),
            );
        }
        // The point, and its record with the parts it lies on (usually none or one).
        let each = (std::mem::size_of::<DVec3>() + std::mem::size_of::<Detector>() + 16) as u64;
        let (need, allowed) = (total * each, memory_allowed());
        if need > allowed {
            return self.err(
                span,
                format!(
                    "detector set '{name}': the scene's {total} detector points need {:.2} GiB, more than the {:.2} GiB allowed (80 % of what this process may take: MemAvailable, ulimit -v, the cgroup limit)",
                    need as f64 / (1u64 << 30) as f64,
                    allowed as f64 / (1u64 << 30) as f64
                ),
            );
        }
        Ok(())
    }

    fn check_detector(
        &self,
        p: DVec3,
        normal: DVec3,
        name: &str,
        span: &Range<usize>,
        parts: &[Part],
        surfaces: &[Surface],
    ) -> Result<Vec<usize>> {
        for s in surfaces {
            if let Some((lo, hi, inside)) = s.box_bounds {
                let eps = 1e-9 * (hi - lo).max_element();
                let within = p.cmpge(lo - eps).all() && p.cmple(hi + eps).all();
                let strictly = p.cmpgt(lo + eps).all() && p.cmplt(hi - eps).all();
                if inside && !within {
                    return self.err(span.clone(), format!("detector set '{name}': point {p} lies outside box '{}' whose faces look inside (it is behind a wall)", s.name));
                }
                if !inside && strictly {
                    return self.err(span.clone(), format!("detector set '{name}': point {p} lies inside the solid box '{}' (it is behind a wall)", s.name));
                }
            }
        }
        let mut on = Vec::new();
        for (i, part) in parts.iter().enumerate() {
            let scale = part.region.diameter();
            if part.region.plane_distance(p).abs() <= 1e-9 * scale
                && part.region.contains_planar(p, 1e-9)
            {
                if normal.dot(part.normal) < -1e-9 {
                    return self.err(
                        span.clone(),
                        format!(
                            "detector set '{name}': point {p} lies on '{}' but its normal {normal} faces into the surface (the surface's normal is {})",
                            part.name, part.normal
                        ),
                    );
                }
                on.push(i);
            }
        }
        Ok(on)
    }
}
