//! Meridian reference frames and the rotations between them (docs/model.md §2: meridian frame eq. 3, tangent fallback eq. 4, φ eq. 5, dot-product
//! rotation eqs. 7–8), and the detectors' frame conventions (meridian, or a fixed axis:
//! eqs. 10, 47–49).

use crate::optics::stokes::Rotator;
use glam::DVec3;

/// Below this |N × d| the meridian plane is undefined and the surface tangent is used.
pub const DEGENERATE_CROSS: f64 = 1e-9;

/// The x-axis s of the meridian frame of unit direction `d` at a surface with unit
/// normal `n`: s = normalize(N × d); y = p = d × s.
///
/// The same rule serves incoming rays (d points into the surface) and outgoing rays
/// (d points away). When |N × d| < 1e-9 (d along the normal) the surface's tangent `t`,
/// projected onto the plane ⊥ d, is used instead; both sides of an interaction call this
/// same function, so they use the same fallback.
#[inline]
pub fn meridian_s(n: DVec3, d: DVec3, t: DVec3) -> DVec3 {
    let s = n.cross(d);
    let len2 = s.length_squared();
    if len2 >= DEGENERATE_CROSS * DEGENERATE_CROSS {
        s / len2.sqrt()
    } else {
        (t - d * t.dot(d)).normalize()
    }
}

/// The rotation R(φ) that maps a Stokes vector in the frame with x-axis `x1` to the frame
/// with x-axis `x2`, both unit and ⊥ `d`: φ = atan2((x1 × x2)·d, x1·x2).
///
/// cos 2φ = c² − s² and sin 2φ = 2cs with c = x1·x2, s = (x1 × x2)·d: no trigonometry.
#[inline]
pub fn rotation_between(x1: DVec3, x2: DVec3, d: DVec3) -> Rotator {
    let c = x1.dot(x2);
    let s = x1.cross(x2).dot(d);
    // Renormalise so that rounding in x1, x2 cannot make the rotation non-orthogonal.
    let n2 = c * c + s * s;
    Rotator {
        cos2: (c * c - s * s) / n2,
        sin2: 2.0 * c * s / n2,
    }
}

/// The rotation from the meridian frame of direction `d` at a surface (n1, t1) to the
/// meridian frame of the same direction at a surface (n2, t2): for a transfer, the exit
/// frame at r' (n1) to the incidence frame at r (n2), with d = r − r' (any length).
///
/// Equal to `rotation_between(meridian_s(n1, d̂, t1), meridian_s(n2, d̂, t2), d̂)`, but
/// without square roots: with s1 ∝ n1 × d and s2 ∝ n2 × d,
/// c ∝ s1·s2 = (n1·n2)|d|² − (n1·d)(n2·d) and s ∝ (s1 × s2)·d̂ = −|d| (n1 × d)·n2, and
/// the common positive factor cancels in cos 2φ = (c² − s²)/(c² + s²), sin 2φ = 2cs/(c² + s²).
///
/// c and s are formed from the two cross products, c = (n1 × d)·(n2 × d) and
/// s = ((n1 × d) × (n2 × d))·d / |d| (the same values as eq. 8 by Lagrange's identity),
/// not from the dot-product form of eq. 8: near a pole (d almost along parallel normals)
/// (n1·n2)|d|² and (n1·d)(n2·d) agree to every digit, their difference rounds to 0 and
/// c = s = 0 gave cos 2φ = 0/0 = NaN (tests/hostile_numerics.rs). The cross products keep their
/// relative accuracy however small they are.
#[inline]
pub fn meridian_rotation(n1: DVec3, t1: DVec3, n2: DVec3, t2: DVec3, d: DVec3) -> Rotator {
    let dd = d.length_squared();
    meridian_rotation_with(n1, t1, n2, t2, d, dd, dd.sqrt())
}

/// [`meridian_rotation`] with |d|² and |d| already known.
#[inline]
pub fn meridian_rotation_with(
    n1: DVec3,
    t1: DVec3,
    n2: DVec3,
    t2: DVec3,
    d: DVec3,
    dd: f64,
    len: f64,
) -> Rotator {
    match meridian_rotation_off_pole(n1, n2, d, dd, len) {
        Some(r) => r,
        None => meridian_rotation_at_pole(n1, t1, n2, t2, d, len),
    }
}

/// [`meridian_rotation_with`] where neither normal is along d, None where one is (then
/// [`meridian_rotation_at_pole`] gives the rotation). Split from the tangent fallback so
/// that a caller's hot path holds no more than the normals and d: with the fallback
/// inlined beside it (as a closure capturing the six vectors by reference) every link
/// stored the vectors to the stack and read them back at another width, a
/// store-forwarding stall per link that doubled the cost of a forward local estimate on
/// the paper room, although the fallback itself hardly ever runs.
#[inline(always)]
pub fn meridian_rotation_off_pole(
    n1: DVec3,
    n2: DVec3,
    d: DVec3,
    dd: f64,
    len: f64,
) -> Option<Rotator> {
    let lim = DEGENERATE_CROSS * DEGENERATE_CROSS * dd;
    let c1 = n1.cross(d);
    let c2 = n2.cross(d);
    if c1.length_squared() < lim || c2.length_squared() < lim {
        return None;
    }
    // c ∝ s1·s2 and s ∝ (s1 × s2)·d̂, both from the cross products (eq. 8 without its
    // cancellation); c² + s² = |c1|²|c2|² > 0 here. Both are scaled by |d| (c·|d| and
    // (c1 × c2)·d), which cancels in the ratios, so that one division serves both.
    let c = c1.dot(c2) * len;
    let s = c1.cross(c2).dot(d);
    let n = c * c + s * s;
    if !(n > 0.0 && n.is_finite()) {
        return None;
    }
    let inv = 1.0 / n;
    Some(Rotator {
        cos2: (c * c - s * s) * inv,
        sin2: 2.0 * c * s * inv,
    })
}

/// The tangent fallback of [`meridian_rotation_with`] (eq. 4): d along a normal, where
/// the meridian plane is undefined. Out of line: it hardly ever runs.
#[cold]
#[inline(never)]
pub fn meridian_rotation_at_pole(
    n1: DVec3,
    t1: DVec3,
    n2: DVec3,
    t2: DVec3,
    d: DVec3,
    len: f64,
) -> Rotator {
    let dir = d / len;
    rotation_between(meridian_s(n1, dir, t1), meridian_s(n2, dir, t2), dir)
}

/// The Stokes reference convention of the detectors (docs/model.md §2, "Detector
/// frames"): the command line's `--frame meridian|axis:X,Y,Z`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FrameConvention {
    /// Each detector's incidence meridian frame: s = normalize(n_d × d) (eq. 3 with
    /// N = n_d, tangent fallback eq. 4). polarad's default.
    Meridian,
    /// A fixed reference axis a, as given (finite, not zero; normalized where used):
    /// s = normalize(a × d), Q and U measured against the plane through a and the
    /// propagation direction d (eq. 10; fallback eq. 48).
    Axis(DVec3),
}

impl FrameConvention {
    /// `meridian` or `axis:X,Y,Z` (three finite numbers, not all zero). The error says
    /// what is allowed.
    pub fn parse(s: &str) -> Result<FrameConvention, String> {
        if s == "meridian" {
            return Ok(FrameConvention::Meridian);
        }
        let Some(rest) = s.strip_prefix("axis:") else {
            return Err(format!(
                "the detector frame must be meridian or axis:X,Y,Z, got '{s}'"
            ));
        };
        let v: Vec<f64> = rest
            .split(',')
            .map(|c| c.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| format!("axis:X,Y,Z needs three numbers, got '{s}'"))?;
        if v.len() != 3 {
            return Err(format!(
                "axis:X,Y,Z needs three numbers, got {} in '{s}'",
                v.len()
            ));
        }
        let a = DVec3::new(v[0], v[1], v[2]);
        if !a.is_finite() || a == DVec3::ZERO {
            return Err(format!(
                "the axis of '{s}' must be finite and not zero (a direction)"
            ));
        }
        Ok(FrameConvention::Axis(a))
    }

    /// `meridian` or `axis:X,Y,Z` with the axis as given (shortest round-trip numbers,
    /// so that [`FrameConvention::parse`] reads back the same bits).
    pub fn name(&self) -> String {
        match self {
            FrameConvention::Meridian => "meridian".to_string(),
            FrameConvention::Axis(a) => format!("axis:{},{},{}", a.x, a.y, a.z),
        }
    }

    /// The unit axis of an axis convention (scaled before normalizing, so that tiny or
    /// huge components neither underflow nor overflow).
    pub fn unit_axis(&self) -> Option<DVec3> {
        match self {
            FrameConvention::Meridian => None,
            FrameConvention::Axis(a) => Some((*a / a.abs().max_element()).normalize()),
        }
    }
}

/// A detector's frame, resolved for one detector: the x-axis of the frame of a
/// propagation direction d is s ∝ `pole` × d (the detector normal n_d for meridian
/// frames, the unit axis a for a fixed axis), and `tangent` is projected instead when
/// |pole × d| < [`DEGENERATE_CROSS`] (eq. 4 for meridian frames, eq. 48 for an axis).
/// With `pole = n_d, tangent = t_d` the rotation of a transfer into the detector is the
/// meridian one bit for bit; with `pole = a` it is eq. 47.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DetectorFrame {
    pub pole: DVec3,
    pub tangent: DVec3,
}

impl DetectorFrame {
    /// The frame of a detector of unit normal `normal` and unit tangent `tangent` (⊥
    /// normal) under `convention`. For an axis a, the fallback tangent is (eq. 48)
    /// t_a = normalize(t − (t·a)a) when |t − (t·a)a|² ≥ 1/2, else
    /// normalize(n − (n·a)a): t ⊥ n gives |t − (t·a)a|² + |n − (n·a)a|² ≥ 1, so one of
    /// the two is at least 1/2 and t_a is always a unit vector ⊥ a.
    pub fn new(convention: FrameConvention, normal: DVec3, tangent: DVec3) -> DetectorFrame {
        match convention.unit_axis() {
            None => DetectorFrame {
                pole: normal,
                tangent,
            },
            Some(a) => {
                let tp = tangent - a * tangent.dot(a);
                let t = if tp.length_squared() >= 0.5 {
                    tp
                } else {
                    normal - a * normal.dot(a)
                };
                DetectorFrame {
                    pole: a,
                    tangent: t.normalize(),
                }
            }
        }
    }

    /// The x-axis s of this frame for the unit propagation direction `d` (eq. 10, or the
    /// meridian eq. 3), with the tangent fallback.
    pub fn s_axis(&self, d: DVec3) -> DVec3 {
        meridian_s(self.pole, d, self.tangent)
    }
}

/// Any unit vector perpendicular to `n` (used as a default tangent).
pub fn any_perpendicular(n: DVec3) -> DVec3 {
    let a = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    n.cross(a).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn rotation_matches_atan2_definition() {
        let d = DVec3::new(0.3, -0.4, 0.866).normalize();
        let x1 = any_perpendicular(d);
        let y1 = d.cross(x1);
        for &phi in &[0.0, 0.3, 1.2, 2.9, -2.0] {
            let x2 = x1 * f64::cos(phi) + y1 * f64::sin(phi);
            let r = rotation_between(x1, x2, d);
            let e = Rotator::from_angle(phi);
            assert_relative_eq!(r.cos2, e.cos2, epsilon = 1e-12);
            assert_relative_eq!(r.sin2, e.sin2, epsilon = 1e-12);
        }
    }

    #[test]
    fn meridian_rotation_equals_the_frame_construction() {
        let mut seed = 12345u64;
        let mut r = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for i in 0..2000 {
            let n1 = DVec3::new(r(), r(), r()).normalize();
            let n2 = DVec3::new(r(), r(), r()).normalize();
            // Every tenth direction lies along a normal (the fallback).
            let d = if i % 10 == 0 {
                n1 * 0.7
            } else {
                DVec3::new(r(), r(), r()) * 3.0
            };
            let (t1, t2) = (any_perpendicular(n1), any_perpendicular(n2));
            let dir = d.normalize();
            let want = rotation_between(meridian_s(n1, dir, t1), meridian_s(n2, dir, t2), dir);
            let got = meridian_rotation(n1, t1, n2, t2, d);
            assert!(
                (got.cos2 - want.cos2).abs() < 1e-9 && (got.sin2 - want.sin2).abs() < 1e-9,
                "{got:?} vs {want:?}"
            );
        }
    }

    /// A direction 1e-8 off parallel normals (a detector on the axis
    /// of a tiny disk) gave c = s = 0 in the dot-product form of eq. 8, hence NaN.
    #[test]
    fn near_pole_rotation_is_finite_and_matches_the_frames() {
        let (n1, n2) = (-DVec3::Z, DVec3::Z);
        let (t1, t2) = (any_perpendicular(n1), any_perpendicular(n2));
        for off in [3e-9, 1e-8, 7e-8, 1e-6, 1e-3] {
            for dir in [
                DVec3::new(off, 0.0, -1.0),
                DVec3::new(0.6 * off, -0.8 * off, -1.0),
            ] {
                let got = meridian_rotation(n1, t1, n2, t2, dir);
                let u = dir.normalize();
                let want = rotation_between(meridian_s(n1, u, t1), meridian_s(n2, u, t2), u);
                assert!(
                    got.cos2.is_finite() && got.sin2.is_finite(),
                    "{off}: {got:?}"
                );
                assert!(
                    (got.cos2 - want.cos2).abs() < 1e-9 && (got.sin2 - want.sin2).abs() < 1e-9,
                    "{off}: {got:?} vs {want:?}"
                );
            }
        }
    }

    #[test]
    fn fallback_uses_projected_tangent() {
        let n = DVec3::Z;
        let s = meridian_s(n, -DVec3::Z, DVec3::new(1.0, 0.0, 0.5));
        assert_relative_eq!(s.x, 1.0, epsilon = 1e-15);
        assert!(s.y.abs() < 1e-15 && s.z.abs() < 1e-15);
    }
}
