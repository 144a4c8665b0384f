//! Integrals of the deterministic scheme (docs/model.md §6, eqs. 21–26): the blocks K_ij, the luminaire
//! term B_lum,i and the detector gather G_dj.
//!
//!   K_ij = (1/A_i) ∫_{P_i} ∫_{P_j} T(r, r') dA' dA
//!   G_dj = ∫_{P_j} R(φ(r_d, r')) k(r_d, r') dA'
//!
//! The kernel is singular where patches touch (a plain 8 × 8 Gauss rule is 30% off for two
//! unit squares at a right angle), so both integrals are adaptive: the source region is
//! split in four until each piece is far from the receiving point compared with its size,
//! and the receiving region is split likewise near the source. The Gauss order grows as
//! the distance/size ratio falls. The error of each rule is about (size/distance)^(2n);
//! the thresholds below keep it near 1e-6 per piece (measured against ORACLES.md in the
//! tests: C-14 touching squares to ~1e-5).

use crate::geom::bvh::Geometry;
use crate::geom::region::Region;
use crate::optics::material::Material;
use crate::optics::stokes::Mueller;
pub use crate::transport::Response;
use crate::transport::{
    intensity_transfer, kernel, transfer, Direction, Polarization, SurfacePoint,
};
use glam::DVec3;

/// The source side of an integral: a patch or a luminaire.
#[derive(Clone, Copy, Debug)]
pub struct Source<'a> {
    pub region: Region,
    pub normal: DVec3,
    pub tangent: DVec3,
    /// Parts the source lies on (empty for luminaires, which block nothing).
    pub on: &'a [usize],
}

impl<'a> Source<'a> {
    /// A luminaire as a source (it lies on `on_parts`, e.g. the ceiling it is set in).
    pub fn luminaire(l: &'a crate::scene::Luminaire) -> Self {
        Source {
            region: l.region,
            normal: l.normal,
            tangent: l.tangent,
            on: &l.on_parts,
        }
    }

    /// A patch as a source, lying on the parts `on` (its own part).
    pub fn patch(p: &crate::scene::patch::Patch, on: &'a [usize]) -> Self {
        Source {
            region: p.region,
            normal: p.normal,
            tangent: p.tangent,
            on,
        }
    }
}

/// Accuracy knobs of the adaptive rules.
#[derive(Clone, Copy, Debug)]
pub struct Accuracy {
    /// Largest depth of the source-side splitting.
    pub max_inner_depth: u32,
    /// Largest depth of the receiver-side splitting.
    pub max_outer_depth: u32,
    /// Gauss order of the receiver cells at the largest depth (they touch the source).
    pub outer_leaf_order: usize,
    /// Largest depth to which cells crossed by a shadow edge are split.
    pub max_shadow_depth: u32,
    /// Depth to which a source whose visibility is in doubt is always split before its
    /// cells are tested for shadow edges (so small shadows are not missed).
    pub min_shadow_depth: u32,
    /// Before a source whose visibility is in doubt is integrated, Θ is probed on a
    /// (2^p + 1) × (2^p + 1) grid of its points; if any is hidden, the source is split to
    /// depth p (at least) before its cells are tested for shadow edges. A cell's own test
    /// (its corners and Gauss points) misses a shadow that falls between them — a table
    /// leg's, seen from the floor beside it — and then counts light the leg blocks; the
    /// probe costs (2^p + 1)² rays and no kernel evaluations where nothing is hidden.
    pub shadow_probe: u32,
    /// Distance/size ratios above which Gauss orders 2, 3, 4 and 6 are used; below the
    /// last one a region is split.
    pub thresholds: [f64; 4],
}

impl Accuracy {
    /// The rules for luminaires: small, bright and often partly shadowed, so their
    /// visibility is tested on at least 4⁴ = 256 cells.
    pub fn for_luminaires(&self) -> Accuracy {
        Accuracy {
            min_shadow_depth: self.min_shadow_depth.max(4),
            ..*self
        }
    }
}

impl Default for Accuracy {
    fn default() -> Self {
        Accuracy {
            max_inner_depth: 10,
            max_outer_depth: 2,
            outer_leaf_order: 8,
            max_shadow_depth: 9,
            min_shadow_depth: 0,
            shadow_probe: 2,
            thresholds: [3.0, 1.5, 0.75, 0.4],
        }
    }
}

/// Gauss order for a region at distance/size `ratio` from the point it is seen from,
/// or None when it should be split.
#[inline]
fn order_for(ratio: f64, t: &[f64; 4]) -> Option<usize> {
    if ratio > t[0] {
        Some(2)
    } else if ratio > t[1] {
        Some(3)
    } else if ratio > t[2] {
        Some(4)
    } else if ratio > t[3] {
        Some(6)
    } else {
        None
    }
}

/// Lower bound on the distance from `p` to a region with centroid `c` and diameter `d`.
#[inline]
fn gap(p: DVec3, c: DVec3, d: f64) -> f64 {
    (p - c).length() - 0.5 * d
}

/// Largest number of levels a detector's integral may split beyond
/// [`Accuracy::max_inner_depth`] when the detector is near the source's plane
/// ([`detector_depth`]): 2^-50 ≈ 1e-15, the relative resolution of f64 positions.
pub const MAX_NEAR_FIELD_LEVELS: u32 = 50;

/// The depth to which the source-side integral of a detector at `recv` may split: the
/// default [`Accuracy::max_inner_depth`], plus ⌈log2(D / 8h)⌉ levels when the detector
/// lies at a distance h < D/8 from the plane of a source of diameter D (at most
/// [`MAX_NEAR_FIELD_LEVELS`] more).
///
/// Near a planar source the kernel at a detector is a peak of width h about the
/// detector's foot (k = h²/(π(ρ² + h²)²) under a parallel source). The distance/size rule
/// refines the cells there until they are about h across, and the frame-pole rule splits
/// the cells holding a pole to the largest depth: with a fixed depth, cells of D·2^-10
/// stop both before the peak is resolved once h ≪ D·2^-10 (a detector 1e-6 below a lamp
/// of radius 0.05 read 0.24 instead of 127.3: issue 11, finding 10). With the extra levels
/// the smallest cells are at most h/128, so the integral is resolved as it is at h ~ D
/// (the problem is self-similar in h). Patch receivers keep the fixed depth: their points
/// are the outer rule's Gauss points, never that close to another plane.
pub fn detector_depth(recv: &SurfacePoint, src: &Source, acc: &Accuracy) -> u32 {
    let h = src.region.plane_distance(recv.position).abs();
    let d = src.region.diameter();
    let extra = if h < d / 8.0 {
        // h may be 0 (a detector in the source's plane, where k = 0): capped.
        (d / (8.0 * h))
            .log2()
            .ceil()
            .min(MAX_NEAR_FIELD_LEVELS as f64)
    } else {
        0.0
    };
    acc.max_inner_depth + extra as u32
}

/// ∫_{source} block(recv ← r') dA' over the source region, adaptively.
///
/// `check_visibility` false means Θ is known to be 1 for this pair of parts. A detector
/// (`Response::Detector`) near the source's plane is refined deeper
/// ([`detector_depth`]).
#[allow(clippy::too_many_arguments)]
pub fn point_from_source(
    recv: &SurfacePoint,
    response: Response,
    polarization: Polarization,
    src: &Source,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
) -> Mueller {
    let mut sum = Mueller::zeros();
    let max_depth = match response {
        Response::Detector | Response::DetectorIn(_) => detector_depth(recv, src, acc),
        Response::Surface(_) => acc.max_inner_depth,
    };
    // Only the source's exposed part: Θ = 0 where a solid covers it (eq. 52).
    for piece in geometry.exposed(src.on, &src.region).iter() {
        let split = if !check_visibility {
            0
        } else if acc.shadow_probe > acc.min_shadow_depth
            && probe_hides(recv, src, piece, geometry, acc.shadow_probe)
        {
            acc.shadow_probe
        } else {
            acc.min_shadow_depth
        };
        inner(
            recv,
            response,
            polarization,
            src,
            piece,
            geometry,
            check_visibility,
            acc,
            max_depth,
            split,
            0,
            &mut sum,
        );
    }
    sum
}

/// Whether some point of a (2^p + 1)² grid over `region` is hidden from `recv` (see
/// [`Accuracy::shadow_probe`]). Points behind either end (k = 0) are not tested.
fn probe_hides(
    recv: &SurfacePoint,
    src: &Source,
    region: &Region,
    geometry: &Geometry,
    p: u32,
) -> bool {
    let m = 1usize << p.min(8);
    let step = 1.0 / m as f64;
    (0..=m).any(|a| {
        (0..=m).any(|b| {
            let q = region.point(a as f64 * step, b as f64 * step);
            let facing =
                src.normal.dot(recv.position - q) > 0.0 && recv.normal.dot(q - recv.position) > 0.0;
            facing && !geometry.visible(recv.position, recv.on, q, src.on)
        })
    })
}

#[allow(clippy::too_many_arguments)]
fn inner(
    recv: &SurfacePoint,
    response: Response,
    polarization: Polarization,
    src: &Source,
    region: &Region,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
    max_depth: u32,
    split: u32,
    depth: u32,
    sum: &mut Mueller,
) {
    let c = region.centroid();
    let d = region.diameter();
    // The cells split near frame poles do not depend on the material or the mode, so that
    // every transport mode and every material integrates at the same points (a sweep's
    // basis then reproduces separate solves to rounding).
    let ratio = if region.too_wide()
        || depth < split
        || (depth < max_depth && holds_frame_pole(recv, response, src, region, c, d))
    {
        0.0
    } else {
        gap(recv.position, c, d) / d
    };
    let split = |sum: &mut Mueller| {
        for sub in region.split_adaptive() {
            inner(
                recv,
                response,
                polarization,
                src,
                &sub,
                geometry,
                check_visibility,
                acc,
                max_depth,
                split,
                depth + 1,
                sum,
            );
        }
    };
    let order = match order_for(ratio, &acc.thresholds) {
        Some(n) => n,
        None if depth >= max_depth => 6,
        None => return split(sum),
    };
    if check_visibility && depth < acc.max_shadow_depth {
        // A shadow edge crossing the cell: refine where the visibility changes, since a
        // Gauss rule cannot integrate a discontinuity.
        // The corners are tested too: an edge between a corner and the outermost Gauss
        // point would otherwise go unnoticed.
        let (mut seen, mut hidden) = (false, false);
        let mut test = |p: DVec3| {
            if geometry.visible(recv.position, recv.on, p, src.on) {
                seen = true;
            } else {
                hidden = true;
            }
        };
        for (s, t) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            test(region.point(s, t));
        }
        region.for_each_gauss(order, |p, _| test(p));
        if !seen {
            return;
        }
        if hidden {
            return split(sum);
        }
    }
    let source_point = |p: DVec3| SurfacePoint {
        position: p,
        normal: src.normal,
        tangent: src.tangent,
        on: src.on,
    };
    // Where only the intensity can travel, frames are not needed.
    if response.intensity_only(polarization) {
        let mut acc00 = 0.0;
        region.for_each_gauss(order, |p, w| {
            let Some((k, cos_i)) = kernel(recv, &source_point(p)) else {
                return;
            };
            if check_visibility && !geometry.visible(recv.position, recv.on, p, src.on) {
                return;
            }
            acc00 += intensity_transfer(response, cos_i, k) * w;
        });
        sum[(0, 0)] += acc00;
        return;
    }
    region.for_each_gauss(order, |p, w| {
        let Some(l) = response.link(recv, &source_point(p)) else {
            return;
        };
        if check_visibility && !geometry.visible(recv.position, recv.on, p, src.on) {
            return;
        }
        *sum += transfer(response, polarization, Direction::Forward, &l) * w;
    });
}

/// Whether the cell holds (or nearly holds) a pole of the meridian frames: the point where
/// the receiver's normal line meets the source plane (d ∥ N: the incidence frame turns
/// through 2π around it), or the foot of the receiver on the source plane (d ∥ N': the
/// exit frame does). R(φ) is bounded there but not smooth, so Gauss rules cannot resolve
/// it: such cells are split to the largest depth, which confines the error to cells of
/// size 2^-depth. A detector with a fixed-axis frame (eq. 47) has a third pole, where
/// its axis line meets the source plane (d ∥ a); its normal's pole is kept as well, so
/// that the axis frame only adds cells to the meridian frame's (I, which no rotation
/// touches, then moves only by the rules' error in the added cells).
fn holds_frame_pole(
    recv: &SurfacePoint,
    response: Response,
    src: &Source,
    region: &Region,
    c: DVec3,
    d: f64,
) -> bool {
    let o = region.anchor();
    let h = (recv.position - o).dot(src.normal);
    // Foot of the perpendicular from the receiver to the source plane.
    let foot = recv.position - src.normal * h;
    let near = |p: DVec3| (p - c).length() <= 0.75 * d;
    if near(foot) {
        return true;
    }
    // recv + t·P on the plane: (recv + t P − o)·N' = 0, for P the normal and the
    // frame's pole (the same vector unless a detector has a fixed axis).
    let line_meets = |p: DVec3| {
        let denom = p.dot(src.normal);
        denom.abs() > 1e-12 && near(recv.position + p * (-h / denom))
    };
    let pole = response.frame_pole(recv);
    line_meets(recv.normal) || (pole != recv.normal && line_meets(pole))
}

/// The receiving side of a patch integral.
#[derive(Clone, Copy, Debug)]
pub struct Receiver<'a> {
    pub region: Region,
    pub normal: DVec3,
    pub tangent: DVec3,
    pub on: &'a [usize],
    pub material: &'a Material,
}

/// (1/A_recv) ∫_{recv} ∫_{src} T dA' dA: the block K_ij (or B_lum,i per unit exitance).
pub fn region_from_source(
    recv: &Receiver,
    polarization: Polarization,
    src: &Source,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
) -> Mueller {
    // Quick rejection: the source wholly behind the receiver's plane or vice versa.
    let (_, hi) = src.region.plane_extent(recv.region.anchor(), recv.normal);
    let (_, hi2) = recv.region.plane_extent(src.region.anchor(), src.normal);
    let scale = recv.region.diameter().max(src.region.diameter());
    if hi <= 1e-12 * scale || hi2 <= 1e-12 * scale {
        return Mueller::zeros();
    }
    let mut sum = Mueller::zeros();
    let src_c = src.region.centroid();
    let src_d = src.region.diameter();
    // Over the receiver's exposed part only (Θ = 0 where a solid covers it, eq. 52), but
    // divided by its whole area A_i (eq. 24): a Gauss rule over the whole region would
    // weigh the covered part by whichever of its points happen to fall there.
    for piece in geometry.exposed(recv.on, &recv.region).iter() {
        outer(
            recv,
            piece,
            polarization,
            src,
            src_c,
            src_d,
            geometry,
            check_visibility,
            acc,
            0,
            &mut sum,
        );
    }
    sum / recv.region.area()
}

#[allow(clippy::too_many_arguments)]
fn outer(
    recv: &Receiver,
    region: &Region,
    polarization: Polarization,
    src: &Source,
    src_c: DVec3,
    src_d: f64,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
    depth: u32,
    sum: &mut Mueller,
) {
    let c = region.centroid();
    let d = region.diameter();
    let ratio = if region.too_wide() {
        0.0
    } else {
        gap(c, src_c, src_d + d) / d
    };
    let order = match order_for(ratio, &acc.thresholds) {
        Some(n) => n,
        None if depth >= acc.max_outer_depth => acc.outer_leaf_order,
        None => {
            for sub in region.split_adaptive() {
                outer(
                    recv,
                    &sub,
                    polarization,
                    src,
                    src_c,
                    src_d,
                    geometry,
                    check_visibility,
                    acc,
                    depth + 1,
                    sum,
                );
            }
            return;
        }
    };
    region.for_each_gauss(order, |p, w| {
        let rp = SurfacePoint {
            position: p,
            normal: recv.normal,
            tangent: recv.tangent,
            on: recv.on,
        };
        let block = point_from_source(
            &rp,
            Response::Surface(recv.material),
            polarization,
            src,
            geometry,
            check_visibility,
            acc,
        );
        *sum += block * w;
    });
}
