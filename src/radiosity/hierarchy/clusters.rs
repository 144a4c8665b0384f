//! Clusters of parts (Smits–Arvo–Greenberg 1994, Sillion 1995): a tree over the parts so
//! that groups of parts link to each other, or to an element, as one. Without it the first
//! links join every facing pair of parts, O(s²) in the number s of parts (a 20 480-triangle
//! mesh: 4·10⁸ pairs); with it the linking starts from one pair, the whole scene with
//! itself, and splits clusters as the oracle asks (docs/model.md §11).
//!
//! **The approximation (eqs. 60–63).** A cluster has no single exit frame: its members
//! are not coplanar. A link with a cluster at either end carries the **intensity only**,
//! evaluated point to point between the parts of its ends at every application (each part
//! a point at its centroid with its root element's mean radiosity; an element end a point
//! at its centroid):
//! - into an element r from a cluster s: ΔB_r = ρ(θ_r) V Σ_m B_m A_m cos⁺θ_m cos⁺θ_r /
//!   (π d_m²) (eqs. 60–61);
//! - into a cluster from an element s: each part m reflects ρ_h,m V B_s A_s cos⁺θ_s
//!   cos⁺θ_m / (π d²) (eq. 62, ρ_h its material's hemispherical albedo), as unpolarized
//!   radiosity;
//! - into a cluster r from a cluster s: the irradiance at r's centre at normal incidence,
//!   times each part's own cosine toward s's centre (eq. 63);
//! - V is the fraction of 4 × 4 rays between the ends (centroids of the parts facing the
//!   other end, for a cluster) that no part outside both ends blocks.
//!
//! What is lost: the Q, U, V a Fresnel member would give to light arriving through a
//! cluster link, the extent of each part (a point), and occlusion inside a cluster. The
//! oracle therefore counts a cluster link's whole transfer (estimated between the ends'
//! centres) as its error, and accepts it only below ε·Φ, with the ends' bounding spheres
//! apart; everything nearer is split down to elements, which link as before. Applying a
//! link costs the number of parts of its ends; the geometric factors of those terms are
//! computed once per operator into a table (`FactorTable`), where the memory allows.
//!
//! **Invariants.** Clusters are stored parent first (a forward pass pushes, a reverse
//! pass pulls); the members of cluster c are the contiguous parts `order[start..end]`;
//! building, refining and applying are deterministic whatever the thread count.

use super::elements::Hierarchy;
use super::links::{self, Context};
use crate::geom::quadrature::gauss_legendre;
use crate::optics::stokes::Stokes;
use crate::scene::Scene;
use crate::transport::{kernel, SurfacePoint};
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::PI;

/// One end of a link with clusters: a cluster, or an element of a part's quadtree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Node {
    Cluster(usize),
    Element(usize),
}

/// A group of parts.
#[derive(Clone, Debug)]
pub struct Cluster {
    /// Sub-clusters, or the root elements of single parts.
    pub children: Vec<Node>,
    pub parent: Option<usize>,
    /// Centre and radius of a sphere around all its parts (the box's centre and
    /// half-diagonal).
    pub center: DVec3,
    pub radius: f64,
    pub area: f64,
    /// Its parts are `order[start..end]`.
    pub start: usize,
    pub end: usize,
    /// Largest hemispherical albedo among its parts (the oracle's reflectance).
    pub albedo_max: f64,
}

/// The cluster tree over all parts of a scene.
#[derive(Clone, Debug)]
pub struct ClusterTree {
    pub clusters: Vec<Cluster>,
    /// The parts in tree order.
    pub order: Vec<usize>,
    /// Position of each part in `order`.
    rank: Vec<usize>,
    /// Per part: the hemispherical albedo ρ_h = 2 ∫₀¹ ρ(μ) μ dμ of its material (eq. 62).
    pub albedo: Vec<f64>,
    /// Per part: the cluster whose children hold the part's root element.
    pub parent_of_part: Vec<Option<usize>>,
    /// Per part: its centroid, normal and area (the members' terms of eqs. 60–61).
    centroid: Vec<DVec3>,
    normal: Vec<DVec3>,
    part_area: Vec<f64>,
}

/// A member whose diameter exceeds this fraction of its group's box diagonal becomes a
/// child of its own (a room's walls split off first), so that the remaining parts make a
/// compact cluster.
const DOMINANT: f64 = 0.5;

/// The ends of a cluster link must be this many times the sum of their radii apart
/// (their bounding spheres disjoint): nearer, the point-to-point form of eqs. 60–63 is
/// not an estimate of the transfer.
const SEPARATION: f64 = 1.0;

impl ClusterTree {
    /// The tree over the parts of `scene` (root elements `h.roots`): a group splits off
    /// its dominant members ([`DOMINANT`]), or else at the median of its parts' centroids
    /// along the longest axis of their box (ties by part index).
    pub fn build(scene: &Scene, h: &Hierarchy) -> ClusterTree {
        let n = scene.parts.len();
        let albedo: Vec<f64> = (0..n)
            .map(|p| {
                let m = scene.part_material(p);
                gauss_legendre(16)
                    .iter()
                    .map(|&(mu, w)| 2.0 * w * mu * m.reflectance_scalar(mu))
                    .sum()
            })
            .collect();
        let mut tree = ClusterTree {
            clusters: Vec::new(),
            order: (0..n).collect(),
            rank: vec![0; n],
            albedo,
            parent_of_part: vec![None; n],
            centroid: scene.parts.iter().map(|p| p.region.centroid()).collect(),
            normal: scene.parts.iter().map(|p| p.normal).collect(),
            part_area: scene.parts.iter().map(|p| p.region.area()).collect(),
        };
        let bounds: Vec<(DVec3, DVec3)> = scene.parts.iter().map(|p| p.region.bounds()).collect();
        let diam: Vec<f64> = scene.parts.iter().map(|p| p.region.diameter()).collect();
        if n > 1 {
            tree.build_range(0, n, None, &bounds, &diam, h);
        }
        for (i, &p) in tree.order.iter().enumerate() {
            tree.rank[p] = i;
        }
        tree
    }

    fn build_range(
        &mut self,
        start: usize,
        end: usize,
        parent: Option<usize>,
        bounds: &[(DVec3, DVec3)],
        diam: &[f64],
        h: &Hierarchy,
    ) -> Node {
        if end - start == 1 {
            let p = self.order[start];
            self.parent_of_part[p] = parent;
            return Node::Element(h.roots[p]);
        }
        let idx = self.clusters.len();
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for &p in &self.order[start..end] {
            lo = lo.min(bounds[p].0);
            hi = hi.max(bounds[p].1);
        }
        let diag = (hi - lo).length();
        let members = &self.order[start..end];
        let area = members.iter().map(|&p| self.part_area[p]).sum();
        let albedo_max = members.iter().map(|&p| self.albedo[p]).fold(0.0, f64::max);
        self.clusters.push(Cluster {
            children: Vec::new(),
            parent,
            center: (lo + hi) * 0.5,
            radius: diag * 0.5,
            area,
            start,
            end,
            albedo_max,
        });
        let len = end - start;
        // Dominant members first (a stable partition keeps the order deterministic).
        let (dom, rest): (Vec<usize>, Vec<usize>) =
            members.iter().partition(|&&p| diam[p] > DOMINANT * diag);
        let mut children = Vec::new();
        if !dom.is_empty() && (dom.len() < len || len <= 8) {
            let ndom = dom.len();
            self.order[start..start + ndom].copy_from_slice(&dom);
            self.order[start + ndom..end].copy_from_slice(&rest);
            let singles = if ndom == len { len } else { ndom };
            for k in start..start + singles {
                children.push(self.build_range(k, k + 1, Some(idx), bounds, diam, h));
            }
            if singles < len {
                children.push(self.build_range(start + ndom, end, Some(idx), bounds, diam, h));
            }
        } else {
            let (mut clo, mut chi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
            for &p in &self.order[start..end] {
                clo = clo.min(self.centroid[p]);
                chi = chi.max(self.centroid[p]);
            }
            let ext = chi - clo;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let centroid = &self.centroid;
            self.order[start..end].sort_by(|&a, &b| {
                centroid[a][axis]
                    .total_cmp(&centroid[b][axis])
                    .then(a.cmp(&b))
            });
            let mid = start + len / 2;
            children.push(self.build_range(start, mid, Some(idx), bounds, diam, h));
            children.push(self.build_range(mid, end, Some(idx), bounds, diam, h));
        }
        self.clusters[idx].children = children;
        Node::Cluster(idx)
    }

    /// Whether part `part` is a member of cluster `c`.
    #[inline]
    pub fn contains(&self, c: usize, part: usize) -> bool {
        let r = self.rank[part];
        r >= self.clusters[c].start && r < self.clusters[c].end
    }

    /// The parts of cluster `c`.
    pub fn members(&self, c: usize) -> &[usize] {
        &self.order[self.clusters[c].start..self.clusters[c].end]
    }

    /// Σ_m A_m B_m,I cos⁺(n_m · dir) over the parts m of cluster `c`, from their root
    /// elements' pulled radiosities `b`: the oracle's estimate of what the cluster sends
    /// toward `dir` (the links themselves use eq. 60 part by part).
    pub fn emitted(&self, h: &Hierarchy, b: &[Stokes], c: usize, dir: DVec3) -> f64 {
        self.members(c)
            .iter()
            .map(|&p| {
                let cos = self.normal[p].dot(dir);
                if cos > 0.0 {
                    self.part_area[p] * b[h.roots[p]][0] * cos
                } else {
                    0.0
                }
            })
            .sum()
    }

    /// The normal of part `p`.
    pub fn part_normal(&self, p: usize) -> DVec3 {
        self.normal[p]
    }

    /// The irradiance (per unit radiosity I) a surface point `x` with normal `nx` gets
    /// from the part or element at `xs` with normal `ns` and area `a`, taken as a point:
    /// a · k(x, xs) with the kernel of [`crate::transport::kernel`] (eq. 20 without Θ;
    /// eqs. 60–63). Only intensities travel, so the tangents are irrelevant.
    #[inline]
    fn point_factor(xs: DVec3, ns: DVec3, a: f64, x: DVec3, nx: DVec3) -> f64 {
        let point = |position: DVec3, normal: DVec3| SurfacePoint {
            position,
            normal,
            tangent: normal.any_orthonormal_vector(),
            on: &[],
        };
        kernel(&point(x, nx), &point(xs, ns)).map_or(0.0, |(k, _)| a * k)
    }

    fn center(&self, h: &Hierarchy, n: Node) -> DVec3 {
        match n {
            Node::Cluster(c) => self.clusters[c].center,
            Node::Element(e) => h.elements[e].region.centroid(),
        }
    }

    fn radius(&self, h: &Hierarchy, n: Node) -> f64 {
        match n {
            Node::Cluster(c) => self.clusters[c].radius,
            // Every point of an element lies within its diameter of its centroid (half of
            // it is not enough: a triangle's vertices are up to 0.58 of it away).
            Node::Element(e) => h.elements[e].region.diameter(),
        }
    }

    /// Whether some part of cluster `c` has some of the sphere (`center`, `radius`) in
    /// front of its plane: if none has, the cluster and anything inside the sphere
    /// exchange no light.
    fn may_face(&self, c: usize, center: DVec3, radius: f64) -> bool {
        self.members(c)
            .iter()
            .any(|&p| self.normal[p].dot(center - self.centroid[p]) > -radius)
    }

    /// The members' area-weighted mean of cos⁺θ toward the point `toward` (eqs. 60–61).
    fn mean_cosine(&self, c: usize, toward: DVec3) -> f64 {
        let cl = &self.clusters[c];
        let s: f64 = self
            .members(c)
            .iter()
            .map(|&p| {
                let d = toward - self.centroid[p];
                let l = d.length();
                if l == 0.0 {
                    0.0
                } else {
                    self.part_area[p] * (self.normal[p].dot(d) / l).max(0.0)
                }
            })
            .sum();
        s / cl.area
    }

    /// Up to 4 sample points of a link's end, with the normal to test them by: for a
    /// cluster the centroids of members spread over those facing `toward` (a member facing
    /// away sends and receives nothing, eqs. 60–61, and its ray would cross its own mesh),
    /// for an element the points (¼, ¾)² with its normal.
    fn samples(&self, h: &Hierarchy, n: Node, toward: DVec3) -> Vec<(DVec3, Option<DVec3>)> {
        match n {
            Node::Cluster(c) => {
                let facing: Vec<usize> = self
                    .members(c)
                    .iter()
                    .copied()
                    .filter(|&p| self.normal[p].dot(toward - self.centroid[p]) > 0.0)
                    .collect();
                if facing.is_empty() {
                    return Vec::new();
                }
                (0..4)
                    .map(|k| (self.centroid[facing[(2 * k + 1) * facing.len() / 8]], None))
                    .collect()
            }
            Node::Element(e) => {
                const Q: [(f64, f64); 4] = [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)];
                let r = &h.elements[e].region;
                Q.iter()
                    .map(|&(s, t)| (r.point(s, t), Some(h.normal(e))))
                    .collect()
            }
        }
    }

    fn owns(&self, h: &Hierarchy, n: Node, part: usize) -> bool {
        match n {
            Node::Cluster(c) => self.contains(c, part),
            Node::Element(e) => h.elements[e].part == part,
        }
    }

    /// V of eqs. 61–63: the fraction of the rays between the ends' facing sample points
    /// that no part outside both ends blocks (1 where no pair faces: then the cosines of
    /// eqs. 60–63 carry next to nothing).
    fn visibility(&self, ctx: &Context, h: &Hierarchy, a: Node, b: Node) -> f64 {
        let (ca, cb) = (self.center(h, a), self.center(h, b));
        let (pa, pb) = (self.samples(h, a, cb), self.samples(h, b, ca));
        let skip = |part: usize| self.owns(h, a, part) || self.owns(h, b, part);
        let (mut seen, mut pairs) = (0usize, 0usize);
        for &(p, np) in &pa {
            for &(q, nq) in &pb {
                if np.is_some_and(|n| n.dot(q - p) <= 0.0)
                    || nq.is_some_and(|n| n.dot(p - q) <= 0.0)
                {
                    continue;
                }
                pairs += 1;
                if ctx.scene.geometry.visible_unless(p, q, skip) {
                    seen += 1;
                }
            }
        }
        if pairs == 0 {
            return 1.0;
        }
        seen as f64 / pairs as f64
    }

    /// The children of a node (splitting an element).
    fn children(&self, h: &mut Hierarchy, b_node: &mut Vec<Stokes>, n: Node) -> Vec<Node> {
        match n {
            Node::Cluster(c) => self.clusters[c].children.clone(),
            Node::Element(e) => links::split_with_estimate(h, b_node, e)
                .into_iter()
                .map(Node::Element)
                .collect(),
        }
    }
}

/// The oracle's estimate of what a source sends toward `dir`: an element its flux A B_I
/// (its cosine is in the estimate's factor), a cluster [`ClusterTree::emitted`].
#[inline]
fn source_term(tree: &ClusterTree, h: &Hierarchy, b: &[Stokes], n: Node, dir: DVec3) -> f64 {
    match n {
        Node::Cluster(c) => tree.emitted(h, b, c, dir),
        Node::Element(e) => h.elements[e].area * b[e][0],
    }
}

/// A link with a cluster at one end or both (eqs. 60–63), evaluated point to point
/// between the ends' parts (a cluster's members, an element's centroid) at every
/// application: `k` is V times the receiver's reflectance for an element receiver (V for a
/// cluster receiver, whose members reflect with their own albedos).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClusterLink {
    pub recv: Node,
    pub src: Node,
    pub k: f64,
    /// Unit vector from the source's centre toward the receiver's (the oracle's estimate).
    pub dir: [f64; 3],
    pub visibility: f64,
}

/// The oracle's decision for a pair with a cluster.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Decision {
    Link {
        k: f64,
        dir: [f64; 3],
        visibility: f64,
    },
    Drop,
    SplitRecv,
    SplitSrc,
    /// A cluster with itself: every pair of its children.
    SplitBoth,
}

/// For recv ← src without visibility: the receiver's reflectance in the link's factor
/// (ρ(θ) of an element receiver, 1 for a cluster), the estimated reflected flux per unit
/// source term, and the direction from src to recv; `None` where
/// the ends cannot exchange light (one wholly behind the other's plane, or behind the
/// plane of every part of the other).
fn transfer(
    ctx: &Context,
    tree: &ClusterTree,
    h: &Hierarchy,
    a: Node,
    b: Node,
) -> Option<(f64, f64, DVec3)> {
    let (ca, cb) = (tree.center(h, a), tree.center(h, b));
    let (ra, rb) = (tree.radius(h, a), tree.radius(h, b));
    let d = ca - cb;
    let dist2 = d.length_squared();
    let dir = d / dist2.sqrt(); // from the source toward the receiver
    let emit = match b {
        Node::Cluster(c) => {
            if !tree.may_face(c, ca, ra) {
                return None;
            }
            1.0 / PI
        }
        Node::Element(e) => {
            let n = h.normal(e);
            if n.dot(d) <= -ra {
                return None;
            }
            n.dot(dir).max(0.0) / PI
        }
    };
    let (k, reflected) = match a {
        Node::Cluster(c) => {
            if !tree.may_face(c, cb, rb) {
                return None;
            }
            let k = emit / dist2;
            let q = tree.mean_cosine(c, cb);
            (
                1.0,
                k * q * tree.clusters[c].albedo_max * tree.clusters[c].area,
            )
        }
        Node::Element(e) => {
            let n = h.normal(e);
            if n.dot(-d) <= -rb {
                return None;
            }
            let cos = (-n.dot(dir)).max(0.0);
            let rho = ctx.material_of(h, e).reflectance_scalar(cos);
            (rho, rho * emit * cos / dist2 * h.elements[e].area)
        }
    };
    Some((k, reflected, dir))
}

fn decide(
    ctx: &Context,
    tree: &ClusterTree,
    h: &Hierarchy,
    a: Node,
    b: Node,
    b_node: &[Stokes],
    threshold: f64,
) -> Decision {
    if a == b {
        return Decision::SplitBoth;
    }
    let can = |n: Node| match n {
        Node::Cluster(_) => true,
        // An element already split up front still passes its link down.
        Node::Element(e) => h.elements[e].children.is_some() || h.can_split(e),
    };
    let (ra, rb) = (tree.radius(h, a), tree.radius(h, b));
    let split = if can(a) && (ra >= rb || !can(b)) {
        Decision::SplitRecv
    } else {
        Decision::SplitSrc
    };
    let dist = (tree.center(h, a) - tree.center(h, b)).length();
    if dist <= SEPARATION * (ra + rb) {
        return split;
    }
    // A receiver that reflects nothing (every member black) passes no light on: the pair
    // needs no link at any depth. Without this test its transfer below is 0 and the pair
    // was split down to every pair of elements (a black room around a 5000-triangle
    // boulder grew past 23 GB).
    if !reflects(ctx, tree, h, a) {
        return Decision::Drop;
    }
    let Some((k, reflected, dir)) = transfer(ctx, tree, h, a, b) else {
        return Decision::Drop;
    };
    // Facing away at the centres but not wholly behind each other's planes: the ends
    // still exchange light through their other points.
    if k <= 0.0 || reflected <= 0.0 {
        return split;
    }
    // The whole transfer is the error of the approximation (module documentation).
    let err = reflected * source_term(tree, h, b_node, b, dir).abs();
    if err > threshold {
        return split;
    }
    let visibility = tree.visibility(ctx, h, a, b);
    if visibility == 0.0 {
        return Decision::Drop;
    }
    Decision::Link {
        k: k * visibility,
        dir: dir.to_array(),
        visibility,
    }
}

/// Whether receiver `a` reflects any light: its material, or for a cluster the material of
/// one of its parts (largest hemispherical albedo > 0).
fn reflects(ctx: &Context, tree: &ClusterTree, h: &Hierarchy, a: Node) -> bool {
    match a {
        Node::Cluster(c) => tree.clusters[c].albedo_max > 0.0,
        Node::Element(e) => ctx.material_of(h, e).reflects(),
    }
}

/// Refines pairs with a cluster at one end or both: repeated oracle passes until every
/// pair is linked, dropped or split down to two elements. Returns the cluster links and
/// the element pairs (facing, of different parts) for [`links::refine_pairs`], both in a
/// deterministic order.
pub fn refine_pairs(
    ctx: &Context,
    tree: &ClusterTree,
    h: &mut Hierarchy,
    mut candidates: Vec<(Node, Node)>,
    b_node: &mut Vec<Stokes>,
    threshold: f64,
) -> (Vec<ClusterLink>, Vec<(usize, usize)>) {
    let (mut linked, mut elements) = (Vec::new(), Vec::new());
    while !candidates.is_empty() {
        let decisions: Vec<Decision> = {
            let (hh, bn): (&Hierarchy, &[Stokes]) = (h, b_node);
            candidates
                .par_iter()
                .map(|&(a, b)| decide(ctx, tree, hh, a, b, bn, threshold))
                .collect()
        };
        let mut next = Vec::new();
        let mut push = |x: Node, y: Node, h: &Hierarchy| match (x, y) {
            (Node::Element(r), Node::Element(s)) => {
                if r != s && links::facing(h, r, s) {
                    elements.push((r, s));
                }
            }
            _ => next.push((x, y)),
        };
        for (&(a, b), d) in candidates.iter().zip(decisions) {
            match d {
                Decision::Link { k, dir, visibility } => linked.push(ClusterLink {
                    recv: a,
                    src: b,
                    k,
                    dir,
                    visibility,
                }),
                Decision::Drop => {}
                Decision::SplitRecv => {
                    for c in tree.children(h, b_node, a) {
                        push(c, b, h);
                    }
                }
                Decision::SplitSrc => {
                    for c in tree.children(h, b_node, b) {
                        push(a, c, h);
                    }
                }
                Decision::SplitBoth => {
                    let cs = tree.children(h, b_node, a);
                    for &x in &cs {
                        for &y in &cs {
                            push(x, y, h);
                        }
                    }
                }
            }
        }
        candidates = next;
    }
    (linked, elements)
}

/// Whether an existing cluster link still passes the oracle with the estimates `b_node`.
pub fn needs_refinement(
    ctx: &Context,
    tree: &ClusterTree,
    h: &Hierarchy,
    l: &ClusterLink,
    b_node: &[Stokes],
    threshold: f64,
) -> bool {
    !matches!(
        decide(ctx, tree, h, l.recv, l.src, b_node, threshold),
        Decision::Link { .. } | Decision::Drop
    )
}

/// The clustered part of the operator: the tree and its links, applied between the
/// element gather and the element push.
#[derive(Clone, Debug)]
pub struct Clustering {
    pub tree: ClusterTree,
    /// Sorted by (recv, src): the links into clusters first, those into cluster c at
    /// `links[into_cluster[c]..into_cluster[c + 1]]`.
    pub links: Vec<ClusterLink>,
    into_cluster: Vec<usize>,
    /// The factors of every application, computed once ([`FactorTable`]); `None` where
    /// they did not fit the memory allowed.
    table: Option<FactorTable>,
}

/// The geometric factors of the cluster links (eqs. 60–63), fixed while the links are:
/// per link, the terms (element, f) of [`Clustering::link_terms`]; per part, the terms
/// (link, f) of [`Clustering::part_terms`]. Applying the links from the table is a
/// sparse product instead of a kernel evaluation per term: on the 20 480-triangle room
/// 17 million terms at each of the solves' ~110 iterations. The terms are the ones the
/// application would compute, in the same order, so the sums are the same to the bit.
#[derive(Clone, Debug)]
struct FactorTable {
    /// Per link: (root element, f).
    links: Rows,
    /// Per part: (link, f).
    parts: Rows,
}

/// Rows of (index, factor) terms, row i at `start[i]..start[i + 1]`.
#[derive(Clone, Debug)]
struct Rows {
    start: Vec<usize>,
    index: Vec<u32>,
    factor: Vec<f64>,
}

impl Rows {
    /// Two passes over the rows in parallel: the number of terms of each, then the terms
    /// into their places; so the rows are allocated once at their size, and are the same
    /// whatever the thread count.
    fn build(rows: usize, row: impl Fn(usize, &mut dyn FnMut(u32, f64)) + Sync) -> Rows {
        let counts: Vec<usize> = (0..rows)
            .into_par_iter()
            .map(|i| {
                let mut n = 0;
                row(i, &mut |_, _| n += 1);
                n
            })
            .collect();
        let mut start = Vec::with_capacity(rows + 1);
        start.push(0);
        for n in &counts {
            start.push(start.last().expect("not empty") + n);
        }
        let total = start[rows];
        let (mut index, mut factor) = (vec![0u32; total], vec![0.0f64; total]);
        let mut slices = Vec::with_capacity(rows);
        let (mut is, mut fs) = (&mut index[..], &mut factor[..]);
        for &n in &counts {
            let (i0, i1) = std::mem::take(&mut is).split_at_mut(n);
            let (f0, f1) = std::mem::take(&mut fs).split_at_mut(n);
            slices.push((i0, f0));
            (is, fs) = (i1, f1);
        }
        slices
            .into_par_iter()
            .enumerate()
            .for_each(|(i, (is, fs))| {
                let mut k = 0;
                row(i, &mut |j, f| {
                    is[k] = j;
                    fs[k] = f;
                    k += 1;
                });
            });
        Rows {
            start,
            index,
            factor,
        }
    }

    /// Σ over the terms of row i of `value(index) · factor`, in the row's order.
    #[inline]
    fn sum(&self, i: usize, value: impl Fn(usize) -> f64) -> f64 {
        let r = self.start[i]..self.start[i + 1];
        let mut s = 0.0;
        for (&j, &f) in self.index[r.clone()].iter().zip(&self.factor[r]) {
            s += value(j as usize) * f;
        }
        s
    }
}

impl FactorTable {
    fn build(c: &Clustering, h: &Hierarchy) -> FactorTable {
        FactorTable {
            links: Rows::build(c.links.len(), |j, t| {
                c.link_terms(h, &c.links[j], |e, f| t(e as u32, f))
            }),
            parts: Rows::build(c.tree.order.len(), |p, t| {
                c.part_terms(h, p, |j, f| t(j as u32, f))
            }),
        }
    }

    /// Bytes of a table of `terms` terms over `rows` rows (two row lists).
    fn bytes_for(terms: usize, rows: usize) -> u64 {
        (terms * (std::mem::size_of::<u32>() + std::mem::size_of::<f64>())
            + (rows + 2) * std::mem::size_of::<usize>()) as u64
    }

    fn bytes(&self) -> u64 {
        Self::bytes_for(
            self.links.factor.len() + self.parts.factor.len(),
            self.links.start.len() + self.parts.start.len() - 2,
        )
    }
}

impl Clustering {
    /// The clustered part of the operator with the links `links`; its factor table
    /// ([`Clustering::table_bytes`]) is built when it needs at most `table_budget` bytes,
    /// and the factors are computed at every application otherwise (the same numbers).
    pub fn new(
        tree: ClusterTree,
        mut links: Vec<ClusterLink>,
        h: &Hierarchy,
        table_budget: u64,
    ) -> Clustering {
        links.sort_by_key(|l| (l.recv, l.src));
        let into_cluster = (0..=tree.clusters.len())
            .map(|c| links.partition_point(|l| l.recv < Node::Cluster(c)))
            .collect();
        let mut c = Clustering {
            tree,
            links,
            into_cluster,
            table: None,
        };
        // The table's indices are u32.
        let indexable = h.len() <= u32::MAX as usize && c.links.len() <= u32::MAX as usize;
        if indexable && c.table_bytes() <= table_budget {
            c.table = Some(FactorTable::build(&c, h));
        }
        c
    }

    /// The clusters above part `p`: its parent, up to the root.
    fn clusters_above(&self, p: usize) -> impl Iterator<Item = usize> + '_ {
        std::iter::successors(self.tree.parent_of_part[p], |&c| {
            self.tree.clusters[c].parent
        })
    }

    fn links_into_cluster(&self, c: usize) -> &[ClusterLink] {
        &self.links[self.into_cluster[c]..self.into_cluster[c + 1]]
    }

    /// An upper bound on the bytes of the factor table: one term per member of each
    /// link's source cluster and one per link into each cluster above each part.
    pub fn table_bytes(&self) -> u64 {
        let sources: usize = self
            .links
            .iter()
            .map(|l| match l.src {
                Node::Cluster(c) => self.tree.members(c).len(),
                Node::Element(_) => 1,
            })
            .sum();
        let parts: usize = (0..self.tree.order.len())
            .map(|p| {
                self.clusters_above(p)
                    .map(|c| self.links_into_cluster(c).len())
                    .sum::<usize>()
            })
            .sum();
        FactorTable::bytes_for(sources + parts, self.links.len() + self.tree.order.len())
    }

    /// The terms (element, f) of what link l delivers before its factor k, Σ f·B_I(element)
    /// over the terms with f ≠ 0: into an element, the irradiance at its centroid; into a
    /// cluster with a cluster source, the irradiance at the receiver's centre at normal
    /// incidence (its members then take their own cosine toward the source's centre); into
    /// a cluster with an element source, the element's radiosity (f = 1; its members then
    /// take their own point factor, `ClusterTree::point_factor`). Each term of a cluster
    /// source is one member, at its root element.
    fn link_terms(&self, h: &Hierarchy, l: &ClusterLink, mut term: impl FnMut(usize, f64)) {
        let tree = &self.tree;
        let (x, nx, c) = match (l.recv, l.src) {
            (Node::Element(r), Node::Cluster(c)) => {
                (h.elements[r].region.centroid(), h.normal(r), c)
            }
            (Node::Cluster(a), Node::Cluster(c)) => {
                let x = tree.clusters[a].center;
                (x, (tree.clusters[c].center - x).normalize_or_zero(), c)
            }
            (_, Node::Element(e)) => return term(e, 1.0),
        };
        for &p in tree.members(c) {
            let f = ClusterTree::point_factor(
                tree.centroid[p],
                tree.normal[p],
                tree.part_area[p],
                x,
                nx,
            );
            if f != 0.0 {
                term(h.roots[p], f);
            }
        }
    }

    /// The terms (link j, f) of the irradiance part `p` gets through the links into the
    /// clusters above it, Σ f·(what link j delivers, times its k) (eqs. 61–62), f > 0.
    fn part_terms(&self, h: &Hierarchy, p: usize, mut term: impl FnMut(usize, f64)) {
        let tree = &self.tree;
        let (x, n) = (tree.centroid[p], tree.normal[p]);
        for ci in self.clusters_above(p) {
            let start = self.into_cluster[ci];
            for (j, l) in self.links_into_cluster(ci).iter().enumerate() {
                let f = match l.src {
                    Node::Element(s) => {
                        let el = &h.elements[s];
                        ClusterTree::point_factor(el.region.centroid(), h.normal(s), el.area, x, n)
                    }
                    Node::Cluster(s) => {
                        let u = (tree.clusters[s].center - x).normalize_or_zero();
                        n.dot(u).max(0.0)
                    }
                };
                if f > 0.0 {
                    term(start + j, f);
                }
            }
        }
    }

    /// What link j delivers before its factor k ([`Clustering::link_terms`]), from the
    /// table when there is one.
    fn link_value(&self, h: &Hierarchy, j: usize, b_of: &dyn Fn(usize) -> f64) -> f64 {
        match &self.table {
            Some(t) => t.links.sum(j, b_of),
            None => {
                let mut v = 0.0;
                self.link_terms(h, &self.links[j], |e, f| v += b_of(e) * f);
                v
            }
        }
    }

    /// ρ_h E part `p` gets through the links into the clusters above it (eqs. 61–62,
    /// [`Clustering::part_terms`]), `value_of(j)` what link j delivers
    /// ([`Clustering::link_value`] times its k).
    fn reflected_into_part(&self, h: &Hierarchy, p: usize, value_of: &dyn Fn(usize) -> f64) -> f64 {
        let e = match &self.table {
            Some(t) => t.parts.sum(p, value_of),
            None => {
                let mut e = 0.0;
                self.part_terms(h, p, |j, f| e += value_of(j) * f);
                e
            }
        };
        self.tree.albedo[p] * e
    }

    /// Adds the cluster links' transfer to `g` (what every element gathered, before the
    /// push): the links into elements add to their I; the links into a cluster reach each
    /// part below it with that part's own distance and cosines, and the part's root
    /// reflects ρ_h E (eqs. 61–62). `b` is every element's pulled radiosity.
    pub fn gather_push(&self, h: &Hierarchy, b: &[Stokes], g: &mut [Stokes]) {
        let b_of = |e: usize| b[e][0];
        let values: Vec<f64> = self
            .links
            .par_iter()
            .enumerate()
            .map(|(j, l)| l.k * self.link_value(h, j, &b_of))
            .collect();
        for (l, v) in self.links.iter().zip(&values) {
            if let Node::Element(e) = l.recv {
                g[e][0] += v;
            }
        }
        let per_part: Vec<f64> = (0..self.tree.order.len())
            .into_par_iter()
            .map(|p| self.reflected_into_part(h, p, &|j| values[j]))
            .collect();
        for (p, r) in per_part.into_iter().enumerate() {
            g[h.roots[p]][0] += r;
        }
    }

    /// The cluster links' part of (K x) for the leaf `leaf` (its I only): the links into
    /// its element ancestors and into the clusters above its part, with each element's
    /// radiosity I from `b_of`.
    pub fn row(&self, h: &Hierarchy, leaf: usize, b_of: &dyn Fn(usize) -> f64) -> f64 {
        let mut s = 0.0;
        let mut e = Some(leaf);
        let mut root = leaf;
        while let Some(el) = e {
            let n = Node::Element(el);
            let lo = self.links.partition_point(|l| l.recv < n);
            let hi = self.links.partition_point(|l| l.recv <= n);
            for j in lo..hi {
                s += self.links[j].k * self.link_value(h, j, b_of);
            }
            root = el;
            e = h.elements[el].parent;
        }
        let part = h.elements[root].part;
        let value_of = |j: usize| self.links[j].k * self.link_value(h, j, b_of);
        s + self.reflected_into_part(h, part, &value_of)
    }

    /// Drops the factor table (the links are applied as before, computing the factors):
    /// for an operator kept after its solve.
    pub fn drop_table(&mut self) {
        self.table = None;
    }

    /// Bytes of the factor table (0 without one).
    pub fn table_bytes_used(&self) -> u64 {
        self.table.as_ref().map_or(0, FactorTable::bytes)
    }

    /// Bytes of the tree and the links, for the memory estimate.
    pub fn bytes_for(links: usize, parts: usize) -> u64 {
        (links * std::mem::size_of::<ClusterLink>()
            + parts
                * (2 * std::mem::size_of::<Cluster>()
                    + 4 * std::mem::size_of::<usize>()
                    + 2 * std::mem::size_of::<DVec3>()
                    + 2 * std::mem::size_of::<f64>())) as u64
    }
}
