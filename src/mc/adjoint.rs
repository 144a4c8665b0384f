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
use crate::optics::stokes::{Mueller, Stokes};
use crate::transport::{
    detector_block, detector_link, detector_response, link, reflection_block, transfer, Direction,
    Response,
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

/// A luminaire as the adjoint walks see it.
struct Lum {
    index: usize,
    /// (Φ / A_l) s_e · A_l = Φ s_e (unpolarized Φ in scalar transport).
    emission: Stokes,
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
            .map(|(index, l)| Lum {
                index,
                emission: if scalar {
                    Stokes::new(l.flux, 0.0, 0.0, 0.0)
                } else {
                    l.stokes * (l.flux / l.stokes[0])
                },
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
        let emission = ctx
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
        Setup {
            lums,
            part_lum_clear,
            det_lum_clear,
            emission,
        }
    }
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
            if let Some(lk) = detector_link(det, frame, &src) {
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
        let Some(lk) = detector_link(det, frame, &vertex) else {
            return (vertices, connections); // the back of a surface
        };
        // Pᵀ_1 = (R k)ᵀ / k: transport's adjoint detector block without its kernel.
        let mut pt: Mueller = detector_block(pol, Direction::Adjoint, &lk);
        let mut vpart = first_part;
        loop {
            vertices += 1;
            if vertices > MAX_COLLISIONS {
                break; // counted by the block, which then fails the run
            }
            self.relocate(&mut vertex, vpart, rng);
            let material = &scene.materials[self.part_material[vpart]];
            // Emission on arrival (eq. 41).
            let e = &setup.emission[vpart];
            if e[0] > 0.0 {
                *out += pt.tr_mul(e);
            }
            // Next-event estimates of the luminaires (eq. 40).
            for (j, lum) in setup.lums.iter().enumerate() {
                let src = self.luminaire_point(lum.index, rng);
                let position = src.position;
                connections += 1;
                if let Some(lk) = link(&vertex, &src) {
                    if setup.part_lum_clear[vpart * nl + j]
                        || self
                            .geom
                            .visible(vertex.position, vertex.on, position, src.on)
                    {
                        let t = transfer(Response::Surface(material), pol, Direction::Forward, &lk);
                        *out += pt.tr_mul(&(t * lum.emission));
                    }
                }
            }
            // Continue by the cosine: r_{n+1} with density k(r_n, r_{n+1}).
            let Some((next, next_part)) = self.next_vertex(&vertex, rng) else {
                break; // escaped
            };
            // Light travels r_{n+1} → r_n: the link into the current vertex.
            let Some(lk) = link(&vertex, &next) else {
                break; // r_n lies behind r_{n+1}'s surface: k = 0
            };
            pt = reflection_block(material, pol, Direction::Adjoint, &lk) * pt;
            // Russian roulette on P_00 (P_00 = 1 at the start).
            let p00 = pt[(0, 0)];
            if p00 < ROULETTE {
                let survive = p00 / ROULETTE;
                if survive.is_nan() || survive <= 0.0 || uniform(rng) >= survive {
                    break;
                }
                pt /= survive;
            }
            vertex = next;
            vpart = next_part;
        }
        (vertices, connections)
    }
}
