//! A hierarchical solve refined to an asked accuracy (`polarad solve --target-err R`,
//! docs/model.md §18, eq. 74): levels at 4ε₀, ε₀, ε₀/4, ε₀/16, …, each continuing from
//! the last one's hierarchy, until every detector's error columns (eq. 68, from the last
//! two levels) are at most R times its I, or a limit ends the walk: the time, the
//! memory, the smallest tolerance [`MIN_EPS`], or the largest depth.

use super::solve::{
    gather_depth, level_errors, solve_scheduled, HierOptions, HierSolution, Level, MAX_DEPTH,
    MAX_GATHER_DEPTH,
};
use crate::error::{Error, Result};
use crate::optics::stokes::Stokes;
use crate::progress::Progress;
use crate::radiosity::Options;
use crate::scene::Scene;
use std::time::Instant;

/// What a `--target-err` solve asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct ErrorTarget {
    /// R: every detector's I_err, Q_err, U_err and V_err at most R × its I.
    pub relative: f64,
    /// No further level is started once the time so far plus the next level's predicted
    /// time would pass this many seconds (None: no limit).
    pub max_seconds: Option<f64>,
}

impl ErrorTarget {
    /// A target of `relative` with no time limit.
    pub fn new(relative: f64) -> Result<ErrorTarget> {
        ErrorTarget {
            relative,
            max_seconds: None,
        }
        .checked()
    }

    /// The same target with a time limit.
    pub fn with_max_seconds(self, seconds: Option<f64>) -> Result<ErrorTarget> {
        ErrorTarget {
            max_seconds: seconds,
            ..self
        }
        .checked()
    }

    fn checked(self) -> Result<ErrorTarget> {
        if !(self.relative.is_finite() && self.relative > 0.0 && self.relative < 1.0) {
            return Err(Error::input(format!(
                "target_err must lie in (0, 1) (a relative error), got {}",
                self.relative
            )));
        }
        if let Some(s) = self.max_seconds {
            if !(s.is_finite() && s > 0.0) {
                return Err(Error::input(format!(
                    "max_seconds must be a positive number of seconds, got {s}"
                )));
            }
        }
        Ok(self)
    }
}

/// The smallest ε a `--target-err` solve refines to: at 1e-9 a link carries at most a
/// billionth of the emitted flux, below what the link rules integrate to.
pub const MIN_EPS: f64 = 1e-9;

/// How much deeper the next level may split when links of the last one were capped by
/// its depth. A link along a contact line (two walls meeting) keeps failing the oracle
/// while ε falls by 4 per level and its elements' areas by 4 per depth: one depth per
/// level kept 616 of 2.2·10⁶ links capped on the paper room at depth 9; two outrun it.
pub const DEPTH_STEP: u32 = 2;

/// Why a `--target-err` solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetStop {
    /// Every detector's error columns are at most the target.
    Reached,
    /// The next level would have ended past the time limit.
    MaxSeconds,
    /// The next level's links would not fit in the memory limit.
    Memory,
    /// ε reached [`MIN_EPS`].
    MinEps,
    /// Links still ask for finer elements at [`MAX_DEPTH`]: the error columns then miss
    /// their error ([`super::HierStats::depth_warning`]).
    MaxDepth,
}

impl TargetStop {
    /// What the stop means, for a person.
    pub fn describe(self) -> &'static str {
        match self {
            TargetStop::Reached => "every detector reached the target",
            TargetStop::MaxSeconds => "the next level would have passed the time limit",
            TargetStop::Memory => "the next level's links would not fit in the memory limit",
            TargetStop::MinEps => "eps reached its smallest value",
            TargetStop::MaxDepth => {
                "links ask for elements finer than the largest depth, so the error columns may read low"
            }
        }
    }
}

/// One level of a `--target-err` solve, as summary.json records it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LevelRecord {
    pub eps: f64,
    pub max_depth: u32,
    /// The deepest shadow edges of its detector gather (docs/model.md eq. 69).
    pub gather_depth: u32,
    pub leaves: usize,
    pub links: usize,
    /// The largest error column relative to its detector's I against the level before
    /// (None for the first level).
    pub worst_relative_err: Option<f64>,
    /// Wall-clock seconds since the solve began, when the level ended.
    pub seconds: f64,
}

/// The detector and component whose error column is largest relative to the detector's I.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Worst {
    pub detector: usize,
    /// 0..4: I, Q, U, V.
    pub component: usize,
    /// err / I (infinite where I = 0 and err > 0).
    pub relative: f64,
}

/// A `--target-err` solve's answer: the finest level's solution, its error columns, the
/// level before it, and how the walk went.
pub struct TargetSolution {
    pub fine: HierSolution,
    pub err: Vec<Stokes>,
    pub coarse: HierSolution,
    pub target: ErrorTarget,
    pub stop: TargetStop,
    pub worst: Worst,
    pub levels: Vec<LevelRecord>,
    /// The memory refusal that ended the walk ([`TargetStop::Memory`]).
    pub memory_note: Option<String>,
}

impl TargetSolution {
    /// Whether every detector reached the target.
    pub fn reached(&self) -> bool {
        self.stop == TargetStop::Reached
    }
}

/// The largest of `err[d][c] / detectors[d].I` (eq. 74).
pub fn worst_relative(detectors: &[Stokes], err: &[Stokes]) -> Worst {
    let mut worst = Worst {
        detector: 0,
        component: 0,
        relative: 0.0,
    };
    for (d, (s, e)) in detectors.iter().zip(err).enumerate() {
        for c in 0..4 {
            let r = if e[c] == 0.0 {
                0.0
            } else if s[0] > 0.0 {
                e[c] / s[0]
            } else {
                f64::INFINITY
            };
            if r > worst.relative {
                worst = Worst {
                    detector: d,
                    component: c,
                    relative: r,
                };
            }
        }
    }
    worst
}

/// The hierarchical solve refined until `target` is reached or a limit ends it (module
/// documentation). `h.eps` is ε₀, the first level pair's finer tolerance (the default
/// solve's), and `h.max_depth` the first levels' depth; a level whose links are capped by
/// the depth ([`super::HierStats::capped_links`]) raises the next level's by one, up to
/// [`MAX_DEPTH`].
pub fn solve_to_target(
    scene: &Scene,
    opts: &Options,
    h: &HierOptions,
    target: ErrorTarget,
    progress: &dyn Progress,
) -> Result<TargetSolution> {
    let target = target.checked()?;
    if scene.detectors.is_empty() {
        return Err(Error::input(
            "target_err needs detectors: the target is on their error columns, and this scene has none",
        ));
    }
    let t0 = Instant::now();
    let mut levels: Vec<LevelRecord> = Vec::new();
    let mut stop = None;
    let mut gather_now = gather_depth(opts);
    let mut schedule = |solved: &[HierSolution]| -> Option<Level> {
        let now = t0.elapsed().as_secs_f64();
        let Some(last) = solved.last() else {
            return Some(Level {
                eps: (4.0 * h.eps).min(0.5),
                max_depth: h.max_depth,
                gather_depth: gather_depth(opts),
            });
        };
        let worst = (solved.len() == 2).then(|| {
            worst_relative(
                &last.detectors,
                &level_errors(last, &solved[0], opts.polarization),
            )
            .relative
        });
        levels.push(LevelRecord {
            eps: last.eps,
            max_depth: last.max_depth,
            gather_depth: gather_now,
            leaves: last.stats.leaves,
            links: last.stats.links,
            worst_relative_err: worst,
            seconds: now,
        });
        let capped = last.stats.capped_links > 0;
        let next = match worst {
            None => Level {
                eps: h.eps,
                max_depth: h.max_depth,
                gather_depth: gather_depth(opts),
            },
            Some(w) => {
                if w <= target.relative && !capped {
                    stop = Some(TargetStop::Reached);
                    return None;
                }
                if capped && last.max_depth >= MAX_DEPTH {
                    stop = Some(TargetStop::MaxDepth);
                    return None;
                }
                let eps = last.eps / 4.0;
                if eps < MIN_EPS {
                    stop = Some(TargetStop::MinEps);
                    return None;
                }
                Level {
                    eps,
                    max_depth: last.max_depth + DEPTH_STEP * u32::from(capped),
                    // The gather's tolerance falls with ε, by 4 per level, and a penumbra
                    // halves per shadow-edge depth (eq. 69): two depths per level.
                    gather_depth: (gather_now + 2).min(MAX_GATHER_DEPTH),
                }
            }
        };
        // The first two levels are the error columns' least: the limit applies after.
        if let (Some(limit), Some(_)) = (target.max_seconds, worst) {
            if now + predicted_seconds(&levels) > limit {
                stop = Some(TargetStop::MaxSeconds);
                return None;
            }
        }
        gather_now = next.gather_depth;
        Some(next)
    };
    let scheduled = solve_scheduled(scene, opts, h, &mut schedule, progress)?;
    let mut stop = stop.unwrap_or(TargetStop::Memory);
    let memory_note = scheduled.memory_stop.map(|e| e.to_string());
    if memory_note.is_some() {
        stop = TargetStop::Memory;
    }
    let mut solutions = scheduled.solutions;
    let fine = solutions.pop().expect("at least two levels");
    let coarse = solutions.pop().expect("at least two levels");
    let err = level_errors(&fine, &coarse, opts.polarization);
    let worst = worst_relative(&fine.detectors, &err);
    Ok(TargetSolution {
        fine,
        err,
        coarse,
        target,
        stop,
        worst,
        levels,
        memory_note,
    })
}

/// The next level's predicted wall time: the last level's, times the growth from the
/// level before it (at least 1, at most 8: a level at ε/4 refines more links than the one
/// at ε, and reads the ones kept).
fn predicted_seconds(levels: &[LevelRecord]) -> f64 {
    let took = |k: usize| levels[k].seconds - if k == 0 { 0.0 } else { levels[k - 1].seconds };
    match levels.len() {
        0 => 0.0,
        1 => took(0),
        n => {
            let (a, b) = (took(n - 2), took(n - 1));
            b * if a > 0.0 {
                (b / a).clamp(1.0, 8.0)
            } else {
                1.0
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq. 74: the worst ratio is over every component, relative to I; a zero error is
    /// never worst, an error at a dark detector is infinitely so.
    #[test]
    fn the_worst_detector_is_the_largest_ratio_to_its_intensity() {
        let det = [
            Stokes::new(2.0, 0.1, 0.0, 0.0),
            Stokes::new(0.5, 0.0, 0.0, 0.0),
        ];
        let err = [
            Stokes::new(2e-3, 4e-3, 0.0, 0.0),
            Stokes::new(1e-4, 0.0, 0.0, 1e-3),
        ];
        let w = worst_relative(&det, &err);
        assert_eq!((w.detector, w.component), (0, 1));
        assert!((w.relative - 2e-3).abs() < 1e-15);
        let dark = [Stokes::zeros(), Stokes::new(1.0, 0.0, 0.0, 0.0)];
        let none = [Stokes::zeros(), Stokes::new(1e-3, 0.0, 0.0, 0.0)];
        assert_eq!(worst_relative(&dark, &none).detector, 1);
        let some = [Stokes::new(1e-9, 0.0, 0.0, 0.0), Stokes::zeros()];
        assert!(worst_relative(&dark, &some).relative.is_infinite());
    }

    #[test]
    fn targets_outside_zero_one_are_refused_naming_the_parameter() {
        for bad in [0.0, -1e-3, 1.0, f64::NAN, f64::INFINITY] {
            let e = ErrorTarget::new(bad).unwrap_err().to_string();
            assert!(e.contains("target_err"), "{e}");
        }
        let e = ErrorTarget::new(1e-3)
            .unwrap()
            .with_max_seconds(Some(0.0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_seconds"), "{e}");
    }

    #[test]
    fn the_next_level_is_predicted_from_the_growth_of_the_last_two() {
        let rec = |seconds: f64| LevelRecord {
            eps: 1e-4,
            max_depth: 7,
            gather_depth: 9,
            leaves: 0,
            links: 0,
            worst_relative_err: None,
            seconds,
        };
        // Levels took 1, 2 and 6 s: the next is predicted at 6 × 3 = 18 s.
        let levels = [rec(1.0), rec(3.0), rec(9.0)];
        assert!((predicted_seconds(&levels) - 18.0).abs() < 1e-12);
        // A level faster than the one before predicts no speed-up.
        let levels = [rec(4.0), rec(5.0)];
        assert!((predicted_seconds(&levels) - 1.0).abs() < 1e-12);
    }
}
