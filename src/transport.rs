//! The point-to-point transfer (MODEL.md §2 and §5), written once and used by both the
//! deterministic and the Monte Carlo solver.
//!
//! Light leaves r' (normal N') in the exit meridian frame of d = normalize(r − r') at N'
//! and arrives at r (normal N) in the incidence meridian frame of d at N:
//!
//!   T(r ← r') = ρ_r(θi) · R(φ(r, r')) · k(r, r')
//!   k(r, r')  = |N·(r − r')| |N'·(r − r')| / (π |r − r'|⁴) · Θ(r, r')
//!
//! A detector takes R(φ)·k, with no reflection matrix. Θ (visibility) is the caller's
//! business through [`crate::geom::bvh::Geometry::visible`], so that a solver may skip
//! it where it is known to be 1.

use crate::optics::frames::meridian_rotation_with;
use crate::optics::material::Material;
use crate::optics::stokes::{Mueller, Rotator, Stokes};
use glam::DVec3;
use std::f64::consts::FRAC_1_PI;

/// A point on a surface (or a detector) as one end of a transfer.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint<'a> {
    pub position: DVec3,
    pub normal: DVec3,
    /// The meridian-frame fallback tangent of the surface.
    pub tangent: DVec3,
    /// Parts the point lies on (they never shadow it).
    pub on: &'a [usize],
}

/// The geometric part of a transfer r' → r: kernel (without Θ), incidence cosine at r and
/// the frame rotation from the exit frame at r' to the incidence frame at r.
#[derive(Clone, Copy, Debug)]
pub struct Link {
    pub kernel: f64,
    pub cos_incidence: f64,
    pub rotation: Rotator,
}

/// The kernel k(r, r') without Θ and the incidence cosine at r, or None when either
/// point lies behind the other (k = 0). Enough where only intensities travel (E11·R = E11).
#[inline]
pub fn kernel(recv: &SurfacePoint, src: &SurfacePoint) -> Option<(f64, f64)> {
    let d = recv.position - src.position;
    let cos_src = src.normal.dot(d);
    let cos_recv = -recv.normal.dot(d);
    if cos_src <= 0.0 || cos_recv <= 0.0 {
        return None;
    }
    let r2 = d.length_squared();
    Some((
        cos_src * cos_recv * FRAC_1_PI / (r2 * r2),
        cos_recv / r2.sqrt(),
    ))
}

/// The link from `src` to `recv`, or None when either lies behind the other (k = 0).
#[inline]
pub fn link(recv: &SurfacePoint, src: &SurfacePoint) -> Option<Link> {
    let d = recv.position - src.position;
    let cos_src = src.normal.dot(d);
    let cos_recv = -recv.normal.dot(d);
    if cos_src <= 0.0 || cos_recv <= 0.0 {
        return None;
    }
    let r2 = d.length_squared();
    let len = r2.sqrt();
    Some(Link {
        kernel: cos_src * cos_recv * FRAC_1_PI / (r2 * r2),
        cos_incidence: cos_recv / len,
        // Exit frame at r' → incidence frame at r.
        rotation: meridian_rotation_with(
            src.normal,
            src.tangent,
            recv.normal,
            recv.tangent,
            d,
            r2,
            len,
        ),
    })
}

/// ρ_r(θi)·R(φ): what a surface of `material` makes of a unit Stokes vector arriving along
/// the link (the transfer without its kernel; the Monte Carlo weight update).
#[inline]
pub fn reflection_block(material: &Material, scalar: bool, link: &Link) -> Mueller {
    let m = material.reflection(link.cos_incidence, scalar);
    if scalar {
        m
    } else {
        link.rotation.right_multiply(&m)
    }
}

/// T(r ← r') = ρ_r(θi)·R(φ)·k (Θ not included).
#[inline]
pub fn surface_transfer(material: &Material, scalar: bool, link: &Link) -> Mueller {
    reflection_block(material, scalar, link) * link.kernel
}

/// The detector transfer R(φ)·k as a 4×4 block (Θ not included).
#[inline]
pub fn detector_transfer(scalar: bool, link: &Link) -> Mueller {
    let mut m = if scalar {
        crate::optics::stokes::e11()
    } else {
        link.rotation.matrix()
    };
    m *= link.kernel;
    m
}

/// The detector's local estimate R(φ)·S·k of a Stokes radiosity S leaving the source end.
#[inline]
pub fn detector_response(scalar: bool, link: &Link, s: &Stokes) -> Stokes {
    if scalar {
        Stokes::new(s[0] * link.kernel, 0.0, 0.0, 0.0)
    } else {
        link.rotation.apply(s) * link.kernel
    }
}
