//! Comparison of two detector results (`polarad compare`): a reference and a candidate,
//! each a polarad detectors.csv or a plain CSV `x,y,z,I,Q,U,V[,I_se,Q_se,U_se,V_se]
//! [,I_err,Q_err,U_err,V_err][,nx,ny,nz]`, matched by position.
//!
//! Per matched row and component c: the difference d = cand − ref and the z-score
//! z = d / σ with σ = sqrt(se_ref² + se_cand² + err_ref² + err_cand²) (`_se`: Monte Carlo
//! standard errors; `_err`: a deterministic error bound, absent columns count 0). Where
//! σ = 0 (two deterministic results) z uses the floor σ = [`SIGMA_FLOOR_REL`] × mean |I_ref|
//! instead, and the row is flagged: z then measures the difference against that tiny
//! tolerance. Per component: max |z|, the RMS difference in % of mean |I_ref|, the
//! fraction of rows with |z| ≤ 2, the mean absolute values, χ² = Σ z² and its p-value
//! P(χ²_n ≥ χ²) for n rows (the upper regularized incomplete gamma Q(n/2, χ²/2)).
//!
//! Frames: the candidate is brought into the reference's frame before anything is
//! compared. The reference's frame is the one its `frame` column declares (polarad's
//! detectors.csv of `--frame axis:X,Y,Z`), else meridian; the candidate's is
//! [`CompareOptions::frame`]. Sign flips (U, V) and identical frames are exact for any
//! light; a change between meridian and fixed-axis frames (or two axes) is a rotation by
//! an angle that depends on the light's direction (docs/model.md eq. 49), so it is made
//! only for rows that give that one direction (columns `dx,dy,dz`, exact when all the
//! light a row measures travels along it) and is refused otherwise.
//!
//! The parts: reading the tables (table.rs), the frames and the conversion of a row
//! (frames.rs), matching rows by position (matching.rs), the χ² tail (chi2.rs); here the
//! statistics, the messages and compare.csv.

#![allow(clippy::needless_range_loop)] // component loops index several arrays at once

mod chi2;
mod frames;
mod matching;
mod table;

pub use chi2::{chi2_sf, gamma_q, ln_gamma};
pub use frames::{convert_row, same_frames, Frame};
pub use matching::{match_rows, Matching};
pub use table::{read_table, read_table_str, Row, Table};

use crate::error::{Error, Result};
use crate::optics::frames::FrameConvention;

/// σ floor, relative to mean |I_ref|, where both errors are 0.
pub const SIGMA_FLOOR_REL: f64 = 1e-9;

pub const COMPONENTS: [&str; 4] = ["I", "Q", "U", "V"];

#[derive(Clone, Debug)]
pub struct CompareOptions {
    /// Largest distance between matched positions.
    pub pos_tol: f64,
    pub frame: Frame,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            pos_tol: 1e-5,
            frame: Frame::Meridian,
        }
    }
}

/// One matched pair (indices into the tables' rows).
#[derive(Clone, Debug, PartialEq)]
pub struct Pair {
    pub reference: usize,
    pub candidate: usize,
    /// The candidate's values in the reference's frame.
    pub cand: [f64; 4],
    /// Candidate (in the reference's frame) − reference.
    pub diff: [f64; 4],
    /// The σ used (the floor where the errors are all 0).
    pub sigma: [f64; 4],
    pub z: [f64; 4],
    /// σ was 0 and the floor was used.
    pub floored: [bool; 4],
}

#[derive(Clone, Debug, PartialEq)]
pub struct ComponentStats {
    pub name: &'static str,
    pub n: usize,
    pub mean_abs_ref: f64,
    pub mean_abs_cand: f64,
    pub max_abs_z: f64,
    /// Index into [`Comparison::pairs`] of the largest |z|.
    pub max_at: usize,
    /// 100 × sqrt(mean d²) / mean |I_ref|.
    pub rms_diff_pct: f64,
    /// Fraction of rows with |z| ≤ 2.
    pub within_2sigma: f64,
    pub chi2: f64,
    pub p_value: f64,
    /// Rows where σ was 0 and the floor was used.
    pub floored: usize,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    pub pairs: Vec<Pair>,
    /// Reference rows without a candidate within the tolerance (indices into rows).
    pub unmatched_reference: Vec<usize>,
    pub unmatched_candidate: Vec<usize>,
    pub components: Vec<ComponentStats>,
    /// Mean |I_ref| over the matched rows.
    pub mean_abs_i: f64,
    pub sigma_floor: f64,
    /// The reference's frame (what the candidate was brought into).
    pub reference_frame: FrameConvention,
    /// Matched rows whose candidate values were rotated into the reference's frame by
    /// their own direction (eq. 49); 0 when the frames agree up to sign flips.
    pub rotated: usize,
}

impl Comparison {
    /// Matched rows whose σ of some component is above the comparison's scale, the mean
    /// |I_ref|, as (index into [`Comparison::pairs`], component): at such errors no
    /// difference as large as the values themselves reaches |z| = 1, so these rows can
    /// show no agreement (a candidate's se of 1e300 made any values "agree"). In row order.
    pub fn uninformative(&self) -> Vec<(usize, usize)> {
        let scale = self.mean_abs_i;
        self.pairs
            .iter()
            .enumerate()
            .flat_map(|(i, p)| {
                (0..4)
                    .filter(move |&k| p.sigma[k] > scale)
                    .map(move |k| (i, k))
            })
            .collect()
    }

    /// The words for [`Comparison::uninformative`]'s rows, or None when there are none.
    pub fn uninformative_message(&self, r: &Table, c: &Table) -> Option<String> {
        let rows = self.uninformative();
        let &(i, k) = rows
            .iter()
            .max_by(|a, b| self.pairs[a.0].sigma[a.1].total_cmp(&self.pairs[b.0].sigma[b.1]))?;
        let p = &self.pairs[i];
        let mut distinct: Vec<usize> = rows.iter().map(|x| x.0).collect();
        distinct.dedup();
        Some(format!(
            "{} matched rows have a σ above the mean |I_ref| = {:.6e} (largest: σ of {} = {:.3e} at reference row {}, candidate row {}); at such errors no difference of the size of the values would show, so they cannot agree: check the se/err columns of {} and {}, or run more walks",
            distinct.len(),
            self.mean_abs_i,
            COMPONENTS[k],
            p.sigma[k],
            r.rows[p.reference].row,
            c.rows[p.candidate].row,
            r.source,
            c.source
        ))
    }

    pub fn max_abs_z(&self) -> f64 {
        self.components
            .iter()
            .map(|c| c.max_abs_z)
            .fold(0.0, f64::max)
    }
}

/// Matches rows by position (each reference row takes the nearest unused candidate row
/// within `pos_tol` whose normal, when both give one, agrees; [`match_rows`]) and forms
/// the statistics.
pub fn compare(r: &Table, c: &Table, opts: &CompareOptions) -> Result<Comparison> {
    if !(opts.pos_tol.is_finite() && opts.pos_tol >= 0.0) {
        return Err(Error::input(format!(
            "the position tolerance must be finite and >= 0, got {}",
            opts.pos_tol
        )));
    }
    if let Some(declared) = c.frame {
        if !same_frames(declared, opts.frame.convention()) {
            return Err(Error::input(format!(
                "{} declares frame {} (its `frame` column), but the candidate's frame was given as {}",
                c.source,
                declared.name(),
                opts.frame.name()
            )));
        }
    }
    let reference_frame = r.frame.unwrap_or(FrameConvention::Meridian);
    let Matching {
        pairs: matched,
        unmatched_reference,
        unmatched_candidate,
        ..
    } = match_rows(r, c, opts.pos_tol);
    if matched.is_empty() {
        return Err(Error::input(format!(
            "no row of {} matches a row of {} within {} in position",
            c.source, r.source, opts.pos_tol
        )));
    }
    let n = matched.len();
    let mean_abs_i = matched
        .iter()
        .map(|&(i, _)| r.rows[i].s[0].abs())
        .sum::<f64>()
        / n as f64;
    let sigma_floor = if mean_abs_i > 0.0 {
        SIGMA_FLOOR_REL * mean_abs_i
    } else {
        f64::MIN_POSITIVE
    };
    let rotated = if same_frames(opts.frame.convention(), reference_frame) {
        0
    } else {
        n
    };
    let pairs: Vec<Pair> = matched
        .iter()
        .map(|&(i, j)| {
            let (rr, cr) = (&r.rows[i], &c.rows[j]);
            let cs = convert_row(cr, Some(rr), opts.frame, reference_frame)?;
            let mut p = Pair {
                reference: i,
                candidate: j,
                cand: cs,
                diff: [0.0; 4],
                sigma: [0.0; 4],
                z: [0.0; 4],
                floored: [false; 4],
            };
            for k in 0..4 {
                let d = cs[k] - rr.s[k];
                let s2 =
                    rr.se[k].powi(2) + cr.se[k].powi(2) + rr.err[k].powi(2) + cr.err[k].powi(2);
                let mut sigma = s2.sqrt();
                if sigma == 0.0 {
                    sigma = sigma_floor;
                    p.floored[k] = true;
                }
                p.diff[k] = d;
                p.sigma[k] = sigma;
                p.z[k] = d / sigma;
            }
            Ok(p)
        })
        .collect::<Result<_>>()?;
    let components = (0..4)
        .map(|k| {
            let (mut max_abs_z, mut max_at) = (0.0f64, 0usize);
            let (mut chi2, mut d2, mut within, mut floored) = (0.0, 0.0, 0usize, 0usize);
            let (mut ar, mut ac) = (0.0, 0.0);
            for (m, p) in pairs.iter().enumerate() {
                let z = p.z[k];
                // NaN (a NaN input) counts as the largest possible |z|.
                let az = if z.is_nan() { f64::INFINITY } else { z.abs() };
                if az > max_abs_z {
                    max_abs_z = az;
                    max_at = m;
                }
                chi2 += z * z;
                d2 += p.diff[k] * p.diff[k];
                if az <= 2.0 {
                    within += 1;
                }
                if p.floored[k] {
                    floored += 1;
                }
                ar += r.rows[p.reference].s[k].abs();
                ac += p.cand[k].abs();
            }
            ComponentStats {
                name: COMPONENTS[k],
                n,
                mean_abs_ref: ar / n as f64,
                mean_abs_cand: ac / n as f64,
                max_abs_z,
                max_at,
                rms_diff_pct: 100.0 * (d2 / n as f64).sqrt() / mean_abs_i,
                within_2sigma: within as f64 / n as f64,
                chi2,
                p_value: chi2_sf(chi2, n as f64),
                floored,
            }
        })
        .collect();
    Ok(Comparison {
        pairs,
        unmatched_reference,
        unmatched_candidate,
        components,
        mean_abs_i,
        sigma_floor,
        reference_frame,
        rotated,
    })
}

/// compare.csv: one row per matched pair (status `matched`) and per unmatched row
/// (`reference_only`, `candidate_only`), with reference and candidate values (the
/// candidate in the reference's frame; an unmatched candidate row as far as it converts
/// alone, else as given), difference, σ and z per component.
pub fn compare_csv(r: &Table, c: &Table, cmp: &Comparison, frame: Frame) -> Result<Vec<u8>> {
    let mut header: Vec<String> = ["status", "ref_row", "cand_row", "name", "x", "y", "z"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for k in COMPONENTS {
        for what in ["ref", "cand", "diff", "sigma", "z"] {
            header.push(format!("{k}_{what}"));
        }
    }
    let num = crate::report::output::num;
    let mut rows: Vec<Vec<String>> = Vec::new();
    for p in &cmp.pairs {
        let (rr, cr) = (&r.rows[p.reference], &c.rows[p.candidate]);
        let cs = p.cand;
        let mut v = vec![
            "matched".to_string(),
            rr.row.to_string(),
            cr.row.to_string(),
            rr.label.clone(),
            num(rr.pos[0]),
            num(rr.pos[1]),
            num(rr.pos[2]),
        ];
        for k in 0..4 {
            v.extend([
                num(rr.s[k]),
                num(cs[k]),
                num(p.diff[k]),
                num(p.sigma[k]),
                num(p.z[k]),
            ]);
        }
        rows.push(v);
    }
    let lone = |status: &str, row: &Row, is_ref: bool, s: [f64; 4]| {
        let mut v = vec![
            status.to_string(),
            if is_ref {
                row.row.to_string()
            } else {
                String::new()
            },
            if is_ref {
                String::new()
            } else {
                row.row.to_string()
            },
            row.label.clone(),
            num(row.pos[0]),
            num(row.pos[1]),
            num(row.pos[2]),
        ];
        for x in s {
            if is_ref {
                v.extend([num(x), String::new()]);
            } else {
                v.extend([String::new(), num(x)]);
            }
            v.extend([String::new(), String::new(), String::new()]);
        }
        v
    };
    for &i in &cmp.unmatched_reference {
        rows.push(lone("reference_only", &r.rows[i], true, r.rows[i].s));
    }
    for &j in &cmp.unmatched_candidate {
        let row = &c.rows[j];
        let cs = convert_row(row, None, frame, cmp.reference_frame).unwrap_or(row.s);
        rows.push(lone("candidate_only", row, false, cs));
    }
    let h: Vec<&str> = header.iter().map(|s| s.as_str()).collect();
    crate::report::output::csv_bytes(&h, rows.into_iter())
}
