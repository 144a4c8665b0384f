//! Geometry queries over the scene's planar parts: closest hit along a ray and
//! visibility between two points, with an obvhs compressed wide BVH (CWBVH: 8-wide nodes
//! with quantized f32 boxes, at most 3 parts per leaf) and exact f64 intersection tests
//! against the parts themselves.
//!
//! A point never is shadowed by the part it lies on: callers pass, for each end of a
//! query, the parts that end lies on, and those are skipped.
//!
//! The index also knows where faces of solids lie back to back on other parts (a box
//! standing on the floor): Θ = 0 at the covered points (docs/model.md eq. 52), and
//! [`Geometry::exposed`] gives the rest of a region, which is what integrals run over.

use crate::geom::cover;
use crate::geom::region::Region;
use glam::{DVec3, UVec2, Vec3A};
use obvhs::aabb::Aabb;
use obvhs::cwbvh::node::{extract_byte64, CwBvhNode};
use obvhs::cwbvh::CwBvh;
use obvhs::ray::Ray;
use obvhs::{Boundable, BvhBuildParams};
use std::borrow::Cow;
use std::time::Duration;

/// Relative length at both ends of a visibility segment within which hits are ignored.
pub const SEGMENT_EPS: f64 = 1e-9;

pub struct Geometry {
    bvh: CwBvh,
    /// Parts in BVH order, with their original index.
    prims: Vec<(Region, usize)>,
    /// The plane (unit normal n, offset n · x) of each part in BVH order: a segment whose
    /// ends lie strictly on one side cannot meet the part (tested before the part itself).
    planes: Vec<(DVec3, f64)>,
    /// Parts in their own order (normal, region).
    parts: Vec<(DVec3, Region)>,
    /// clear[a·n + b]: no third part can block a segment between a point in front of
    /// part a on a and a point in front of it on b (only for scenes of few parts).
    clear: Vec<bool>,
    /// The parts form a convex enclosure seen from inside: Θ = 1 between any two of them.
    all_clear: bool,
    /// Tolerance of the plane-side tests (SIDE_EPS × the scene's size).
    eps: f64,
    /// How far the f32 boxes of the BVH reach beyond the parts' own bounds.
    pad: f64,
    /// The bounding ball (centre, radius) of each part in BVH order.
    balls: Vec<(DVec3, f64)>,
    /// covers[p]: the faces of solids lying back to back on part p, as polygons
    /// counter-clockwise about p's normal (see [`Geometry::set_solid_faces`]).
    covers: Vec<Vec<Vec<DVec3>>>,
    /// standing[p]: the parts that stand on part p across its interior (they touch p's
    /// plane inside p from its front, and their plane cuts p): a shelf on a wall, a
    /// box's side on the floor. Empty beyond [`STANDING_TABLE_MAX_PARTS`] parts.
    standing: Vec<Vec<usize>>,
}

/// Replaces each of `pieces` by what `cut` makes of it (None: the piece stays), keeping
/// them borrowed where nothing is cut.
fn replace_pieces(pieces: &mut Cow<'_, [Region]>, cut: impl Fn(&Region) -> Option<Vec<Region>>) {
    let mut next = Vec::new();
    let mut changed = false;
    for r in pieces.iter() {
        match cut(r) {
            Some(v) => {
                next.extend(v);
                changed = true;
            }
            None => next.push(*r),
        }
    }
    if changed {
        *pieces = Cow::Owned(next);
    }
}

/// Up to this many parts the table of the parts standing on each part
/// ([`Geometry::integration_pieces`]) is built (n² plane tests, 0.1 s at the limit).
pub const STANDING_TABLE_MAX_PARTS: usize = 4096;

/// Up to this many parts the part-pair table of [`Geometry::parts_clear`] is built.
pub const CLEAR_TABLE_MAX_PARTS: usize = 128;

/// Up to this many parts, rays test every part instead of traversing the BVH.
pub const BRUTE_FORCE_PARTS: usize = 8;

/// At most this many occluders are listed by [`Geometry::occluders`]: beyond them rays
/// walk the BVH.
pub const SHAFT_CANDIDATES: usize = 40;

/// At most this many candidate parts are examined by [`Geometry::occluders`]: beyond them
/// it gives up (every part may block), so that a shaft across a mesh costs no more than a
/// few rays.
pub const SHAFT_EXAMINED: usize = 160;

const EVERY_PART: usize = usize::MAX;

/// The hit mask of a node's children whose boxes meet `aabb` and whose bounding balls may
/// meet `hull` (obvhs's `CwBvhNode::intersect_aabb` with the hull test added).
#[inline]
fn hull_hits(node: &CwBvhNode, aabb: &Aabb, hull: &BallHull, oct_inv4: u32) -> u32 {
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let mut mask = 0;
    for child in 0..8 {
        if node.is_child_empty(child) {
            continue;
        }
        let b = node.child_aabb(child);
        if !b.intersect_aabb(aabb) {
            continue;
        }
        let (lo, hi) = (b.min.as_dvec3(), b.max.as_dvec3());
        if hull.may_meet((lo + hi) * 0.5, (hi - lo).length() * 0.5) {
            mask |= extract_byte64(child_bits8, child) << extract_byte64(bit_index8, child);
        }
    }
    mask
}

/// The parts that may block the segments between two regions ([`Geometry::occluders`]):
/// none, a short list, or every part.
#[derive(Clone, Copy)]
pub struct Occluders<'g> {
    geometry: &'g Geometry,
    /// How many of `ids` are listed, or `EVERY_PART`.
    len: usize,
    /// The listed parts, by their index in BVH order.
    ids: [u32; SHAFT_CANDIDATES],
}

impl Occluders<'_> {
    /// Nothing can block: Θ = 1 between the two regions.
    #[inline]
    pub fn none(&self) -> bool {
        self.len == 0
    }

    /// How many parts are listed, or None for every part.
    pub fn listed(&self) -> Option<usize> {
        (self.len != EVERY_PART).then_some(self.len)
    }

    /// The occluders of the shaft between the point `p` (normal `n`, on the parts `p_on`)
    /// and `b`, where this list is of a region holding `p` and the same `b`: the point's
    /// own list is a subset of the region's, so Θ is the same whichever is tested. The
    /// shorter of the two is returned (the point's shaft may give up, as every part,
    /// where the region's did not).
    pub fn narrowed_to_point(
        &self,
        p: DVec3,
        n: DVec3,
        p_on: &[usize],
        b: &Region,
        nb: DVec3,
        b_on: &[usize],
    ) -> Self {
        if self.len == 0 {
            return *self;
        }
        let own = self
            .geometry
            .occluders(&point_region(p), n, p_on, b, nb, b_on);
        match (own.listed(), self.listed()) {
            (Some(k), Some(m)) if k > m => *self,
            (None, Some(_)) => *self,
            _ => own,
        }
    }

    /// Θ between `p` and `q` ([`Geometry::visible`]), testing only the listed parts:
    /// the same answer for every segment between points of the two regions that lie in
    /// front of each other (tests/shaft.rs).
    #[inline]
    pub fn visible(&self, p: DVec3, p_on: &[usize], q: DVec3, q_on: &[usize]) -> bool {
        if self.len == EVERY_PART {
            return self.geometry.visible(p, p_on, q, q_on);
        }
        let g = self.geometry;
        let Some((dir, _, t0, t1)) = segment(p, q) else {
            return true;
        };
        !self.ids[..self.len].iter().any(|&id| {
            let part = g.prims[id as usize].1;
            g.crosses(id as usize, p, q, dir, t0, t1)
                && !p_on.contains(&part)
                && !q_on.contains(&part)
        })
    }
}

/// The BVH's node test (obvhs 0.4, `CwBvhNode::intersect_ray`) takes the ray's entry
/// distance as at least this (an absolute 1e-4, whatever the ray's own tmin): a box that
/// the ray leaves nearer its origin is skipped, and with it every part inside. Rays
/// from a point within ~1e-4 of a wall (a walk vertex beside an edge of a box) passed
/// through it: adjoint paths leaked out of a closed box. The BVH's rays therefore start
/// [`Geometry::bvh_back_off`] behind the true origin; hits are still taken in f64 from
/// the true origin (t > 0 only), so the answer is the exact test's.
const BVH_NODE_EPSILON: f64 = 1e-4;

/// Tolerance, relative to the scene size, of the plane-side tests.
const SIDE_EPS: f64 = 1e-9;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction.
    pub t: f64,
    /// The hit point, recomputed in f64 from the part.
    pub point: DVec3,
    /// Index of the part that was hit.
    pub part: usize,
}

impl std::fmt::Debug for Geometry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Geometry({} parts)", self.prims.len())
    }
}

struct PaddedBox(Aabb);

impl Boundable for PaddedBox {
    fn aabb(&self) -> Aabb {
        self.0
    }
}

/// A point as a region of zero size (for the plane-side tests).
pub fn point_region(p: DVec3) -> Region {
    Region::Triangle {
        v0: p,
        e1: DVec3::ZERO,
        e2: DVec3::ZERO,
    }
}

/// The unit direction and length of the segment p → q and the range (t0, t1) of distances
/// along it within which a crossing blocks it ([`SEGMENT_EPS`] of its length kept clear at
/// both ends), or None for a segment of zero length (nothing blocks it).
#[inline]
fn segment(p: DVec3, q: DVec3) -> Option<(DVec3, f64, f64, f64)> {
    let d = q - p;
    let len = d.length();
    (len != 0.0).then(|| (d / len, len, SEGMENT_EPS * len, (1.0 - SEGMENT_EPS) * len))
}

/// The ball about a region's bounding box (centre, half its diagonal).
fn bounding_ball(r: &Region) -> (DVec3, f64) {
    let (lo, hi) = r.bounds();
    ((lo + hi) * 0.5, (hi - lo).length() * 0.5)
}

/// The convex hull of two balls (centres a and b, radii ra and rb): the union of the balls
/// about (1 − t)·a + t·b of radius (1 − t)·ra + t·rb, t ∈ [0, 1] (a convex combination of
/// a point of each ball lies in the ball of its t). Every segment between two regions lies
/// in the hull of their bounding balls: the shaft of [`Geometry::occluders`].
#[derive(Clone, Copy, Debug)]
struct BallHull {
    a: DVec3,
    /// Unit axis a → b (zero when the centres coincide).
    axis: DVec3,
    len: f64,
    ra: f64,
    rb: f64,
    /// k / √(1 − k²), k = (rb − ra)/len, where |k| < 1 (else NaN: one ball holds the other).
    slope: f64,
}

impl BallHull {
    fn new(a: DVec3, ra: f64, b: DVec3, rb: f64) -> BallHull {
        let d = b - a;
        let len = d.length();
        let axis = if len > 0.0 { d / len } else { DVec3::ZERO };
        let k = if len > 0.0 { (rb - ra) / len } else { f64::NAN };
        let slope = if k.abs() < 1.0 {
            k / (1.0 - k * k).sqrt()
        } else {
            f64::NAN
        };
        BallHull {
            a,
            axis,
            len,
            ra,
            rb,
            slope,
        }
    }

    /// Whether the ball about `x` of radius `r` may meet the hull: the least over t of
    /// f(t) = |x − c(t)| − r(t) is at most r. f is convex; its stationary point is
    /// t = (s + h·k/√(1 − k²))/len (s, h the distances of x along and off the axis), so
    /// the least is at that t clamped to [0, 1], or at an end when |k| ≥ 1.
    /// Each f(t) ≤ r is tested squared, |x − c(t)|² ≤ (r + r(t))², so that only the
    /// stationary point takes a square root.
    #[inline]
    fn may_meet(&self, x: DVec3, r: f64) -> bool {
        let w = x - self.a;
        let s = w.dot(self.axis);
        let h2 = (w.length_squared() - s * s).max(0.0);
        let within = |t: f64| {
            let z = s - t * self.len;
            let reach = r + self.ra + t * (self.rb - self.ra);
            z * z + h2 <= reach * reach
        };
        if within(0.0) || within(1.0) {
            return true;
        }
        self.slope.is_finite() && within(((s + self.slope * h2.sqrt()) / self.len).clamp(0.0, 1.0))
    }
}

fn f32v(v: DVec3) -> Vec3A {
    Vec3A::new(v.x as f32, v.y as f32, v.z as f32)
}

impl Geometry {
    /// The index over these planar parts (a scene's parts, in their order: part i is
    /// `parts[i]`, its normal `parts[i].normal()`).
    pub fn build(parts: &[Region]) -> Geometry {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        let bounds: Vec<(DVec3, DVec3)> = parts.iter().map(|r| r.bounds()).collect();
        for (a, b) in &bounds {
            lo = lo.min(*a);
            hi = hi.max(*b);
        }
        // Pad the f32 boxes well beyond f32 rounding so that no f64 hit is ever culled.
        let mag = if parts.is_empty() {
            1.0
        } else {
            lo.abs()
                .max(hi.abs())
                .max_element()
                .max((hi - lo).max_element())
        };
        let pad = 1e-5 * mag;
        let boxes: Vec<PaddedBox> = bounds
            .iter()
            .map(|(a, b)| PaddedBox(Aabb::new(f32v(*a - pad), f32v(*b + pad))))
            .collect();
        let bvh = if boxes.is_empty() {
            CwBvh::default()
        } else {
            obvhs::cwbvh::builder::build_cwbvh(
                &boxes,
                BvhBuildParams::medium_build(),
                &mut Duration::default(),
            )
        };
        // Reorder the parts into BVH order so that leaves index them directly.
        let prims = bvh
            .primitive_indices
            .iter()
            .map(|&i| (parts[i as usize], i as usize))
            .collect();
        let planes = bvh
            .primitive_indices
            .iter()
            .map(|&i| {
                let r = &parts[i as usize];
                let n = r.normal();
                (n, n.dot(r.anchor()))
            })
            .collect();
        let balls = bvh
            .primitive_indices
            .iter()
            .map(|&i| bounding_ball(&parts[i as usize]))
            .collect();
        let plain: Vec<(DVec3, Region)> = parts.iter().map(|r| (r.normal(), *r)).collect();
        let mut g = Geometry {
            bvh,
            prims,
            planes,
            parts: plain,
            clear: Vec::new(),
            all_clear: false,
            eps: SIDE_EPS * mag,
            pad,
            balls,
            covers: vec![Vec::new(); parts.len()],
            standing: vec![Vec::new(); parts.len()],
        };
        let n = parts.len();
        let eps = g.eps;
        if n <= STANDING_TABLE_MAX_PARTS {
            g.standing = (0..n).map(|p| g.find_standing(p)).collect();
        }
        // A convex enclosure seen from inside (every part in front of every other part's
        // plane): no part can block any segment between two of them.
        g.all_clear = (0..n).all(|c| {
            let (nc, rc) = &g.parts[c];
            let oc = rc.anchor();
            (0..n).all(|a| a == c || g.parts[a].1.plane_extent(oc, *nc).0 >= -eps)
        });
        if !g.all_clear && n <= CLEAR_TABLE_MAX_PARTS {
            g.clear = (0..n * n)
                .map(|ab| {
                    let (a, b) = (ab / n, ab % n);
                    (0..n).all(|c| {
                        c == a
                            || c == b
                            || g.cannot_block(c, &[&g.parts[a].1, &g.parts[b].1], &[a, b], eps)
                    })
                })
                .collect();
        }
        g
    }

    /// Whether part c can block no segment that joins two of the given sets and leaves
    /// each set's own part (`ends`) towards its front: either all the sets lie on one
    /// side of c's plane, or c lies behind the plane of one end.
    fn cannot_block(&self, c: usize, sets: &[&Region], ends: &[usize], eps: f64) -> bool {
        let (nc, rc) = &self.parts[c];
        let oc = rc.anchor();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in sets {
            let (a, b) = r.plane_extent(oc, *nc);
            lo = lo.min(a);
            hi = hi.max(b);
        }
        if lo >= -eps || hi <= eps {
            return true;
        }
        ends.iter().any(|&e| {
            let (ne, re) = &self.parts[e];
            rc.plane_extent(re.anchor(), *ne).1 <= eps
        })
    }

    /// Tells the index which parts are faces of solids (`solid[c]`: part c bounds a solid
    /// that lies behind it, as a box with `facing = "outside"`), and records each such
    /// face that lies back to back on another part: in the same plane, facing the other
    /// way, overlapping it. The covered points of that part look only into the solid, so
    /// Θ = 0 between them and any other point (eq. 52); [`Geometry::exposed`] cuts them
    /// out of the regions that integrals run over.
    pub fn set_solid_faces(&mut self, solid: &[bool]) {
        let n = self.parts.len();
        let mut covers = vec![Vec::new(); n];
        for (p, list) in covers.iter_mut().enumerate() {
            let (np, rp) = &self.parts[p];
            for c in (0..n).filter(|&c| c != p && solid.get(c) == Some(&true)) {
                let (nc, rc) = &self.parts[c];
                if nc.dot(*np) > -1.0 + 1e-9 || rp.plane_distance(rc.anchor()).abs() > self.eps {
                    continue;
                }
                if let Some(poly) = cover::cover_polygon(rc) {
                    if cover::subtract(rp, &poly).is_some() {
                        list.push(poly);
                    }
                }
            }
        }
        self.covers = covers;
    }

    /// Whether some face of a solid lies back to back on part `p` (see
    /// [`Geometry::set_solid_faces`]).
    pub fn is_covered(&self, p: usize) -> bool {
        self.covers.get(p).is_some_and(|c| !c.is_empty())
    }

    /// The parts c that stand on part p across its interior: c touches p's plane from
    /// its front at a corner inside p, reaches in front of it, and c's plane cuts p.
    fn find_standing(&self, p: usize) -> Vec<usize> {
        let eps = self.eps;
        let (np, rp) = &self.parts[p];
        let op = rp.anchor();
        (0..self.parts.len())
            .filter(|&c| {
                let (nc, rc) = &self.parts[c];
                if c == p || rc.polygon().is_none() {
                    return false;
                }
                let (lo, hi) = rp.plane_extent(rc.anchor(), *nc);
                let (lo2, hi2) = rc.plane_extent(op, *np);
                if !(lo < -eps && hi > eps && lo2.abs() <= eps && hi2 > eps) {
                    return false;
                }
                let (corners, k) = rc.polygon().expect("a polygon");
                let tol = eps / rp.diameter().max(f64::MIN_POSITIVE);
                corners[..k]
                    .iter()
                    .any(|q| rp.plane_distance(*q).abs() <= eps && rp.contains_planar(*q, tol))
            })
            .collect()
    }

    /// The pieces an integral over `region` (lying on the parts `on`) runs over: the
    /// exposed pieces ([`Geometry::exposed`]), each cut along the plane of every part
    /// that stands on its part across it ([`Region::split_by_plane`]). On each side of
    /// such a plane the visibility of what the region sees, and of the region from
    /// elsewhere, changes smoothly; across it, it jumps (a shelf hides the wall above it
    /// from the floor), and a Gauss rule over a cell the jump crosses is off by a share
    /// of the cell: a dense patch of a wall cut by a shelf at half its height sent
    /// 0.8729 of its light to the room through the receiver-side rule instead of
    /// 0.8292 (docs/model.md eq. 72). Disk sectors are not cut.
    pub fn integration_pieces<'r>(&self, on: &[usize], region: &'r Region) -> Cow<'r, [Region]> {
        let mut pieces = self.exposed(on, region);
        for &p in on {
            let Some(list) = self.standing.get(p) else {
                continue;
            };
            for &c in list {
                let (nc, rc) = &self.parts[c];
                let (clo, chi) = rc.bounds();
                replace_pieces(&mut pieces, |r| {
                    let (lo, hi) = r.bounds();
                    let apart =
                        (0..3).any(|i| lo[i] > chi[i] + self.eps || hi[i] < clo[i] - self.eps);
                    (!apart)
                        .then(|| r.split_by_plane(rc.anchor(), *nc))
                        .flatten()
                });
            }
        }
        pieces
    }

    /// The exposed pieces of `region`, which lies on the parts `on` (facing as they do):
    /// the region itself when no solid's face covers any of it, else the convex pieces
    /// that the covers leave (empty when it is all covered). Integrals over the region
    /// are integrals over these pieces, since Θ = 0 at the covered points (eq. 52).
    /// Disk sectors are not cut.
    pub fn exposed<'r>(&self, on: &[usize], region: &'r Region) -> Cow<'r, [Region]> {
        let mut pieces = Cow::Borrowed(std::slice::from_ref(region));
        for &p in on {
            let Some(list) = self.covers.get(p) else {
                continue;
            };
            if list.is_empty() || region.normal().dot(self.parts[p].0) <= 0.0 {
                continue;
            }
            for poly in list {
                replace_pieces(&mut pieces, |r| cover::subtract(r, poly));
            }
        }
        pieces
    }

    /// Whether the parts form a convex enclosure seen from inside, so that no part hides
    /// any other (Θ = 1 between every two of them).
    pub fn is_convex_enclosure(&self) -> bool {
        self.all_clear
    }

    /// Θ = 1 for every pair of mutually facing points on parts a and b (see `clear`).
    #[inline]
    pub fn parts_clear(&self, a: usize, b: usize) -> bool {
        if self.all_clear {
            return true;
        }
        let n = self.parts.len();
        !self.clear.is_empty() && self.clear[a * n + b]
    }

    /// Whether `set` lies inside the convex enclosure that the parts form (in front of
    /// every part's plane): nothing then blocks a segment from it to any part
    /// (`all_clear` scenes only).
    fn inside_enclosure(&self, set: &Region) -> bool {
        self.parts
            .iter()
            .all(|(nc, rc)| set.plane_extent(rc.anchor(), *nc).0 >= -self.eps)
    }

    /// Θ = 1 between every point of `set` (normal `n`, lying on the parts `on`; a
    /// luminaire, or a detector as a zero-size triangle) and every point of part b in
    /// front of it. Checked against every part: meant for set-up work.
    pub fn set_part_clear(&self, set: &Region, n: DVec3, on: &[usize], b: usize) -> bool {
        let eps = self.eps;
        if self.all_clear {
            return self.inside_enclosure(set);
        }
        if self.parts.len() > 4 * CLEAR_TABLE_MAX_PARTS {
            return false;
        }
        let (nb, rb) = &self.parts[b];
        let anchor = set.anchor();
        (0..self.parts.len()).all(|c| {
            if c == b || on.contains(&c) {
                return true;
            }
            let (nc, rc) = &self.parts[c];
            let oc = rc.anchor();
            let (lo1, hi1) = set.plane_extent(oc, *nc);
            let (lo2, hi2) = rb.plane_extent(oc, *nc);
            let (lo, hi) = (lo1.min(lo2), hi1.max(hi2));
            if lo >= -eps || hi <= eps {
                return true;
            }
            rc.plane_extent(anchor, n).1 <= eps || rc.plane_extent(rb.anchor(), *nb).1 <= eps
        })
    }

    /// Θ = 1 between every point of set `a` and every point of set `b` (lying on the parts
    /// `a_on`, `b_on`): every other part has both sets on one side of its plane.
    pub fn sets_clear(&self, a: &Region, a_on: &[usize], b: &Region, b_on: &[usize]) -> bool {
        self.parts.iter().enumerate().all(|(c, (nc, rc))| {
            if a_on.contains(&c) || b_on.contains(&c) {
                return true;
            }
            let o = rc.anchor();
            let (a0, a1) = a.plane_extent(o, *nc);
            let (b0, b1) = b.plane_extent(o, *nc);
            a0.min(b0) >= -self.eps || a1.max(b1) <= self.eps
        })
    }

    /// The parts that may block a segment between a point of region `a` (unit normal
    /// `na`, lying on the parts `a_on`) and a point of region `b` (normal `nb`, on `b_on`)
    /// that each lies in front of the other's end: shaft culling after Haines and Wallace
    /// (1994). A part that meets such a segment meets the convex hull of a ∪ b, which lies
    /// in the box of a ∪ b and in the hull of their bounding balls (`BallHull`); the
    /// BVH is walked through the nodes that meet both, and its parts that meet both are
    /// candidates. A candidate cannot block when both regions lie on one side of its
    /// plane, or when it lies wholly behind the plane of either end (the segment leaves
    /// each end towards its front). The others are the occluders; past
    /// [`SHAFT_EXAMINED`] candidates or [`SHAFT_CANDIDATES`] occluders the answer is
    /// every part (rays then walk the BVH). A point is a region of zero size
    /// ([`point_region`]).
    ///
    /// This is what lets the integrals of large scenes skip rays, or test them against a
    /// few parts instead of the BVH: the part-pair table ([`Geometry::parts_clear`])
    /// exists only for scenes of up to [`CLEAR_TABLE_MAX_PARTS`] parts, while a small
    /// element or a point sees a luminaire, say, past a few candidates at most.
    #[allow(clippy::too_many_arguments)]
    pub fn occluders(
        &self,
        a: &Region,
        na: DVec3,
        a_on: &[usize],
        b: &Region,
        nb: DVec3,
        b_on: &[usize],
    ) -> Occluders<'_> {
        let mut occ = Occluders {
            geometry: self,
            len: 0,
            ids: [0; SHAFT_CANDIDATES],
        };
        if self.all_clear {
            if !(self.inside_enclosure(a) && self.inside_enclosure(b)) {
                occ.len = EVERY_PART;
            }
            return occ;
        }
        if self.prims.is_empty() {
            return occ;
        }
        let eps = self.eps;
        let (oa, ob) = (a.anchor(), b.anchor());
        let (ca, ra) = bounding_ball(a);
        let (cb, rb) = bounding_ball(b);
        let hull = BallHull::new(ca, ra + self.pad, cb, rb + self.pad);
        let may_block = |id: usize| {
            let (region, part) = &self.prims[id];
            if a_on.contains(part) || b_on.contains(part) {
                return false;
            }
            let (nc, c) = self.planes[id];
            let oc = nc * c;
            let (l1, h1) = a.plane_extent(oc, nc);
            let (l2, h2) = b.plane_extent(oc, nc);
            let (l, h) = (l1.min(l2), h1.max(h2));
            if l >= -eps || h <= eps {
                return false;
            }
            region.plane_extent(oa, na).1 > eps && region.plane_extent(ob, nb).1 > eps
        };
        let mut examined = 0usize;
        let mut take = |id: usize, occ: &mut Occluders| {
            let (c, r) = self.balls[id];
            if !hull.may_meet(c, r) {
                return true;
            }
            examined += 1;
            if examined > SHAFT_EXAMINED {
                occ.len = EVERY_PART;
                return false;
            }
            if may_block(id) {
                if occ.len == SHAFT_CANDIDATES {
                    occ.len = EVERY_PART;
                    return false;
                }
                occ.ids[occ.len] = id as u32;
                occ.len += 1;
            }
            true
        };
        if self.prims.len() <= BRUTE_FORCE_PARTS {
            for id in 0..self.prims.len() {
                if !take(id, &mut occ) {
                    break;
                }
            }
            return occ;
        }
        let (a0, a1) = a.bounds();
        let (b0, b1) = b.bounds();
        let aabb = Aabb::new(f32v(a0.min(b0) - self.pad), f32v(a1.max(b1) + self.pad));
        let mut state = self.bvh.new_traversal(Vec3A::X);
        let mut node;
        'walk: {
            obvhs::traverse!(
                self.bvh,
                node,
                state,
                hull_hits(node, &aabb, &hull, state.oct_inv4),
                {
                    if !take(state.primitive_id as usize, &mut occ) {
                        break 'walk;
                    }
                }
            );
        }
        occ
    }

    /// No occluder: Θ = 1 (for a pair known clear by other means, e.g.
    /// [`Geometry::set_part_clear`]).
    pub fn no_occluders(&self) -> Occluders<'_> {
        Occluders {
            geometry: self,
            len: 0,
            ids: [0; SHAFT_CANDIDATES],
        }
    }

    /// Every part as an occluder: rays walk the BVH ([`Occluders::visible`] is then
    /// [`Geometry::visible`]).
    pub fn every_part(&self) -> Occluders<'_> {
        Occluders {
            geometry: self,
            len: EVERY_PART,
            ids: [0; SHAFT_CANDIDATES],
        }
    }

    /// [`Geometry::set_part_clear`] for a single point.
    pub fn point_part_clear(&self, p: DVec3, n: DVec3, on: &[usize], b: usize) -> bool {
        self.set_part_clear(&point_region(p), n, on, b)
    }

    /// The closest part hit by the ray origin + t·dir (dir unit), t > `t_min`, skipping
    /// the parts in `skip`.
    pub fn closest_hit(&self, origin: DVec3, dir: DVec3, skip: &[usize]) -> Option<Hit> {
        if self.prims.is_empty() {
            return None;
        }
        if self.prims.len() <= BRUTE_FORCE_PARTS {
            // A handful of parts: testing them all beats walking the tree.
            let (mut best, mut best_part) = (f64::INFINITY, usize::MAX);
            for (region, part) in &self.prims {
                if skip.contains(part) {
                    continue;
                }
                if let Some(t) = region.intersect(origin, dir) {
                    if t > 0.0 && t < best {
                        best = t;
                        best_part = *part;
                    }
                }
            }
            return (best_part != usize::MAX).then(|| Hit {
                t: best,
                point: origin + dir * best,
                part: best_part,
            });
        }
        let back = self.bvh_back_off();
        let ray = Ray::new(f32v(origin - dir * back), f32v(dir), 0.0, f32::INFINITY);
        let mut best = f64::INFINITY;
        let mut best_part = usize::MAX;
        let mut hit = obvhs::ray::RayHit::none();
        self.bvh.ray_traverse(ray, &mut hit, |_, id| {
            let (region, part) = &self.prims[id];
            if skip.contains(part) {
                return f32::INFINITY;
            }
            match region.intersect(origin, dir) {
                Some(t) if t > 0.0 && t < best => {
                    best = t;
                    best_part = *part;
                    (t + back) as f32
                }
                _ => f32::INFINITY,
            }
        });
        if best_part == usize::MAX {
            return None;
        }
        Some(Hit {
            t: best,
            point: origin + dir * best,
            part: best_part,
        })
    }

    /// Whether the segment from `p` to `q` (unit direction `dir`) crosses part `id` (in
    /// BVH order) at a distance in (t0, t1).
    #[inline]
    fn crosses(&self, id: usize, p: DVec3, q: DVec3, dir: DVec3, t0: f64, t1: f64) -> bool {
        let (n, c) = self.planes[id];
        // Both ends strictly on one side of the part's plane: no crossing (the cheap
        // test that rejects most parts, the room's walls above all).
        if (n.dot(p) - c) * (n.dot(q) - c) > 0.0 {
            return false;
        }
        matches!(self.prims[id].0.intersect(p, dir), Some(t) if t > t0 && t < t1)
    }

    /// How far behind its true origin a BVH ray starts: twice [`BVH_NODE_EPSILON`] plus
    /// the boxes' padding (which is far above the f32 rounding of the origin).
    #[inline]
    fn bvh_back_off(&self) -> f64 {
        2.0 * BVH_NODE_EPSILON + self.pad
    }

    /// Θ: whether nothing lies between `p` and `q` (parts in `p_on`/`q_on` are skipped).
    pub fn visible(&self, p: DVec3, p_on: &[usize], q: DVec3, q_on: &[usize]) -> bool {
        self.visible_unless(p, q, |part| p_on.contains(&part) || q_on.contains(&part))
    }

    /// Θ with the parts for which `skip` is true ignored (the members of a cluster,
    /// which the hierarchy tests by their rank instead of by a list).
    pub fn visible_unless(&self, p: DVec3, q: DVec3, skip: impl Fn(usize) -> bool) -> bool {
        if self.prims.is_empty() {
            return true;
        }
        let Some((dir, len, t0, t1)) = segment(p, q) else {
            return true;
        };
        let blocks = |id: usize| {
            let part = self.prims[id].1;
            self.crosses(id, p, q, dir, t0, t1) && !skip(part)
        };
        if self.prims.len() <= BRUTE_FORCE_PARTS {
            return !(0..self.prims.len()).any(blocks);
        }
        let back = self.bvh_back_off();
        let ray = Ray::new(
            f32v(p - dir * back),
            f32v(dir),
            0.0,
            (len * (1.0 + 1e-5) + back) as f32,
        );
        self.bvh
            .ray_traverse_miss(ray, |_, id| if blocks(id) { 0.0 } else { f32::INFINITY })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rng(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    fn in_ball(seed: &mut u64, c: DVec3, r: f64) -> DVec3 {
        loop {
            let v = DVec3::new(rng(seed), rng(seed), rng(seed)) * 2.0 - 1.0;
            if v.length_squared() <= 1.0 {
                return c + v * r;
            }
        }
    }

    /// Every convex combination of a point of each ball meets the hull (the hull test is
    /// conservative), and balls clearly outside it do not (so it culls), against a scan
    /// of f(t) = |x − c(t)| − r(t) over 10⁴ steps of t: |f'| ≤ len + |rb − ra| < 13
    /// here, so the scan's least is within 13 · 10⁻⁴ / 2 < 10⁻² of the true least, the
    /// margin used on the culled side.
    #[test]
    fn the_ball_hull_holds_every_segment_between_the_balls() {
        let mut seed = 5u64;
        let (mut outside, mut inside) = (0, 0);
        for case in 0..400 {
            let a = DVec3::new(rng(&mut seed), rng(&mut seed), rng(&mut seed)) * 4.0;
            let b = DVec3::new(rng(&mut seed), rng(&mut seed), rng(&mut seed)) * 4.0;
            // Some pairs where one ball holds the other (|k| ≥ 1), and points (r = 0).
            let ra = if case % 7 == 0 { 0.0 } else { rng(&mut seed) };
            let rb = if case % 11 == 0 {
                6.0
            } else {
                rng(&mut seed) * 2.0
            };
            let hull = BallHull::new(a, ra, b, rb);
            for _ in 0..20 {
                let p = in_ball(&mut seed, a, ra);
                let q = in_ball(&mut seed, b, rb);
                let t = rng(&mut seed);
                assert!(hull.may_meet(p + (q - p) * t, 0.0), "case {case}");
                inside += 1;
            }
            for _ in 0..20 {
                let x = DVec3::new(rng(&mut seed), rng(&mut seed), rng(&mut seed)) * 12.0 - 4.0;
                let r = rng(&mut seed) * 0.3;
                let scan = (0..=10_000)
                    .map(|i| {
                        let t = i as f64 / 10_000.0;
                        x.distance(a + (b - a) * t) - (ra + t * (rb - ra))
                    })
                    .fold(f64::INFINITY, f64::min);
                if scan > r + 1e-2 {
                    assert!(!hull.may_meet(x, r), "case {case}: culled nothing at {x:?}");
                    outside += 1;
                } else if scan < r - 1e-9 {
                    assert!(hull.may_meet(x, r), "case {case}: {x:?} meets the hull");
                }
            }
        }
        assert!(outside > 1000 && inside == 8000, "{outside} {inside}");
    }
}
