//! Validation: the file format ([`super::schema`]) → the validated [`Scene`], section by
//! section (materials, surfaces, luminaires, detectors), each error at the line and column
//! of the value (or the item) it rejects.

mod detectors;
mod luminaires;
mod materials;
mod overlap;
mod surfaces;

use super::limits::{DEFAULT_DIVISIONS, MAX_COORDINATE, MAX_DIVISIONS, MIN_RADIUS};
use super::overrides::Line;
use super::schema::SceneFile;
use super::Scene;
use crate::error::{at_span, line_col, parse_at, Error, Result};
use crate::optics::stokes::{degree_of_polarization, Stokes};
use glam::DVec3;
use std::ops::Range;
use std::path::Path;
use toml::Spanned;

pub(super) struct Builder<'a> {
    pub(super) path: &'a Path,
    pub(super) text: &'a str,
    /// The origin of each line of `text` when overrides changed it.
    pub(super) lines: Option<&'a [Line]>,
    pub(super) overrides: &'a [String],
}

/// How surfaces are cut into patches: divisions per edge, or a target patch size.
#[derive(Clone, Copy)]
enum Cut {
    Divisions(usize, usize),
    Size(f64),
}

impl Builder<'_> {
    fn err<T>(&self, span: Range<usize>, msg: impl AsRef<str>) -> Result<T> {
        Err(self.at(span, msg.as_ref()))
    }

    /// "FILE:LINE:COL: MESSAGE" for a span of `text`, with the line of the file as
    /// written; "FILE: --set 'PATH=VALUE': MESSAGE" for a value that only an override gave;
    /// "FILE:LINE:COL: --set 'PATH=VALUE': MESSAGE" for a value of the file that an
    /// override replaced.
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
            Some(Line::File(l)) => parse_at(self.path, l + 1, col, msg),
            // The file's line, but the value there is the override's.
            Some(Line::Changed(l, i)) => parse_at(
                self.path,
                l + 1,
                col,
                &format!("--set '{}': {msg}", self.overrides[*i]),
            ),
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

    /// A disk radius: finite, from [`MIN_RADIUS`] to [`MAX_COORDINATE`] (so that its
    /// area π r² is positive and finite).
    fn radius(&self, v: &Spanned<f64>, what: &str) -> Result<f64> {
        let r = *v.get_ref();
        let area = std::f64::consts::PI * r * r;
        let ok = (MIN_RADIUS..=MAX_COORDINATE).contains(&r) && area.is_finite() && area > 0.0;
        if !ok {
            return self.err(
                v.span(),
                format!("{what} must be a positive finite number from {MIN_RADIUS:e} to {MAX_COORDINATE:e} (MIN_RADIUS, MAX_COORDINATE), got {r:e}"),
            );
        }
        Ok(r)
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
        if !(1..=MAX_DIVISIONS as i64).contains(&n) {
            return self.err(
                v.span(),
                format!("{what} must be an integer from 1 to {MAX_DIVISIONS}, got {n}"),
            );
        }
        Ok(n as usize)
    }

    /// Parses the (overridden) text into the file format, errors at their position.
    pub(super) fn parse(&self) -> Result<SceneFile> {
        toml::from_str(self.text).map_err(|e| {
            let msg = e.message().trim().to_string();
            match e.span() {
                Some(span) => self.at(span, &msg),
                None => Error::input(format!("{}: {msg}", self.path.display())),
            }
        })
    }

    /// The validated scene, checking the sections in file-format order: `[mesh]`,
    /// materials, surfaces, luminaires, detectors.
    pub(super) fn build(&self, file: SceneFile) -> Result<Scene> {
        let default_cut = self.default_cut(file.mesh.unwrap_or_default())?;
        let materials = self.materials(&file.materials)?;
        let (surfaces, parts, patches) = self.surfaces(file.surfaces, &materials, default_cut)?;
        if patches.is_empty() && file.luminaires.is_empty() {
            return Err(Error::input(format!(
                "{}: the scene has no surfaces and no luminaires",
                self.path.display()
            )));
        }
        let luminaires = self.luminaires(&file.luminaires, &parts)?;
        if luminaires.is_empty() && !materials.list.iter().any(|m| m.is_emissive()) {
            return Err(Error::input(format!(
                "{}: nothing emits light: add a [[luminaires]] entry or a material with 'exitance'",
                self.path.display()
            )));
        }
        let (detectors, detector_sets) = self.detectors(&file.detectors, &parts, &surfaces)?;
        if detectors.is_empty() {
            return Err(Error::input(format!(
                "{}: the scene has no detectors; add a [[detectors]] entry (type \"points\" or \"grid\")",
                self.path.display()
            )));
        }
        let geometry = super::parts_geometry(&parts, &surfaces);
        Ok(Scene {
            source: self.path.to_path_buf(),
            materials: materials.list,
            surfaces,
            parts,
            patches,
            luminaires,
            detectors,
            detector_sets,
            geometry,
            detector_frame: crate::optics::frames::FrameConvention::Meridian,
        })
    }

    /// The line of the file (as written) of a byte offset of `text`.
    fn file_line(&self, pos: usize) -> usize {
        let (line, _) = line_col(self.text, pos);
        match self.lines.and_then(|l| l.get(line - 1)) {
            Some(Line::File(l)) | Some(Line::Changed(l, _)) => l + 1,
            _ => line,
        }
    }

    /// The scene-wide default cut (`[mesh]`), and the span of the value that gives it.
    fn default_cut(
        &self,
        defaults: super::schema::MeshDefaults,
    ) -> Result<(Cut, Option<Range<usize>>)> {
        let span = (defaults.divisions.as_ref().map(|d| d.span()))
            .or_else(|| defaults.patch_size.as_ref().map(|p| p.span()));
        let cut = match (&defaults.divisions, &defaults.patch_size) {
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
        Ok((cut, span))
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
}

/// Whether the parallelogram (or triangle) on e1, e2 has (numerically) zero area.
fn is_degenerate(e1: DVec3, e2: DVec3) -> bool {
    let l = e1.length() * e2.length();
    l.is_nan() || l <= 0.0 || e1.cross(e2).length() <= 1e-12 * l
}

#[cfg(test)]
mod tests {
    use crate::scene::Scene;
    use std::path::Path;

    /// Every shape: quads (default and [n1, n2] cuts), a triangle, a disk, a box and a
    /// mesh cut further.
    fn all_shapes() -> Scene {
        let obj = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/pyramid.obj");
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
