//! `[[surfaces]]`: each entry's typed [`Shape`] → its planar parts (a box has six, a mesh
//! one per triangle) → their patches, cut as the surface or `[mesh]` asks.

use super::materials::Materials;
use super::overlap::coplanar_overlap;
use super::{is_degenerate, Builder, Cut};
use crate::error::Result;
use crate::geom::mesh::{Layout, PatchLayout};
use crate::geom::region::{disk, Region};
use crate::optics::frames::any_perpendicular;
use crate::scene::limits::{
    memory_allowed, MAX_COORDINATE, MAX_DIVISIONS, MAX_OBJ_BYTES, MAX_PATCHES,
};
use crate::scene::patch::{Patch, PATCH_RULE_ORDER};
use crate::scene::schema::{
    DivisionsDef, Exact, ScaleDef, Shape, ShapeError, ShapeKind, SurfaceDef,
};
use crate::scene::{Part, Surface};
use glam::{DMat3, DVec3};
use std::ops::Range;
use std::path::Path;
use toml::Spanned;

/// Bytes one patch takes while the scene is built: the record, its Gauss rule and the
/// region it is cut from.
pub(super) const PATCH_BYTES: u64 = (std::mem::size_of::<Patch>()
    + (PATCH_RULE_ORDER * PATCH_RULE_ORDER) * std::mem::size_of::<(DVec3, f64)>()
    + std::mem::size_of::<Region>()) as u64;

/// A surface checked but not yet cut: its parts with their layouts.
struct Laid {
    surface: Surface,
    span: Range<usize>,
    cut_span: Range<usize>,
    patches: u64,
    parts: Vec<(Region, String, Layout)>,
}

impl Builder<'_> {
    /// The surfaces, their parts and their patches (in surface, then part order; the
    /// patches of a part are contiguous, in the order of its layout).
    pub(super) fn surfaces(
        &self,
        defs: Vec<Spanned<SurfaceDef>>,
        materials: &Materials,
        default_cut: (Cut, Option<Range<usize>>),
    ) -> Result<(Vec<Surface>, Vec<Part>, Vec<Patch>)> {
        // First every surface is checked and its layouts counted: nothing is cut (or
        // allocated per patch) before the scene's patch count and memory are known.
        let mut laid: Vec<Laid> = Vec::new();
        let mut total: u64 = 0;
        let mut n_parts = 0;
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
            let (cut, cut_span) =
                self.surface_cut(&s, kind_of == Some(ShapeKind::Mesh), default_cut.clone())?;
            let cut_span = cut_span.unwrap_or_else(|| span.clone());
            let shape = s.shape(kind_of).map_err(shape_error)?;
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
                    let rad = self.radius(radius, &format!("surface '{name}': radius"))?;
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
            let mut own: u64 = 0;
            let mut laid_parts = Vec::with_capacity(pieces.len());
            for (region, label) in pieces {
                let (n1, n2) = cut_counts(&region, cut, rings, sectors);
                let count = match region {
                    Region::Triangle { .. } => n1.saturating_mul(n1),
                    _ => n1.saturating_mul(n2),
                };
                own = own.saturating_add(count);
                laid_parts.push((
                    region,
                    label,
                    Layout::for_region(&region, n1 as usize, n2 as usize),
                ));
            }
            if total.saturating_add(own) > MAX_PATCHES {
                return self.err(
                    cut_span,
                    format!(
                        "surface '{name}' would be cut into {} patches, and the scene into more than the limit of {MAX_PATCHES} patches (MAX_PATCHES); cut it more coarsely (fewer divisions, a larger patch_size)",
                        count_text(own)
                    ),
                );
            }
            total += own;
            let first = n_parts;
            n_parts += laid_parts.len();
            laid.push(Laid {
                surface: Surface {
                    name,
                    kind,
                    material,
                    parts: first..n_parts,
                    box_bounds,
                },
                span,
                cut_span,
                patches: own,
                parts: laid_parts,
            });
        }
        let need = total.saturating_mul(PATCH_BYTES);
        let allowed = memory_allowed();
        if need > allowed {
            let big = laid.iter().max_by_key(|l| l.patches).expect("patches > 0");
            return self.err(
                big.cut_span.clone(),
                format!(
                    "the scene's {total} patches need {:.2} GiB to build, more than the {:.2} GiB allowed (80 % of what this process may take: MemAvailable, ulimit -v, the cgroup limit); cut surface '{}' ({} patches) more coarsely",
                    gib(need),
                    gib(allowed),
                    big.surface.name,
                    big.patches
                ),
            );
        }
        self.check_overlaps(&laid)?;
        let mut surfaces = Vec::with_capacity(laid.len());
        let mut parts: Vec<Part> = Vec::with_capacity(n_parts);
        let mut patches = Vec::with_capacity(total as usize);
        for (si, l) in laid.into_iter().enumerate() {
            let material = l.surface.material;
            for (region, label, layout) in l.parts {
                let part = parts.len();
                let tangent = region.tangent();
                let layout = PatchLayout::new(&region, layout, patches.len());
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
            surfaces.push(l.surface);
        }
        Ok((surfaces, parts, patches))
    }

    /// Refuses parts of two surfaces that overlap in one plane, facing the same way.
    fn check_overlaps(&self, laid: &[Laid]) -> Result<()> {
        let mut all: Vec<(Region, usize)> = Vec::new();
        let mut owner: Vec<(usize, usize)> = Vec::new();
        for (si, l) in laid.iter().enumerate() {
            for (k, (r, ..)) in l.parts.iter().enumerate() {
                all.push((*r, si));
                owner.push((si, k));
            }
        }
        let Some((i, j)) = coplanar_overlap(&all) else {
            return Ok(());
        };
        let ((sa, ka), (sb, kb)) = (owner[i], owner[j]);
        let (first, second) = if sa <= sb {
            ((sa, ka), (sb, kb))
        } else {
            ((sb, kb), (sa, ka))
        };
        let (a, b) = (&laid[first.0], &laid[second.0]);
        let name = |l: &Laid, k: usize| {
            let label = &l.parts[k].1;
            if *label == l.surface.name {
                format!("surface '{label}'")
            } else {
                format!("surface '{}' (part '{label}')", l.surface.name)
            }
        };
        self.err(
            b.span.clone(),
            format!(
                "{} overlaps {}, defined at line {}, in the same plane and facing the same way; the light on the shared area would be ambiguous: move one off the plane or cut the other around it",
                name(b, second.1),
                name(a, first.1),
                self.file_line(a.span.start)
            ),
        )
    }

    /// The surface's cut, and the span of the value that chose it (None: the default).
    fn surface_cut(
        &self,
        s: &SurfaceDef,
        is_mesh: bool,
        default: (Cut, Option<Range<usize>>),
    ) -> Result<(Cut, Option<Range<usize>>)> {
        let chosen = (s.divisions.as_ref().map(|d| d.span()))
            .or_else(|| s.patch_size.as_ref().map(|p| p.span()));
        let here = |c| Ok((c, chosen.clone()));
        match (&s.divisions, &s.patch_size) {
            (Some(_), Some(p)) => self.err(p.span(), "give 'divisions' or 'patch_size', not both"),
            (Some(d), None) => {
                let (a, b) = match d.get_ref() {
                    DivisionsDef::One(n) => (*n, *n),
                    DivisionsDef::Two(Exact([a, b])) => (*a, *b),
                };
                let range = 1..=MAX_DIVISIONS as i64;
                if !range.contains(&a) || !range.contains(&b) {
                    return self.err(
                        d.span(),
                        format!("divisions must be integers from 1 to {MAX_DIVISIONS}"),
                    );
                }
                here(Cut::Divisions(a as usize, b as usize))
            }
            (None, Some(p)) => here(Cut::Size(self.positive(p, "patch_size")?)),
            (None, None) if is_mesh => Ok(match default {
                // A mesh is already cut: one patch per triangle unless asked.
                (Cut::Divisions(..), _) => (Cut::Divisions(1, 1), None),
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
        let bytes = self.read_obj(&file, f.span())?;
        // Material libraries are not read: only the geometry is used.
        let no_materials = |_: &Path| Err(tobj::LoadError::OpenFileFailed);
        let (models, _) =
            tobj::load_obj_buf(&mut bytes.as_slice(), &opts, no_materials).map_err(|e| {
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
                    ScaleDef::PerAxis(Exact(a)) => DVec3::from_array(*a),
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
            let vert = |i: u32| -> Option<DVec3> {
                let i = i as usize * 3;
                let p = pos.get(i..i + 3)?;
                let p = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                Some(rot * (p * scale) + tr)
            };
            for (fi, tri) in m.mesh.indices.chunks_exact(3).enumerate() {
                let (Some(a), Some(b), Some(c)) = (vert(tri[0]), vert(tri[1]), vert(tri[2])) else {
                    return self.err(
                        f.span(),
                        format!(
                            "OBJ {}: object '{}' face {fi} refers to a vertex that does not exist",
                            file.display(),
                            m.name
                        ),
                    );
                };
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

impl Builder<'_> {
    /// The bytes of an OBJ file: a regular file (not a device, a FIFO or a directory) of
    /// at most [`MAX_OBJ_BYTES`], checked from its metadata before it is opened, and read
    /// no further than that.
    fn read_obj(&self, file: &Path, span: Range<usize>) -> Result<Vec<u8>> {
        use std::io::Read;
        let refuse = |why: String| {
            self.err(
                span.clone(),
                format!("cannot read OBJ file {}: {why}", file.display()),
            )
        };
        let meta = match std::fs::metadata(file) {
            Ok(m) => m,
            Err(e) => return refuse(e.to_string()),
        };
        if !meta.is_file() {
            return refuse(format!(
                "is not a regular file ({}); only regular files are read",
                file_kind(&meta)
            ));
        }
        if meta.len() > MAX_OBJ_BYTES {
            return refuse(format!(
                "is {} bytes, more than the limit of {MAX_OBJ_BYTES} bytes (MAX_OBJ_BYTES, 256 MiB)",
                meta.len()
            ));
        }
        let mut bytes = Vec::with_capacity(meta.len() as usize);
        let read = std::fs::File::open(file)
            .and_then(|f| f.take(MAX_OBJ_BYTES + 1).read_to_end(&mut bytes));
        if let Err(e) = read {
            return refuse(e.to_string());
        }
        if bytes.len() as u64 > MAX_OBJ_BYTES {
            return refuse(format!(
                "grew past the limit of {MAX_OBJ_BYTES} bytes (MAX_OBJ_BYTES) while it was read"
            ));
        }
        Ok(bytes)
    }
}

fn file_kind(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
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

/// The cut of a part with `region` as `cut` (and, for disks, the surface's `rings` and
/// `sectors`, already checked) asks for: (n1, n2) as [`Layout::for_region`] reads them,
/// each at least 1, computed without overflow (a huge count saturates).
fn cut_counts(
    region: &Region,
    cut: Cut,
    rings_key: Option<&Spanned<i64>>,
    sectors_key: Option<&Spanned<i64>>,
) -> (u64, u64) {
    // `as u64` saturates (and maps NaN to 0).
    let per = |l: f64, h: f64| ((l / h).ceil() as u64).max(1);
    match *region {
        Region::Parallelogram { e1, e2, .. } => match cut {
            Cut::Divisions(a, b) => (a as u64, b as u64),
            Cut::Size(h) => (per(e1.length(), h), per(e2.length(), h)),
        },
        Region::Triangle { e1, e2, .. } => match cut {
            Cut::Divisions(a, _) => (a as u64, a as u64),
            Cut::Size(h) => {
                let l = e1.length().max(e2.length()).max((e1 - e2).length());
                (per(l, h), 1)
            }
        },
        Region::Sector { r1, .. } => {
            let (mut rings, mut sectors) = match cut {
                Cut::Divisions(a, _) => {
                    let r = (a as u64).div_ceil(2).max(1);
                    (r, 4 * r)
                }
                Cut::Size(h) => {
                    let r = per(r1, h);
                    let n = (std::f64::consts::PI * r1 * r1 / (h * h)).round() as u64;
                    (r, n.div_ceil(r).max(4))
                }
            };
            if let Some(r) = rings_key {
                rings = (*r.get_ref()).clamp(1, MAX_DIVISIONS as i64) as u64;
            }
            if let Some(n) = sectors_key {
                sectors = (*n.get_ref()).clamp(1, MAX_DIVISIONS as i64) as u64;
            }
            (rings, sectors)
        }
    }
}

/// A patch count as a person reads it (1.0e18 rather than 1000000000000000000).
fn count_text(n: u64) -> String {
    if n < 10_000_000 {
        n.to_string()
    } else if n == u64::MAX {
        "more than 1.8e19".to_string()
    } else {
        format!("{:.1e}", n as f64)
    }
}

fn gib(b: u64) -> f64 {
    b as f64 / (1u64 << 30) as f64
}
