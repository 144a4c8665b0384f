//! Links between elements and the refinement oracle (Hanrahan–Salzman–Aupperle 1991).
//!
//! A link (recv ← src) carries the 4×4 block K of eq. 24 with elements in place of
//! patches, integrated by [`region_from_source_with_moment`] (the dense assembly's adaptive rule,
//! visibility included): nothing here forms a kernel or a reflection matrix except
//! through [`crate::transport`]. Where the receiver's material is depolarizing, or
//! the transport is scalar, only the intensity entry K₀₀ is stored.
//!
//! **Oracle.** A candidate pair is linked when its estimated flux error
//!
//!   err = A_r · (B_s.I · ((g_max − g_min) + [0 < V < 1] · g_mean)
//!                + g_mean · max_c |B_c.I − B_s.I|),      g = ρ_r(θi) · F
//!
//! is at most ε·Φ, Φ the scene's emitted flux; otherwise the larger element (by area) is
//! split (the other if the larger cannot be) and its four children pairs are candidates.
//! F = cos_p cos_q A_s / (π d² + A_s) is the point-to-element form factor of a facing
//! disk of the source's area (bounded by 1, exact in the far field), evaluated between 5
//! points of each element (centroid and points near the corners), times the receiver's
//! scalar reflectance at that pair's incidence angle; g_max − g_min is the kernel
//! variation of RenderPark's |ρ ΔK B| oracle (HSA's plain B·F·A, tried first,
//! over-refines far pairs and under-refines the corners: at equal leaf count it was
//! 0.15% off the dense value at the floor centre of the paper room). V is the visibility
//! fraction estimated by 4 × 4 rays between the elements (pairs of parts that provably
//! see each other skip it: V = 1); a partially visible pair adds its whole transfer, so
//! shadow edges are refined. V only steers the refinement: every link whose two elements
//! do not provably see each other whole (an occluder in their shaft) integrates Θ,
//! whatever its 16 rays said (see [`block`]; clustered solves integrate only the pairs
//! with V < 1). Not estimated: the variation of the frame rotation R(φ)
//! across the elements (it moves Q, U only). The last term is the variation of the
//! source's radiosity over its children c (known once a solve has run; new children
//! start from their parent's value): without it a coarse link hands the receiver the
//! source's mean, and the floor centre of the paper room came out 0.35% low. A pair whose integrated
//! block is zero (wholly hidden, or behind) is dropped.
//!
//! **For the detectors (docs/model.md eq. 64).** The threshold ε·Φ is multiplied by
//! [`detector_factor`] w_r ≤ 1 of the receiver, so that no link changes a detector's
//! irradiance by more than c·ε·Φ/A: a small element seen up close by a detector (the
//! underside of a boulder above floor points) is refined although its whole transfer is
//! below ε·Φ.
//!
//! **What a link takes from its source (docs/model.md eqs. 58–59).** A link whose source
//! is split integrates its block over the source's four children and keeps their shares
//! β_c of the intensity transfer and a slope G fitted to them; it transfers
//! Σ_c β_c B_c + G · W_s (W_s the radiosity's first moment within the children) instead of
//! the source's mean, so a leaf's light leaves through a coarse link with (to first
//! order) its own form factor, not its ancestor's: the closed ρ = 0.5 room's flux went
//! from 0.99350 to 1.000145 at ε = 1e-4. The oracle is unchanged (it still bounds the
//! error of the mean).
//!
//! **What a link gives its receiver (docs/model.md eq. 66).** The receiver points that
//! integrate the block also give its first moment, and from it a slope Γ across the
//! receiver ([`Link::recv_slope`]), which the push carries down
//! ([`Hierarchy::push_with_slopes`]): the leaves below a coarse receiver get the linear
//! field of the link instead of its mean. Only between elements that see each other
//! whole (their parts do, or the shaft between the two elements is empty), into
//! receivers nothing stands on ([`block`]).
//!
//! **Determinism.** Each pass evaluates the oracle on its candidates in parallel and
//! collects in candidate order; splits are then applied serially in that order, and the
//! blocks are computed in parallel and collected in order: the same links whatever the
//! number of threads.

use super::elements::{field_at, Hierarchy, Moment};
use crate::geom::bvh::Geometry;
use crate::geom::region::Region;
use crate::optics::material::Material;
use crate::optics::stokes::{Mueller, Stokes};
use crate::radiosity::assembly::{
    region_from_source_with_moment, Accuracy, Receiver, Source, Work,
};
use crate::scene::Scene;
use crate::transport::{kernel, Polarization, Response, SurfacePoint};
use rayon::prelude::*;

/// What a link transfers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Block {
    /// K₀₀ only (depolarizing receiver, or scalar transport).
    Intensity(f64),
    /// The first column K·(1, 0, 0, 0)ᵀ (polarizing receiver, source that radiates
    /// unpolarized light only: its Q, U, V are zero, docs/model.md eq. 65).
    Column(Stokes),
    /// The full 4×4 block.
    Full(Mueller),
}

impl Block {
    #[inline]
    pub fn apply(&self, b: &Stokes) -> Stokes {
        match self {
            Block::Intensity(k) => Stokes::new(k * b[0], 0.0, 0.0, 0.0),
            Block::Column(c) => c * b[0],
            Block::Full(m) => m * b,
        }
    }

    /// K₀₀, the intensity transfer.
    #[inline]
    pub fn intensity(&self) -> f64 {
        match self {
            Block::Intensity(k) => *k,
            Block::Column(c) => c[0],
            Block::Full(m) => m[(0, 0)],
        }
    }

    /// Entry (i, j) of the 4×4 block (zero outside what the variant holds).
    #[inline]
    pub fn entry(&self, i: usize, j: usize) -> f64 {
        match self {
            Block::Intensity(k) => {
                if i == 0 && j == 0 {
                    *k
                } else {
                    0.0
                }
            }
            Block::Column(c) => {
                if j == 0 {
                    c[i]
                } else {
                    0.0
                }
            }
            Block::Full(m) => m[(i, j)],
        }
    }

    /// Whether every entry is zero.
    pub fn is_zero(&self) -> bool {
        match self {
            Block::Intensity(k) => *k == 0.0,
            Block::Column(c) => c.iter().all(|x| *x == 0.0),
            Block::Full(m) => m.iter().all(|x| *x == 0.0),
        }
    }

    /// The sum of two blocks, in the wider of their two forms.
    pub fn sum(&self, other: &Block) -> Block {
        match (self, other) {
            (Block::Intensity(a), Block::Intensity(b)) => Block::Intensity(a + b),
            (Block::Full(_), _) | (_, Block::Full(_)) => Block::Full(Mueller::from_fn(|i, j| {
                self.entry(i, j) + other.entry(i, j)
            })),
            _ => Block::Column(Stokes::from_fn(|i, _| self.entry(i, 0) + other.entry(i, 0))),
        }
    }
}

/// A link from element `src` into element `recv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    pub recv: usize,
    pub src: usize,
    pub block: Block,
    /// Estimated visibility fraction (1 for pairs of parts that provably see each other).
    pub visibility: f64,
    /// Where the source is split: the fraction β_c of the link's intensity transfer that
    /// comes from each of its four children (docs/model.md eq. 58), the block being the
    /// sum of the children's blocks. `None` for a leaf source, or one whose children
    /// carry no transfer.
    pub split: Option<[f64; 4]>,
    /// With `split`: the relative slope G of the transfer across the source (eq. 58,
    /// 1/m, in the source's plane), fitted to the β_c; zero without a split.
    pub slope: [f64; 3],
    /// Whether the oracle estimated the link's transfer below [`FAINT`] of its threshold,
    /// so that its block is integrated by the faint rules ([`Context::faint_accuracy`]).
    pub faint: bool,
    /// The slope of the block's first column across the receiver (docs/model.md eq. 66,
    /// per world axis, 1/m, in the receiver's plane): the link hands the point x of its
    /// receiver (K + Σ_k Γ_k (x − c_r)_k) applied to the source value, to first order in
    /// the source's I, where the mean K alone spreads it evenly.
    pub recv_slope: Moment,
}

/// What [`split_block`] integrates for a link: its block, the source children's shares
/// and slope (eq. 58), and the receiver slope (eq. 66).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transfer {
    pub block: Block,
    pub split: Option<[f64; 4]>,
    pub slope: [f64; 3],
    pub recv_slope: Moment,
}

impl Link {
    /// The radiosity the link transfers (eq. 59): Σ_c β_c B_c + G · W_s for a split link
    /// (W_s the first moment of the radiosity within the children of s about their own
    /// centroids, [`Hierarchy::within_moments`]), else the source's mean B_s. `b` and `w`
    /// hold every element's pulled radiosity (eq. 44) and moment.
    #[inline]
    pub fn source_value(&self, h: &Hierarchy, b: &[Stokes], w: &[Moment]) -> Stokes {
        self.source_value_with(h, |e| b[e], || w[self.src])
    }

    /// [`Link::source_value`] with each element's radiosity from `b_of` and the source's
    /// within-children moment from `w_of`.
    #[inline]
    pub fn source_value_with(
        &self,
        h: &Hierarchy,
        mut b_of: impl FnMut(usize) -> Stokes,
        w_of: impl FnOnce() -> Moment,
    ) -> Stokes {
        match (self.split, h.elements[self.src].children) {
            (Some(beta), Some(c)) => {
                let mut s = Stokes::zeros();
                for (bi, ci) in beta.into_iter().zip(c) {
                    s += b_of(ci) * bi;
                }
                if self.slope != [0.0; 3] {
                    for (wk, gk) in w_of().into_iter().zip(self.slope) {
                        s += wk * gk;
                    }
                }
                s
            }
            _ => b_of(self.src),
        }
    }
}

/// The knobs of the refinement.
#[derive(Clone, Copy, Debug)]
pub struct Refinement {
    /// ε: a link's estimated flux error may be at most ε × the emitted flux.
    pub eps: f64,
}

/// A pair the oracle linked, before its block is integrated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pair {
    pub recv: usize,
    pub src: usize,
    /// The estimated visibility fraction ([`Link::visibility`]).
    pub visibility: f64,
    /// [`Link::faint`].
    pub faint: bool,
}

/// The oracle's decision for a candidate pair.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Decision {
    /// `capped`: the oracle's estimate exceeds the threshold, but neither element may
    /// split further ([`Hierarchy::max_depth`]).
    Link {
        visibility: f64,
        faint: bool,
        capped: bool,
    },
    SplitRecv,
    SplitSrc,
}

/// Source cells a link integrated with visibility may visit (a quarter of them for one
/// receiver point; the dense rules allow 131 072 and 16 384). The oracle bounds a partly
/// visible link's whole transfer by ε·Φ, so its shadow need not be resolved finely, and
/// each cell casts a ray per Gauss point: on the office (270 parts) the dense budget made
/// linking at ε = 3e-2 take 115 s, 1 024 cells 25 s (`--min-depth 0`, back to back).
/// Unoccluded links keep the dense budget: touching walls need it (the paper room's
/// all-leaf hierarchy matches the dense system to 1e-7, tested).
pub const SHADOWED_CELLS_PER_BLOCK: u64 = 1024;

/// What a clustered solve ([`Context::clustered`]) allows a link integrated with
/// visibility: 256 source cells, shadow edges to depth 1, a 3 × 3 shadow probe. Boulder
/// room with a 1 280-triangle mesh (ε = 1e-4, back to back, against the unclustered solve
/// at the dense link rules): with [`SHADOWED_CELLS_PER_BLOCK`] and its rules linking took
/// 7.8 s and the detectors moved by +0.033% on average (0.095% at most); with these 4.5 s
/// and +0.036% (0.095%).
pub const CLUSTERED_SHADOWED_CELLS: u64 = 256;

/// A link whose largest estimated transfer A_r·max ρF·|B_s,I| (the oracle's 5 × 5 point
/// pairs, [`decide`]) is below this fraction of its threshold (ε·Φ, times eq. 64's
/// factor) is *faint*: its block is integrated by [`Context::faint_accuracy`], one Gauss
/// rule over each end with no adaptive splitting, instead of the link rules (whose cells
/// resolve the kernel of touching elements to ~1e-6). Even an error of the size of its
/// whole transfer stays below FAINT·ε·Φ.
///
/// On the 20 480-triangle room the links between adjacent, almost coplanar triangles of
/// the mesh carry almost nothing (60 000 of its 64 000 touching pairs less than 1e-5 of
/// their threshold) and took 60% of the linking's source cells: faint, the linking took
/// 19–20 s instead of 41–44 s, the detectors moved by less than 5e-7. The fraction must be
/// small because faint links are many and the one-rule integral underestimates a peaked
/// kernel (Gauss rules do), so their errors add up: with 1e-3 the office at ε = 1e-3 moved
/// by −0.08% on its floor line, with 1e-5 by less than 1e-8, for the same time on the
/// boulder room. A pair whose 25 estimates are all 0 is never faint: then the estimate says
/// nothing (on the furniture room such pairs, integrated by one rule, moved the detectors
/// by −0.06%).
pub const FAINT: f64 = 1e-5;

/// Gauss order on the receiving end of a faint link ([`FAINT`]): 3 × 3 points (a
/// sector wider than a right angle takes one rule per quarter). The source end takes the
/// order of its distance/size ratio, or 6 where the rules would split it.
pub const FAINT_ORDER: usize = 3;

/// Everything the oracle and the block integrals read.
pub struct Context<'a> {
    pub scene: &'a Scene,
    pub materials: &'a [Material],
    pub polarization: Polarization,
    pub accuracy: &'a Accuracy,
    /// `accuracy` with the refinement budget of a link integrated with visibility
    /// ([`SHADOWED_CELLS_PER_BLOCK`]).
    pub shadowed_accuracy: Accuracy,
    /// The rules of a faint link ([`FAINT`]): no splitting on either end, order
    /// [`FAINT_ORDER`] on the receiver, and Θ tested at every Gauss point when
    /// visibility is in doubt (no shadow-edge cells, no probe).
    pub faint_accuracy: Accuracy,
    /// Material of each part.
    pub part_material: Vec<usize>,
    /// Whether the 16 visibility rays of a pair count its mutually facing point pairs
    /// only (set for clustered solves, [`CLUSTERED_SHADOWED_CELLS`]).
    pub facing_visibility: bool,
    /// Whether every link whose shaft holds an occluder integrates its visibility and
    /// hands its receiver a slope ([`block`], docs/model.md eq. 66); false (clustered
    /// solves) integrates only the links the 16 rays call partly visible and keeps slopes
    /// to pairs of parts that see each other whole.
    pub occluded_links_integrate_visibility: bool,
    /// c of eq. 64 ([`detector_factor`]); 0 leaves the threshold at ε·Φ.
    pub importance: f64,
    /// Per part, the detectors strictly in front of its plane (the only ones eq. 64
    /// reads for its elements).
    pub front_detectors: Vec<Vec<usize>>,
    /// The scene's area A of eq. 64.
    pub total_area: f64,
    /// [`FAINT`] (0: no link is faint).
    pub faint: f64,
    /// Whether links hand their receivers slopes (eq. 66, [`Link::recv_slope`]); false
    /// gives the mean-only links of eq. 46.
    pub receiver_slopes: bool,
}

impl<'a> Context<'a> {
    pub fn new(
        scene: &'a Scene,
        polarization: Polarization,
        accuracy: &'a Accuracy,
        importance: f64,
    ) -> Context<'a> {
        let front_detectors = scene
            .parts
            .iter()
            .map(|p| {
                let scale = p.region.diameter();
                (0..scene.detectors.len())
                    .filter(|&i| {
                        let d = &scene.detectors[i];
                        p.normal.dot(d.position - p.region.anchor()) > 1e-9 * scale
                    })
                    .collect()
            })
            .collect();
        let part_material = scene
            .parts
            .iter()
            .map(|p| scene.surfaces[p.surface].material)
            .collect();
        Context {
            scene,
            materials: &scene.materials,
            polarization,
            accuracy,
            shadowed_accuracy: Accuracy {
                max_cells_per_block: accuracy.max_cells_per_block.min(SHADOWED_CELLS_PER_BLOCK),
                max_cells_per_point: accuracy
                    .max_cells_per_point
                    .min(SHADOWED_CELLS_PER_BLOCK / 4),
                ..*accuracy
            },
            faint_accuracy: Accuracy {
                max_inner_depth: 0,
                max_outer_depth: 0,
                outer_leaf_order: FAINT_ORDER,
                max_shadow_depth: 0,
                min_shadow_depth: 0,
                shadow_probe: 0,
                ..*accuracy
            },
            part_material,
            facing_visibility: false,
            occluded_links_integrate_visibility: true,
            importance,
            front_detectors,
            total_area: scene.total_area(),
            faint: FAINT,
            receiver_slopes: true,
        }
    }

    /// The settings of a clustered solve: [`Context::facing_visibility`] and the cheaper
    /// shadowed rules of [`CLUSTERED_SHADOWED_CELLS`].
    pub fn clustered(mut self) -> Self {
        self.facing_visibility = true;
        self.occluded_links_integrate_visibility = false;
        let a = &mut self.shadowed_accuracy;
        a.max_cells_per_block = a.max_cells_per_block.min(CLUSTERED_SHADOWED_CELLS);
        a.max_cells_per_point = a.max_cells_per_point.min(CLUSTERED_SHADOWED_CELLS / 4);
        a.max_shadow_depth = a.max_shadow_depth.min(1);
        a.shadow_probe = a.shadow_probe.min(1);
        self
    }

    fn geometry(&self) -> &Geometry {
        &self.scene.geometry
    }

    pub fn material_of(&self, h: &Hierarchy, e: usize) -> &Material {
        &self.materials[self.part_material[h.elements[e].part]]
    }
}

/// Whether two elements can exchange light at all: neither lies wholly behind the
/// other's plane (the same quick rejection as [`region_from_source_with_moment`]).
pub fn facing(h: &Hierarchy, r: usize, s: usize) -> bool {
    let (er, es) = (&h.elements[r], &h.elements[s]);
    if er.part == es.part {
        return false;
    }
    let scale = er.region.diameter().max(es.region.diameter());
    let (_, hi) = es.region.plane_extent(er.region.anchor(), h.normal(r));
    let (_, hi2) = er.region.plane_extent(es.region.anchor(), h.normal(s));
    hi > 1e-12 * scale && hi2 > 1e-12 * scale
}

fn surface_point(h: &Hierarchy, e: usize, p: glam::DVec3) -> SurfacePoint<'static> {
    SurfacePoint {
        position: p,
        normal: h.normal(e),
        tangent: h.tangent(e),
        on: &[],
    }
}

/// Visibility fraction between two elements from 4 × 4 rays (every pair of the points
/// at (s, t) ∈ {1/4, 3/4}² of each).
fn visibility(ctx: &Context, h: &Hierarchy, r: usize, s: usize) -> f64 {
    let (er, es) = (&h.elements[r], &h.elements[s]);
    if ctx.geometry().parts_clear(er.part, es.part) {
        return 1.0;
    }
    const Q: [(f64, f64); 4] = [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)];
    let (ron, son) = ([er.part], [es.part]);
    let (nr, ns) = (h.normal(r), h.normal(s));
    let occ = ctx
        .geometry()
        .occluders(&er.region, nr, &ron, &es.region, ns, &son);
    if occ.none() {
        return 1.0;
    }
    let (mut seen, mut facing) = (0usize, 0usize);
    for &(s1, t1) in &Q {
        let p = er.region.point(s1, t1);
        for &(s2, t2) in &Q {
            let q = es.region.point(s2, t2);
            // Clustered solves count the mutually facing pairs only: the others carry no
            // light, and a ray from behind a mesh triangle crosses its own mesh, so that
            // most pairs with a triangle came out partly visible.
            if ctx.facing_visibility && (nr.dot(q - p) <= 0.0 || ns.dot(p - q) <= 0.0) {
                continue;
            }
            facing += 1;
            if occ.visible(p, &ron, q, &son) {
                seen += 1;
            }
        }
    }
    if facing == 0 {
        return 1.0;
    }
    seen as f64 / facing as f64
}

/// The factor w_r ≤ 1 of eq. 64 on the oracle's threshold for a link into `r`: a flux
/// error δΦ in what `r` reflects changes a detector's irradiance by about δΦ · k(d, r),
/// k = cos θ_r cos θ_d / (π d²) the point-to-point kernel between `r`'s centroid and the
/// detector, so a link may change a detector by at most c · ε · Φ / A (A the scene's
/// area, c = [`Context::importance`]): w_r = min(1, c / (A · max_d k(d, r))). The
/// distance is taken at least the element's radius; detectors behind `r`, or that face
/// away from it, are skipped, occlusion is not (the factor can only tighten the test).
/// After Smits, Arvo and Salesin's importance-driven radiosity (1992), with the direct
/// importance only.
pub fn detector_factor(ctx: &Context, h: &Hierarchy, r: usize) -> f64 {
    let list = &ctx.front_detectors[h.elements[r].part];
    if ctx.importance <= 0.0 || list.is_empty() {
        return 1.0;
    }
    let er = &h.elements[r];
    let (p, n) = (er.region.centroid(), h.normal(r));
    let radius = 0.5 * er.region.diameter();
    let mut k_max = 0.0f64;
    for &i in list {
        let d = &ctx.scene.detectors[i];
        let v = d.position - p;
        let dist = v.length();
        let (cos_r, cos_d) = (n.dot(v) / dist, -d.normal.dot(v) / dist);
        if dist > 0.0 && cos_r > 0.0 && cos_d > 0.0 {
            let dd = dist.max(radius);
            k_max = k_max.max(cos_r * cos_d / (std::f64::consts::PI * dd * dd));
        }
    }
    let eta = ctx.total_area * k_max;
    if eta <= ctx.importance {
        1.0
    } else {
        ctx.importance / eta
    }
}

/// [`detector_factor`] of every element, `known` extended to the elements added since
/// (elements are only ever appended, so a factor never changes once computed).
pub fn detector_factors(ctx: &Context, h: &Hierarchy, mut known: Vec<f64>) -> Vec<f64> {
    let new: Vec<f64> = (known.len()..h.len())
        .into_par_iter()
        .map(|e| detector_factor(ctx, h, e))
        .collect();
    known.extend(new);
    known
}

/// The oracle (see the module documentation). `b_node` is the current radiosity
/// estimate of every element, `factors` its [`detector_factor`] (eq. 64); a kept link
/// passes its `known_visibility` instead of casting the 16 rays again.
#[allow(clippy::too_many_arguments)]
fn decide(
    ctx: &Context,
    h: &Hierarchy,
    r: usize,
    s: usize,
    b_node: &[Stokes],
    factors: &[f64],
    threshold: f64,
    known_visibility: Option<f64>,
) -> Decision {
    let (er, es) = (&h.elements[r], &h.elements[s]);
    // Point-to-element form factor estimates F(p → s) = cos_p cos_q A_s / (π d² + A_s)
    // (a facing disk of the source's area) between 5 points of each element.
    const P: [(f64, f64); 5] = [(0.5, 0.5), (0.1, 0.1), (0.9, 0.1), (0.1, 0.9), (0.9, 0.9)];
    // g = ρ(θi)·F per pair of points: the reflectance of a Fresnel receiver varies with
    // the incidence angle as much as the kernel does.
    let material = ctx.material_of(h, r);
    let (mut g_min, mut g_max, mut g_sum) = (f64::INFINITY, 0.0f64, 0.0);
    for &(s1, t1) in &P {
        let pr = surface_point(h, r, er.region.point(s1, t1));
        for &(s2, t2) in &P {
            let ps = surface_point(h, s, es.region.point(s2, t2));
            let d2 = (pr.position - ps.position).length_squared();
            let g = match kernel(&pr, &ps) {
                Some((k, cos_i)) => {
                    let f = (k * std::f64::consts::PI * d2 * es.area
                        / (std::f64::consts::PI * d2 + es.area))
                        .min(1.0);
                    material.reflectance_scalar(cos_i.clamp(0.0, 1.0)) * f
                }
                None => 0.0,
            };
            g_min = g_min.min(g);
            g_max = g_max.max(g);
            g_sum += g;
        }
    }
    let g_mean = g_sum / 25.0;
    let scale = er.area * b_node[s][0].abs();
    // The variation of the source's radiosity over its children: a coarse link hands the
    // receiver the source's mean only.
    let db = match es.children {
        Some(c) => c
            .iter()
            .map(|&ci| (b_node[ci][0] - b_node[s][0]).abs())
            .fold(0.0, f64::max),
        None => 0.0,
    };
    // Kernel variation (RenderPark's |ρ ΔK B|) and source variation; the whole transfer is
    // added below where the visibility is partial.
    let err_smooth = scale * (g_max - g_min) + er.area * g_mean * db;
    let threshold = threshold * factors[r];
    let can_r = er.depth < h.max_depth;
    let can_s = es.depth < h.max_depth;
    // The visibility term only adds to the error, so a pair already over the threshold
    // without it is split without casting its 16 rays (the same decision either way).
    let split_anyway = err_smooth > threshold && (can_r || can_s);
    if !split_anyway {
        // A kept link's pair has the visibility it was linked with (the same rays).
        let vis = known_visibility.unwrap_or_else(|| visibility(ctx, h, r, s));
        let partial = vis > 0.0 && vis < 1.0;
        // As err_smooth with the partial term inside the product: never below err_smooth
        // (rounding is monotonic), the formula the links were always decided by.
        let err =
            scale * ((g_max - g_min) + if partial { g_mean } else { 0.0 }) + er.area * g_mean * db;
        if err <= threshold || (!can_r && !can_s) {
            return Decision::Link {
                capped: err > threshold,
                visibility: vis,
                // Only where the estimate says something: all 25 kernels zero (points
                // that miss each other's hemispheres) or no radiosity yet is no estimate.
                faint: g_max > 0.0 && scale > 0.0 && scale * g_max < ctx.faint * threshold,
            };
        }
    }
    if can_r && (er.area >= es.area || !can_s) {
        Decision::SplitRecv
    } else {
        Decision::SplitSrc
    }
}

/// Refines the candidate pairs to links: repeated oracle passes (splitting elements
/// as decided) until every candidate is linked; returns the linked pairs with their
/// visibility, in a deterministic order.
pub fn refine_pairs(
    ctx: &Context,
    h: &mut Hierarchy,
    mut candidates: Vec<(usize, usize)>,
    b_node: &mut Vec<Stokes>,
    threshold: f64,
) -> Vec<Pair> {
    let mut linked = Vec::new();
    let mut factors = Vec::new();
    // A black receiver reflects none of what it receives (T = ρRk = 0): its pairs would
    // be linked with zero blocks and dropped by [`make_links`] after their integrals.
    candidates.retain(|&(r, _)| ctx.material_of(h, r).reflects());
    while !candidates.is_empty() {
        factors = detector_factors(ctx, h, factors);
        let decisions: Vec<Decision> = {
            let hh: &Hierarchy = h;
            let bn: &[Stokes] = b_node;
            let fs: &[f64] = &factors;
            candidates
                .par_iter()
                .map(|&(r, s)| decide(ctx, hh, r, s, bn, fs, threshold, None))
                .collect()
        };
        let mut next = Vec::new();
        for (&(r, s), d) in candidates.iter().zip(decisions) {
            match d {
                Decision::Link {
                    visibility, faint, ..
                } => linked.push(Pair {
                    recv: r,
                    src: s,
                    visibility,
                    faint,
                }),
                Decision::SplitRecv => {
                    for c in split_with_estimate(h, b_node, r) {
                        if facing(h, c, s) {
                            next.push((c, s));
                        }
                    }
                }
                Decision::SplitSrc => {
                    for c in split_with_estimate(h, b_node, s) {
                        if facing(h, r, c) {
                            next.push((r, c));
                        }
                    }
                }
            }
        }
        candidates = next;
    }
    linked
}

/// Splits `e` (if not yet split); new children start from their parent's radiosity
/// estimate (push of the estimate, eq. 45).
pub(super) fn split_with_estimate(
    h: &mut Hierarchy,
    b_node: &mut Vec<Stokes>,
    e: usize,
) -> [usize; 4] {
    let c = h.split(e);
    while b_node.len() < h.len() {
        let i = b_node.len();
        let p = h.elements[i].parent.expect("new elements are children");
        b_node.push(b_node[p]);
    }
    c
}

/// Whether the existing link still passes the oracle with the estimates `b_node`
/// (`factors` from [`detector_factors`]).
pub fn needs_refinement(
    ctx: &Context,
    h: &Hierarchy,
    l: &Link,
    b_node: &[Stokes],
    factors: &[f64],
    threshold: f64,
) -> bool {
    !matches!(
        decide_kept(ctx, h, l, b_node, factors, threshold),
        Decision::Link { .. }
    )
}

/// The oracle's decision for a kept link, from the visibility it was linked with.
fn decide_kept(
    ctx: &Context,
    h: &Hierarchy,
    l: &Link,
    b_node: &[Stokes],
    factors: &[f64],
    threshold: f64,
) -> Decision {
    decide(
        ctx,
        h,
        l.recv,
        l.src,
        b_node,
        factors,
        threshold,
        Some(l.visibility),
    )
}

/// Whether the oracle would refine link `l` at `threshold` but neither of its elements
/// may split ([`Hierarchy::max_depth`]): its error then exceeds what the threshold
/// allows, and the difference of two levels (eq. 68) cannot see it, since both keep the
/// link as it is.
pub fn capped_by_depth(
    ctx: &Context,
    h: &Hierarchy,
    l: &Link,
    b_node: &[Stokes],
    factors: &[f64],
    threshold: f64,
) -> bool {
    let (er, es) = (&h.elements[l.recv], &h.elements[l.src]);
    if er.depth < h.max_depth || es.depth < h.max_depth {
        return false;
    }
    matches!(
        decide_kept(ctx, h, l, b_node, factors, threshold),
        Decision::Link { capped: true, .. }
    )
}

/// The block of each linked pair (in parallel, collected in order); zero blocks are
/// dropped.
pub fn make_links(ctx: &Context, h: &Hierarchy, pairs: &[Pair]) -> Vec<Link> {
    pairs
        .par_iter()
        .filter_map(|p| {
            let t = split_block(ctx, h, p.recv, p.src, p.visibility, p.faint);
            (!t.block.is_zero()).then_some(Link {
                recv: p.recv,
                src: p.src,
                block: t.block,
                visibility: p.visibility,
                split: t.split,
                slope: t.slope,
                faint: p.faint,
                recv_slope: t.recv_slope,
            })
        })
        .collect()
}

/// Recomputes, as split links (eq. 58), the links whose source has been split since
/// they were made (by the refinement of other pairs); in parallel, in place.
pub fn split_new_sources(ctx: &Context, h: &Hierarchy, links: &mut [Link]) {
    links.par_iter_mut().for_each(|l| {
        if l.split.is_none() && h.elements[l.src].children.is_some() {
            let t = split_block(ctx, h, l.recv, l.src, l.visibility, l.faint);
            l.block = t.block;
            l.split = t.split;
            l.slope = t.slope;
            l.recv_slope = t.recv_slope;
        }
    });
}

/// The block of the link r ← s and, where s is split, the children's shares of it and
/// the slope fitted to them (docs/model.md eq. 58): K_rs = Σ_c K_rc over the four
/// children c of s (each with its own factor of eq. 57), β_c = (K_rc)₀₀ / (K_rs)₀₀, and G
/// the least-squares solution of β_c = a_c (1 + G · (x_c − x_s)) (a_c = A_c / A_s, x the
/// centroids), scaled down where it would make the transfer negative across the source
/// (max_c 2 |G · (x_c − x_s)| ≤ 1). A leaf source gives [`block`], no shares, no slope.
pub fn split_block(
    ctx: &Context,
    h: &Hierarchy,
    r: usize,
    s: usize,
    visibility: f64,
    faint: bool,
) -> Transfer {
    let Some(children) = h.elements[s].children else {
        let (block, moment) = block(ctx, h, r, s, visibility, faint);
        return Transfer {
            block,
            split: None,
            slope: [0.0; 3],
            recv_slope: receiver_slope(h, r, block.intensity(), &moment),
        };
    };
    let parts = children.map(|c| block(ctx, h, r, c, visibility, faint));
    let total: f64 = parts.iter().map(|p| p.0.intensity()).sum();
    // A child covered whole gives Intensity(0) even into a polarizing receiver: the sum
    // takes the widest of the children's forms.
    let sum = parts[1..].iter().fold(parts[0].0, |acc, b| acc.sum(&b.0));
    let mut moment = [Stokes::zeros(); 3];
    for (_, m) in &parts {
        for k in 0..3 {
            moment[k] += m[k];
        }
    }
    let recv_slope = receiver_slope(h, r, sum.intensity(), &moment);
    if total <= 0.0 {
        return Transfer {
            block: sum,
            split: None,
            slope: [0.0; 3],
            recv_slope,
        };
    }
    let beta = parts.map(|b| b.0.intensity() / total);
    Transfer {
        block: sum,
        split: Some(beta),
        slope: slope(h, s, &children, &beta),
        recv_slope,
    }
}

/// Γ of eq. 66 from the first moment m of the block's first column over the receiver r
/// ([`region_from_source_with_moment`]): the least-squares linear fit, Γ = M⁻¹ m with M
/// = (1/A_r) ∫ (x − c_r)(x − c_r)ᵀ dA in the plane of r (4 × 4 Gauss points), scaled down
/// where it would make the transfer negative across the receiver
/// (max_c 2 |Γ_I · (x_c − c_r)| ≤ K₀₀ over r's four would-be children c, as the source
/// slope of eq. 58). Zero where K₀₀ ≤ 0 or the fit is singular.
fn receiver_slope(h: &Hierarchy, r: usize, k00: f64, m: &Moment) -> Moment {
    let zero = [Stokes::zeros(); 3];
    if k00 <= 0.0 || !k00.is_finite() || m.iter().all(|v| v[0] == 0.0) {
        return zero;
    }
    let region = &h.elements[r].region;
    let (t, u) = (h.tangent(r), h.normal(r).cross(h.tangent(r)));
    let c = region.centroid();
    let mut mm = [[0.0f64; 2]; 2];
    let mut area = 0.0;
    region.for_each_gauss(4, |p, w| {
        let d = p - c;
        let q = [d.dot(t), d.dot(u)];
        for i in 0..2 {
            for j in 0..2 {
                mm[i][j] += w * q[i] * q[j];
            }
        }
        area += w;
    });
    if area <= 0.0 {
        return zero;
    }
    for row in mm.iter_mut() {
        for v in row.iter_mut() {
            *v /= area;
        }
    }
    // The moment along t and u, per Stokes component.
    let Some([g1, g2]) = solve_2x2(&mm, [field_at(m, t), field_at(m, u)]) else {
        return zero;
    };
    let mut g = [
        g1 * t.x + g2 * u.x,
        g1 * t.y + g2 * u.y,
        g1 * t.z + g2 * u.z,
    ];
    let gi = glam::DVec3::new(g[0][0], g[1][0], g[2][0]);
    let reach = region
        .split4()
        .iter()
        .map(|ch| 2.0 * gi.dot(ch.centroid() - c).abs())
        .fold(0.0, f64::max);
    if reach > k00 {
        let f = k00 / reach;
        for v in g.iter_mut() {
            *v *= f;
        }
    }
    if g.iter().all(|v| v.iter().all(|x| x.is_finite())) {
        g
    } else {
        zero
    }
}

/// x of m x = rhs for a 2 × 2 m (the normal equations of the in-plane fits of eqs. 58
/// and 66, per component of T), by Cramer's rule; None where m is singular.
fn solve_2x2<T>(m: &[[f64; 2]; 2], rhs: [T; 2]) -> Option<[T; 2]>
where
    T: Copy
        + std::ops::Mul<f64, Output = T>
        + std::ops::Sub<Output = T>
        + std::ops::Div<f64, Output = T>,
{
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    if det.abs() <= 1e-300 || det.is_nan() {
        return None;
    }
    Some([
        (rhs[0] * m[1][1] - rhs[1] * m[0][1]) / det,
        (rhs[1] * m[0][0] - rhs[0] * m[1][0]) / det,
    ])
}

/// The least-squares G of [`split_block`], in the plane of s (tangent t, bitangent n × t).
fn slope(h: &Hierarchy, s: usize, children: &[usize; 4], beta: &[f64; 4]) -> [f64; 3] {
    let t = h.tangent(s);
    let u = h.normal(s).cross(t);
    let (xs, area) = (h.elements[s].region.centroid(), h.elements[s].area);
    let (mut m, mut rhs) = ([[0.0f64; 2]; 2], [0.0f64; 2]);
    let mut offsets = [glam::DVec3::ZERO; 4];
    for (k, (&c, &b)) in children.iter().zip(beta).enumerate() {
        let a = h.elements[c].area / area;
        let d = h.elements[c].region.centroid() - xs;
        offsets[k] = d;
        let p = [a * d.dot(t), a * d.dot(u)];
        for i in 0..2 {
            for j in 0..2 {
                m[i][j] += p[i] * p[j];
            }
            rhs[i] += p[i] * (b - a);
        }
    }
    let Some([g1, g2]) = solve_2x2(&m, rhs) else {
        return [0.0; 3];
    };
    let mut g = t * g1 + u * g2;
    let reach = offsets
        .iter()
        .map(|d| 2.0 * g.dot(*d).abs())
        .fold(0.0, f64::max);
    if reach > 1.0 {
        g /= reach;
    }
    if g.is_finite() {
        g.to_array()
    } else {
        [0.0; 3]
    }
}

/// K_rs of eq. 24 between two elements, by the dense assembly's integral. Visibility is
/// tested inside the integral unless the two elements provably see each other whole
/// (their parts do, or the shaft between them is empty); clustered solves
/// ([`Context::occluded_links_integrate_visibility`] false) also skip it where the 16
/// rays of [`visibility`] all pass. Since 15f999a (2026-12-24; docs/hierarchical-log.md) integrating every
/// occluded link took the furniture room from 0.31% / 0.97% / 0.58% to 0.24% / 0.76% /
/// 0.25% of Monte Carlo at ε = 1e-4 (largest single detector outside the umbra / in it /
/// on the work plane), at 1.08 × the time (5.57 s against 5.14 s, interleaved). A link
/// whose 16 rays are all blocked is integrated with visibility too, not dropped: an element partly
/// under a box standing on it has its sample points under the box and still sends and
/// receives through its exposed part (eq. 57); dropping such links left the furniture room
/// 0.48% / 0.67% / 0.31% below Monte Carlo (floor line, under the table, work plane; ε =
/// 1e-4), integrating them 0.20% / 0.24% / 0.22%, for 40% more linking time (on the
/// office it moved the floor line under the desks from +2.2% to +4.7% above Monte Carlo
/// at ε = 1e-3, not understood: docs/hierarchical-log.md). The oracle
/// counts a partial link's whole transfer as its error, so penumbrae are refined by
/// splitting elements, not by the integral. With the block, the first moment of its
/// first column over the receiver (eq. 66, [`region_from_source_with_moment`]), zero
/// where the link keeps no receiver slope.
pub fn block(
    ctx: &Context,
    h: &Hierarchy,
    r: usize,
    s: usize,
    visibility: f64,
    faint: bool,
) -> (Block, Moment) {
    let (er, es) = (&h.elements[r], &h.elements[s]);
    let (ron, son) = ([er.part], [es.part]);
    let material = ctx.material_of(h, r);
    let recv = Receiver {
        region: er.region,
        normal: h.normal(r),
        tangent: h.tangent(r),
        on: &ron,
        material,
    };
    let src = Source {
        region: es.region,
        normal: h.normal(s),
        tangent: h.tangent(s),
        on: &son,
        unpolarized: ctx.material_of(h, s).radiates_unpolarized(),
    };
    let clear = ctx.geometry().parts_clear(er.part, es.part);
    // Θ = 1 between every pair of points: the parts' table, or an empty shaft between the
    // two elements. Anything else integrates Θ, however many of the oracle's 16 rays
    // passed (a pair whose rays all pass may still be partly hidden: integrated as
    // unoccluded, such links sent the boxed closed room 0.13% more flux than it received,
    // docs/hierarchical-log.md, 15f999a), and then its slope is that of the shadowed field.
    let check = if ctx.occluded_links_integrate_visibility {
        !clear && !shaft_is_empty(ctx, h, r, s)
    } else {
        visibility < 1.0 && !clear
    };
    // A source partly covered by a solid radiates its mean radiosity (which counts the
    // covered part as 0, eq. 44) from its exposed part only: eq. 57's factor A_s/A_s^exp.
    let uncover = uncover_factor(ctx.geometry(), &son, &es.region, es.area);
    if uncover == 0.0 {
        // All covered: dropped by `make_links`.
        return (Block::Intensity(0.0), [Stokes::zeros(); 3]);
    }
    let accuracy = if faint {
        &ctx.faint_accuracy
    } else if check {
        &ctx.shadowed_accuracy
    } else {
        ctx.accuracy
    };
    let (k, m) = region_from_source_with_moment(
        &recv,
        ctx.polarization,
        &src,
        ctx.geometry(),
        check,
        accuracy,
        &mut Work::default(),
    );
    let k = k * uncover;
    let mut m = m.map(|v| v * uncover);
    // The slope is the least-squares linear fit of the link's field across the receiver,
    // shadow included where Θ was integrated (eq. 66). Without that (clustered solves)
    // only pairs of parts that see each other whole get one: a pair the 16 rays call
    // unoccluded may still be partly hidden (docs/hierarchical-log.md, "Receiver
    // slopes"). No slope where a solid stands on the receiver: a linear field cannot
    // follow the solid's edge.
    let slope_allowed = ctx.occluded_links_integrate_visibility || clear;
    if !ctx.receiver_slopes
        || !slope_allowed
        || uncover_factor(ctx.geometry(), &ron, &er.region, er.area) != 1.0
    {
        m = [Stokes::zeros(); 3];
    }
    let block = if Response::Surface(material).intensity_only(ctx.polarization) {
        for v in m.iter_mut() {
            *v = Stokes::new(v[0], 0.0, 0.0, 0.0);
        }
        Block::Intensity(k[(0, 0)])
    } else if src.unpolarized {
        Block::Column(k.column(0).into_owned())
    } else {
        Block::Full(k)
    };
    (block, m)
}

/// Whether no part can block any segment between elements `r` and `s`: the shaft
/// between them ([`Geometry::occluders`], conservative) holds no occluder.
fn shaft_is_empty(ctx: &Context, h: &Hierarchy, r: usize, s: usize) -> bool {
    let (er, es) = (&h.elements[r], &h.elements[s]);
    ctx.geometry()
        .occluders(
            &er.region,
            h.normal(r),
            &[er.part],
            &es.region,
            h.normal(s),
            &[es.part],
        )
        .none()
}

/// A_e / A_e^exp (docs/model.md eq. 57): the whole area of an element over the area of its
/// exposed part (the pieces `Geometry::exposed` leaves where solids stand on it); exactly 1
/// for an uncovered element, 0 for an element covered whole.
pub fn uncover_factor(geometry: &Geometry, on: &[usize], region: &Region, area: f64) -> f64 {
    let pieces = geometry.exposed(on, region);
    if let [only] = pieces.as_ref() {
        if only == region {
            return 1.0;
        }
    }
    let exposed: f64 = pieces.iter().map(Region::area).sum();
    if exposed > 0.0 {
        area / exposed
    } else {
        0.0
    }
}
