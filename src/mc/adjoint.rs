//! Adjoint (detector-side) walks, and the combined estimator (MODEL.md §8, eqs. 36–42).
//!
//! A path starts at the detector r_d, goes in a cosine-distributed direction about n_d to
//! the first hit r_1 (area density exactly k(r_d, r_1), so no pdf appears) and carries the
//! 4×4 importance P of eq. 39, kept transposed as in `transport`'s adjoint direction:
//!
//!   Pᵀ_1     = R(φ(r_d, r_1))ᵀ
//!   Pᵀ_{n+1} = (ρ_{r_n}(θi(r_n, r_{n+1})) · R(φ(r_n, r_{n+1})))ᵀ · Pᵀ_n
//!            = reflection_block(material at r_n, Adjoint, link r_{n+1} → r_n) · Pᵀ_n
//!
//! At every vertex r_n (n ≥ 1) the sources are estimated: each luminaire by one uniform
//! point r_l on it (eq. 40: P_n · ρ R k(r_n, r_l) · (Φ/A_l) s_e · A_l, when Θ = 1) and the
//! surface's own exitance on arrival (eq. 41: P_n · B_e(r_n)). The detector's direct term
//! E_lum(r_d) is estimated the same way from r_d (R k, no ρ). Luminaires neither reflect
//! nor block, so no continuation ray ever reaches one and nothing is counted twice.
//! Russian roulette acts on P_00 (P is a product of Mueller matrices of physical
//! operations and rotations, so |P_ij| ≤ P_00, and P_00 = 1 at the start): below
//! [`super::ROULETTE`] the path survives with probability P_00 / ROULETTE and is divided
//! by it. In patch mode every vertex is moved to a uniform point of its patch before it
//! estimates and continues (eq. 35); the link that updates P uses the true hit point.
//!
//! Frames: P's rows come out in the detector's own frames (meridian or a fixed axis),
//! because the first factor is the very `detector_link(detector, frame, r_1)` rotation
//! that the forward local estimate uses.
//!
//! **What a walk is.** For [`Estimator::Adjoint`] one walk is one path from *every*
//! detector (the walk's score x_w has one independent path per detector), so N walks cost
//! about N × detectors paths, and `_se` comes from the spread over the N paths of each
//! detector. For [`Estimator::Combined`] one walk is one forward walk plus one adjoint
//! path per detector, their scores summed.
//!
//! **Combined** (eq. 42): the integral of eq. 22 (and E_lum, eq. 23) is split by the
//! distance of the first point r' (surface point or luminaire point) from the detector.
//! Forward local estimates score only nodes with |r' − r_d| ≥ δ, where k ≤ 1/(π δ²) is
//! bounded; adjoint paths score only when their first point lies within δ (a path whose
//! first hit is farther stops at once, after one ray). The two parts estimate disjoint
//! pieces of the same integral, each unbiasedly, so their sum is unbiased, and both have
//! bounded weights, so the variance is finite for every detector, on a wall or in a
//! corner included. δ = [`COMBINED_SPLIT`] × the scene's size.

use super::{luminaire_point_clear, scene_scale, uniform, Ctx, MAX_COLLISIONS, ROULETTE};
use crate::optics::stokes::{Mueller, Rotator, Stokes};
use crate::transport::{
    detector_block, detector_link, detector_response, intensity_transfer, kernel, link,
    reflection_block, transfer, Direction, Link, Response, SurfacePoint,
};
use rand_pcg::Pcg64;

/// Which walks estimate the detectors.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Estimator {
    /// Walks from the sources with local estimates at every detector (MODEL.md §7).
    #[default]
    Forward,
    /// Walks from each detector carrying 4×4 importance (MODEL.md §8).
    Adjoint,
    /// Both, split by distance to the detector (MODEL.md eq. 42): finite variance
    /// everywhere.
    Combined,
}

impl Estimator {
    /// "forward", "adjoint" or "combined".
    pub fn name(&self) -> &'static str {
        match self {
            Estimator::Forward => "forward",
            Estimator::Adjoint => "adjoint",
            Estimator::Combined => "combined",
        }
    }

    pub fn parse(s: &str) -> Option<Estimator> {
        match s {
            "forward" => Some(Estimator::Forward),
            "adjoint" => Some(Estimator::Adjoint),
            "combined" => Some(Estimator::Combined),
            _ => None,
        }
    }
}

/// The combined estimator's split distance δ as a fraction of the scene's size
/// (the largest coordinate or extent; 1 for the unit room).
pub const COMBINED_SPLIT: f64 = 0.1;

/// Unpolarized light of unit intensity.
const E0: Stokes = Stokes::new(1.0, 0.0, 0.0, 0.0);

/// A luminaire as the adjoint walks see it.
struct Lum {
    index: usize,
    /// (Φ / A_l) s_e · A_l = Φ s_e (unpolarized Φ in scalar transport).
    emission: Stokes,
    /// Q = U = V = 0: its links need no frame rotation (R(φ)·e0 = e0).
    unpolarized: bool,
}

/// What the adjoint walks need, precomputed once.
pub(super) struct Setup {
    lums: Vec<Lum>,
    /// Θ = 1 known for every point of part p and every point of luminaire j: [p·nl + j].
    part_lum_clear: Vec<bool>,
    /// Θ = 1 known between detector d and every point of luminaire j: [d·nl + j].
    det_lum_clear: Vec<bool>,
    /// B_e of each part (its material's exitance; unpolarized in scalar transport).
    emission: Vec<Stokes>,
    /// Per part: only the intensity leaves it whatever arrives (ρ = ρ11·E11: a
    /// depolarizing material, or scalar transport), so frames are irrelevant there.
    intensity_only: Vec<bool>,
    /// Per part: `intensity_only` and B_e unpolarized, so the importance P_1 of a path
    /// whose first hit lies on it only ever acts on unpolarized light.
    plain_arrival: Vec<bool>,
}

impl Setup {
    pub(super) fn new(ctx: &Ctx) -> Setup {
        let scene = ctx.scene;
        let scalar = ctx.polarization.is_scalar();
        let lums: Vec<Lum> = scene
            .luminaires
            .iter()
            .enumerate()
            .filter(|(_, l)| l.flux > 0.0)
            .map(|(index, l)| {
                let emission = if scalar {
                    Stokes::new(l.flux, 0.0, 0.0, 0.0)
                } else {
                    l.stokes * (l.flux / l.stokes[0])
                };
                Lum {
                    index,
                    emission,
                    unpolarized: emission.fixed_rows::<3>(1).iter().all(|&c| c == 0.0),
                }
            })
            .collect();
        let eps = 1e-9 * scene_scale(scene);
        let mut part_lum_clear = Vec::new();
        for p in 0..scene.parts.len() {
            for lum in &lums {
                let l = &scene.luminaires[lum.index];
                part_lum_clear.push(ctx.geom.set_part_clear(&l.region, l.normal, &l.on_parts, p));
            }
        }
        let mut det_lum_clear = Vec::new();
        for d in 0..scene.detectors.len() {
            for lum in &lums {
                det_lum_clear.push(luminaire_point_clear(scene, lum.index, d, eps));
            }
        }
        let emission: Vec<Stokes> = ctx
            .part_material
            .iter()
            .map(|&m| {
                let e = scene.materials[m].exitance;
                if e[0] > 0.0 {
                    if scalar {
                        Stokes::new(e[0], 0.0, 0.0, 0.0)
                    } else {
                        e
                    }
                } else {
                    Stokes::zeros()
                }
            })
            .collect();
        let intensity_only: Vec<bool> = ctx
            .part_material
            .iter()
            .map(|&m| Response::Surface(&scene.materials[m]).intensity_only(ctx.polarization))
            .collect();
        let plain_arrival = intensity_only
            .iter()
            .zip(&emission)
            .map(|(&i, e)| i && e.fixed_rows::<3>(1).iter().all(|&c| c == 0.0))
            .collect();
        Setup {
            lums,
            part_lum_clear,
            det_lum_clear,
            emission,
            intensity_only,
            plain_arrival,
        }
    }
}

/// The importance P of a path (eq. 39), in the cheapest exact form.
///
/// `Full` keeps Pᵀ (as `transport`'s adjoint blocks produce it). Once the path has left
/// a depolarizing surface (ρ = ρ11·E11, eq. 16 with a = 0, or any surface in scalar
/// transport) P is rank one: P_{n+1} = P_n·ρ11 E11·R(φ) = ρ11 (P_n e0) e0ᵀ, since
/// e0ᵀ·R(φ) = e0ᵀ (eq. 6). It is then kept as P = u·vᵀ, u = P_n e0 fixed for the rest of
/// the path and v updated by v ← (ρR)ᵀ v: a matrix–vector product per vertex instead of
/// a matrix product, and none at all (v stays ∝ e0) while the surfaces stay
/// depolarizing. Both forms are the same matrix; only the arithmetic differs.
#[derive(Clone, Copy)]
enum Importance {
    Full(Mueller),
    RankOne { u: Stokes, v: Stokes },
}

impl Importance {
    /// P·s.
    #[inline]
    fn apply(&self, s: &Stokes) -> Stokes {
        match self {
            Importance::Full(pt) => pt.tr_mul(s),
            Importance::RankOne { u, v } => u * v.dot(s),
        }
    }

    /// P·e0: what P makes of unpolarized light of unit intensity.
    #[inline]
    fn column0(&self) -> Stokes {
        match self {
            Importance::Full(pt) => pt.row(0).transpose(),
            Importance::RankOne { u, v } => u * v[0],
        }
    }

    /// P_00, the roulette's norm.
    #[inline]
    fn p00(&self) -> f64 {
        match self {
            Importance::Full(pt) => pt[(0, 0)],
            Importance::RankOne { u, v } => u[0] * v[0],
        }
    }

    #[inline]
    fn divide(&mut self, f: f64) {
        match self {
            Importance::Full(pt) => *pt /= f,
            Importance::RankOne { v, .. } => *v /= f,
        }
    }
}

/// A link r' → r that carries only the kernel and the incidence cosine: exact wherever
/// the light it transfers is unpolarized, since R(φ)·e0 = e0 (eq. 6), or where the
/// receiving end keeps only the intensity (ρ11·E11·R(φ) = ρ11·E11). None when k = 0, as
/// [`link`] (the same sign tests, `transport::kernel`).
#[inline]
fn intensity_link(recv: &SurfacePoint, src: &SurfacePoint) -> Option<Link> {
    kernel(recv, src).map(|(k, cos)| Link {
        kernel: k,
        cos_incidence: cos,
        rotation: Rotator::IDENTITY,
    })
}

impl Ctx<'_> {
    /// One adjoint path from every detector, each path's score added into `acc[d]`.
    /// Returns (surface vertices, luminaire connections made).
    pub(super) fn adjoint_paths(&self, rng: &mut Pcg64, acc: &mut [Stokes]) -> (u64, u64) {
        let (mut vertices, mut connections) = (0u64, 0u64);
        for (d, a) in acc.iter_mut().enumerate() {
            let (v, c) = self.adjoint_path(d, rng, a);
            vertices += v;
            connections += c;
        }
        (vertices, connections)
    }

    /// One adjoint path from detector `d` (docs/model.md eqs. 39–41); in the combined
    /// estimator only its part nearer than δ to the detector (eq. 42).
    fn adjoint_path(&self, d: usize, rng: &mut Pcg64, out: &mut Stokes) -> (u64, u64) {
        let setup = self.adjoint.as_ref().expect("adjoint set-up");
        let scene = self.scene;
        let pol = self.polarization;
        let nl = setup.lums.len();
        let det = &self.detectors[d];
        let frame = &self.frames[d];
        let near_only = self.near2 > 0.0;
        let (mut vertices, mut connections) = (0u64, 0u64);

        // n = 0: the luminaires' direct term E_lum(r_d) (eq. 23), R k (Φ/A) s_e A.
        for (j, lum) in setup.lums.iter().enumerate() {
            if self.is_near(lum.index, d) {
                continue; // estimated from the detector's side (eq. 50)
            }
            let src = self.luminaire_point(lum.index, rng);
            let position = src.position;
            if near_only && det.position.distance_squared(position) >= self.near2 {
                continue; // the forward walks' share
            }
            connections += 1;
            let lk = if lum.unpolarized {
                intensity_link(det, &src)
            } else {
                detector_link(det, frame, &src)
            };
            if let Some(lk) = lk {
                if setup.det_lum_clear[d * nl + j]
                    || self.geom.visible(det.position, det.on, position, src.on)
                {
                    *out += detector_response(pol, &lk, &lum.emission);
                }
            }
        }

        // The first segment: cosine about n_d, density k(r_d, r_1); P_1 = R(φ(r_d, r_1)).
        let Some((mut vertex, first_part)) = self.next_vertex(det, rng) else {
            return (vertices, connections);
        };
        if near_only && det.position.distance_squared(vertex.position) >= self.near2 {
            return (vertices, connections); // the forward walks' share
        }
        // Where r_1's surface keeps only the intensity and emits unpolarized light, P_1
        // only ever acts on unpolarized vectors, and R(φ)·e0 = e0: P_1 ≡ e0·e0ᵀ there.
        let mut p = if setup.plain_arrival[first_part] {
            if kernel(det, &vertex).is_none() {
                return (vertices, connections); // the back of a surface
            }
            Importance::RankOne { u: E0, v: E0 }
        } else {
            let Some(lk) = detector_link(det, frame, &vertex) else {
                return (vertices, connections); // the back of a surface
            };
            // Pᵀ_1 = (R k)ᵀ / k: transport's adjoint detector block without its kernel.
            Importance::Full(detector_block(pol, Direction::Adjoint, &lk))
        };
        let mut vpart = first_part;
        loop {
            vertices += 1;
            if vertices > MAX_COLLISIONS {
                break; // counted by the block, which then fails the run
            }
            self.relocate(&mut vertex, vpart, rng);
            let material = &scene.materials[self.part_material[vpart]];
            let surface = Response::Surface(material);
            let plain = setup.intensity_only[vpart];
            // Emission on arrival (eq. 41).
            let e = &setup.emission[vpart];
            if e[0] > 0.0 {
                *out += p.apply(e);
            }
            // Next-event estimates of the luminaires (eq. 40).
            for (j, lum) in setup.lums.iter().enumerate() {
                let src = self.luminaire_point(lum.index, rng);
                let position = src.position;
                connections += 1;
                let lk = if plain || lum.unpolarized {
                    intensity_link(&vertex, &src)
                } else {
                    link(&vertex, &src)
                };
                if let Some(lk) = lk {
                    if setup.part_lum_clear[vpart * nl + j]
                        || self
                            .geom
                            .visible(vertex.position, vertex.on, position, src.on)
                    {
                        if plain {
                            // ρ R k s_e = ρ11 k s_e.I e0.
                            let w = intensity_transfer(surface, lk.cos_incidence, lk.kernel);
                            *out += p.column0() * (w * lum.emission[0]);
                        } else {
                            let t = transfer(surface, pol, Direction::Forward, &lk);
                            *out += p.apply(&(t * lum.emission));
                        }
                    }
                }
            }
            // Continue by the cosine: r_{n+1} with density k(r_n, r_{n+1}).
            let Some((next, next_part)) = self.next_vertex(&vertex, rng) else {
                break; // escaped
            };
            // Light travels r_{n+1} → r_n: the link into the current vertex.
            if plain {
                // P_{n+1} = P_n ρ11 E11 R = ρ11 (P_n e0) e0ᵀ.
                let Some((_, cos)) = kernel(&vertex, &next) else {
                    break; // r_n lies behind r_{n+1}'s surface: k = 0
                };
                let w = intensity_transfer(surface, cos, 1.0);
                p = match p {
                    Importance::Full(pt) => Importance::RankOne {
                        u: pt.row(0).transpose(),
                        v: E0 * w,
                    },
                    Importance::RankOne { u, v } => Importance::RankOne {
                        u,
                        v: E0 * (w * v[0]),
                    },
                };
            } else {
                let Some(lk) = link(&vertex, &next) else {
                    break; // r_n lies behind r_{n+1}'s surface: k = 0
                };
                let block = reflection_block(material, pol, Direction::Adjoint, &lk);
                match &mut p {
                    Importance::Full(pt) => *pt = block * *pt,
                    Importance::RankOne { v, .. } => *v = block * *v,
                }
            }
            // Russian roulette on P_00 (P_00 = 1 at the start).
            let p00 = p.p00();
            if p00 < ROULETTE {
                let survive = p00 / ROULETTE;
                if survive.is_nan() || survive <= 0.0 || uniform(rng) >= survive {
                    break;
                }
                p.divide(survive);
            }
            vertex = next;
            vpart = next_part;
        }
        (vertices, connections)
    }
}
