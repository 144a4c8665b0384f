//! Coplanar overlap: two parts of different surfaces that lie in one plane, face the
//! same way and share a positive area (two rugs on one floor, a quad on a box face) make
//! the light on that area ambiguous, so the scene is refused. Touching edges are fine,
//! and so are parts back to back (opposite normals).
//!
//! Cost: a sort of the parts by (normal, plane offset), then, within each plane, a sweep
//! over the parts' extents; the exact (clipping) test runs only for coplanar pairs whose
//! extents overlap.

use crate::geom::region::Region;
use crate::optics::frames::any_perpendicular;
use glam::DVec3;
use std::f64::consts::PI;

/// Vertices of the polygon standing for a disk sector (inscribed, so that a disk that
/// only touches an edge is not taken for an overlap).
const ARC_VERTICES: usize = 64;

/// A part in its plane's 2-D coordinates.
enum Shape2 {
    /// A convex polygon, counter-clockwise.
    Poly(Vec<[f64; 2]>),
    /// A full disk (centre, radius).
    Circle([f64; 2], f64),
}

/// The first pair (i, j), i < j, of `parts` (region, surface) from different surfaces
/// that overlap in a positive area in one plane, facing the same way.
pub(super) fn coplanar_overlap(parts: &[(Region, usize)]) -> Option<(usize, usize)> {
    if parts.len() < 2 {
        return None;
    }
    let scale = parts
        .iter()
        .map(|(r, _)| r.centroid().abs().max_element() + r.diameter())
        .fold(0.0f64, f64::max)
        .max(f64::MIN_POSITIVE);
    let tol = 1e-9 * scale;
    // (quantized normal, plane offset, index).
    let mut keys: Vec<([i64; 3], f64, usize)> = parts
        .iter()
        .enumerate()
        .map(|(i, (r, _))| {
            let n = r.normal();
            let q = (n * 1e6).round();
            ([q.x as i64, q.y as i64, q.z as i64], n.dot(r.centroid()), i)
        })
        .collect();
    keys.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut start = 0;
    while start < keys.len() {
        // One plane: the same normal, offsets chained within tol.
        let mut end = start + 1;
        while end < keys.len()
            && keys[end].0 == keys[start].0
            && keys[end].1 - keys[end - 1].1 <= tol
        {
            end += 1;
        }
        if end - start > 1 {
            let members: Vec<usize> = keys[start..end].iter().map(|k| k.2).collect();
            if let Some(pair) = overlap_in_plane(parts, &members, tol) {
                return Some(pair);
            }
        }
        start = end;
    }
    None
}

fn overlap_in_plane(
    parts: &[(Region, usize)],
    members: &[usize],
    tol: f64,
) -> Option<(usize, usize)> {
    let n = parts[members[0]].0.normal();
    let u = any_perpendicular(n);
    let v = n.cross(u);
    let o = parts[members[0]].0.centroid();
    let to2 = |p: DVec3| [(p - o).dot(u), (p - o).dot(v)];
    let shapes: Vec<(Shape2, [f64; 4])> = members
        .iter()
        .map(|&i| {
            let s = shape2(&parts[i].0, &to2);
            let b = bounds(&s);
            (s, b)
        })
        .collect();
    // Sweep along the first axis.
    let mut order: Vec<usize> = (0..members.len()).collect();
    order.sort_by(|&a, &b| shapes[a].1[0].total_cmp(&shapes[b].1[0]));
    let mut best: Option<(usize, usize)> = None;
    for (k, &a) in order.iter().enumerate() {
        let ba = shapes[a].1;
        for &b in &order[k + 1..] {
            let bb = shapes[b].1;
            if bb[0] >= ba[2] - tol {
                break;
            }
            let (pa, pb) = (members[a], members[b]);
            if parts[pa].1 == parts[pb].1 || bb[1] >= ba[3] - tol || ba[1] >= bb[3] - tol {
                continue;
            }
            let area_tol = 1e-9 * parts[pa].0.area().min(parts[pb].0.area());
            if overlap_area(&shapes[a].0, &shapes[b].0, tol) > area_tol {
                let pair = (pa.min(pb), pa.max(pb));
                if best.is_none_or(|q| pair.1 < q.1 || (pair.1 == q.1 && pair.0 < q.0)) {
                    best = Some(pair);
                }
            }
        }
    }
    best
}

fn shape2(r: &Region, to2: &dyn Fn(DVec3) -> [f64; 2]) -> Shape2 {
    let poly = |pts: Vec<DVec3>| {
        let mut p: Vec<[f64; 2]> = pts.into_iter().map(to2).collect();
        if signed_area(&p) < 0.0 {
            p.reverse();
        }
        Shape2::Poly(p)
    };
    match *r {
        Region::Parallelogram { origin, e1, e2 } => {
            poly(vec![origin, origin + e1, origin + e1 + e2, origin + e2])
        }
        Region::Triangle { v0, e1, e2 } => poly(vec![v0, v0 + e1, v0 + e2]),
        Region::Sector {
            center,
            r0,
            r1,
            th0,
            th1,
            ..
        } => {
            if r0 == 0.0 && th1 - th0 >= 2.0 * PI - 1e-12 {
                return Shape2::Circle(to2(center), r1);
            }
            // A partial sector (not convex when r0 > 0): its inscribed outline from r1
            // and the centre, a convex superset-free approximation good enough here.
            let mut pts = vec![center];
            for k in 0..=ARC_VERTICES {
                let t = k as f64 / ARC_VERTICES as f64;
                pts.push(r.point(1.0, t));
            }
            poly(pts)
        }
    }
}

fn circle_poly(c: [f64; 2], r: f64) -> Vec<[f64; 2]> {
    (0..ARC_VERTICES)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / ARC_VERTICES as f64;
            [c[0] + r * a.cos(), c[1] + r * a.sin()]
        })
        .collect()
}

fn bounds(s: &Shape2) -> [f64; 4] {
    match s {
        Shape2::Circle(c, r) => [c[0] - r, c[1] - r, c[0] + r, c[1] + r],
        Shape2::Poly(p) => p.iter().fold(
            [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ],
            |b, q| {
                [
                    b[0].min(q[0]),
                    b[1].min(q[1]),
                    b[2].max(q[0]),
                    b[3].max(q[1]),
                ]
            },
        ),
    }
}

fn signed_area(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    0.5 * (0..n)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % n]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum::<f64>()
}

/// The area two shapes share (approximately for disks against polygons).
fn overlap_area(a: &Shape2, b: &Shape2, tol: f64) -> f64 {
    match (a, b) {
        (Shape2::Circle(c1, r1), Shape2::Circle(c2, r2)) => {
            let d = ((c1[0] - c2[0]).powi(2) + (c1[1] - c2[1]).powi(2)).sqrt();
            if d < r1 + r2 - tol {
                // Positive: the exact lens area is not needed, only its sign.
                f64::INFINITY
            } else {
                0.0
            }
        }
        (Shape2::Circle(c, r), Shape2::Poly(p)) | (Shape2::Poly(p), Shape2::Circle(c, r)) => {
            clipped_area(&circle_poly(*c, *r), p)
        }
        (Shape2::Poly(p), Shape2::Poly(q)) => clipped_area(p, q),
    }
}

/// Area of the intersection of two convex counter-clockwise polygons
/// (Sutherland–Hodgman: `subject` clipped by each edge of `clip`).
fn clipped_area(subject: &[[f64; 2]], clip: &[[f64; 2]]) -> f64 {
    let mut out = subject.to_vec();
    let m = clip.len();
    for i in 0..m {
        if out.is_empty() {
            return 0.0;
        }
        let (a, b) = (clip[i], clip[(i + 1) % m]);
        let side = |p: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        let input = std::mem::take(&mut out);
        let k = input.len();
        for j in 0..k {
            let (p, q) = (input[j], input[(j + 1) % k]);
            let (sp, sq) = (side(p), side(q));
            if sp >= 0.0 {
                out.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                let t = sp / (sp - sq);
                out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
            }
        }
    }
    if out.len() < 3 {
        0.0
    } else {
        signed_area(&out).abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::region::disk;

    fn quad(x: f64, y: f64, w: f64) -> Region {
        Region::Parallelogram {
            origin: DVec3::new(x, y, 0.0),
            e1: DVec3::X * w,
            e2: DVec3::Y * w,
        }
    }

    #[test]
    fn overlap_touch_and_back_to_back() {
        assert_eq!(
            coplanar_overlap(&[(quad(0.0, 0.0, 1.0), 0), (quad(0.5, 0.5, 1.0), 1)]),
            Some((0, 1))
        );
        // Sharing an edge, or the same surface: fine.
        assert_eq!(
            coplanar_overlap(&[(quad(0.0, 0.0, 1.0), 0), (quad(1.0, 0.0, 1.0), 1)]),
            None
        );
        assert_eq!(
            coplanar_overlap(&[(quad(0.0, 0.0, 1.0), 0), (quad(0.5, 0.5, 1.0), 0)]),
            None
        );
        // Another plane.
        let mut up = quad(0.5, 0.5, 1.0);
        if let Region::Parallelogram { origin, .. } = &mut up {
            origin.z = 1e-3;
        }
        assert_eq!(coplanar_overlap(&[(quad(0.0, 0.0, 1.0), 0), (up, 1)]), None);
        // Back to back.
        let back = Region::Parallelogram {
            origin: DVec3::ZERO,
            e1: DVec3::Y,
            e2: DVec3::X,
        };
        assert_eq!(
            coplanar_overlap(&[(quad(0.0, 0.0, 1.0), 0), (back, 1)]),
            None
        );
        // A disk inside, a disk tangent to an edge.
        let d = disk(DVec3::new(0.5, 0.5, 0.0), DVec3::Z, 0.2, DVec3::X);
        assert_eq!(
            coplanar_overlap(&[(quad(0.0, 0.0, 1.0), 0), (d, 1)]),
            Some((0, 1))
        );
        let t = disk(DVec3::new(1.5, 0.5, 0.0), DVec3::Z, 0.5, DVec3::X);
        assert_eq!(coplanar_overlap(&[(quad(0.0, 0.0, 1.0), 0), (t, 1)]), None);
    }
}
