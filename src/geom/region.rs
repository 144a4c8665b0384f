//! Planar pieces of surfaces: parallelograms, triangles and disk sectors.
//!
//! Every surface of a scene is made of [`Region`]s (a box of six parallelograms, a mesh
//! of triangles, a disk of one sector). A region knows its area, normal, how to map the
//! unit square onto itself with a constant Jacobian (for Gauss rules and for uniform
//! sampling), how to split itself in four, and how to intersect a ray in f64.

use crate::geom::quadrature::gauss_legendre;
use glam::DVec3;
use std::f64::consts::PI;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Region {
    /// origin + s·e1 + t·e2, s, t ∈ [0, 1]; normal = normalize(e1 × e2).
    Parallelogram { origin: DVec3, e1: DVec3, e2: DVec3 },
    /// v0 + u·e1 + v·e2, u, v ≥ 0, u + v ≤ 1; normal = normalize(e1 × e2).
    Triangle { v0: DVec3, e1: DVec3, e2: DVec3 },
    /// The part of the disk (centre, in-plane orthonormal axes u, v, normal u × v) with
    /// r0 ≤ r ≤ r1 and th0 ≤ θ ≤ th1.
    Sector {
        center: DVec3,
        u: DVec3,
        v: DVec3,
        r0: f64,
        r1: f64,
        th0: f64,
        th1: f64,
    },
}

impl Region {
    pub fn area(&self) -> f64 {
        match *self {
            Region::Parallelogram { e1, e2, .. } => e1.cross(e2).length(),
            Region::Triangle { e1, e2, .. } => 0.5 * e1.cross(e2).length(),
            Region::Sector {
                r0, r1, th0, th1, ..
            // (r1² − r0²) as (r1 − r0)(r1 + r0): exact to rounding for thin rings too.
            } => 0.5 * (r1 - r0) * (r1 + r0) * (th1 - th0),
        }
    }

    /// Unit normal (right-hand rule on the edges; u × v for sectors).
    pub fn normal(&self) -> DVec3 {
        match *self {
            Region::Parallelogram { e1, e2, .. } | Region::Triangle { e1, e2, .. } => {
                e1.cross(e2).normalize()
            }
            Region::Sector { u, v, .. } => u.cross(v).normalize(),
        }
    }

    /// A unit tangent (the first edge, or the disk's u axis): the meridian-frame fallback.
    pub fn tangent(&self) -> DVec3 {
        match *self {
            Region::Parallelogram { e1, .. } | Region::Triangle { e1, .. } => e1.normalize(),
            Region::Sector { u, .. } => u,
        }
    }

    /// Maps (s, t) ∈ [0, 1]² onto the region so that the area element is constant
    /// (= area): uniform (s, t) gives points uniform by area, and a Gauss rule in (s, t)
    /// with weights × area integrates over the region.
    #[inline]
    pub fn point(&self, s: f64, t: f64) -> DVec3 {
        match *self {
            Region::Parallelogram { origin, e1, e2 } => origin + e1 * s + e2 * t,
            Region::Triangle { v0, e1, e2 } => {
                // Square-root map: uniform by area.
                let a = s.sqrt();
                v0 + e1 * (a * (1.0 - t)) + e2 * (a * t)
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
                let r = (r0 * r0 + s * (r1 * r1 - r0 * r0)).sqrt();
                let th = th0 + t * (th1 - th0);
                let (sn, cs) = th.sin_cos();
                center + (u * cs + v * sn) * r
            }
        }
    }

    /// The corners of a parallelogram (4) or triangle (3, the array's last entry unused),
    /// counter-clockwise about e1 × e2, without allocating; None for a disk sector (not a
    /// polygon).
    #[inline]
    pub fn polygon(&self) -> Option<([DVec3; 4], usize)> {
        match *self {
            Region::Parallelogram { origin, e1, e2 } => {
                Some(([origin, origin + e1, origin + e1 + e2, origin + e2], 4))
            }
            Region::Triangle { v0, e1, e2 } => Some(([v0, v0 + e1, v0 + e2, v0], 3)),
            Region::Sector { .. } => None,
        }
    }

    pub fn centroid(&self) -> DVec3 {
        match *self {
            Region::Parallelogram { origin, e1, e2 } => origin + (e1 + e2) * 0.5,
            Region::Triangle { v0, e1, e2 } => v0 + (e1 + e2) / 3.0,
            Region::Sector {
                center,
                u,
                v,
                r0,
                r1,
                th0,
                th1,
            } => {
                if th1 - th0 >= 2.0 * PI - 1e-12 && r0 == 0.0 {
                    return center;
                }
                // Centroid of an annular sector: r̄ = (2/3)(r1³ − r0³)/(r1² − r0²) · sinc,
                // the quotient reduced to (r1² + r1 r0 + r0²)/(r1 + r0): the differences
                // lose every digit for a ring 1e-11 thick at r = 0.03 (the cells beside a
                // detector 1e-10 under a lamp), whose diameter then read 500 times its size.
                let half = 0.5 * (th1 - th0);
                let mid = th0 + half;
                let rbar =
                    (2.0 / 3.0) * (r1 * r1 + r1 * r0 + r0 * r0) / (r1 + r0) * (half.sin() / half);
                let (sn, cs) = mid.sin_cos();
                center + (u * cs + v * sn) * rbar
            }
        }
    }

    /// The largest distance between two points of the region (or a close upper bound).
    pub fn diameter(&self) -> f64 {
        match *self {
            Region::Parallelogram { e1, e2, .. } => (e1 + e2).length().max((e1 - e2).length()),
            Region::Triangle { e1, e2, .. } => e1.length().max(e2.length()).max((e1 - e2).length()),
            Region::Sector { .. } => {
                let c = self.centroid();
                let mut r: f64 = 0.0;
                for &(s, t) in &[
                    (0.0, 0.0),
                    (0.0, 1.0),
                    (1.0, 0.0),
                    (1.0, 1.0),
                    (1.0, 0.5),
                    (0.0, 0.5),
                ] {
                    r = r.max((self.point(s, t) - c).length());
                }
                2.0 * r
            }
        }
    }

    /// Splits into four regions of equal area (parallelogram and sector: 2 × 2 in (s, t);
    /// triangle: the midpoint subdivision).
    pub fn split4(&self) -> [Region; 4] {
        match *self {
            Region::Parallelogram { origin, e1, e2 } => {
                let (h1, h2) = (e1 * 0.5, e2 * 0.5);
                [
                    Region::Parallelogram {
                        origin,
                        e1: h1,
                        e2: h2,
                    },
                    Region::Parallelogram {
                        origin: origin + h1,
                        e1: h1,
                        e2: h2,
                    },
                    Region::Parallelogram {
                        origin: origin + h2,
                        e1: h1,
                        e2: h2,
                    },
                    Region::Parallelogram {
                        origin: origin + h1 + h2,
                        e1: h1,
                        e2: h2,
                    },
                ]
            }
            Region::Triangle { v0, e1, e2 } => {
                let (h1, h2) = (e1 * 0.5, e2 * 0.5);
                [
                    Region::Triangle { v0, e1: h1, e2: h2 },
                    Region::Triangle {
                        v0: v0 + h1,
                        e1: h1,
                        e2: h2,
                    },
                    Region::Triangle {
                        v0: v0 + h2,
                        e1: h1,
                        e2: h2,
                    },
                    // The middle triangle, reversed twice so that the normal is kept.
                    Region::Triangle {
                        v0: v0 + h1 + h2,
                        e1: -h1,
                        e2: -h2,
                    },
                ]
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
                let rm = (0.5 * (r0 * r0 + r1 * r1)).sqrt();
                let tm = 0.5 * (th0 + th1);
                let mk = |a: f64, b: f64, c: f64, d: f64| Region::Sector {
                    center,
                    u,
                    v,
                    r0: a,
                    r1: b,
                    th0: c,
                    th1: d,
                };
                [
                    mk(r0, rm, th0, tm),
                    mk(rm, r1, th0, tm),
                    mk(r0, rm, tm, th1),
                    mk(rm, r1, tm, th1),
                ]
            }
        }
    }

    /// Splits into four regions for adaptive quadrature, keeping the pieces' aspect ratio
    /// bounded: a parallelogram whose one edge is at least [`ELONGATED`] times the other
    /// is cut into four strips across its long edge, a sector whose arc (at its mean radius) or
    /// radial extent is at least [`ELONGATED`] times the other is cut into four pieces
    /// along it (four radial pieces of equal width, which shrink the pieces holding the
    /// centre geometrically), and everything else (triangles, and sectors wider than a
    /// right angle) is split as [`Region::split4`]. The pieces need not have equal areas.
    ///
    /// [`Region::split4`] keeps the shape: a 0.5 × 500 patch (a wall of a 1 × 1 × 1000
    /// room) stays 1000:1 at every depth, so a cell near a point is split 2^depth times
    /// across its width for nothing, and the pie slices at a disk's centre double in
    /// number at every level (tests/hostile_numerics.rs).
    pub fn split_adaptive(&self) -> [Region; 4] {
        let k = ELONGATED;
        match *self {
            Region::Parallelogram { origin, e1, e2 } => {
                let (l1, l2) = (e1.length(), e2.length());
                let strips = |long: DVec3, short: DVec3| {
                    let q = long * 0.25;
                    [0.0, 1.0, 2.0, 3.0].map(|i| Region::Parallelogram {
                        origin: origin + q * i,
                        e1: q,
                        e2: short,
                    })
                };
                if l1 >= k * l2 {
                    strips(e1, e2)
                } else if l2 >= k * l1 {
                    // Keep e1 × e2 (the normal): strips along e2 as (e1, e2/4).
                    let q = e2 * 0.25;
                    [0.0, 1.0, 2.0, 3.0].map(|i| Region::Parallelogram {
                        origin: origin + q * i,
                        e1,
                        e2: q,
                    })
                } else {
                    self.split4()
                }
            }
            // A sliver cannot be tiled by few well-shaped triangles (longest-edge
            // bisection keeps the angles: halving the base and then the height gives
            // the same aspect), so triangles keep the midpoint subdivision.
            Region::Triangle { .. } => self.split4(),
            Region::Sector {
                center,
                u,
                v,
                r0,
                r1,
                th0,
                th1,
            } => {
                let dr = r1 - r0;
                let arc = 0.5 * (r0 + r1) * (th1 - th0);
                let mk = |a: f64, b: f64, c: f64, d: f64| Region::Sector {
                    center,
                    u,
                    v,
                    r0: a,
                    r1: b,
                    th0: c,
                    th1: d,
                };
                if self.too_wide() {
                    // Wider than a right angle: halved first, as the Gauss rules do.
                    self.split4()
                } else if arc >= k * dr {
                    let q = 0.25 * (th1 - th0);
                    [0.0, 1.0, 2.0, 3.0].map(|i| {
                        mk(
                            r0,
                            r1,
                            th0 + q * i,
                            if i == 3.0 { th1 } else { th0 + q * (i + 1.0) },
                        )
                    })
                } else if dr >= k * arc {
                    let q = 0.25 * dr;
                    [0.0, 1.0, 2.0, 3.0].map(|i| {
                        mk(
                            r0 + q * i,
                            if i == 3.0 { r1 } else { r0 + q * (i + 1.0) },
                            th0,
                            th1,
                        )
                    })
                } else {
                    self.split4()
                }
            }
        }
    }

    /// Cuts into n1 × n2 pieces of equal area (for triangles n1 is used: n1² pieces;
    /// for sectors n1 rings × n2 sectors).
    pub fn grid(&self, n1: usize, n2: usize) -> Vec<Region> {
        let (n1, n2) = (n1.max(1), n2.max(1));
        match *self {
            Region::Parallelogram { origin, e1, e2 } => {
                let (h1, h2) = (e1 / n1 as f64, e2 / n2 as f64);
                let mut out = Vec::with_capacity(n1 * n2);
                for j in 0..n2 {
                    for i in 0..n1 {
                        out.push(Region::Parallelogram {
                            origin: origin + h1 * i as f64 + h2 * j as f64,
                            e1: h1,
                            e2: h2,
                        });
                    }
                }
                out
            }
            Region::Triangle { v0, e1, e2 } => {
                let n = n1;
                let (h1, h2) = (e1 / n as f64, e2 / n as f64);
                let mut out = Vec::with_capacity(n * n);
                for j in 0..n {
                    for i in 0..(n - j) {
                        let p = v0 + h1 * i as f64 + h2 * j as f64;
                        out.push(Region::Triangle {
                            v0: p,
                            e1: h1,
                            e2: h2,
                        });
                        if i + j + 1 < n {
                            out.push(Region::Triangle {
                                v0: p + h1 + h2,
                                e1: -h1,
                                e2: -h2,
                            });
                        }
                    }
                }
                out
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
                let mut out = Vec::with_capacity(n1 * n2);
                let a0 = r0 * r0;
                let da = (r1 * r1 - a0) / n1 as f64;
                let dt = (th1 - th0) / n2 as f64;
                for i in 0..n1 {
                    let ra = (a0 + da * i as f64).sqrt();
                    let rb = if i + 1 == n1 {
                        r1
                    } else {
                        (a0 + da * (i + 1) as f64).sqrt()
                    };
                    for j in 0..n2 {
                        let tb = if j + 1 == n2 {
                            th1
                        } else {
                            th0 + dt * (j + 1) as f64
                        };
                        out.push(Region::Sector {
                            center,
                            u,
                            v,
                            r0: ra,
                            r1: rb,
                            th0: th0 + dt * j as f64,
                            th1: tb,
                        });
                    }
                }
                out
            }
        }
    }

    /// An n × n Gauss product rule: points and weights (weights sum to the area).
    /// Triangles use the collapsed square (u, v) = (s(1 − t), s t), dA = 2·area·s ds dt,
    /// which is exact for polynomials on the triangle, unlike the square-root map.
    pub fn gauss_rule(&self, n: usize) -> Vec<(DVec3, f64)> {
        let mut out = Vec::with_capacity(n * n);
        self.for_each_gauss(n, |p, w| out.push((p, w)));
        out
    }

    /// The plane through the region: (point on it, unit normal).
    fn plane(&self) -> (DVec3, DVec3) {
        match *self {
            Region::Parallelogram { origin, .. } => (origin, self.normal()),
            Region::Triangle { v0, .. } => (v0, self.normal()),
            Region::Sector { center, .. } => (center, self.normal()),
        }
    }

    /// Whether a point of the plane lies inside the region (edges included, with a
    /// relative tolerance `tol` in parameter space).
    pub fn contains_planar(&self, p: DVec3, tol: f64) -> bool {
        match *self {
            Region::Parallelogram { origin, e1, e2 } => {
                let (s, t) = plane_coords(p - origin, e1, e2);
                s >= -tol && s <= 1.0 + tol && t >= -tol && t <= 1.0 + tol
            }
            Region::Triangle { v0, e1, e2 } => {
                let (s, t) = plane_coords(p - v0, e1, e2);
                s >= -tol && t >= -tol && s + t <= 1.0 + tol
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
                let q = p - center;
                let (x, y) = (q.dot(u), q.dot(v));
                let r = (x * x + y * y).sqrt();
                let scale = r1.max(1e-300);
                if r < r0 - tol * scale || r > r1 + tol * scale {
                    return false;
                }
                if th1 - th0 >= 2.0 * PI - 1e-12 || r <= tol * scale {
                    return true;
                }
                let mut th = y.atan2(x);
                while th < th0 - tol {
                    th += 2.0 * PI;
                }
                th <= th1 + tol
            }
        }
    }

    /// Signed distance of `p` from the region's plane (positive in front).
    pub fn plane_distance(&self, p: DVec3) -> f64 {
        let (o, n) = self.plane();
        (p - o).dot(n)
    }

    /// Ray parameter t > 0 where origin + t·dir meets the region, in f64.
    #[inline]
    pub fn intersect(&self, origin: DVec3, dir: DVec3) -> Option<f64> {
        match *self {
            Region::Parallelogram { origin: o, e1, e2 } | Region::Triangle { v0: o, e1, e2 } => {
                // Möller–Trumbore on the (s, t) parametrisation.
                let pvec = dir.cross(e2);
                let det = e1.dot(pvec);
                if det.abs() < 1e-300 {
                    return None;
                }
                let inv = 1.0 / det;
                let tvec = origin - o;
                let s = tvec.dot(pvec) * inv;
                if !(0.0..=1.0).contains(&s) {
                    return None;
                }
                let qvec = tvec.cross(e1);
                let t = dir.dot(qvec) * inv;
                let inside = match self {
                    Region::Parallelogram { .. } => (0.0..=1.0).contains(&t),
                    _ => t >= 0.0 && s + t <= 1.0,
                };
                if !inside {
                    return None;
                }
                Some(e2.dot(qvec) * inv)
            }
            Region::Sector { center, .. } => {
                let n = self.normal();
                let denom = dir.dot(n);
                if denom.abs() < 1e-300 {
                    return None;
                }
                let t = (center - origin).dot(n) / denom;
                let p = origin + dir * t;
                if self.contains_planar(p, 0.0) {
                    Some(t)
                } else {
                    None
                }
            }
        }
    }

    /// (min, max) of the signed distance (p − o)·n over the region's points.
    pub fn plane_extent(&self, o: DVec3, n: DVec3) -> (f64, f64) {
        let Some((pts, k)) = self.polygon() else {
            let Region::Sector {
                center, u, v, r1, ..
            } = *self
            else {
                unreachable!("only sectors have no corners")
            };
            let m = u.cross(v);
            let reach = (n - m * n.dot(m)).length() * r1;
            let c = (center - o).dot(n);
            return (c - reach, c + reach);
        };
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for p in &pts[..k] {
            let x = (*p - o).dot(n);
            lo = lo.min(x);
            hi = hi.max(x);
        }
        (lo, hi)
    }

    /// The part of the region in front of the plane through `o` with unit normal `n`
    /// ((p − o)·n ≥ 0), for integrals whose integrand ends there with a kink: a
    /// point's cos θ falls to 0 at its horizon, so a Gauss rule over a source crossed by
    /// the receiving point's plane cannot converge (docs/model.md eq. 70). A parallelogram
    /// or triangle is cut exactly into triangles; a disk sector is split
    /// ([`Region::split_adaptive`]) to [`SECTOR_CLIP_LEVELS`] levels, its pieces wholly
    /// behind the plane dropped and those still crossed by it kept whole.
    pub fn front_of(&self, o: DVec3, n: DVec3) -> Front {
        let eps = 1e-12 * self.diameter();
        let (lo, hi) = self.exact_extent(o, n);
        if lo >= -eps {
            return Front::Whole;
        }
        if hi <= eps {
            return Front::Nothing;
        }
        let mut pieces = Vec::new();
        self.clip_into(o, n, eps, SECTOR_CLIP_LEVELS, &mut pieces);
        Front::Pieces(pieces)
    }

    /// The region cut along the plane through `o` with unit normal `n` into the pieces on
    /// either side, or None when the plane does not cross it (within 1e-9 of its
    /// diameter) or it is a disk sector. A parallelogram cut parallel to an edge gives
    /// two parallelograms (the Gauss rules' best shape), any other cut the triangles of
    /// [`Region::front_of`] on each side.
    pub fn split_by_plane(&self, o: DVec3, n: DVec3) -> Option<Vec<Region>> {
        self.polygon()?;
        let eps = 1e-9 * self.diameter();
        let (lo, hi) = self.plane_extent(o, n);
        if lo >= -eps || hi <= eps {
            return None;
        }
        if let Region::Parallelogram { origin, e1, e2 } = *self {
            // Parallel to e1 (n ⊥ e1): the cut is at a fixed t along e2, and likewise.
            let parallel = |a: DVec3, b: DVec3| -> Option<Vec<Region>> {
                if n.dot(a).abs() > 1e-12 * a.length() {
                    return None;
                }
                let t = (o - origin).dot(n) / b.dot(n);
                (t > 0.0 && t < 1.0).then(|| {
                    vec![
                        Region::Parallelogram {
                            origin,
                            e1: if a == e1 { e1 } else { b * t },
                            e2: if a == e1 { b * t } else { e2 },
                        },
                        Region::Parallelogram {
                            origin: origin + b * t,
                            e1: if a == e1 { e1 } else { b * (1.0 - t) },
                            e2: if a == e1 { b * (1.0 - t) } else { e2 },
                        },
                    ]
                })
            };
            if let Some(v) = parallel(e1, e2).or_else(|| parallel(e2, e1)) {
                return Some(v);
            }
        }
        let mut pieces = Vec::new();
        for side in [n, -n] {
            match self.front_of(o, side) {
                Front::Whole => pieces.push(*self),
                Front::Nothing => {}
                Front::Pieces(p) => pieces.extend(p),
            }
        }
        Some(pieces)
    }

    /// (min, max) of (p − o)·n over the region, exact for sectors too (unlike
    /// [`Region::plane_extent`], which bounds a sector by its whole disk).
    fn exact_extent(&self, o: DVec3, n: DVec3) -> (f64, f64) {
        let Region::Sector {
            center,
            u,
            v,
            r0,
            r1,
            th0,
            th1,
        } = *self
        else {
            return self.plane_extent(o, n);
        };
        // (p − o)·n = c + r·(a cos θ + b sin θ): extreme at the corners or where the
        // arcs meet θ* = atan2(b, a) (+π).
        let (c, a, b) = ((center - o).dot(n), u.dot(n), v.dot(n));
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        let mut at = |th: f64| {
            let f = a * th.cos() + b * th.sin();
            for r in [r0, r1] {
                lo = lo.min(c + r * f);
                hi = hi.max(c + r * f);
            }
        };
        at(th0);
        at(th1);
        let star = b.atan2(a);
        for k in -2..=3 {
            let th = star + k as f64 * PI;
            if th > th0 && th < th1 {
                at(th);
            }
        }
        (lo, hi)
    }

    fn clip_into(&self, o: DVec3, n: DVec3, eps: f64, levels: u32, out: &mut Vec<Region>) {
        let Some((corners, k)) = self.polygon() else {
            let (lo, hi) = self.exact_extent(o, n);
            if lo >= -eps || levels == 0 {
                out.push(*self);
            } else if hi > eps {
                for piece in self.split_adaptive() {
                    piece.clip_into(o, n, eps, levels - 1, out);
                }
            }
            return;
        };
        // One plane of Sutherland–Hodgman: the corners in front, and where each edge
        // crosses the plane; the order (counter-clockwise about the normal) is kept.
        let mut poly = [DVec3::ZERO; 5];
        let mut m = 0;
        for i in 0..k {
            let (p, q) = (corners[i], corners[(i + 1) % k]);
            let (dp, dq) = ((p - o).dot(n), (q - o).dot(n));
            if dp >= 0.0 {
                poly[m] = p;
                m += 1;
            }
            if (dp >= 0.0) != (dq >= 0.0) {
                poly[m] = p + (q - p) * (dp / (dp - dq));
                m += 1;
            }
        }
        for j in 1..m.saturating_sub(1) {
            let (e1, e2) = (poly[j] - poly[0], poly[j + 1] - poly[0]);
            if e1.cross(e2).length() > 0.0 {
                out.push(Region::Triangle {
                    v0: poly[0],
                    e1,
                    e2,
                });
            }
        }
    }

    /// Calls `f(point, weight)` for each point of the n × n Gauss rule, without allocating.
    #[inline]
    pub fn for_each_gauss(&self, n: usize, mut f: impl FnMut(DVec3, f64)) {
        self.gauss_points(n, &mut f);
    }

    fn gauss_points(&self, n: usize, f: &mut impl FnMut(DVec3, f64)) {
        if self.too_wide() {
            // A sector wider than a right angle: one rule per quarter.
            for sub in self.split4() {
                sub.gauss_points(n, f);
            }
            return;
        }
        let g = gauss_legendre(n);
        let area = self.area();
        match *self {
            Region::Triangle { v0, e1, e2 } => {
                for &(s, ws) in g {
                    for &(t, wt) in g {
                        f(
                            v0 + e1 * (s * (1.0 - t)) + e2 * (s * t),
                            2.0 * area * s * ws * wt,
                        );
                    }
                }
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
                // Polar Gauss rule with dA = r dr dθ: smooth at the centre, unlike the
                // area-uniform square-root map.
                for &(s, ws) in g {
                    let r = r0 + s * (r1 - r0);
                    for &(t, wt) in g {
                        let (sn, cs) = (th0 + t * (th1 - th0)).sin_cos();
                        f(
                            center + (u * cs + v * sn) * r,
                            r * (r1 - r0) * (th1 - th0) * ws * wt,
                        );
                    }
                }
            }
            Region::Parallelogram { .. } => {
                for &(s, ws) in g {
                    for &(t, wt) in g {
                        f(self.point(s, t), area * ws * wt);
                    }
                }
            }
        }
    }

    /// Whether a Gauss rule of modest order cannot resolve the region whatever the
    /// distance (a sector wider than a right angle).
    #[inline]
    pub fn too_wide(&self) -> bool {
        matches!(*self, Region::Sector { th0, th1, .. } if th1 - th0 > 0.5 * PI + 1e-12)
    }

    /// A point on the plane of the region.
    pub fn anchor(&self) -> DVec3 {
        self.plane().0
    }

    /// Axis-aligned bounds (min, max).
    pub fn bounds(&self) -> (DVec3, DVec3) {
        let Some((pts, k)) = self.polygon() else {
            let Region::Sector {
                center, u, v, r1, ..
            } = *self
            else {
                unreachable!("only sectors have no corners")
            };
            // The whole disk's box (a slight over-estimate for a sector).
            let n = u.cross(v);
            let ext = DVec3::new(
                (1.0 - n.x * n.x).max(0.0).sqrt(),
                (1.0 - n.y * n.y).max(0.0).sqrt(),
                (1.0 - n.z * n.z).max(0.0).sqrt(),
            ) * r1;
            return (center - ext, center + ext);
        };
        let mut lo = pts[0];
        let mut hi = pts[0];
        for p in &pts[1..k] {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        (lo, hi)
    }
}

/// The aspect ratio (long edge / short edge, or arc / radial extent of a sector) at and
/// above which [`Region::split_adaptive`] cuts a region along its long side only.
pub const ELONGATED: f64 = 3.0;

/// Coordinates (s, t) of an in-plane vector q = s·e1 + t·e2.
fn plane_coords(q: DVec3, e1: DVec3, e2: DVec3) -> (f64, f64) {
    let (a, b, c) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (d, e) = (q.dot(e1), q.dot(e2));
    let det = a * c - b * b;
    ((c * d - b * e) / det, (a * e - b * d) / det)
}

/// A full disk as a sector.
/// What [`Region::front_of`] leaves of a region.
#[derive(Clone, Debug, PartialEq)]
pub enum Front {
    /// All of it (within 1e-12 of its diameter).
    Whole,
    /// None of it.
    Nothing,
    /// These pieces.
    Pieces(Vec<Region>),
}

/// Levels to which [`Region::front_of`] splits a disk sector crossed by the plane: the
/// pieces still crossed at the last level hold a share ~2^-levels of the sector, and a
/// Gauss rule over a kink errs by ~(size)² of the kink's slope, so ~4^-levels ≈ 2.4e-4
/// of the sector's share at 6 levels.
pub const SECTOR_CLIP_LEVELS: u32 = 6;

pub fn disk(center: DVec3, normal: DVec3, radius: f64, tangent: DVec3) -> Region {
    let n = normal.normalize();
    let u = (tangent - n * tangent.dot(n)).normalize();
    let v = n.cross(u);
    Region::Sector {
        center,
        u,
        v,
        r0: 0.0,
        r1: radius,
        th0: 0.0,
        th1: 2.0 * PI,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// split_adaptive covers the region (areas add up, normals kept) and bounds the
    /// aspect ratio of its pieces: a 1000:1 strip and a thin pie slice at a disk's centre
    /// come down to diameter²/area < 9·ELONGATED² in a few levels (split4 keeps them).
    #[test]
    fn adaptive_split_covers_and_bounds_the_aspect() {
        let aspect = |r: &Region| r.diameter() * r.diameter() / r.area();
        let regions = [
            Region::Parallelogram {
                origin: DVec3::ZERO,
                e1: DVec3::new(0.0, 0.0, 500.0),
                e2: DVec3::new(0.5, 0.0, 0.0),
            },
            Region::Sector {
                center: DVec3::ZERO,
                u: DVec3::X,
                v: DVec3::Y,
                r0: 0.0,
                r1: 0.05,
                th0: 0.0,
                th1: PI / 16.0,
            },
        ];
        for r in regions {
            let mut level = vec![r];
            for depth in 0..8 {
                let mut next = Vec::new();
                for c in &level {
                    let kids = c.split_adaptive();
                    let a: f64 = kids.iter().map(|k| k.area()).sum();
                    assert!((a - c.area()).abs() <= 1e-12 * c.area(), "{c:?}");
                    for k in &kids {
                        assert!((k.normal() - c.normal()).length() < 1e-12);
                    }
                    next.extend(kids);
                }
                level = next;
                if depth >= 5 {
                    // The piece at the first corner (or the centre) is no longer a sliver.
                    let worst = level.iter().map(aspect).fold(0.0, f64::max);
                    assert!(
                        worst < 9.0 * ELONGATED * ELONGATED,
                        "{r:?}: aspect² {worst}"
                    );
                }
            }
        }
    }

    fn shapes() -> Vec<Region> {
        vec![
            Region::Parallelogram {
                origin: DVec3::new(0.1, 0.2, 0.3),
                e1: DVec3::new(1.0, 0.2, 0.0),
                e2: DVec3::new(0.3, 0.0, 0.7),
            },
            Region::Triangle {
                v0: DVec3::new(0.0, 0.0, 1.0),
                e1: DVec3::new(2.0, 0.0, 0.0),
                e2: DVec3::new(0.5, 1.5, 0.2),
            },
            disk(DVec3::new(0.5, 0.5, 1.0), -DVec3::Z, 0.3, DVec3::X),
        ]
    }

    #[test]
    fn grid_and_split_preserve_area_and_normal() {
        for r in shapes() {
            let a = r.area();
            for (n1, n2) in [(1, 1), (3, 5), (7, 2)] {
                let parts = r.grid(n1, n2);
                let sum: f64 = parts.iter().map(|p| p.area()).sum();
                assert!((sum - a).abs() <= 1e-12 * a, "{r:?}: {sum} vs {a}");
                for p in &parts {
                    assert!(p.normal().dot(r.normal()) > 1.0 - 1e-12);
                }
            }
            let sum: f64 = r.split4().iter().map(|p| p.area()).sum();
            assert!((sum - a).abs() <= 1e-12 * a);
        }
    }

    #[test]
    fn gauss_rule_gives_area_and_centroid() {
        for r in shapes() {
            let rule = r.gauss_rule(4);
            let w: f64 = rule.iter().map(|x| x.1).sum();
            assert!((w - r.area()).abs() < 1e-12 * r.area());
            let c = rule.iter().fold(DVec3::ZERO, |acc, (p, w)| acc + *p * *w) / w;
            assert!(
                (c - r.centroid()).length() < 1e-9,
                "{r:?}: {c} vs {}",
                r.centroid()
            );
        }
    }

    #[test]
    fn rays_hit_inside_and_miss_outside() {
        let sq = Region::Parallelogram {
            origin: DVec3::ZERO,
            e1: DVec3::X,
            e2: DVec3::Y,
        };
        let t = sq.intersect(DVec3::new(0.3, 0.4, 2.0), -DVec3::Z).unwrap();
        assert!((t - 2.0).abs() < 1e-15);
        assert!(sq.intersect(DVec3::new(1.3, 0.4, 2.0), -DVec3::Z).is_none());
        let d = disk(DVec3::ZERO, DVec3::Z, 1.0, DVec3::X);
        assert!(d.intersect(DVec3::new(0.7, 0.7, 1.0), -DVec3::Z).is_some());
        assert!(d
            .intersect(DVec3::new(0.75, 0.75, 1.0), -DVec3::Z)
            .is_none());
    }
}
