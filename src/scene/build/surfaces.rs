//! `[[surfaces]]`: each entry's typed [`Shape`] → its planar parts (a box has six, a mesh
//! one per triangle) → their patches, cut as the surface or `[mesh]` asks.

use super::materials::Materials;
use super::{is_degenerate, Builder, Cut};
use crate::error::Result;
use crate::geom::mesh::{Layout, PatchLayout};
use crate::geom::region::{disk, Region};
use crate::optics::frames::any_perpendicular;
use crate::scene::limits::{MAX_COORDINATE, MAX_DIVISIONS};
use crate::scene::patch::Patch;
use crate::scene::schema::{DivisionsDef, ScaleDef, Shape, ShapeError, ShapeKind, SurfaceDef};
use crate::scene::{Part, Surface};
use glam::{DMat3, DVec3};
use std::path::Path;
use toml::Spanned;

impl Builder<'_> {
    /// The surfaces, their parts and their patches (in surface, then part order; the
    /// patches of a part are contiguous, in the order of its layout).
    pub(super) fn surfaces(
        &self,
        defs: Vec<Spanned<SurfaceDef>>,
        materials: &Materials,
        default_cut: Cut,
    ) -> Result<(Vec<Surface>, Vec<Part>, Vec<Patch>)> {
        let mut surfaces = Vec::new();
        let mut parts: Vec<Part> = Vec::new();
        let mut patches = Vec::new();
        for (si, sdef) in defs.into_iter().enumerate() {
            let span = sdef.span();
            let mut s = sdef.into_inner();
            let kind = s.kind.get_ref().clone();
            let name = s.name.clone().unwrap_or_else(|| format!("surface{si}"));
            let material = match materials.index.get(s.material.get_ref()) {
                Some(&m) => m,
                None => {
                    let known: Vec<&str> = materials.index.keys().map(|s| s.as_str()).collect();
                    return self.err(
                        s.material.span(),
                        format!(
                            "surface '{name}' uses unknown material '{}'; defined materials: [{}]",
                            s.material.get_ref(),
                            known.join(", ")
                        ),
                    );
                }
            };
            let type_span = s.kind.span();
            let shape_error = |e| match e {
                ShapeError::UnknownType(msg) => self.at(type_span.clone(), &msg),
                ShapeError::Entry(msg) => self.at(span.clone(), &msg),
            };
            let kind_of = s.check_keys().map_err(shape_error)?;
            let cut = self.surface_cut(&s, kind_of == Some(ShapeKind::Mesh), default_cut)?;
            let shape = s.shape(kind_of).map_err(shape_error)?;
            let first = parts.len();
            let mut box_bounds = None;
            let (mut rings, mut sectors) = (None, None);
            let pieces: Vec<(Region, String)> = match &shape {
                Shape::Parallelogram {
                    origin,
                    edge1,
                    edge2,
                } => {
                    let o = self.vec3(origin, "origin")?;
                    let e1 = self.vec3(edge1, "edge1")?;
                    let e2 = self.vec3(edge2, "edge2")?;
                    self.check_parallelogram(e1, e2, &span, &name)?;
                    vec![(Region::Parallelogram { origin: o, e1, e2 }, name.clone())]
                }
                Shape::Triangle { vertices: v } => {
                    if v.get_ref().len() != 3 {
                        return self.err(
                            v.span(),
                            format!(
                                "a triangle needs exactly 3 vertices, got {}",
                                v.get_ref().len()
                            ),
                        );
                    }
                    let p: Vec<DVec3> = v.get_ref().iter().map(|a| DVec3::from_array(*a)).collect();
                    if p.iter()
                        .any(|x| !x.is_finite() || x.abs().max_element() > MAX_COORDINATE)
                    {
                        return self.err(
                            v.span(),
                            format!("triangle vertices must be finite numbers of magnitude at most {MAX_COORDINATE:e}"),
                        );
                    }
                    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
                    if is_degenerate(e1, e2) {
                        return self.err(v.span(), format!("triangle '{name}' is degenerate (zero area): its vertices are collinear or repeated"));
                    }
                    vec![(Region::Triangle { v0: p[0], e1, e2 }, name.clone())]
                }
                Shape::Disk {
                    center,
                    normal,
                    radius,
                    rings: r,
                    sectors: n,
                } => {
                    let c = self.vec3(center, "center")?;
                    let n0 = self.unit(normal, "normal")?;
                    let rad = self.positive(radius, "radius")?;
                    for (v, what) in [(r, "rings"), (n, "sectors")] {
                        if let Some(v) = v {
                            self.count(v, what)?;
                        }
                    }
                    (rings, sectors) = (r.as_ref(), n.as_ref());
                    vec![(disk(c, n0, rad, any_perpendicular(n0)), name.clone())]
                }
                Shape::Box { min, max, facing } => {
                    let lo = self.vec3(min, "min")?;
                    let hi = self.vec3(max, "max")?;
                    if (hi - lo).min_element() <= 0.0 {
                        return self.err(max.span(), format!("box '{name}': max must exceed min on every axis (min {lo}, max {hi})"));
                    }
                    let inside = match facing {
                        None => true,
                        Some(f) => match f.get_ref().as_str() {
                            "inside" => true,
                            "outside" => false,
                            other => {
                                return self.err(
                                    f.span(),
                                    format!(
                                        "facing must be \"inside\" or \"outside\", got \"{other}\""
                                    ),
                                )
                            }
                        },
                    };
                    box_bounds = Some((lo, hi, inside));
                    box_faces(lo, hi, inside)
                        .into_iter()
                        .map(|(r, face)| (r, format!("{name}/{face}")))
                        .collect()
                }
                Shape::Mesh {
                    file,
                    scale,
                    rotate,
                    translate,
                } => self.load_mesh(
                    file,
                    scale.as_ref(),
                    rotate.as_ref(),
                    translate.as_ref(),
                    &name,
                )?,
            };
            for (region, label) in pieces {
                let part = parts.len();
                let tangent = region.tangent();
                let layout = PatchLayout::new(
                    &region,
                    cut_layout(&region, cut, rings, sectors),
                    patches.len(),
                );
                for r in PatchLayout::cut(&region, layout.layout) {
                    patches.push(Patch::new(r, si, part, material, tangent));
                }
                parts.push(Part {
                    normal: region.normal(),
                    tangent,
                    region,
                    surface: si,
                    name: label,
                    layout,
                });
            }
            surfaces.push(Surface {
                name,
                kind,
                material,
                parts: first..parts.len(),
                box_bounds,
            });
        }
        Ok((surfaces, parts, patches))
    }

    fn surface_cut(&self, s: &SurfaceDef, is_mesh: bool, default: Cut) -> Result<Cut> {
        match (&s.divisions, &s.patch_size) {
            (Some(_), Some(p)) => self.err(p.span(), "give 'divisions' or 'patch_size', not both"),
            (Some(d), None) => {
                let (a, b) = match d.get_ref() {
                    DivisionsDef::One(n) => (*n, *n),
                    DivisionsDef::Two([a, b]) => (*a, *b),
                };
                let range = 1..=MAX_DIVISIONS as i64;
                if !range.contains(&a) || !range.contains(&b) {
                    return self.err(
                        d.span(),
                        format!("divisions must be integers from 1 to {MAX_DIVISIONS}"),
                    );
                }
                Ok(Cut::Divisions(a as usize, b as usize))
            }
            (None, Some(p)) => Ok(Cut::Size(self.positive(p, "patch_size")?)),
            (None, None) if is_mesh => Ok(match default {
                // A mesh is already cut: one patch per triangle unless asked.
                Cut::Divisions(..) => Cut::Divisions(1, 1),
                size => size,
            }),
            (None, None) => Ok(default),
        }
    }

    fn load_mesh(
        &self,
        f: &Spanned<String>,
        scale: Option<&Spanned<ScaleDef>>,
        rotate: Option<&Spanned<[f64; 3]>>,
        translate: Option<&Spanned<[f64; 3]>>,
        name: &str,
    ) -> Result<Vec<(Region, String)>> {
        let file = self
            .path
            .parent()
            .unwrap_or(Path::new("."))
            .join(f.get_ref());
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let (models, _) = tobj::load_obj(&file, &opts).map_err(|e| {
            self.at(
                f.span(),
                &format!("cannot read OBJ file {}: {e}", file.display()),
            )
        })?;
        let scale = match scale {
            None => DVec3::ONE,
            Some(sc) => {
                let v = match sc.get_ref() {
                    ScaleDef::Uniform(x) => DVec3::splat(*x),
                    ScaleDef::PerAxis(a) => DVec3::from_array(*a),
                };
                if !v.is_finite() || v.min_element() <= 0.0 {
                    return self.err(
                        sc.span(),
                        "scale must be positive finite (a number or [sx, sy, sz])",
                    );
                }
                v
            }
        };
        let rot = match rotate {
            None => DMat3::IDENTITY,
            Some(r) => {
                let d = self.vec3(r, "rotate (degrees about x, y, z)")?;
                DMat3::from_rotation_z(d.z.to_radians())
                    * DMat3::from_rotation_y(d.y.to_radians())
                    * DMat3::from_rotation_x(d.x.to_radians())
            }
        };
        let tr = match translate {
            None => DVec3::ZERO,
            Some(t) => self.vec3(t, "translate")?,
        };
        let mut out = Vec::new();
        for m in &models {
            let pos = &m.mesh.positions;
            let vert = |i: u32| -> DVec3 {
                let i = i as usize * 3;
                let p = DVec3::new(pos[i] as f64, pos[i + 1] as f64, pos[i + 2] as f64);
                rot * (p * scale) + tr
            };
            for (fi, tri) in m.mesh.indices.chunks_exact(3).enumerate() {
                let (a, b, c) = (vert(tri[0]), vert(tri[1]), vert(tri[2]));
                if !(a.is_finite() && b.is_finite() && c.is_finite()) {
                    return self.err(
                        f.span(),
                        format!(
                            "OBJ {}: object '{}' face {fi} has non-finite coordinates",
                            file.display(),
                            m.name
                        ),
                    );
                }
                if is_degenerate(b - a, c - a) {
                    return self.err(
                        f.span(),
                        format!("OBJ {}: object '{}' face {fi} is a degenerate triangle (zero area): {a}, {b}, {c}", file.display(), m.name),
                    );
                }
                out.push((
                    Region::Triangle {
                        v0: a,
                        e1: b - a,
                        e2: c - a,
                    },
                    format!("{name}/{}", out.len()),
                ));
            }
        }
        if out.is_empty() {
            return self.err(
                f.span(),
                format!("OBJ {} contains no triangles", file.display()),
            );
        }
        Ok(out)
    }
}

/// The six faces of an axis-aligned box, normals inward (`inside`) or outward.
fn box_faces(lo: DVec3, hi: DVec3, inside: bool) -> Vec<(Region, &'static str)> {
    let d = hi - lo;
    let (ex, ey, ez) = (DVec3::X * d.x, DVec3::Y * d.y, DVec3::Z * d.z);
    // (origin, e1, e2) with e1 × e2 pointing inward.
    let faces = [
        (lo, ey, ez, "x_min"),
        (lo + ex, ez, ey, "x_max"),
        (lo, ez, ex, "y_min"),
        (lo + ey, ex, ez, "y_max"),
        (lo, ex, ey, "z_min"),
        (lo + ez, ey, ex, "z_max"),
    ];
    faces
        .into_iter()
        .map(|(o, a, b, name)| {
            let (e1, e2) = if inside { (a, b) } else { (b, a) };
            (Region::Parallelogram { origin: o, e1, e2 }, name)
        })
        .collect()
}

/// How a part with `region` is cut: the layout that `cut` (and, for disks, the surface's
/// `rings` and `sectors`, already checked) asks for.
fn cut_layout(
    region: &Region,
    cut: Cut,
    rings_key: Option<&Spanned<i64>>,
    sectors_key: Option<&Spanned<i64>>,
) -> Layout {
    let (n1, n2) = match *region {
        Region::Parallelogram { e1, e2, .. } => match cut {
            Cut::Divisions(a, b) => (a, b),
            Cut::Size(h) => (
                ((e1.length() / h).ceil() as usize).max(1),
                ((e2.length() / h).ceil() as usize).max(1),
            ),
        },
        Region::Triangle { e1, e2, .. } => match cut {
            Cut::Divisions(a, _) => (a, a),
            Cut::Size(h) => {
                let l = e1.length().max(e2.length()).max((e1 - e2).length());
                (((l / h).ceil() as usize).max(1), 1)
            }
        },
        Region::Sector { r1, .. } => {
            let (mut rings, mut sectors) = match cut {
                Cut::Divisions(a, _) => {
                    let r = a.div_ceil(2).max(1);
                    (r, 4 * r)
                }
                Cut::Size(h) => {
                    let r = ((r1 / h).ceil() as usize).max(1);
                    let n = (std::f64::consts::PI * r1 * r1 / (h * h)).round() as usize;
                    (r, n.div_ceil(r).max(4))
                }
            };
            if let Some(r) = rings_key {
                rings = (*r.get_ref()).clamp(1, MAX_DIVISIONS as i64) as usize;
            }
            if let Some(n) = sectors_key {
                sectors = (*n.get_ref()).clamp(1, MAX_DIVISIONS as i64) as usize;
            }
            (rings, sectors)
        }
    };
    Layout::for_region(region, n1, n2)
}
