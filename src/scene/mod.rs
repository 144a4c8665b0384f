//! Scene files (TOML): parsing, `--set` overrides, validation, and the validated
//! [`Scene`] with its parts, patches, luminaires, detectors and geometry index.
//!
//! Every error names the file and the line and column of the offending value (or the
//! offending item), and says what is allowed. The format is documented in README.md.

pub mod patch;

use crate::error::{at_span, line_col, Error, Result};
use crate::geom::bvh::Geometry;
use crate::geom::mesh::{Layout, PatchLayout};
use crate::geom::region::{disk, Region};
use crate::optics::frames::any_perpendicular;
use crate::optics::material::Material;
use crate::optics::stokes::{degree_of_polarization, Stokes};
use crate::scene::patch::Patch;
use glam::{DMat3, DVec3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

// ---------------------------------------------------------------------------------------
// The file format (what serde reads)
// ---------------------------------------------------------------------------------------

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    mesh: Option<MeshDefaults>,
    #[serde(default)]
    materials: BTreeMap<String, Spanned<MaterialDef>>,
    #[serde(default)]
    surfaces: Vec<Spanned<SurfaceDef>>,
    #[serde(default)]
    luminaires: Vec<Spanned<LuminaireDef>>,
    #[serde(default)]
    detectors: Vec<Spanned<DetectorDef>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct MeshDefaults {
    divisions: Option<Spanned<i64>>,
    patch_size: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "ior must be a number n or a pair [n, k] (η = n + ik, n > 0, k >= 0)"
)]
enum IorDef {
    Real(f64),
    Complex([f64; 2]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialDef {
    lambert: Spanned<f64>,
    fresnel_fraction: Option<Spanned<f64>>,
    ior: Option<Spanned<IorDef>>,
    exitance: Option<Spanned<f64>>,
    exitance_stokes: Option<Spanned<[f64; 4]>>,
}

#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "divisions must be an integer or a pair [n1, n2] of integers"
)]
enum DivisionsDef {
    One(i64),
    Two([i64; 2]),
}

#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "scale must be a positive number or [sx, sy, sz]"
)]
enum ScaleDef {
    Uniform(f64),
    PerAxis([f64; 3]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SurfaceDef {
    #[serde(rename = "type")]
    kind: Spanned<String>,
    name: Option<String>,
    material: Spanned<String>,
    origin: Option<Spanned<[f64; 3]>>,
    edge1: Option<Spanned<[f64; 3]>>,
    edge2: Option<Spanned<[f64; 3]>>,
    vertices: Option<Spanned<Vec<[f64; 3]>>>,
    center: Option<Spanned<[f64; 3]>>,
    normal: Option<Spanned<[f64; 3]>>,
    radius: Option<Spanned<f64>>,
    min: Option<Spanned<[f64; 3]>>,
    max: Option<Spanned<[f64; 3]>>,
    facing: Option<Spanned<String>>,
    file: Option<Spanned<String>>,
    scale: Option<Spanned<ScaleDef>>,
    rotate: Option<Spanned<[f64; 3]>>,
    translate: Option<Spanned<[f64; 3]>>,
    divisions: Option<Spanned<DivisionsDef>>,
    patch_size: Option<Spanned<f64>>,
    rings: Option<Spanned<i64>>,
    sectors: Option<Spanned<i64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LuminaireDef {
    #[serde(rename = "type")]
    kind: Spanned<String>,
    name: Option<String>,
    flux: Spanned<f64>,
    stokes: Option<Spanned<[f64; 4]>>,
    center: Option<Spanned<[f64; 3]>>,
    normal: Option<Spanned<[f64; 3]>>,
    radius: Option<Spanned<f64>>,
    origin: Option<Spanned<[f64; 3]>>,
    edge1: Option<Spanned<[f64; 3]>>,
    edge2: Option<Spanned<[f64; 3]>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DetectorDef {
    #[serde(rename = "type")]
    kind: Spanned<String>,
    name: Spanned<String>,
    normal: Option<Spanned<[f64; 3]>>,
    tangent: Option<Spanned<[f64; 3]>>,
    points: Option<Spanned<Vec<[f64; 3]>>>,
    origin: Option<Spanned<[f64; 3]>>,
    edge1: Option<Spanned<[f64; 3]>>,
    edge2: Option<Spanned<[f64; 3]>>,
    counts: Option<Spanned<[i64; 2]>>,
}

// ---------------------------------------------------------------------------------------
// The validated scene
// ---------------------------------------------------------------------------------------

/// One surface of the file.
#[derive(Clone, Debug)]
pub struct Surface {
    pub name: String,
    /// "quad", "triangle", "disk", "box" or "mesh".
    pub kind: String,
    pub material: usize,
    /// Its planar parts (indices into [`Scene::parts`]).
    pub parts: Range<usize>,
    /// For boxes: (min, max, facing inside).
    pub box_bounds: Option<(DVec3, DVec3, bool)>,
}

/// A planar primitive: the unit of the geometry index (one face of a box, one triangle).
#[derive(Clone, Debug)]
pub struct Part {
    pub region: Region,
    pub surface: usize,
    /// e.g. "room/z_min" or "teapot/17".
    pub name: String,
    pub normal: DVec3,
    pub tangent: DVec3,
    /// How the part is cut into patches (they are `layout.patches()` of
    /// [`Scene::patches`]), and the patch containing a point.
    pub layout: PatchLayout,
}

/// A Lambertian luminaire: it emits, but neither reflects nor blocks light.
#[derive(Clone, Debug)]
pub struct Luminaire {
    pub name: String,
    pub region: Region,
    pub normal: DVec3,
    pub tangent: DVec3,
    pub area: f64,
    pub flux: f64,
    /// Normalized Stokes state (I = 1) in the exit meridian frames.
    pub stokes: Stokes,
    /// Parts the luminaire lies on, facing the same way (e.g. the ceiling it is set in).
    pub on_parts: Vec<usize>,
}

impl Luminaire {
    /// Stokes exitance (Φ/A)·s_e.
    pub fn exitance(&self) -> Stokes {
        self.stokes * (self.flux / self.area)
    }
}

/// A detector point with its normal; it measures Stokes irradiance in its own
/// incidence meridian frames.
#[derive(Clone, Debug)]
pub struct Detector {
    /// Index into [`Scene::detector_sets`].
    pub set: usize,
    pub position: DVec3,
    pub normal: DVec3,
    pub tangent: DVec3,
    /// Parts the point lies on: they never shadow it.
    pub on_parts: Vec<usize>,
}

#[derive(Clone, Debug)]
pub struct DetectorSet {
    pub name: String,
    pub range: Range<usize>,
}

#[derive(Debug)]
pub struct Scene {
    pub source: PathBuf,
    pub materials: Vec<Material>,
    pub surfaces: Vec<Surface>,
    pub parts: Vec<Part>,
    pub patches: Vec<Patch>,
    pub luminaires: Vec<Luminaire>,
    pub detectors: Vec<Detector>,
    pub detector_sets: Vec<DetectorSet>,
    pub geometry: Geometry,
}

impl Scene {
    /// Reads, overrides (`PATH=VALUE` pairs) and validates a scene file.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            Error::input(format!(
                "{}: cannot read the scene file: {e}",
                path.display()
            ))
        })?;
        Scene::from_str(&text, path, overrides)
    }

    /// Parses a scene from text; `path` names it in messages and anchors relative paths.
    pub fn from_str(text: &str, path: &Path, overrides: &[String]) -> Result<Scene> {
        let (text, lines) = apply_overrides_mapped(text, path, overrides)?;
        let b = Builder {
            path,
            text: &text,
            lines: lines.as_deref(),
            overrides,
        };
        let file: SceneFile = toml::from_str(&text).map_err(|e| {
            let msg = e.message().trim().to_string();
            match e.span() {
                Some(span) => b.at(span, &msg),
                None => Error::input(format!("{}: {msg}", path.display())),
            }
        })?;
        b.build(file)
    }

    pub fn total_area(&self) -> f64 {
        self.patches.iter().map(|p| p.area).sum()
    }

    pub fn total_flux(&self) -> f64 {
        self.luminaires.iter().map(|l| l.flux).sum::<f64>()
            + self
                .patches
                .iter()
                .map(|p| self.materials[p.material].exitance[0] * p.area)
                .sum::<f64>()
    }

    pub fn material_of_patch(&self, i: usize) -> &Material {
        &self.materials[self.patches[i].material]
    }

    /// A short human-readable summary (what `polarad check` prints).
    pub fn summary(&self) -> String {
        let mut s = String::new();
        use std::fmt::Write;
        let _ = writeln!(s, "scene      {}", self.source.display());
        let _ = writeln!(
            s,
            "surfaces   {} ({} planar parts), materials {}",
            self.surfaces.len(),
            self.parts.len(),
            self.materials.len()
        );
        for (i, surf) in self.surfaces.iter().enumerate() {
            let n = self.patches.iter().filter(|p| p.surface == i).count();
            let area: f64 = self
                .patches
                .iter()
                .filter(|p| p.surface == i)
                .map(|p| p.area)
                .sum();
            let _ = writeln!(
                s,
                "  {:<16} {:<8} material {:<10} {:>6} patches  area {:.6}",
                surf.name, surf.kind, self.materials[surf.material].name, n, area
            );
        }
        let _ = writeln!(
            s,
            "patches    {} ({} unknowns)",
            self.patches.len(),
            4 * self.patches.len()
        );
        let _ = writeln!(s, "total area {:.6}", self.total_area());
        let lum: f64 = self.luminaires.iter().map(|l| l.flux).sum();
        let _ = writeln!(
            s,
            "luminaires {} (total flux {:.6})",
            self.luminaires.len(),
            lum
        );
        for l in &self.luminaires {
            let _ = writeln!(
                s,
                "  {:<16} flux {:.6}  area {:.6}  stokes [{}, {}, {}, {}]",
                l.name, l.flux, l.area, l.stokes[0], l.stokes[1], l.stokes[2], l.stokes[3]
            );
        }
        let _ = writeln!(
            s,
            "detectors  {} points in {} sets",
            self.detectors.len(),
            self.detector_sets.len()
        );
        for d in &self.detector_sets {
            let _ = writeln!(s, "  {:<16} {} points", d.name, d.range.len());
        }
        s
    }
}

// ---------------------------------------------------------------------------------------
// --set PATH=VALUE
// ---------------------------------------------------------------------------------------

/// Applies `PATH=VALUE` overrides to the TOML text, keeping its layout (so that line
/// numbers in later messages still match the file).
pub fn apply_overrides(text: &str, path: &Path, overrides: &[String]) -> Result<String> {
    Ok(apply_overrides_mapped(text, path, overrides)?.0)
}

/// Where a line of the overridden text comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Line {
    /// This (0-based) line of the file.
    File(usize),
    /// Added by the override with this index (a key the file does not have).
    Set(usize),
}

/// [`apply_overrides`], and (when there are overrides) the origin of each line of the
/// result: an override can add lines (a new key) or remove some (a multi-line value
/// replaced by a one-line one), and messages must still name lines of the file.
fn apply_overrides_mapped(
    text: &str,
    path: &Path,
    overrides: &[String],
) -> Result<(String, Option<Vec<Line>>)> {
    if overrides.is_empty() {
        return Ok((text.to_string(), None));
    }
    let mut doc: toml_edit::DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| {
        let msg = e.message().trim().to_string();
        match e.span() {
            Some(span) => at_span(path, text, span, &msg),
            None => Error::input(format!("{}: {msg}", path.display())),
        }
    })?;
    // toml_edit may normalize line endings and the final newline, but keeps the lines.
    let mut out = doc.to_string();
    let n = text.split('\n').count();
    let mut lines: Vec<Line> = (0..out.split('\n').count())
        .map(|i| Line::File(i.min(n - 1)))
        .collect();
    for (i, o) in overrides.iter().enumerate() {
        let (key, value) = parse_override(o)?;
        let segs: Vec<&str> = key.split('.').collect();
        set_in_table(doc.as_table_mut(), &segs, value, o)?;
        // Each override changes one run of lines: map the new text onto the previous one.
        let next = doc.to_string();
        let (a, b): (Vec<&str>, Vec<&str>) =
            (out.split('\n').collect(), next.split('\n').collect());
        let pre = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
        let room = a.len().min(b.len()) - pre;
        let suf = a
            .iter()
            .rev()
            .zip(b.iter().rev())
            .take(room)
            .take_while(|(x, y)| x == y)
            .count();
        let (old_run, new_end) = (a.len() - suf - pre, b.len() - suf);
        lines = (0..b.len())
            .map(|j| match j {
                j if j < pre => lines[j],
                j if j >= new_end => lines[j + a.len() - b.len()],
                _ if old_run == 0 => Line::Set(i),
                j => lines[pre + (j - pre).min(old_run - 1)],
            })
            .collect();
        out = next;
    }
    Ok((out, Some(lines)))
}

/// Splits "PATH=VALUE" and parses VALUE as a TOML value (a bare word becomes a string).
pub fn parse_override(o: &str) -> Result<(String, toml_edit::Value)> {
    let (key, value) = o.split_once('=').ok_or_else(|| {
        Error::input(format!(
            "--set '{o}': expected PATH=VALUE, e.g. materials.wall.fresnel_fraction=0.3"
        ))
    })?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|s| s.is_empty()) {
        return Err(Error::input(format!(
            "--set '{o}': the path '{key}' has an empty part"
        )));
    }
    let value = value.trim();
    let v = value
        .parse::<toml_edit::Value>()
        .unwrap_or_else(|_| toml_edit::Value::from(value));
    Ok((key.to_string(), v))
}

fn set_in_table(
    t: &mut toml_edit::Table,
    segs: &[&str],
    val: toml_edit::Value,
    o: &str,
) -> Result<()> {
    let (seg, rest) = segs.split_first().expect("non-empty path");
    if rest.is_empty() {
        return match t.get_mut(seg) {
            Some(toml_edit::Item::Value(v)) => replace_value(v, val, o),
            Some(_) => Err(Error::input(format!(
                "--set '{o}': '{seg}' is a table, not a value"
            ))),
            None => {
                t.insert(seg, toml_edit::Item::Value(val));
                Ok(())
            }
        };
    }
    let keys: Vec<String> = t.iter().map(|(k, _)| k.to_string()).collect();
    match t.get_mut(seg) {
        Some(toml_edit::Item::Table(child)) => set_in_table(child, rest, val, o),
        Some(toml_edit::Item::ArrayOfTables(arr)) => {
            let n = arr.len();
            let idx = parse_index(rest[0], n, o)?;
            let child = arr.get_mut(idx).expect("index checked");
            if rest.len() == 1 {
                return Err(Error::input(format!(
                    "--set '{o}': cannot replace a whole table"
                )));
            }
            set_in_table(child, &rest[1..], val, o)
        }
        Some(toml_edit::Item::Value(v)) => set_in_value(v, rest, val, o),
        _ => Err(Error::input(format!(
            "--set '{o}': there is no '{seg}' here (keys present: {})",
            keys.join(", ")
        ))),
    }
}

fn set_in_value(
    v: &mut toml_edit::Value,
    segs: &[&str],
    val: toml_edit::Value,
    o: &str,
) -> Result<()> {
    let (seg, rest) = segs.split_first().expect("non-empty path");
    let child = match v {
        toml_edit::Value::InlineTable(t) => {
            if rest.is_empty() && !t.contains_key(seg) {
                t.insert(*seg, val);
                return Ok(());
            }
            t.get_mut(seg)
                .ok_or_else(|| Error::input(format!("--set '{o}': there is no '{seg}' here")))?
        }
        toml_edit::Value::Array(a) => {
            let idx = parse_index(seg, a.len(), o)?;
            a.get_mut(idx).expect("index checked")
        }
        _ => {
            return Err(Error::input(format!(
                "--set '{o}': '{seg}' is below a plain value"
            )))
        }
    };
    if rest.is_empty() {
        replace_value(child, val, o)
    } else {
        set_in_value(child, rest, val, o)
    }
}

fn parse_index(seg: &str, n: usize, o: &str) -> Result<usize> {
    match seg.parse::<usize>() {
        Ok(i) if i < n => Ok(i),
        _ => Err(Error::input(format!(
            "--set '{o}': '{seg}' must be an index from 0 to {} here",
            n.saturating_sub(1)
        ))),
    }
}

fn replace_value(slot: &mut toml_edit::Value, mut val: toml_edit::Value, o: &str) -> Result<()> {
    if matches!(slot, toml_edit::Value::InlineTable(_)) {
        return Err(Error::input(format!(
            "--set '{o}': the target is a table, not a value"
        )));
    }
    *val.decor_mut() = slot.decor().clone();
    *slot = val;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Validation: file format → Scene
// ---------------------------------------------------------------------------------------

struct Builder<'a> {
    path: &'a Path,
    text: &'a str,
    /// The origin of each line of `text` when overrides changed it.
    lines: Option<&'a [Line]>,
    overrides: &'a [String],
}

/// Largest coordinate magnitude accepted (areas and kernels stay far from overflow).
pub const MAX_COORDINATE: f64 = 1e12;

/// Default divisions per edge when neither the surface nor `[mesh]` says.
pub const DEFAULT_DIVISIONS: usize = 8;

#[derive(Clone, Copy)]
enum Cut {
    Divisions(usize, usize),
    Size(f64),
}

impl<'a> Builder<'a> {
    fn err<T>(&self, span: Range<usize>, msg: impl AsRef<str>) -> Result<T> {
        Err(self.at(span, msg.as_ref()))
    }

    /// "FILE:LINE:COL: MESSAGE" for a span of `text`, with the line of the file as
    /// written; "FILE: --set 'PATH=VALUE': MESSAGE" for a value that only an override gave.
    fn at(&self, span: Range<usize>, msg: &str) -> Error {
        let Some(lines) = self.lines else {
            return at_span(self.path, self.text, span, msg);
        };
        let (line, col) = line_col(self.text, span.start);
        match lines.get(line - 1) {
            Some(Line::Set(i)) => Error::input(format!(
                "{}: --set '{}': {msg}",
                self.path.display(),
                self.overrides[*i]
            )),
            Some(Line::File(l)) => {
                Error::input(format!("{}:{}:{col}: {msg}", self.path.display(), l + 1))
            }
            None => Error::input(format!("{}: {msg}", self.path.display())),
        }
    }

    fn vec3(&self, v: &Spanned<[f64; 3]>, what: &str) -> Result<DVec3> {
        let a = v.get_ref();
        if a.iter().any(|x| !x.is_finite() || x.abs() > MAX_COORDINATE) {
            return self.err(
                v.span(),
                format!("{what} must be three finite numbers of magnitude at most {MAX_COORDINATE:e}, got {a:?}"),
            );
        }
        Ok(DVec3::from_array(*a))
    }

    fn unit(&self, v: &Spanned<[f64; 3]>, what: &str) -> Result<DVec3> {
        let d = self.vec3(v, what)?;
        if d.length() < 1e-12 {
            return self.err(
                v.span(),
                format!("{what} is a zero vector; it must have a direction"),
            );
        }
        Ok(d.normalize())
    }

    fn need<'b, T>(
        &self,
        v: &'b Option<Spanned<T>>,
        item: &Range<usize>,
        key: &str,
        kind: &str,
    ) -> Result<&'b Spanned<T>> {
        match v {
            Some(x) => Ok(x),
            None => self.err(item.clone(), format!("a {kind} needs '{key}'")),
        }
    }

    fn positive(&self, v: &Spanned<f64>, what: &str) -> Result<f64> {
        let x = *v.get_ref();
        if !(x.is_finite() && x > 0.0) {
            return self.err(
                v.span(),
                format!("{what} must be a positive finite number, got {x}"),
            );
        }
        Ok(x)
    }

    fn fraction(&self, v: &Spanned<f64>, what: &str) -> Result<f64> {
        let x = *v.get_ref();
        if !(0.0..=1.0).contains(&x) {
            return self.err(v.span(), format!("{what} must lie in [0, 1], got {x}"));
        }
        Ok(x)
    }

    fn stokes_state(&self, v: &Spanned<[f64; 4]>, what: &str) -> Result<Stokes> {
        let a = v.get_ref();
        if a.iter().any(|x| !x.is_finite()) || a[0] <= 0.0 {
            return self.err(
                v.span(),
                format!("{what} must be [I, Q, U, V] with finite entries and I > 0, got {a:?}"),
            );
        }
        let s = Stokes::new(1.0, a[1] / a[0], a[2] / a[0], a[3] / a[0]);
        let dop = degree_of_polarization(&s);
        if dop > 1.0 + 1e-12 {
            return self.err(
                v.span(),
                format!("{what} {a:?} has degree of polarization {dop:.6} > 1; sqrt(Q² + U² + V²) must not exceed I"),
            );
        }
        Ok(s)
    }

    fn count(&self, v: &Spanned<i64>, what: &str) -> Result<usize> {
        let n = *v.get_ref();
        if !(1..=100_000).contains(&n) {
            return self.err(
                v.span(),
                format!("{what} must be an integer from 1 to 100000, got {n}"),
            );
        }
        Ok(n as usize)
    }

    fn build(&self, file: SceneFile) -> Result<Scene> {
        // Scene-wide default cut.
        let defaults = file.mesh.unwrap_or_default();
        let default_cut = match (&defaults.divisions, &defaults.patch_size) {
            (Some(_), Some(p)) => {
                return self.err(
                    p.span(),
                    "[mesh] takes 'divisions' or 'patch_size', not both",
                )
            }
            (Some(d), None) => {
                let n = self.count(d, "mesh.divisions")?;
                Cut::Divisions(n, n)
            }
            (None, Some(p)) => Cut::Size(self.positive(p, "mesh.patch_size")?),
            (None, None) => Cut::Divisions(DEFAULT_DIVISIONS, DEFAULT_DIVISIONS),
        };

        // Materials.
        let mut materials = Vec::new();
        let mut material_index = BTreeMap::new();
        for (name, def) in &file.materials {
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
                None => (1.5, 0.0),
                Some(ior) => {
                    let (n, k) = match ior.get_ref() {
                        IorDef::Real(n) => (*n, 0.0),
                        IorDef::Complex([n, k]) => (*n, *k),
                    };
                    if !(n.is_finite() && n > 0.0) {
                        return self.err(
                            ior.span(),
                            format!("materials.{name}.ior: n must be > 0, got {n}"),
                        );
                    }
                    if !(k.is_finite() && k >= 0.0) {
                        return self.err(
                            ior.span(),
                            format!("materials.{name}.ior: k must be >= 0 (η = n + ik), got {k}"),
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
                if !(x.is_finite() && x >= 0.0) {
                    return self.err(
                        e.span(),
                        format!("materials.{name}.exitance must be >= 0 (flux per area), got {x}"),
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

        // Surfaces → parts → patches.
        let mut surfaces = Vec::new();
        let mut parts: Vec<Part> = Vec::new();
        let mut patches = Vec::new();
        for (si, sdef) in file.surfaces.iter().enumerate() {
            let span = sdef.span();
            let s = sdef.get_ref();
            let kind = s.kind.get_ref().as_str();
            let name = s.name.clone().unwrap_or_else(|| format!("surface{si}"));
            let material = match material_index.get(s.material.get_ref()) {
                Some(&m) => m,
                None => {
                    let known: Vec<&str> = material_index.keys().map(|s| s.as_str()).collect();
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
            self.check_keys(s, &span, kind)?;
            let cut = self.surface_cut(s, default_cut)?;
            let first = parts.len();
            let mut box_bounds = None;
            // (region, label, cut counts)
            let pieces: Vec<(Region, String)> = match kind {
                "quad" | "parallelogram" => {
                    let o = self.vec3(self.need(&s.origin, &span, "origin", kind)?, "origin")?;
                    let e1 = self.vec3(self.need(&s.edge1, &span, "edge1", kind)?, "edge1")?;
                    let e2 = self.vec3(self.need(&s.edge2, &span, "edge2", kind)?, "edge2")?;
                    self.check_parallelogram(e1, e2, &span, &name)?;
                    vec![(Region::Parallelogram { origin: o, e1, e2 }, name.clone())]
                }
                "triangle" => {
                    let v = self.need(&s.vertices, &span, "vertices", kind)?;
                    if v.get_ref().len() != 3 {
                        return self.err(v.span(), format!("a triangle needs exactly 3 vertices, got {}", v.get_ref().len()));
                    }
                    let p: Vec<DVec3> = v.get_ref().iter().map(|a| DVec3::from_array(*a)).collect();
                    if p.iter().any(|x| !x.is_finite() || x.abs().max_element() > MAX_COORDINATE) {
                        return self.err(v.span(), "triangle vertices must be finite numbers of magnitude at most 1e12");
                    }
                    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
                    if is_degenerate(e1, e2) {
                        return self.err(v.span(), format!("triangle '{name}' is degenerate (zero area): its vertices are collinear or repeated"));
                    }
                    vec![(Region::Triangle { v0: p[0], e1, e2 }, name.clone())]
                }
                "disk" => {
                    let c = self.vec3(self.need(&s.center, &span, "center", kind)?, "center")?;
                    let n = self.unit(self.need(&s.normal, &span, "normal", kind)?, "normal")?;
                    let r = self.need(&s.radius, &span, "radius", kind)?;
                    let r = self.positive(r, "radius")?;
                    for (v, what) in [(&s.rings, "rings"), (&s.sectors, "sectors")] {
                        if let Some(v) = v {
                            self.count(v, what)?;
                        }
                    }
                    vec![(disk(c, n, r, any_perpendicular(n)), name.clone())]
                }
                "box" => {
                    let lo = self.vec3(self.need(&s.min, &span, "min", kind)?, "min")?;
                    let hi_s = self.need(&s.max, &span, "max", kind)?;
                    let hi = self.vec3(hi_s, "max")?;
                    if (hi - lo).min_element() <= 0.0 {
                        return self.err(hi_s.span(), format!("box '{name}': max must exceed min on every axis (min {lo}, max {hi})"));
                    }
                    let inside = match &s.facing {
                        None => true,
                        Some(f) => match f.get_ref().as_str() {
                            "inside" => true,
                            "outside" => false,
                            other => return self.err(f.span(), format!("facing must be \"inside\" or \"outside\", got \"{other}\"")),
                        },
                    };
                    box_bounds = Some((lo, hi, inside));
                    box_faces(lo, hi, inside)
                        .into_iter()
                        .map(|(r, face)| (r, format!("{name}/{face}")))
                        .collect()
                }
                "mesh" => self.load_mesh(s, &span, &name)?,
                other => {
                    return self.err(
                        s.kind.span(),
                        format!("unknown surface type \"{other}\"; allowed: quad, parallelogram, triangle, disk, box, mesh"),
                    )
                }
            };
            for (region, label) in pieces {
                let part = parts.len();
                let tangent = region.tangent();
                let layout = PatchLayout::new(&region, cut_layout(&region, cut, s), patches.len());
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
                kind: kind.to_string(),
                material,
                parts: first..parts.len(),
                box_bounds,
            });
        }
        if patches.is_empty() && file.luminaires.is_empty() {
            return Err(Error::input(format!(
                "{}: the scene has no surfaces and no luminaires",
                self.path.display()
            )));
        }

        // Luminaires.
        let mut luminaires = Vec::new();
        for (li, ldef) in file.luminaires.iter().enumerate() {
            let span = ldef.span();
            let l = ldef.get_ref();
            let name = l.name.clone().unwrap_or_else(|| format!("luminaire{li}"));
            let flux = self.positive(&l.flux, &format!("luminaire '{name}': flux"))?;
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
                    let r = self.positive(
                        self.need(&l.radius, &span, "radius", "disk luminaire")?,
                        "radius",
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
        if luminaires.is_empty() && !materials.iter().any(|m| m.is_emissive()) {
            return Err(Error::input(format!(
                "{}: nothing emits light: add a [[luminaires]] entry or a material with 'exitance'",
                self.path.display()
            )));
        }

        // Detectors.
        let mut detectors = Vec::new();
        let mut detector_sets: Vec<DetectorSet> = Vec::new();
        for ddef in &file.detectors {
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
                    let pts: Vec<DVec3> =
                        p.get_ref().iter().map(|a| DVec3::from_array(*a)).collect();
                    if pts
                        .iter()
                        .any(|x| !x.is_finite() || x.abs().max_element() > MAX_COORDINATE)
                    {
                        return self.err(
                            p.span(),
                            format!("detector set '{name}': points must be finite numbers of magnitude at most 1e12"),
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
                    if !(1..=10_000).contains(&n1) || !(1..=10_000).contains(&n2) {
                        return self.err(
                            c.span(),
                            format!(
                                "counts must be two integers from 1 to 10000, got [{n1}, {n2}]"
                            ),
                        );
                    }
                    let mut pts = Vec::new();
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
                let on_parts = self.check_detector(p, normal, &name, &span, &parts, &surfaces)?;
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
        if detectors.is_empty() {
            return Err(Error::input(format!(
                "{}: the scene has no detectors; add a [[detectors]] entry (type \"points\" or \"grid\")",
                self.path.display()
            )));
        }

        let regions: Vec<Region> = parts.iter().map(|p| p.region).collect();
        let geometry = Geometry::build(&regions);
        Ok(Scene {
            source: self.path.to_path_buf(),
            materials,
            surfaces,
            parts,
            patches,
            luminaires,
            detectors,
            detector_sets,
            geometry,
        })
    }

    /// Rejects keys that the surface type does not use (they are likely mistakes).
    fn check_keys(&self, s: &SurfaceDef, span: &Range<usize>, kind: &str) -> Result<()> {
        let given: [(&str, bool); 15] = [
            ("origin", s.origin.is_some()),
            ("edge1", s.edge1.is_some()),
            ("edge2", s.edge2.is_some()),
            ("vertices", s.vertices.is_some()),
            ("center", s.center.is_some()),
            ("normal", s.normal.is_some()),
            ("radius", s.radius.is_some()),
            ("min", s.min.is_some()),
            ("max", s.max.is_some()),
            ("facing", s.facing.is_some()),
            ("file", s.file.is_some()),
            ("scale", s.scale.is_some()),
            ("rotate", s.rotate.is_some()),
            ("translate", s.translate.is_some()),
            ("rings", s.rings.is_some() || s.sectors.is_some()),
        ];
        let allowed: &[&str] = match kind {
            "quad" | "parallelogram" => &["origin", "edge1", "edge2"],
            "triangle" => &["vertices"],
            "disk" => &["center", "normal", "radius", "rings"],
            "box" => &["min", "max", "facing"],
            "mesh" => &["file", "scale", "rotate", "translate"],
            _ => return Ok(()),
        };
        for (key, present) in given {
            if present && !allowed.contains(&key) {
                let key = if key == "rings" { "rings/sectors" } else { key };
                return self.err(
                    span.clone(),
                    format!(
                        "a {kind} surface does not take '{key}'; it takes: {}",
                        allowed.join(", ")
                    ),
                );
            }
        }
        Ok(())
    }

    fn surface_cut(&self, s: &SurfaceDef, default: Cut) -> Result<Cut> {
        match (&s.divisions, &s.patch_size) {
            (Some(_), Some(p)) => self.err(p.span(), "give 'divisions' or 'patch_size', not both"),
            (Some(d), None) => {
                let (a, b) = match d.get_ref() {
                    DivisionsDef::One(n) => (*n, *n),
                    DivisionsDef::Two([a, b]) => (*a, *b),
                };
                if !(1..=100_000).contains(&a) || !(1..=100_000).contains(&b) {
                    return self.err(d.span(), "divisions must be integers from 1 to 100000");
                }
                Ok(Cut::Divisions(a as usize, b as usize))
            }
            (None, Some(p)) => Ok(Cut::Size(self.positive(p, "patch_size")?)),
            (None, None) if s.kind.get_ref() == "mesh" => Ok(match default {
                // A mesh is already cut: one patch per triangle unless asked.
                Cut::Divisions(..) => Cut::Divisions(1, 1),
                size => size,
            }),
            (None, None) => Ok(default),
        }
    }

    fn check_parallelogram(
        &self,
        e1: DVec3,
        e2: DVec3,
        span: &Range<usize>,
        name: &str,
    ) -> Result<()> {
        if is_degenerate(e1, e2) {
            return self.err(
                span.clone(),
                format!("'{name}': edge1 {e1} and edge2 {e2} span zero area (one is zero or they are parallel)"),
            );
        }
        Ok(())
    }

    fn load_mesh(
        &self,
        s: &SurfaceDef,
        span: &Range<usize>,
        name: &str,
    ) -> Result<Vec<(Region, String)>> {
        let f = self.need(&s.file, span, "file", "mesh")?;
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
        let scale = match &s.scale {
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
        let rot = match &s.rotate {
            None => DMat3::IDENTITY,
            Some(r) => {
                let d = self.vec3(r, "rotate (degrees about x, y, z)")?;
                DMat3::from_rotation_z(d.z.to_radians())
                    * DMat3::from_rotation_y(d.y.to_radians())
                    * DMat3::from_rotation_x(d.x.to_radians())
            }
        };
        let tr = match &s.translate {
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

fn is_degenerate(e1: DVec3, e2: DVec3) -> bool {
    let l = e1.length() * e2.length();
    l.is_nan() || l <= 0.0 || e1.cross(e2).length() <= 1e-12 * l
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
/// `rings` and `sectors`) asks for.
fn cut_layout(region: &Region, cut: Cut, s: &SurfaceDef) -> Layout {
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
            if let Some(r) = &s.rings {
                rings = (*r.get_ref()).clamp(1, 100_000) as usize;
            }
            if let Some(n) = &s.sectors {
                sectors = (*n.get_ref()).clamp(1, 100_000) as usize;
            }
            (rings, sectors)
        }
    };
    Layout::for_region(region, n1, n2)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every shape: quads (default and [n1, n2] cuts), a triangle, a disk, a box and a
    /// mesh cut further.
    fn all_shapes() -> Scene {
        let obj = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/pyramid.obj");
        let text = format!(
            r#"
[mesh]
divisions = 5

[materials.m]
lambert = 0.5

[[surfaces]]
type = "quad"
origin = [0.0, 0.0, 0.0]
edge1 = [1.0, 0.2, 0.0]
edge2 = [0.3, 0.0, 0.8]
material = "m"

[[surfaces]]
type = "quad"
origin = [0.0, 0.0, 2.0]
edge1 = [1.0, 0.0, 0.0]
edge2 = [0.0, 1.0, 0.0]
divisions = [3, 7]
material = "m"

[[surfaces]]
type = "triangle"
vertices = [[0.0, 0.0, 3.0], [1.0, 0.0, 3.0], [0.2, 0.9, 3.2]]
material = "m"

[[surfaces]]
type = "disk"
center = [0.0, 0.0, 5.0]
normal = [0.2, 0.1, 1.0]
radius = 0.5
material = "m"

[[surfaces]]
type = "disk"
center = [3.0, 0.0, 5.0]
normal = [0.0, 0.0, 1.0]
radius = 0.5
rings = 2
sectors = 7
material = "m"

[[surfaces]]
type = "box"
min = [-3.0, -3.0, -3.0]
max = [-2.0, -1.0, -2.5]
divisions = [2, 3]
facing = "outside"
material = "m"

[[surfaces]]
type = "mesh"
file = "{obj}"
translate = [5.0, 0.0, 0.0]
material = "m"

[[surfaces]]
type = "mesh"
file = "{obj}"
translate = [8.0, 0.0, 0.0]
divisions = 3
material = "m"

[[luminaires]]
type = "disk"
center = [0.5, 0.5, 1.0]
normal = [0.0, 0.0, -1.0]
radius = 0.1
flux = 1.0

[[detectors]]
name = "d"
type = "points"
normal = [0.0, 0.0, 1.0]
points = [[0.5, 0.5, 0.5]]
"#
        );
        Scene::from_str(&text, Path::new("t.toml"), &[]).unwrap()
    }

    #[test]
    fn parts_store_their_patches_in_layout_order() {
        let scene = all_shapes();
        let mut next = 0;
        for (p, part) in scene.parts.iter().enumerate() {
            assert_eq!(part.layout.first, next, "part {p}");
            next += part.layout.len();
            for i in part.layout.patches() {
                assert_eq!(scene.patches[i].part, p);
            }
        }
        assert_eq!(next, scene.patches.len());
    }

    #[test]
    fn locate_of_each_patch_centroid_returns_that_patch() {
        let scene = all_shapes();
        for (i, patch) in scene.patches.iter().enumerate() {
            let layout = &scene.parts[patch.part].layout;
            assert_eq!(
                layout.locate(patch.centroid),
                i,
                "{}",
                scene.parts[patch.part].name
            );
        }
    }

    #[test]
    fn patch_lookup_finds_the_containing_patch_on_every_shape() {
        let scene = all_shapes();
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for (p, part) in scene.parts.iter().enumerate() {
            for _ in 0..2000 {
                let x = part.region.point(uniform(), uniform());
                let k = part.layout.locate(x);
                assert!(
                    part.layout.patches().contains(&k)
                        && scene.patches[k].region.contains_planar(x, 1e-9),
                    "part {p}: {x} not in patch {k}"
                );
            }
        }
    }
}
