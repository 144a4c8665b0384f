//! The scene as a neutral JSON description (`polarad export --format json`), for other
//! codes to load a benchmark case without polarad's scene format or its binding: every
//! reflecting part as an explicit quad, triangle or disk after all transforms (boxes as
//! six quads, meshes as their triangles), every material with the parameters of
//! docs/model.md eq. 16, every luminaire with its shape, flux, exitance and Stokes state
//! in its exit frames (eq. 3), and every detector with its Stokes frame spelled out
//! (eqs. 3–4, 10, 48). The format is specified in docs/reference/benchmark-format.md;
//! [`SceneJson`] reads back with serde.

use crate::geom::region::Region;
use crate::optics::frames::FrameConvention;
use crate::optics::Polarization;
use crate::report::records::scene_fingerprint;
use crate::scene::Scene;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The `format` field: what the file is.
pub const SCENE_JSON_FORMAT: &str = "polarad-scene";

/// The version of the layout below; a reader refuses a version it does not know.
pub const SCENE_JSON_VERSION: u32 = 1;

/// The whole file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SceneJson {
    /// Always [`SCENE_JSON_FORMAT`].
    pub format: String,
    /// [`SCENE_JSON_VERSION`].
    pub format_version: u32,
    /// The scene file as given on the command line, and its `--set` overrides.
    pub scene: String,
    pub overrides: Vec<String>,
    /// The fingerprint `solve` and `mc` write into summary.json for this scene.
    pub scene_fingerprint: String,
    /// "polarized" (eq. 16) or "scalar" (polarization-blind, eq. 17: `--scalar`).
    pub transport: String,
    pub units: Units,
    /// The Stokes conventions every Stokes vector of the file and of the results uses.
    pub conventions: Conventions,
    pub counts: Counts,
    pub materials: Vec<MaterialJson>,
    pub surfaces: Vec<SurfaceJson>,
    pub parts: Vec<PartJson>,
    pub luminaires: Vec<LuminaireJson>,
    /// The detectors' frame convention, shared by all of them.
    pub detector_frame: DetectorFrameJson,
    pub detectors: Vec<DetectorJson>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Units {
    pub length: String,
    pub flux: String,
    pub irradiance: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Conventions {
    /// Eq. 1 in words: the frame, the time factor and I, Q, U, V.
    pub stokes: String,
    /// Eqs. 3–4: the meridian frame of a direction at a surface.
    pub meridian_frame: String,
    /// Eqs. 5–6: the rotation between two frames of one direction.
    pub rotation: String,
    /// How surfaces, luminaires and detectors see each other (eq. 20's Θ).
    pub visibility: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Counts {
    pub materials: usize,
    pub surfaces: usize,
    pub parts: usize,
    /// Patches of polarad's own cut (not needed to use the file; for reference).
    pub patches: usize,
    pub luminaires: usize,
    pub detectors: usize,
}

/// A material: ρ(θi) = a·M_F(θi; η) + (1 − a)·ρ_d·E11 (eq. 16), M_F of eqs. 11–14.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MaterialJson {
    pub index: usize,
    pub name: String,
    /// The reflection model in words, with its equation numbers.
    pub model: String,
    /// a of eq. 16 (Fresnel fraction).
    pub fresnel_fraction_a: f64,
    /// ρ_d of eq. 16 (Lambertian reflectance).
    pub lambert_rho_d: f64,
    /// η = n + ik of eqs. 11–12.
    pub ior_n: f64,
    pub ior_k: f64,
    /// The weights of eq. 16: w_F = a, w_L = (1 − a)·ρ_d.
    pub weight_fresnel: f64,
    pub weight_lambert: f64,
    /// Own Lambertian Stokes exitance B_e (flux per area, exit meridian frames; eq. 18),
    /// zero when the material does not emit.
    pub exitance: [f64; 4],
}

/// A surface of the file: a named group of parts sharing a material.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SurfaceJson {
    pub index: usize,
    pub name: String,
    /// The type in the scene file: quad, triangle, disk, box or mesh.
    pub kind: String,
    pub material: usize,
    /// Its parts: indices first..end (end excluded) into `parts`.
    pub parts: [usize; 2],
    /// A box's faces face "inside" (a room) or "outside" (a solid block); absent else.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub facing: Option<String>,
}

/// A planar part: the unit every code intersects rays with.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PartJson {
    pub index: usize,
    pub name: String,
    pub surface: usize,
    pub material: usize,
    /// "quad", "triangle", "disk" or "sector"; the keys below that the shape uses are
    /// present, the others absent.
    pub shape: String,
    /// Unit normal: the lit (reflecting) side.
    pub normal: [f64; 3],
    /// Unit tangent in the plane: the frame fallback of eq. 4 for light along the normal.
    pub tangent: [f64; 3],
    pub area: f64,
    /// quad: origin + s·edge1 + t·edge2 (s, t ∈ [0, 1]); normal = edge1 × edge2 normalized.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edge1: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edge2: Option<[f64; 3]>,
    /// quad (4, counter-clockwise about the normal) and triangle (3) corners.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vertices: Option<Vec<[f64; 3]>>,
    /// disk and sector: centre, radius (outer), in-plane unit axes u, v (normal = u × v).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis_u: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis_v: Option<[f64; 3]>,
    /// sector only: inner radius and the angle range (radians from u towards v).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inner_radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angles: Option<[f64; 2]>,
    /// A face of a solid (a box facing outside): where another part lies on it back to
    /// back, the covered points neither receive nor send light (docs/model.md eq. 52).
    pub solid_face: bool,
}

/// A Lambertian luminaire (eqs. 21, 23): it emits from its front (normal) side, neither
/// reflects nor blocks light.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct LuminaireJson {
    pub index: usize,
    pub name: String,
    /// "disk" or "rectangle".
    pub shape: String,
    pub normal: [f64; 3],
    /// The exit frames' fallback for light along the normal (eq. 4).
    pub tangent: [f64; 3],
    pub area: f64,
    pub flux: f64,
    /// Φ / A, flux per area.
    pub exitance: f64,
    /// Normalized Stokes state s_e (I = 1) in the exit meridian frames.
    pub stokes: [f64; 4],
    /// (Φ / A)·s_e: the Stokes exitance (eq. 21).
    pub stokes_exitance: [f64; 4],
    /// The frame `stokes` is given in, in words.
    pub frame: String,
    /// rectangle: origin + s·edge1 + t·edge2, normal = edge1 × edge2 normalized.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edge1: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edge2: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vertices: Option<Vec<[f64; 3]>>,
    /// disk: centre, radius, in-plane unit axes u (= tangent) and v, normal = u × v.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis_u: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis_v: Option<[f64; 3]>,
}

/// The detectors' frame convention.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DetectorFrameJson {
    /// "meridian" (eq. 3 with N = n_d) or "axis" (eq. 10).
    pub convention: String,
    /// For "axis": the fixed axis a as given; absent for "meridian".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<[f64; 3]>,
    /// The frame in words: s, p, the signs of Q, U and V.
    pub description: String,
}

/// A detector point: Stokes irradiance from its front (normal) side.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DetectorJson {
    /// 0-based, the row order of detectors.csv and reference.csv.
    pub index: usize,
    /// Its detector set in the scene file.
    pub name: String,
    pub position: [f64; 3],
    pub normal: [f64; 3],
    /// Fallback of eq. 4 (meridian) or eq. 48 (axis) for light along the reference axis.
    pub tangent: [f64; 3],
    /// A in s = normalize(A × d): n_d for the meridian convention, the unit axis a for
    /// the axis convention (d the propagation direction, towards the detector).
    pub reference_axis: [f64; 3],
}

fn arr(v: DVec3) -> [f64; 3] {
    v.to_array()
}

const STOKES_TEXT: &str = "docs/model.md eq. 1: a Stokes vector (I, Q, U, V) is given in a frame (x, y) perpendicular to the propagation direction d with y = d x x (right-handed about d); with the field Re[(E_x x + E_y y) e^{+i w t}], I = |E_x|^2 + |E_y|^2, Q = |E_x|^2 - |E_y|^2, U = 2 Re(E_x E_y*), V = 2 Im(E_x* E_y) (Mitsuba 3's convention). Q > 0: field along x; U > 0: field along (x + y)/sqrt 2; V > 0: E_y leads E_x by 90 degrees (E_y = i E_x), the field turning from x towards -y.";

const MERIDIAN_TEXT: &str = "docs/model.md eqs. 3-4: the meridian frame of a unit direction d at a point of unit normal N has x = s = normalize(N x d) and y = p = d x s, for light arriving (incidence frame) and leaving (exit frame) alike; when |N x d| < 1e-9 the tangent t is used instead: s = normalize(t - (t.d) d).";

const ROTATION_TEXT: &str = "docs/model.md eqs. 5-6: a Stokes vector in the frame with x-axis x1 is expressed in the frame with x-axis x2 (same d) by R(phi) = [[1,0,0,0],[0,cos 2phi,sin 2phi,0],[0,-sin 2phi,cos 2phi,0],[0,0,0,1]], phi = atan2((x1 x x2).d, x1.x2). Every contribution to a detector is rotated into the detector's frame of its own direction before it is summed.";

const VISIBILITY_TEXT: &str = "docs/model.md eq. 20: two points exchange light when the segment between them meets no part (other than the parts they lie on) and each lies strictly in front of the other's plane (luminaires and parts emit and reflect from their normal side only; parts block light from both sides; luminaires neither reflect nor block). Reflection: every part reflects diffusely in direction (eq. 2): radiance B/pi in every outgoing direction, given in that direction's exit meridian frame, with B = rho(theta_i) applied to the incident Stokes vector in its incidence meridian frame (eqs. 16, 19).";

const MATERIAL_MODEL: &str = "docs/model.md eq. 16: rho(theta_i) = a M_F(theta_i; eta) + (1 - a) rho_d E11, E11 = diag(1, 0, 0, 0); M_F = [[A, B, 0, 0], [B, A, 0, 0], [0, 0, C, -S], [0, 0, S, C]] (eq. 13) with A = (Rs + Rp)/2, B = (Rs - Rp)/2, C = Re(r_p r_s*), S = -Im(r_p r_s*) (eq. 14, sign of S as stated there) from r_s = (c - eta cos t)/(c + eta cos t), r_p = (eta c - cos t)/(eta c + cos t), cos t = sqrt(1 - (1 - c^2)/eta^2) principal branch (eqs. 11-12), c = cos theta_i; applied in the incidence meridian frame, its result leaving in the exit meridian frame of every outgoing direction; scalar transport (eq. 17): rho11 = a A(theta_i) + (1 - a) rho_d and Q = U = V = 0";

fn meridian_description() -> String {
    "meridian: for light arriving at the detector along the unit propagation direction d \
(pointing towards the detector, from the +normal side), the frame is x = s = normalize(n_d \
x d), y = p = d x s (docs/model.md eq. 3 with N = n_d); when |n_d x d| < 1e-9 the \
detector's tangent t gives s = normalize(t - (t.d) d) (eq. 4). Q > 0: the field is \
perpendicular to the plane through n_d and d (s-polarized with respect to the detector \
plane); Q < 0: in that plane (p); U > 0: along (s + p)/sqrt 2; V > 0 as in eq. 1. I and V \
do not depend on the frame."
        .to_string()
}

fn axis_description() -> String {
    "axis: for light arriving along the unit propagation direction d (towards the \
detector), x = s = normalize(a x d), y = d x s (docs/model.md eq. 10), a the fixed axis \
(its sign does not matter); when |a x d| < 1e-9 the detector's tangent made \
perpendicular to a (or its normal, when the tangent is within 45 degrees of a) gives s \
(eq. 48). Q > 0: the field is perpendicular to the plane through a and d; U > 0: along \
(s + y)/sqrt 2; V > 0 as in eq. 1. I and V do not depend on the frame."
        .to_string()
}

/// The keys of a part's or a luminaire's shape that its region fills (the others stay
/// absent), written once for [`PartJson`] and [`LuminaireJson`].
#[derive(Default)]
struct ShapeKeys {
    shape: String,
    origin: Option<[f64; 3]>,
    edge1: Option<[f64; 3]>,
    edge2: Option<[f64; 3]>,
    vertices: Option<Vec<[f64; 3]>>,
    center: Option<[f64; 3]>,
    radius: Option<f64>,
    axis_u: Option<[f64; 3]>,
    axis_v: Option<[f64; 3]>,
    inner_radius: Option<f64>,
    angles: Option<[f64; 2]>,
}

impl ShapeKeys {
    /// The keys of `r`; `parallelogram` names its shape when it is one ("quad" for a
    /// part, "rectangle" for a luminaire). A full disk is "disk", any other sector
    /// "sector" with its inner radius and angles (a luminaire's is always a full disk).
    fn of(r: &Region, parallelogram: &str) -> Self {
        let mut k = ShapeKeys::default();
        match *r {
            Region::Parallelogram { origin, e1, e2 } => {
                k.shape = parallelogram.into();
                k.origin = Some(arr(origin));
                k.edge1 = Some(arr(e1));
                k.edge2 = Some(arr(e2));
                k.vertices = Some(vec![
                    arr(origin),
                    arr(origin + e1),
                    arr(origin + e1 + e2),
                    arr(origin + e2),
                ]);
            }
            Region::Triangle { v0, e1, e2 } => {
                k.shape = "triangle".into();
                k.vertices = Some(vec![arr(v0), arr(v0 + e1), arr(v0 + e2)]);
            }
            Region::Sector {
                center,
                u,
                v,
                r0,
                r1,
                th0,
                th1,
            } => {
                let full = r0 == 0.0 && (th1 - th0 - 2.0 * PI).abs() <= 1e-12;
                k.shape = if full { "disk" } else { "sector" }.into();
                k.center = Some(arr(center));
                k.radius = Some(r1);
                k.axis_u = Some(arr(u));
                k.axis_v = Some(arr(v));
                if !full {
                    k.inner_radius = Some(r0);
                    k.angles = Some([th0, th1]);
                }
            }
        }
        k
    }
}

impl SceneJson {
    /// The description of `scene` as loaded with `overrides`, for `polarization`
    /// transport.
    pub fn from_scene(scene: &Scene, overrides: &[String], polarization: Polarization) -> Self {
        let scalar = polarization == Polarization::Scalar;
        let materials = scene
            .materials
            .iter()
            .enumerate()
            .map(|(index, m)| {
                let (w_f, w_l) = m.mix_weights();
                MaterialJson {
                    index,
                    name: m.name.clone(),
                    model: MATERIAL_MODEL.to_string(),
                    fresnel_fraction_a: m.fresnel_fraction,
                    lambert_rho_d: m.lambert,
                    ior_n: m.ior_n,
                    ior_k: m.ior_k,
                    weight_fresnel: w_f,
                    weight_lambert: w_l,
                    exitance: [m.exitance[0], m.exitance[1], m.exitance[2], m.exitance[3]],
                }
            })
            .collect();
        let surfaces = scene
            .surfaces
            .iter()
            .enumerate()
            .map(|(index, s)| SurfaceJson {
                index,
                name: s.name.clone(),
                kind: s.kind.clone(),
                material: s.material,
                parts: [s.parts.start, s.parts.end],
                facing: s
                    .box_bounds
                    .map(|(_, _, inside)| if inside { "inside" } else { "outside" }.to_string()),
            })
            .collect();
        let parts = scene
            .parts
            .iter()
            .enumerate()
            .map(|(index, part)| {
                let surf = &scene.surfaces[part.surface];
                let k = ShapeKeys::of(&part.region, "quad");
                PartJson {
                    index,
                    name: part.name.clone(),
                    surface: part.surface,
                    material: surf.material,
                    shape: k.shape,
                    normal: arr(part.normal),
                    tangent: arr(part.tangent),
                    area: part.region.area(),
                    origin: k.origin,
                    edge1: k.edge1,
                    edge2: k.edge2,
                    vertices: k.vertices,
                    center: k.center,
                    radius: k.radius,
                    axis_u: k.axis_u,
                    axis_v: k.axis_v,
                    inner_radius: k.inner_radius,
                    angles: k.angles,
                    solid_face: matches!(surf.box_bounds, Some((_, _, false))),
                }
            })
            .collect();
        let luminaires = scene
            .luminaires
            .iter()
            .enumerate()
            .map(|(index, l)| {
                let s = if scalar {
                    crate::optics::stokes::Stokes::new(1.0, 0.0, 0.0, 0.0)
                } else {
                    l.stokes
                };
                let m = l.flux / l.area;
                let k = ShapeKeys::of(&l.region, "rectangle");
                LuminaireJson {
                    index,
                    name: l.name.clone(),
                    shape: k.shape,
                    normal: arr(l.normal),
                    tangent: arr(l.tangent),
                    area: l.area,
                    flux: l.flux,
                    exitance: m,
                    stokes: [s[0], s[1], s[2], s[3]],
                    stokes_exitance: [m * s[0], m * s[1], m * s[2], m * s[3]],
                    frame: "exit meridian frames (docs/model.md eq. 3 with N = the luminaire's \
normal, d the direction of emission): s = normalize(N x d), p = d x s; for d along N the \
tangent gives s (eq. 4). The same state leaves in every direction, radiance (Phi / A) s_e / pi."
                        .to_string(),
                    origin: k.origin,
                    edge1: k.edge1,
                    edge2: k.edge2,
                    vertices: k.vertices,
                    center: k.center,
                    radius: k.radius,
                    axis_u: k.axis_u,
                    axis_v: k.axis_v,
                }
            })
            .collect();
        let frame = scene.detector_frame();
        let detector_frame = match frame {
            FrameConvention::Meridian => DetectorFrameJson {
                convention: "meridian".into(),
                axis: None,
                description: meridian_description(),
            },
            FrameConvention::Axis(a) => DetectorFrameJson {
                convention: "axis".into(),
                axis: Some(arr(a)),
                description: axis_description(),
            },
        };
        let detectors = scene
            .detectors
            .iter()
            .enumerate()
            .map(|(index, d)| DetectorJson {
                index,
                name: scene.detector_sets[d.set].name.clone(),
                position: arr(d.position),
                normal: arr(d.normal),
                tangent: arr(d.tangent),
                reference_axis: match frame {
                    FrameConvention::Meridian => arr(d.normal),
                    FrameConvention::Axis(a) => arr(a.normalize()),
                },
            })
            .collect();
        SceneJson {
            format: SCENE_JSON_FORMAT.to_string(),
            format_version: SCENE_JSON_VERSION,
            scene: scene.source.display().to_string(),
            overrides: overrides.to_vec(),
            scene_fingerprint: scene_fingerprint(scene),
            transport: if scalar { "scalar" } else { "polarized" }.to_string(),
            units: Units {
                length: "scene units (metres by convention)".into(),
                flux: "the luminaires' flux units (W or lm)".into(),
                irradiance: "flux per square scene unit (W/m^2, or lux for lm and m)".into(),
            },
            conventions: Conventions {
                stokes: STOKES_TEXT.into(),
                meridian_frame: MERIDIAN_TEXT.into(),
                rotation: ROTATION_TEXT.into(),
                visibility: VISIBILITY_TEXT.into(),
            },
            counts: Counts {
                materials: scene.materials.len(),
                surfaces: scene.surfaces.len(),
                parts: scene.parts.len(),
                patches: scene.patches.len(),
                luminaires: scene.luminaires.len(),
                detectors: scene.detectors.len(),
            },
            materials,
            surfaces,
            parts,
            luminaires,
            detector_frame,
            detectors,
        }
    }
}
