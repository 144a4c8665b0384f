//! Clusters of parts (Smits–Arvo–Greenberg 1994, Sillion 1995): a tree over the parts so
//! that groups of parts link to each other, or to an element, as one. Without it the first
//! links join every facing pair of parts, O(s²) in the number s of parts (a 20 480-triangle
//! mesh: 4·10⁸ pairs); with it the linking starts from one pair, the whole scene with
//! itself, and splits clusters as the oracle asks (docs/model.md §11).
//!
//! **The approximation (eqs. 60–63).** A cluster has no single exit frame: its members
//! are not coplanar. A link with a cluster at either end carries the **intensity only**:
//! - the sending end's radiant intensity toward the receiver's centre is Φ_s · e_s, with
//!   Φ_s = Σ_m A_m B_m,I its flux (the members' mean radiosities) and
//!   e_s = (1/π) Σ_m (A_m/A_s) cos⁺θ_m its members' mean cosine toward that centre
//!   (eq. 60: the members' radiosity taken as uniform over the cluster);
//! - the receiving cluster gets the irradiance E = Φ_s e_s q_r V / d² on every member
//!   (q_r its members' mean cosine toward the sender, eq. 61), and each member reflects
//!   ρ_h E, ρ_h its material's hemispherical albedo (eq. 62), as unpolarized radiosity;
//!   an element receiving from a cluster reflects ρ(θ) Φ_s e_s cos⁺θ V / d² (eq. 63);
//! - V is the fraction of 4 × 4 rays between the ends (members' centroids for a
//!   cluster) that no part outside both ends blocks.
//!
//! What is lost: the Q, U, V a Fresnel member would give to light arriving through a
//! cluster link, the variation of the radiosity and of the orientation within a cluster,
//! and occlusion inside a cluster. The oracle therefore counts a cluster link's whole
//! transfer as its error, and accepts it only below ε·Φ, with the ends' bounding spheres
//! apart; everything nearer is split down to elements, which link as before.
//!
//! **Invariants.** Clusters are stored parent first (a forward pass pushes, a reverse
//! pass pulls); the members of cluster c are the contiguous parts `order[start..end]`;
//! building, refining and applying are deterministic whatever the thread count.

use super::elements::Hierarchy;
use super::links::{self, Context};
use crate::geom::quadrature::gauss_legendre;
use crate::optics::stokes::Stokes;
use crate::scene::Scene;
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::PI;

/// One end of a link with clusters: a cluster, or an element of a part's quadtree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Node {
    Cluster(usize),
    Element(usize),
}

/// Σ w, Σ w n and Σ w n nᵀ over weighted unit vectors n (the symmetric tensor as xx, yy,
/// zz, xy, xz, yz): enough to evaluate Σ w cos⁺(n · ω) for any ω in the order-2
/// Legendre expansion of the clamped cosine (docs/model.md eq. 60).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Moments {
    pub s: f64,
    pub v: DVec3,
    pub t: [f64; 6],
}

impl Moments {
    /// Adds the weight `w` in the direction `n` (a unit vector).
    #[inline]
    pub fn add(&mut self, w: f64, n: DVec3) {
        self.s += w;
        self.v += n * w;
        let t = &mut self.t;
        t[0] += w * n.x * n.x;
        t[1] += w * n.y * n.y;
        t[2] += w * n.z * n.z;
        t[3] += w * n.x * n.y;
        t[4] += w * n.x * n.z;
        t[5] += w * n.y * n.z;
    }

    #[inline]
    pub fn add_all(&mut self, o: &Moments) {
        self.s += o.s;
        self.v += o.v;
        for k in 0..6 {
            self.t[k] += o.t[k];
        }
    }

    /// Σ w cos⁺(n · ω) ≈ Σ w (3/32 + (n · ω)/2 + 15/32 (n · ω)²) (eq. 60), at least 0.
    #[inline]
    pub fn clamped_cosine(&self, w: DVec3) -> f64 {
        let t = &self.t;
        let q = w.x * w.x * t[0]
            + w.y * w.y * t[1]
            + w.z * w.z * t[2]
            + 2.0 * (w.x * w.y * t[3] + w.x * w.z * t[4] + w.y * w.z * t[5]);
        (3.0 / 32.0 * self.s + 0.5 * w.dot(self.v) + 15.0 / 32.0 * q).max(0.0)
    }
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
        let albedo: Vec<f64> = scene
            .parts
            .iter()
            .map(|p| {
                let m = &scene.materials[scene.surfaces[p.surface].material];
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

    /// Per cluster, the moments of its members' fluxes A_m B_m,I over their normals n_m
    /// (eq. 60; the flux Φ is `.s`), from every element's pulled radiosity `b`.
    pub fn moments(&self, h: &Hierarchy, b: &[Stokes]) -> Vec<Moments> {
        let mut m = vec![Moments::default(); self.clusters.len()];
        for c in (0..self.clusters.len()).rev() {
            let mut sum = Moments::default();
            for &n in &self.clusters[c].children {
                match n {
                    Node::Cluster(k) => sum.add_all(&m[k]),
                    Node::Element(e) => sum.add(h.elements[e].area * b[e][0], h.normal(e)),
                }
            }
            m[c] = sum;
        }
        m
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

/// What a link's source contributes toward `dir` (eq. 60): an element its flux A B_I
/// (its cosine is in the link's factor), a cluster Σ_m A_m B_m,I cos⁺θ_m from its
/// moments `m`.
#[inline]
fn source_term(h: &Hierarchy, b: &[Stokes], m: &[Moments], n: Node, dir: DVec3) -> f64 {
    match n {
        Node::Cluster(c) => m[c].clamped_cosine(dir),
        Node::Element(e) => h.elements[e].area * b[e][0],
    }
}

/// A link with a cluster at one end or both (eqs. 60–63): the source's term toward
/// `dir` times `k` is the radiosity I an element receiver gains, or the irradiance at
/// normal incidence from −`dir` on a cluster receiver's members.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClusterLink {
    pub recv: Node,
    pub src: Node,
    pub k: f64,
    /// Unit vector from the source's centre toward the receiver's.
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

/// For recv ← src without visibility: the factor k of eqs. 61 and 63, the estimated
/// reflected flux per unit source term, and the direction from src to recv; `None` where
/// the ends cannot exchange light (one wholly behind the other's plane).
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
        Node::Cluster(_) => 1.0 / PI,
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
            let k = emit / dist2;
            let q = tree.mean_cosine(c, cb);
            (
                k,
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
            let k = rho * emit * cos / dist2;
            (k, k * h.elements[e].area)
        }
    };
    Some((k, reflected, dir))
}

#[allow(clippy::too_many_arguments)] // the oracle's inputs, as in links::decide
fn decide(
    ctx: &Context,
    tree: &ClusterTree,
    h: &Hierarchy,
    a: Node,
    b: Node,
    b_node: &[Stokes],
    moments: &[Moments],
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
    let Some((k, reflected, dir)) = transfer(ctx, tree, h, a, b) else {
        return Decision::Drop;
    };
    // Facing away at the centres but not wholly behind each other's planes: the ends
    // still exchange light through their other points.
    if k <= 0.0 || reflected <= 0.0 {
        return split;
    }
    // The whole transfer is the error of the approximation (module documentation).
    let err = reflected * source_term(h, b_node, moments, b, dir).abs();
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
        let moments = tree.moments(h, b_node);
        let decisions: Vec<Decision> = {
            let (hh, bn): (&Hierarchy, &[Stokes]) = (h, b_node);
            candidates
                .par_iter()
                .map(|&(a, b)| decide(ctx, tree, hh, a, b, bn, &moments, threshold))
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
    moments: &[Moments],
    threshold: f64,
) -> bool {
    !matches!(
        decide(ctx, tree, h, l.recv, l.src, b_node, moments, threshold),
        Decision::Link { .. } | Decision::Drop
    )
}

/// The clustered part of the operator: the tree and its links, applied between the
/// element gather and the element push.
#[derive(Clone, Debug)]
pub struct Clustering {
    pub tree: ClusterTree,
    /// Sorted by (recv, src).
    pub links: Vec<ClusterLink>,
}

impl Clustering {
    pub fn new(tree: ClusterTree, mut links: Vec<ClusterLink>) -> Clustering {
        links.sort_by_key(|l| (l.recv, l.src));
        Clustering { tree, links }
    }

    /// Adds the cluster links' transfer to `g` (what every element gathered, before the
    /// push): the links into elements add to their I; the irradiance into a cluster is
    /// kept as moments over its incoming directions, pushed down the cluster tree, and
    /// reflected by each part's root as ρ_h E(n) (eqs. 61–62). `b` is every element's
    /// pulled radiosity.
    pub fn gather_push(&self, h: &Hierarchy, b: &[Stokes], g: &mut [Stokes]) {
        let tree = &self.tree;
        let m = tree.moments(h, b);
        let values: Vec<f64> = self
            .links
            .par_iter()
            .map(|l| l.k * source_term(h, b, &m, l.src, DVec3::from_array(l.dir)))
            .collect();
        let mut incoming = vec![Moments::default(); tree.clusters.len()];
        for (l, v) in self.links.iter().zip(values) {
            match l.recv {
                Node::Cluster(c) => incoming[c].add(v, -DVec3::from_array(l.dir)),
                Node::Element(e) => g[e][0] += v,
            }
        }
        for c in 0..tree.clusters.len() {
            let e_c = incoming[c];
            for &child in &tree.clusters[c].children {
                match child {
                    Node::Cluster(k) => incoming[k].add_all(&e_c),
                    Node::Element(e) => {
                        let part = h.elements[e].part;
                        g[e][0] += tree.albedo[part] * e_c.clamped_cosine(h.normal(e));
                    }
                }
            }
        }
    }

    /// The cluster links' part of (K x) for the leaf `leaf` (its I only): the links into
    /// its element ancestors and into the clusters above its part, each source's term
    /// toward a direction from `source_of`.
    pub fn row(&self, h: &Hierarchy, leaf: usize, source_of: &dyn Fn(Node, DVec3) -> f64) -> f64 {
        let tree = &self.tree;
        let mut s = 0.0;
        let mut e = Some(leaf);
        let mut root = leaf;
        while let Some(el) = e {
            for l in self.links_into(Node::Element(el)) {
                s += l.k * source_of(l.src, DVec3::from_array(l.dir));
            }
            root = el;
            e = h.elements[el].parent;
        }
        let part = h.elements[root].part;
        let mut c = tree.parent_of_part[part];
        let mut incoming = Moments::default();
        while let Some(ci) = c {
            for l in self.links_into(Node::Cluster(ci)) {
                let dir = DVec3::from_array(l.dir);
                incoming.add(l.k * source_of(l.src, dir), -dir);
            }
            c = tree.clusters[ci].parent;
        }
        s + tree.albedo[part] * incoming.clamped_cosine(h.normal(root))
    }

    fn links_into(&self, n: Node) -> &[ClusterLink] {
        let lo = self.links.partition_point(|l| l.recv < n);
        let hi = self.links.partition_point(|l| l.recv <= n);
        &self.links[lo..hi]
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
