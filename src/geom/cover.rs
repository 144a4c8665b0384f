//! Covered parts of surfaces (docs/model.md eq. 52): where a face of a solid lies back to
//! back on a surface — a box standing on the floor, a table top resting on its legs — the
//! surface's points under it look only into the solid, so Θ = 0 between them and every
//! other point. An integral over a region of that surface therefore runs over the exposed
//! rest only. This file cuts a planar region into the convex pieces that a convex cover
//! leaves exposed.
//!
//! The pieces come from half-plane cuts: for the cover's edges k = 1..m in turn, the part
//! of what is left that lies outside edge k is a piece, and what lies inside goes on to
//! edge k + 1; what is inside every edge is the covered part. A rectangle under an
//! axis-aligned box leaves rectangles, which become parallelograms again (the shape the
//! Gauss rules and the splitting like best); other convex pieces are cut into triangles.
//! (A crate's polygon boolean operations would return polygons with holes, which would
//! then need a triangulation and lose the parallelograms.)

use crate::geom::region::Region;
use glam::DVec3;

/// The vertices of a planar polygonal region, counter-clockwise about its normal
/// (e1 × e2); None for disk sectors, which this file does not cut.
pub fn polygon(region: &Region) -> Option<Vec<DVec3>> {
    region.polygon().map(|(corners, n)| corners[..n].to_vec())
}

/// Twice the signed area of a planar polygon about the unit normal `n`.
fn twice_area(poly: &[DVec3], n: DVec3) -> f64 {
    let Some(&o) = poly.first() else {
        return 0.0;
    };
    poly.windows(2)
        .skip(1)
        .map(|w| (w[0] - o).cross(w[1] - o).dot(n))
        .sum()
}

/// The part of the convex polygon `poly` on the kept side of the line through `a` along
/// `edge` (in the plane of normal `n`): side(x) = (edge × (x − a))·n ≥ 0, or ≤ 0 when
/// `outside`. Points within `eps` of the line count as on it (kept on both sides), so no
/// sliver is cut off by rounding.
fn cut(poly: &[DVec3], a: DVec3, edge: DVec3, n: DVec3, outside: bool, eps: f64) -> Vec<DVec3> {
    let sign = if outside { -1.0 } else { 1.0 };
    let side = |x: DVec3| sign * edge.cross(x - a).dot(n);
    let mut out = Vec::with_capacity(poly.len() + 2);
    for (i, &p) in poly.iter().enumerate() {
        let q = poly[(i + 1) % poly.len()];
        let (sp, sq) = (side(p), side(q));
        if sp >= -eps {
            out.push(p);
        }
        if (sp > eps && sq < -eps) || (sp < -eps && sq > eps) {
            out.push(p + (q - p) * (sp / (sp - sq)));
        }
    }
    out
}

/// Drops repeated and collinear vertices (within `eps`, in units of length²).
fn simplify(poly: Vec<DVec3>, n: DVec3, eps: f64) -> Vec<DVec3> {
    let mut v = poly;
    loop {
        let m = v.len();
        if m < 3 {
            return v;
        }
        let drop = (0..m).find(|&i| {
            let (p, c, q) = (v[(i + m - 1) % m], v[i], v[(i + 1) % m]);
            (c - p).length_squared() <= eps || (c - p).cross(q - c).dot(n).abs() <= eps
        });
        match drop {
            Some(i) => {
                v.remove(i);
            }
            None => return v,
        }
    }
}

/// A convex polygon (counter-clockwise about n) as regions of normal n: a triangle, a
/// parallelogram, or a fan of triangles.
fn regions_of(poly: &[DVec3], eps_len: f64, out: &mut Vec<Region>) {
    match poly.len() {
        0..=2 => {}
        3 => out.push(Region::Triangle {
            v0: poly[0],
            e1: poly[1] - poly[0],
            e2: poly[2] - poly[0],
        }),
        4 if (poly[0] + poly[2] - poly[1] - poly[3]).length() <= eps_len => {
            out.push(Region::Parallelogram {
                origin: poly[0],
                e1: poly[1] - poly[0],
                e2: poly[3] - poly[0],
            })
        }
        _ => {
            for w in poly[1..].windows(2) {
                out.push(Region::Triangle {
                    v0: poly[0],
                    e1: w[0] - poly[0],
                    e2: w[1] - poly[0],
                });
            }
        }
    }
}

/// The pieces of `region` that the convex polygon `cover` (in the region's plane,
/// counter-clockwise about the region's normal) leaves exposed: None when the two do not
/// overlap (the region stays as it is), an empty list when the cover hides all of it.
/// Sectors are never cut (None).
pub fn subtract(region: &Region, cover: &[DVec3]) -> Option<Vec<Region>> {
    let poly = polygon(region)?;
    let n = region.normal();
    let d = region.diameter();
    let (eps_len, eps) = (1e-12 * d, 1e-12 * d * d);
    // Bounding boxes apart by more than rounding: no overlap, without cutting (most of
    // a floor's elements lie away from the legs standing on it).
    if boxes_apart(&poly, cover, 1e-6 * d) {
        return None;
    }
    let whole = twice_area(&poly, n);
    let mut rest = poly;
    let mut pieces = Vec::new();
    for (k, &a) in cover.iter().enumerate() {
        let edge = cover[(k + 1) % cover.len()] - a;
        let outside = simplify(cut(&rest, a, edge, n, true, eps), n, eps);
        if twice_area(&outside, n) > 1e-12 * whole {
            pieces.push(outside);
        }
        rest = simplify(cut(&rest, a, edge, n, false, eps), n, eps);
        if twice_area(&rest, n) <= 1e-12 * whole {
            return None; // no overlap: the region is left whole
        }
    }
    let mut out = Vec::new();
    for p in &pieces {
        regions_of(p, eps_len, &mut out);
    }
    Some(out)
}

/// Whether the axis-aligned bounding boxes of two point sets are more than `gap` apart
/// along some axis.
fn boxes_apart(a: &[DVec3], b: &[DVec3], gap: f64) -> bool {
    let bounds = |p: &[DVec3]| {
        p.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), &x| (lo.min(x), hi.max(x)),
        )
    };
    let ((alo, ahi), (blo, bhi)) = (bounds(a), bounds(b));
    (0..3).any(|k| alo[k] > bhi[k] + gap || blo[k] > ahi[k] + gap)
}

/// The polygon of a cover region whose normal is opposite to the covered surface's: its
/// vertices reversed, so that they run counter-clockwise about the surface's normal.
pub fn cover_polygon(region: &Region) -> Option<Vec<DVec3>> {
    let mut p = polygon(region)?;
    p.reverse();
    Some(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x0: f64, y0: f64, w: f64, h: f64) -> Region {
        Region::Parallelogram {
            origin: DVec3::new(x0, y0, 0.0),
            e1: DVec3::new(w, 0.0, 0.0),
            e2: DVec3::new(0.0, h, 0.0),
        }
    }

    /// A face of a solid lying on z = 0 facing down, as a cover seen from the floor.
    fn cover(x0: f64, y0: f64, w: f64, h: f64) -> Vec<DVec3> {
        let down = Region::Parallelogram {
            origin: DVec3::new(x0, y0, 0.0),
            e1: DVec3::new(0.0, h, 0.0),
            e2: DVec3::new(w, 0.0, 0.0),
        };
        assert!(down.normal().z < 0.0);
        cover_polygon(&down).unwrap()
    }

    fn area(rs: &[Region]) -> f64 {
        rs.iter().map(|r| r.area()).sum()
    }

    #[test]
    fn a_cover_inside_leaves_four_parallelograms_of_the_exposed_area() {
        let pieces = subtract(&rect(0.0, 0.0, 1.0, 0.8), &cover(0.3, 0.2, 0.4, 0.5)).unwrap();
        assert_eq!(pieces.len(), 4);
        assert!(pieces
            .iter()
            .all(|r| matches!(r, Region::Parallelogram { .. }) && r.normal().z > 0.999));
        assert!((area(&pieces) - (0.8 - 0.2)).abs() < 1e-14);
        // Every piece lies outside the cover's interior.
        for r in &pieces {
            let c = r.centroid();
            assert!(!(c.x > 0.3 && c.x < 0.7 && c.y > 0.2 && c.y < 0.7));
        }
    }

    #[test]
    fn covers_that_miss_hide_all_or_overlap_an_edge() {
        let patch = rect(0.0, 0.0, 1.0, 1.0);
        assert_eq!(subtract(&patch, &cover(1.0, 0.0, 0.5, 0.5)), None); // touching only
        assert_eq!(subtract(&patch, &cover(2.0, 2.0, 0.5, 0.5)), None);
        assert_eq!(subtract(&patch, &cover(-0.5, -0.5, 2.0, 2.0)), Some(vec![]));
        let p = subtract(&patch, &cover(0.9, 0.25, 0.5, 0.5)).unwrap();
        assert!((area(&p) - (1.0 - 0.05)).abs() < 1e-14);
        // Just apart (the bounding-box test) and just overlapping (the cuts).
        assert_eq!(subtract(&patch, &cover(1.001, 0.25, 0.5, 0.5)), None);
        let p = subtract(&patch, &cover(0.999, 0.25, 0.5, 0.5)).unwrap();
        assert!((area(&p) - (1.0 - 0.0005)).abs() < 1e-14);
        // A cover that misses the patch although the bounding boxes overlap (the cuts
        // decide): a triangle beyond the line x + y = 2.1, counter-clockwise.
        let tri = [
            DVec3::new(1.2, 0.9, 0.0),
            DVec3::new(1.3, 1.3, 0.0),
            DVec3::new(0.9, 1.2, 0.0),
        ];
        assert_eq!(subtract(&patch, &tri), None);
    }

    #[test]
    fn a_slanted_cover_on_a_triangle_keeps_the_area() {
        let tri = Region::Triangle {
            v0: DVec3::ZERO,
            e1: DVec3::new(1.0, 0.0, 0.0),
            e2: DVec3::new(0.0, 1.0, 0.0),
        };
        // A square turned by 45° about (0.25, 0.25), half-diagonal 0.1: inside the triangle.
        let c = DVec3::new(0.25, 0.25, 0.0);
        let sq: Vec<DVec3> = [(0.1, 0.0), (0.0, 0.1), (-0.1, 0.0), (0.0, -0.1)]
            .iter()
            .map(|&(x, y)| c + DVec3::new(x, y, 0.0))
            .collect();
        let p = subtract(&tri, &sq).unwrap();
        assert!((area(&p) - (0.5 - 0.02)).abs() < 1e-14);
        assert!(p.iter().all(|r| r.normal().z > 0.999));
    }
}
