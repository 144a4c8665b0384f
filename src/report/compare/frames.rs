//! The candidate's Stokes frame and the conversion of a row into the reference's frame
//! (docs/model.md eq. 49).

use super::table::Row;
use crate::error::{Error, Result};
use crate::optics::frames::{rotation_between, FrameConvention, DEGENERATE_CROSS};
use glam::DVec3;

/// The candidate's Stokes frame (`--frame`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Frame {
    /// polarad's: each detector's incidence meridian frame (docs/model.md §1–2).
    Meridian,
    /// The same frames with U negated (the other handedness of the reference axis).
    FlipU,
    /// The same frames with V negated (the other circular sign convention).
    FlipV,
    /// The frames turned by 90° about the propagation direction (x = s ↦ y = d × s,
    /// y ↦ −s; the rotator R(90°) of docs/model.md eq. 9): Q and U negated.
    Turn90,
    /// Q negated: the frames' x and y axes exchanged (x = d × s, y = s, which negates Q
    /// and V) together with the opposite circular convention (which negates V back).
    FlipQ,
    /// Several of the above at once (`flip-u+flip-v`, `turn-90+flip-v`, …): which of
    /// Q, U, V are negated. [`Frame::from_signs`] gives the named variant where there is
    /// one.
    Signs([bool; 3]),
    /// Q and U against the plane through a fixed axis (as given) and the propagation
    /// direction (docs/model.md eq. 10): what `polarad mc|solve --frame axis:X,Y,Z`
    /// computes. Comparable without conversion with a reference in the same axis frame;
    /// against a meridian reference only row by row, for rows with one direction of
    /// light (`dx,dy,dz`, eq. 49).
    Axis(DVec3),
}

impl Frame {
    /// `meridian`, `flip-u`, `flip-v`, `turn-90`, `flip-q`, several of these joined by
    /// `+` (`flip-u+flip-v`), or `axis:X,Y,Z`.
    pub fn parse(s: &str) -> Result<Frame> {
        if s.contains('+') {
            let mut signs = [false; 3];
            for term in s.split('+') {
                let t = Frame::parse(term)
                    .map_err(|e| Error::input(format!("--frame {s}: the term '{term}': {e}")))?;
                let Some(x) = t.signs() else {
                    return Err(Error::input(format!(
                        "--frame {s}: an axis frame cannot be joined with sign changes"
                    )));
                };
                for k in 0..3 {
                    signs[k] ^= x[k];
                }
            }
            return Ok(Frame::from_signs(signs));
        }
        match s {
            "meridian" => Ok(Frame::Meridian),
            "flip-u" => Ok(Frame::FlipU),
            "flip-v" => Ok(Frame::FlipV),
            "turn-90" => Ok(Frame::Turn90),
            "flip-q" => Ok(Frame::FlipQ),
            a if a.starts_with("axis:") => match FrameConvention::parse(a) {
                Ok(FrameConvention::Axis(v)) => Ok(Frame::Axis(v)),
                Ok(FrameConvention::Meridian) => Ok(Frame::Meridian),
                Err(e) => Err(Error::input(format!("--frame {a}: {e}"))),
            },
            other => Err(Error::input(format!(
                "--frame must be meridian, flip-u, flip-v, turn-90, flip-q (or several joined by +, e.g. flip-u+flip-v) or axis:X,Y,Z, got '{other}'"
            ))),
        }
    }

    /// The frame of a table that declares `f` (its `frame` column).
    pub fn from_convention(f: FrameConvention) -> Frame {
        match f {
            FrameConvention::Meridian => Frame::Meridian,
            FrameConvention::Axis(a) => Frame::Axis(a),
        }
    }

    /// The underlying convention: meridian for the sign flips.
    pub fn convention(self) -> FrameConvention {
        match self {
            Frame::Axis(a) => FrameConvention::Axis(a),
            _ => FrameConvention::Meridian,
        }
    }

    /// `meridian`, `flip-u`, `flip-v`, `turn-90`, `flip-q`, `flip-u+flip-v`, … or
    /// `axis:X,Y,Z`: what [`Frame::parse`] reads back.
    pub fn name(self) -> String {
        match self {
            Frame::Meridian => "meridian".into(),
            Frame::FlipU => "flip-u".into(),
            Frame::FlipV => "flip-v".into(),
            Frame::Turn90 => "turn-90".into(),
            Frame::FlipQ => "flip-q".into(),
            Frame::Signs(s) => {
                let linear = Frame::from_signs([s[0], s[1], false]);
                match (linear, s[2]) {
                    (Frame::Meridian, true) => "flip-v".into(),
                    (l, true) => format!("{}+flip-v", l.name()),
                    (l, false) => l.name(),
                }
            }
            Frame::Axis(a) => FrameConvention::Axis(a).name(),
        }
    }

    /// Which of Q, U, V this frame negates against [`Frame::convention`] (None for an
    /// axis frame, whose difference from meridian frames is a rotation).
    pub fn signs(self) -> Option<[bool; 3]> {
        match self {
            Frame::Meridian => Some([false; 3]),
            Frame::FlipU => Some([false, true, false]),
            Frame::FlipV => Some([false, false, true]),
            Frame::Turn90 => Some([true, true, false]),
            Frame::FlipQ => Some([true, false, false]),
            Frame::Signs(s) => Some(s),
            Frame::Axis(_) => None,
        }
    }

    /// The meridian-based frame that negates the components `signs` (Q, U, V): the named
    /// variant where there is one.
    pub fn from_signs(signs: [bool; 3]) -> Frame {
        match signs {
            [false, false, false] => Frame::Meridian,
            [false, true, false] => Frame::FlipU,
            [false, false, true] => Frame::FlipV,
            [true, true, false] => Frame::Turn90,
            [true, false, false] => Frame::FlipQ,
            s => Frame::Signs(s),
        }
    }

    /// Undoes the sign flips: the candidate's Stokes vector in [`Frame::convention`].
    pub fn apply(self, s: [f64; 4]) -> [f64; 4] {
        match self.signs() {
            None => s,
            Some(n) => {
                let f = |x: f64, neg: bool| if neg { -x } else { x };
                [s[0], f(s[1], n[0]), f(s[2], n[1]), f(s[3], n[2])]
            }
        }
    }
}

/// Whether two conventions are the same frames (axes compared as unit vectors, to 1e-12:
/// `axis:0,0,1` and `axis:0,0,2` are one frame; an axis and its negative give the same s
/// up to sign, which R(π) = I makes irrelevant, eq. 9).
pub fn same_frames(a: FrameConvention, b: FrameConvention) -> bool {
    match (a.unit_axis(), b.unit_axis()) {
        (None, None) => true,
        (Some(x), Some(y)) => x.cross(y).length() < 1e-12,
        _ => false,
    }
}

/// The x-axis of `f`'s frame for the unit direction `d` at a detector of normal `n`
/// (eq. 3 or eq. 10), or None where it would be the tangent fallback (eqs. 4, 47),
/// which a table does not give.
fn frame_s(f: FrameConvention, d: DVec3, n: Option<DVec3>) -> Option<DVec3> {
    let pole = match f.unit_axis() {
        Some(a) => a,
        None => n?,
    };
    let s = pole.cross(d);
    (s.length() >= DEGENERATE_CROSS).then(|| s.normalize())
}

/// The candidate row's Stokes vector in the reference's frame `to` (eq. 49), or an error
/// saying why it cannot be converted. `reference` supplies a direction or normal the
/// candidate row lacks.
pub fn convert_row(
    cand: &Row,
    reference: Option<&Row>,
    from: Frame,
    to: FrameConvention,
) -> Result<[f64; 4]> {
    let s = from.apply(cand.s);
    let from = from.convention();
    if same_frames(from, to) {
        return Ok(s);
    }
    let unit = |v: [f64; 3]| {
        let v = DVec3::from(v);
        (v.is_finite() && v != DVec3::ZERO).then(|| (v / v.abs().max_element()).normalize())
    };
    let Some(dir) = cand.direction.or(reference.and_then(|r| r.direction)) else {
        return Err(Error::input(format!(
            "the candidate is in frame {} and the reference in frame {}: Q and U measured against a fixed axis cannot be converted after the fact into meridian ones (or another axis): a detector's Stokes irradiance is a sum over incoming directions, each with its own rotation angle between the two frames, and only the sum is stored. Either give each row the one direction its light travels in, where there is one (columns dx,dy,dz, with the detector normal nx,ny,nz; docs/model.md eq. 49), or compute the reference in the candidate's convention: `polarad mc|solve SCENE --frame {}`",
            from.name(),
            to.name(),
            from.name()
        )));
    };
    let row = cand.row;
    let d = unit(dir).ok_or_else(|| {
        Error::input(format!(
            "candidate data row {row}: the direction dx,dy,dz must be finite and not zero"
        ))
    })?;
    let n = match cand.normal.or(reference.and_then(|r| r.normal)) {
        Some(n) => Some(unit(n).ok_or_else(|| {
            Error::input(format!(
                "candidate data row {row}: the normal nx,ny,nz must be finite and not zero"
            ))
        })?),
        None => None,
    };
    let axis_of = |f: FrameConvention| -> Result<DVec3> {
        frame_s(f, d, n).ok_or_else(|| {
            Error::input(match (f, n) {
                (FrameConvention::Meridian, None) => format!(
                    "candidate data row {row}: converting to or from meridian frames needs the detector normal (columns nx,ny,nz in either table)"
                ),
                _ => format!(
                    "candidate data row {row}: the light travels along the {} there, where the frame is the tangent fallback (docs/model.md eqs. 4, 47), which a table does not give: not convertible",
                    if f == FrameConvention::Meridian { "detector normal".to_string() } else { f.name() }
                ),
            })
        })
    };
    let r = rotation_between(axis_of(from)?, axis_of(to)?, d);
    Ok([
        s[0],
        r.cos2 * s[1] + r.sin2 * s[2],
        -r.sin2 * s[1] + r.cos2 * s[2],
        s[3],
    ])
}
