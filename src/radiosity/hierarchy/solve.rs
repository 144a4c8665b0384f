//! The hierarchical solve: refine → solve → refine again with the solved radiosities,
//! until no link needs refining (at most [`HierOptions::max_cycles`] cycles); then the
//! detector gather from the leaves and the scene patches' radiosities.
//!
//! **Error columns.** [`solve_with_error`] solves at 4ε, then refines that solve's
//! hierarchy further to ε (one refinement, two levels: the links that pass at ε keep their
//! blocks, so the root pairs are linked once; office at ε = 1e-3, 80.5 s → 57.5 s), and
//! reports [`ERR_FACTOR`] · |E(ε) − E(4ε)| per detector (the intensity's difference, and
//! the length of the polarized part of the difference for Q, U and V: [`error_columns`],
//! docs/model.md eq. 68) as the error of E(ε) against the solve with every link at the
//! finest level (the same leaves, the dense system of the finest mesh). It does not
//! include the finest mesh's own discretization error (bounded by `max_depth`).

use super::clusters::{self, ClusterLink, ClusterTree, Clustering, Node};
use super::elements::Hierarchy;
use super::links::{self, Context, Link};
use super::operator::HierarchicalOperator;
use crate::error::{Error, Result};
use crate::geom::bvh::Occluders;
use crate::geom::region::Region;
use crate::optics::stokes::{Mueller, Stokes};
use crate::optics::Polarization;
use crate::progress::{check_cancelled, Progress};
use crate::radiosity::assembly::{
    point_from_point_source, point_from_source_among, point_from_source_with_penumbra, Accuracy,
    Receiver, Source,
};
use crate::radiosity::solvers::{self, SolveReport};
use crate::radiosity::{detector_direct, luminaire_clear, memory_limit, receiver_source, Options};
use crate::scene::Scene;
use crate::transport::{Response, SurfacePoint};
use glam::DVec3;
use rayon::prelude::*;
use std::time::Instant;

/// The knobs of the hierarchical method.
#[derive(Clone, Copy, Debug)]
pub struct HierOptions {
    /// ε: the refinement tolerance, relative to the scene's emitted flux.
    pub eps: f64,
    /// Largest element depth (a part splits into at most 4^max_depth leaves).
    pub max_depth: u32,
    /// Depth to which every part is split before refinement (4^min_depth leaves per part
    /// at least): the leaves are what the detectors gather from, and an oracle on the
    /// links alone leaves them too coarse for the gather.
    pub min_depth: u32,
    /// Largest number of refine → solve cycles.
    pub max_cycles: usize,
    /// The integration rules of the link blocks (cheaper than the dense assembly's: a
    /// link's error is bounded by the oracle, not by the rule). The luminaire source
    /// terms and the detector gather keep [`Options::accuracy`].
    pub link_accuracy: Accuracy,
    /// The detector gather's tolerance, in units of ε · Φ / A (A the scene's area): a
    /// detector gathers from a whole element, its radiosity taken as the element's mean,
    /// while the element's radiosity spread times its estimated kernel is below it
    /// (docs/model.md eq. 53). 0 gathers from every leaf.
    pub gather_factor: f64,
    /// Whether parts are grouped into clusters ([`super::clusters`]).
    pub clusters: ClusterMode,
    /// [`links::FAINT`]: links estimated below this fraction of their threshold are
    /// integrated by one Gauss rule per end; 0 integrates every link by the link rules.
    pub faint: f64,
    /// Whether links hand their receivers slopes (docs/model.md eq. 66) where the two
    /// parts see each other whole; false gives the mean-only links of eq. 46.
    pub receiver_slopes: bool,
    /// c of docs/model.md eq. 64: a link may change a detector's irradiance by at most
    /// c · ε · Φ / A (A the scene's area), besides carrying at most ε · Φ
    /// ([`links::detector_factor`]); 0 turns the detector test off.
    pub importance: f64,
}

/// When a hierarchical solve clusters its parts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClusterMode {
    /// Above [`CLUSTER_AUTO_PARTS`] parts.
    Auto,
    On,
    Off,
}

/// [`ClusterMode::Auto`] clusters scenes of more parts than this.
pub const CLUSTER_AUTO_PARTS: usize = 512;

impl ClusterMode {
    /// Whether a scene of `parts` parts is clustered.
    pub fn applies(self, parts: usize) -> bool {
        match self {
            ClusterMode::Auto => parts > CLUSTER_AUTO_PARTS,
            ClusterMode::On => parts > 1,
            ClusterMode::Off => false,
        }
    }
}

impl HierOptions {
    /// The default link rules: source-side splitting to depth 6, receiver-side to depth 1
    /// with order 4 there; where visibility is in doubt, Θ is tested at each Gauss point
    /// only ([`LINK_SHADOW_DEPTH`], no probe); a link integrated with visibility gets at
    /// most [`links::SHADOWED_CELLS_PER_BLOCK`] source cells.
    pub fn default_link_accuracy() -> Accuracy {
        Accuracy {
            max_inner_depth: 6,
            max_outer_depth: 1,
            outer_leaf_order: 4,
            max_shadow_depth: LINK_SHADOW_DEPTH,
            min_shadow_depth: 0,
            shadow_probe: 0,
            closed_form_near_field: true,
            ..Accuracy::default()
        }
    }
}

/// Shadow-edge depth of a partially visible link's integral: 0, no shadow-edge cells and
/// no probe ([`Accuracy::shadow_probe`]); Θ is tested at the Gauss points of the cells the
/// kernel asks for. A link the oracle accepts while partly visible carries at most ε·Φ
/// (its whole transfer counts as its error), so its shadow need not be resolved: the
/// penumbrae are refined by splitting elements. Furniture room (ε = 1e-4): depth 6 with
/// 4 096 cells per link took 28.6 s of linking, depth 2 with 1 024 cells
/// ([`links::SHADOWED_CELLS_PER_BLOCK`]) and a 5 × 5 probe 4.1 s (back to back); depth 0
/// without the probe cut the partly visible links' CPU time from 8.5 to 1.5 s at
/// `--importance 0.5` (back to back; whole solve 18.4 → 14.3 s), the detectors moving
/// by less than 0.01% on average (0.02% at most); office 0.056% at most, boulder room
/// 0.012%.
pub const LINK_SHADOW_DEPTH: u32 = 0;

/// Shadow-edge depth of the elements' luminaire source terms (the dense rules go to 9):
/// the luminaire refinement splits elements across shadow edges anyway. Furniture room:
/// 11.0 s → 1.0 s for the luminaire refinement, the detector sets' mean differences to
/// Monte Carlo moved by less than 0.005%.
pub const SOURCE_SHADOW_DEPTH: u32 = 6;

/// [`Accuracy::luminaire_shadow_depth`] of the elements' source terms (the dense rules:
/// 4): the probe of [`Accuracy::shadow_probe`] still splits a luminaire where any of its
/// 25 probe points is hidden.
pub const SOURCE_LUMINAIRE_DEPTH: u32 = 2;

/// Shadow-edge depth the detector gather's element integrals start from (the dense rules
/// go to 9); the gather goes deeper where an element's penumbra matters (docs/model.md
/// eq. 69). Furniture room, all at this depth: gather 28.5 s → 1.8 s, the detector sets'
/// mean differences to Monte Carlo moved by less than 0.01%.
pub const GATHER_SHADOW_DEPTH: u32 = 4;

/// The default c of docs/model.md eq. 64. Measured against Monte Carlo (10⁶ walks, 4·10⁶
/// on the office; back to back, quiet machine; I, mean / largest deviation;
/// docs/hierarchical-log.md, "Refining for the detectors"), with the 4ε → ε levels of [`solve_with_error`]:
/// 80-triangle boulder room unclustered at ε = 1e-3, floor line −0.15% / 1.05% with c = 4
/// (+0.11% / 1.46% with 8, −0.20% / 0.73% with 2; +1.88% / 8.19% before eq. 64);
/// furniture room at ε = 1e-4, work plane −0.09% / 0.59% in 9.7 s with 4 (−0.14% / 0.86%
/// in 8.0 s with 8, −0.07% / 0.50% in 12.1 s with 2); office at ε = 1e-3, floor line
/// +3.5% in 57.5 s with 4 (+4.0% with 8, +2.3% with 2, the same time); the unoccluded paper
/// room gains least (floor centre at ε = 1e-5: −0.048% in 2.0 s with 0, −0.032% in
/// 5.3 s with 4).
pub const DEFAULT_IMPORTANCE: f64 = 4.0;

impl Default for HierOptions {
    fn default() -> Self {
        HierOptions {
            eps: 1e-4,
            max_depth: 7,
            min_depth: 3,
            max_cycles: 4,
            link_accuracy: HierOptions::default_link_accuracy(),
            gather_factor: 1.0,
            clusters: ClusterMode::Auto,
            importance: DEFAULT_IMPORTANCE,
            faint: links::FAINT,
            receiver_slopes: true,
        }
    }
}

/// Counts and timings of a hierarchical solve.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HierStats {
    pub elements: usize,
    pub leaves: usize,
    pub links: usize,
    /// Links carrying a full 4×4 block (the others carry its first column or the
    /// intensity only).
    pub full_links: usize,
    /// Links carrying the first column of their block (polarizing receiver, unpolarized
    /// source: docs/model.md eq. 65).
    pub column_links: usize,
    pub cycles: usize,
    pub memory_bytes: u64,
    /// Clusters and links with a cluster at an end (0 for an unclustered solve).
    pub clusters: usize,
    pub cluster_links: usize,
    pub link_seconds: f64,
    pub solve_seconds: f64,
    /// Iterations of all the solves so far.
    pub iterations: usize,
    /// Links the oracle would refine at the level's threshold but whose elements are both
    /// at [`HierOptions::max_depth`] ([`links::capped_by_depth`]): their error is not in
    /// the error columns.
    pub capped_links: usize,
}

impl HierStats {
    /// The warning to give when some links were kept coarser than the oracle asks
    /// because both their elements reached the largest depth (None otherwise).
    pub fn depth_warning(&self, max_depth: u32) -> Option<String> {
        (self.capped_links > 0).then(|| {
            format!(
                "warning: {} of {} links would be refined further, but both their elements \
                 are at the largest depth ({max_depth}); their error is not in the error \
                 columns (I_err..V_err), which may then read less than the true error. \
                 Raise the largest depth (max_depth) or the tolerance eps; summary.json \"hierarchical\".\"capped_links\" has the count",
                self.capped_links, self.links
            )
        })
    }
}

pub struct HierSolution {
    pub operator: HierarchicalOperator,
    /// Stokes radiosity of each leaf (`operator.leaves[k]`), in its part's exit frames.
    pub leaf_radiosity: Vec<Stokes>,
    /// Per scene patch: the area-weighted mean of the leaves over it.
    pub patch_radiosity: Vec<Stokes>,
    pub detectors: Vec<Stokes>,
    /// The right-hand side b of the last cycle's system (4 per leaf: the leaves' source
    /// terms B_e + B_lum), for `polarad export --method hierarchical`.
    pub rhs: Vec<f64>,
    pub report: SolveReport,
    pub stats: HierStats,
    pub gather_seconds: f64,
    /// Per detector, the bound of eqs. 53 and 69 on what gathering from whole elements
    /// (instead of their leaves) changed in each Stokes component, and what the
    /// penumbra cells of the elements' visibility integrals may be off by; 0 for a leaf
    /// gather of parts in full view.
    pub gather_bound: Vec<f64>,
    /// Element–detector transfers evaluated by the gather, over all detectors.
    pub gather_transfers: u64,
    /// [`HierOptions::gather_factor`] of this solve.
    pub gather_factor: f64,
    /// [`HierOptions::importance`] of this solve (c of eq. 64).
    pub importance: f64,
    /// The refinement tolerance ε this solution was refined to.
    pub eps: f64,
    /// The largest element depth of this solution's hierarchy.
    pub max_depth: u32,
}

fn check_eps(eps: f64) -> Result<()> {
    if !(eps.is_finite() && eps > 0.0 && eps < 1.0) {
        return Err(Error::input(format!("--eps must lie in (0, 1), got {eps}")));
    }
    Ok(())
}

/// Most planar parts an unclustered hierarchical solve takes: the first links
/// join every facing pair of parts (each refined by the oracle, with visibility rays),
/// so the work grows as parts²: the 48-part furnished room starts from 2 304 pairs,
/// 2 048 parts would start from 4·10⁶. A 20k-triangle mesh (4·10⁸ pairs) is refused.
pub const MAX_PARTS: usize = 2048;

/// Largest [`HierOptions::max_depth`]: 4^12 ≈ 1.7·10⁷ leaves per part.
pub const MAX_DEPTH: u32 = 12;

/// Refuses depths outside 0 ≤ min_depth ≤ max_depth ≤ [`MAX_DEPTH`], and a min_depth
/// whose up-front elements (4^min_depth leaves per part, 4/3 of that with their
/// ancestors, each with its leaf state) would not fit in the memory limit.
fn check_depths(scene: &Scene, opts: &Options, h: &HierOptions) -> Result<()> {
    if h.max_depth > MAX_DEPTH || h.min_depth > h.max_depth {
        return Err(Error::input(format!(
            "element depths must satisfy 0 <= min depth <= max depth <= {MAX_DEPTH}, got min {} and max {}",
            h.min_depth, h.max_depth
        )));
    }
    let parts = scene.parts.len() as u64;
    let leaves = 4u64
        .checked_pow(h.min_depth)
        .and_then(|n| n.checked_mul(parts))
        .unwrap_or(u64::MAX);
    // Per element (a leaf and, for 4 leaves, 4/3 of one with its ancestors): the
    // Element itself, and its Stokes radiosity, source term and gathered value (4 f64
    // each), with the two first moments of eq. 59 (3 Stokes each) — what
    // `HierarchicalOperator::bytes_for` counts per element, and a little more.
    let per_element = std::mem::size_of::<super::elements::Element>() as u64
        + 3 * std::mem::size_of::<Stokes>() as u64
        + 2 * std::mem::size_of::<super::elements::Moment>() as u64;
    let need = leaves
        .saturating_mul(4)
        .div_ceil(3)
        .saturating_mul(per_element);
    let limit = memory_limit(opts);
    if need > limit {
        // Known from the arguments alone, before anything is allocated: a bad value of
        // --min-depth (exit 2), not a run that outgrew the memory.
        return Err(Error::input(format!(
            "--min-depth {} splits the {parts} parts into {leaves} leaves up front, which needs {:.2} GiB, more than the {:.2} GiB allowed; lower --min-depth",
            h.min_depth,
            need as f64 / (1u64 << 30) as f64,
            limit as f64 / (1u64 << 30) as f64
        )));
    }
    Ok(())
}

/// Refuses more than [`MAX_PARTS`] parts without clustering.
fn check_parts(scene: &Scene, clustered: bool) -> Result<()> {
    let parts = scene.parts.len();
    if parts > MAX_PARTS && !clustered {
        return Err(Error::failure(format!(
            "{parts} planar parts: without clustering (--clusters off) the hierarchical \
             method starts by testing every ordered pair of parts ({:.1e} here) and links the facing ones, \
             which it can do for at most {MAX_PARTS} parts; `polarad solve --method hierarchical` clusters them (--clusters auto or on), `polarad export` does not",
            (parts as f64).powi(2)
        )));
    }
    Ok(())
}

/// Moves the links for which `reopened` gives a pair (evaluated in parallel, applied in
/// link order) from `links` to the candidate pairs of the next refinement.
fn reopen<L: Sync, N>(
    links: &mut Vec<L>,
    candidates: &mut Vec<(N, N)>,
    reopened: impl Fn(&L) -> Option<(N, N)> + Sync + Send,
) where
    N: Send,
{
    let pairs: Vec<Option<(N, N)>> = links.par_iter().map(reopened).collect();
    *links = split_reopened(std::mem::take(links), pairs, candidates);
}

/// The links whose entry of `pairs` (one per link, in order) is None, in order; the
/// others' pairs are appended to `candidates`.
fn split_reopened<L, N>(
    mut links: Vec<L>,
    pairs: Vec<Option<(N, N)>>,
    candidates: &mut Vec<(N, N)>,
) -> Vec<L> {
    // In place (`retain` visits the links in order): the kept links are not copied into
    // a second vector.
    let mut reopened = pairs.into_iter();
    links.retain(|_| match reopened.next().flatten() {
        Some(pair) => {
            candidates.push(pair);
            false
        }
        None => true,
    });
    links
}

/// Relative residual at which the solves between refinement cycles stop (or --tol, if
/// looser): the oracle reads the radiosities to far less than this (a link's decision
/// moves only where its estimate lies within ~1e-6 of its threshold), and the last solve
/// of each level is solved on to --tol ([`polish`]). Furniture room at
/// `--importance 0.5`: 177 Jacobi iterations in all (1.5 s) with --tol 1e-10 in every
/// cycle, 94 (1.1 s) with this; 2 389 of 581 287 links decided otherwise, the detectors
/// the same to 1e-8.
pub const CYCLE_TOL: f64 = 1e-6;

/// Solves on from `report.x` to `opts.tol` where the cycle's solve stopped short of it
/// ([`CYCLE_TOL`]); the report then counts both solves' iterations and seconds, its
/// history the continuation's after the first's.
fn polish(
    op: &HierarchicalOperator,
    b: &[f64],
    report: SolveReport,
    opts: &Options,
    progress: &dyn Progress,
) -> Result<SolveReport> {
    if report.residual <= opts.tol {
        return Ok(report);
    }
    progress.begin("solve", 0, "iterations");
    let more = solvers::solve_from(op, b, &report.x, opts.solver, opts.tol, progress)?;
    progress.end();
    let mut history = report.history;
    history.extend(more.history.iter().skip(1));
    let mut history_seconds = report.history_seconds;
    history_seconds.extend(
        more.history_seconds
            .iter()
            .skip(1)
            .map(|t| t + report.seconds),
    );
    Ok(SolveReport {
        x: more.x,
        solver: more.solver,
        iterations: report.iterations + more.iterations,
        residual: more.residual,
        seconds: report.seconds + more.seconds,
        history,
        history_seconds,
    })
}

/// Refines (through 4ε, [`error_levels`]), solves and gathers.
pub fn solve(
    scene: &Scene,
    opts: &Options,
    h: &HierOptions,
    progress: &dyn Progress,
) -> Result<HierSolution> {
    let mut levels = solve_levels(scene, opts, h, &error_levels(h.eps), progress)?;
    Ok(levels.pop().expect("two levels"))
}

/// The tolerances a solve at ε refines through: 4ε (the error columns' coarse solve),
/// then ε. [`solve`] and [`solve_with_error`] build the same hierarchy at ε.
fn error_levels(eps: f64) -> [f64; 2] {
    [(4.0 * eps).min(0.5), eps]
}

/// Refines, solves and gathers at each tolerance of `levels` in turn (`h.eps` is not
/// read), each level continuing from the previous one's hierarchy, links and radiosities:
/// the luminaire refinement runs again over the leaves, and the links that fail the
/// oracle at the new tolerance are refined (the others are kept, blocks and all).
/// Returns one solution per level.
fn solve_levels(
    scene: &Scene,
    opts: &Options,
    h: &HierOptions,
    levels: &[f64],
    progress: &dyn Progress,
) -> Result<Vec<HierSolution>> {
    for &eps in levels {
        check_eps(eps)?;
    }
    let mut next = levels.iter().map(|&eps| Level {
        eps,
        max_depth: h.max_depth,
        gather_depth: gather_depth(opts),
    });
    let solved = solve_scheduled(scene, opts, h, &mut |_| next.next(), progress)?;
    Ok(solved.solutions)
}

/// The settings of one level of [`solve_scheduled`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Level {
    /// The level's refinement tolerance ε.
    pub eps: f64,
    /// Its largest element depth (at least the previous level's: elements are never
    /// merged).
    pub max_depth: u32,
    /// The deepest shadow edges of the detector gather's integrals (eq. 69; at most
    /// [`MAX_GATHER_DEPTH`]).
    pub gather_depth: u32,
}

/// The deepest shadow edges of a default solve's detector gather (eq. 69): the dense
/// rules'.
pub(super) fn gather_depth(opts: &Options) -> u32 {
    opts.accuracy
        .max_shadow_depth
        .max(GATHER_SHADOW_DEPTH.min(opts.accuracy.max_shadow_depth))
}

/// The deepest shadow edges a detector gather resolves (eq. 69): cells 2⁻¹⁸ of their
/// element across.
pub const MAX_GATHER_DEPTH: u32 = 18;

/// What [`solve_scheduled`] returns: the last two levels' solutions (the last one
/// alone if only one was solved), oldest first, and why it stopped early, if it did.
pub(super) struct Scheduled {
    pub solutions: Vec<HierSolution>,
    /// The memory refusal of a level started after two had been solved: the solve then
    /// ends with those two instead of failing.
    pub memory_stop: Option<Error>,
}

/// Refines, solves and gathers level after level, each continuing from the previous
/// one's hierarchy, links and radiosities, as long as `schedule` (handed the solutions
/// so far, the last two at most) names another level ([`solve_levels`] for a fixed
/// list).
pub(super) fn solve_scheduled(
    scene: &Scene,
    opts: &Options,
    h: &HierOptions,
    schedule: &mut dyn FnMut(&[HierSolution]) -> Option<Level>,
    progress: &dyn Progress,
) -> Result<Scheduled> {
    crate::radiosity::check_luminaire_clearance(scene)?;
    let clustered = h.clusters.applies(scene.parts.len());
    check_parts(scene, clustered)?;
    check_depths(scene, opts, h)?;
    let mut ctx = Context::new(scene, opts.polarization, &h.link_accuracy, h.importance);
    ctx.faint = h.faint;
    ctx.receiver_slopes = h.receiver_slopes;
    let ctx = if clustered { ctx.clustered() } else { ctx };
    let mut hier = Hierarchy::new(scene, h.max_depth);
    // Clustered, the up-front split stops at the size of the largest part's min-depth
    // leaves: a mesh's small triangles stay whole until the oracle splits them.
    let min_area = if clustered {
        let largest = hier.elements.iter().map(|e| e.area).fold(0.0, f64::max);
        largest / 4f64.powi(h.min_depth as i32)
    } else {
        0.0
    };
    let mut e = 0;
    while e < hier.len() {
        if hier.elements[e].depth < h.min_depth && hier.elements[e].area > min_area {
            hier.split(e);
        }
        e += 1;
    }
    let tree = clustered.then(|| ClusterTree::build(scene, &hier));
    let total_flux = scene.total_flux();
    let lum_clear = luminaire_clear(scene);
    let limit = memory_limit(opts);

    let sacc = Accuracy {
        max_shadow_depth: SOURCE_SHADOW_DEPTH.min(opts.accuracy.max_shadow_depth),
        luminaire_shadow_depth: SOURCE_LUMINAIRE_DEPTH.min(opts.accuracy.luminaire_shadow_depth),
        ..opts.accuracy
    };
    // Source term per element (computed once, for leaves as they appear; the levels share
    // them through `source`).
    let source_of = |region: Region, part: usize, e_for_frames: usize, hier: &Hierarchy| {
        let on = [part];
        let recv = Receiver {
            region,
            normal: hier.normal(e_for_frames),
            tangent: hier.tangent(e_for_frames),
            on: &on,
            material: ctx.material_of(hier, e_for_frames),
        };
        receiver_source(scene, &recv, part, opts.polarization, &sacc, &lum_clear)
    };
    let mut source: Vec<Option<Stokes>> = Vec::new();
    let fill_sources = |hier: &Hierarchy, source: &mut Vec<Option<Stokes>>, wanted: &[usize]| {
        source.resize(hier.len(), None);
        let missing: Vec<usize> = wanted
            .iter()
            .copied()
            .filter(|&e| source[e].is_none())
            .collect();
        let values: Vec<Stokes> = missing
            .par_iter()
            .map(|&e| {
                let el = &hier.elements[e];
                source_of(el.region, el.part, e, hier)
            })
            .collect();
        for (e, v) in missing.into_iter().zip(values) {
            source[e] = Some(v);
        }
    };

    // Luminaire refinement (the luminaire → element links of HSA): split an element while
    // representing its source term by one value misplaces more than ε·Φ of flux,
    // Σ_c A_c |B_c.I − B.I| > ε·Φ over its four children, B_c.I estimated at the child's
    // centroid (one point per luminaire instead of the child's whole receiver rule: the
    // trial of every element costs what its own source term cost, about 1/16; the
    // children that are made get their source terms from the region rule).
    // The occluders between element e and each luminaire (none where the part sees it
    // whole), shared by the trial points inside e.
    let lum_occluders = |e: usize, hier: &Hierarchy| -> Vec<Occluders> {
        let el = &hier.elements[e];
        scene
            .luminaires
            .iter()
            .enumerate()
            .map(|(li, l)| {
                if lum_clear[li][el.part] || l.point().is_some() {
                    // (A point source's trial tests Θ by rays of its own.)
                    scene.geometry.no_occluders()
                } else {
                    scene.geometry.occluders(
                        &el.region,
                        hier.normal(e),
                        &[el.part],
                        &l.region,
                        l.normal,
                        &l.on_parts,
                    )
                }
            })
            .collect()
    };
    let point_intensity = |p: DVec3, e: usize, hier: &Hierarchy, occ: &[Occluders]| {
        let part = hier.elements[e].part;
        let on = [part];
        let recv = SurfacePoint {
            position: p,
            normal: hier.normal(e),
            tangent: hier.tangent(e),
            on: &on,
        };
        let material = ctx.material_of(hier, e);
        let mut b = material.exitance[0];
        for (li, (l, occ)) in scene.luminaires.iter().zip(occ).enumerate() {
            if let Some(ps) = l.point() {
                b += point_from_point_source(
                    &recv,
                    Response::Surface(material),
                    opts.polarization,
                    ps,
                    &crate::radiosity::luminaire_state(l, opts.polarization),
                    &scene.geometry,
                    !lum_clear[li][part],
                )[0];
                continue;
            }
            let k = point_from_source_among(
                &recv,
                Response::Surface(material),
                opts.polarization,
                &Source::luminaire(l),
                &scene.geometry,
                occ,
                &sacc.for_luminaires(),
            );
            b += (k * l.exitance())[0];
        }
        b
    };
    let roots = hier.roots.clone();
    let mut b_node: Vec<Stokes> = Vec::new();
    let mut candidates: Vec<(usize, usize)> = Vec::new();
    let mut cluster_candidates: Vec<(Node, Node)> = Vec::new();
    let mut all_links: Vec<Link> = Vec::new();
    let mut all_cluster_links: Vec<ClusterLink> = Vec::new();
    let mut stats = HierStats::default();
    let mut factors: Vec<f64> = Vec::new();
    // The luminaire refinement's trial value of each element once computed: a later
    // level compares it with its own threshold instead of evaluating it again (on the
    // 20 480-triangle room the second pass over 87 000 leaves took about 7 of 118 s).
    let mut lum_trial: Vec<Option<f64>> = Vec::new();
    let mut solutions: Vec<HierSolution> = Vec::with_capacity(2);
    let mut gather_cache = vec![GatherCache::default(); scene.detectors.len()];
    let mut level = 0;
    while let Some(Level {
        eps,
        max_depth,
        gather_depth,
    }) = schedule(&solutions)
    {
        check_eps(eps)?;
        if let Some(last) = solutions.last() {
            // This level continues from the last one's hierarchy and links (the
            // solution keeps its own).
            hier = last.operator.hierarchy.clone();
            all_links = last.operator.links.clone();
        }
        hier.max_depth = max_depth.clamp(hier.max_depth, MAX_DEPTH);
        let max_depth = hier.max_depth;
        let threshold = eps * total_flux;
        let start_leaves = hier.leaves();
        fill_sources(&hier, &mut source, &start_leaves);
        if !scene.luminaires.is_empty() {
            let mut current = start_leaves.clone();
            while !current.is_empty() {
                lum_trial.resize(hier.len(), None);
                let trial: Vec<Option<f64>> = {
                    let hh = &hier;
                    let src = &source;
                    let known = &lum_trial;
                    current
                        .par_iter()
                        .map(|&e| {
                            let el = &hh.elements[e];
                            if el.depth >= hh.max_depth {
                                return None;
                            }
                            if known[e].is_some() {
                                return known[e];
                            }
                            // A black element's source term is its exitance, the same
                            // at every point: nothing to misplace.
                            if !ctx.material_of(hh, e).reflects() {
                                return Some(0.0);
                            }
                            let parent = src[e].expect("filled")[0];
                            let occ = lum_occluders(e, hh);
                            Some(
                                el.region
                                    .split4()
                                    .iter()
                                    .map(|r| {
                                        r.area()
                                            * (point_intensity(r.centroid(), e, hh, &occ) - parent)
                                                .abs()
                                    })
                                    .sum(),
                            )
                        })
                        .collect()
                };
                let mut next = Vec::new();
                for (&e, misplaced) in current.iter().zip(trial) {
                    lum_trial[e] = misplaced;
                    if misplaced.is_some_and(|m| m > threshold) {
                        next.extend(hier.split(e));
                    }
                }
                fill_sources(&hier, &mut source, &next);
                current = next;
            }
        }

        if level == 0 {
            // First estimate: each root's own source plus an ambient term Φ/A · ρ̄/(1 − ρ̄).
            let area: f64 = roots.iter().map(|&e| hier.elements[e].area).sum();
            let rho_bar = roots
                .iter()
                .map(|&e| ctx.material_of(&hier, e).reflectance_scalar(1.0) * hier.elements[e].area)
                .sum::<f64>()
                / area;
            let ambient = total_flux / area * rho_bar / (1.0 - rho_bar).max(0.05);
            let leaves0 = hier.leaves();
            let leaf_est: Vec<Stokes> = leaves0
                .iter()
                .map(|&e| {
                    let mut s = source[e].expect("filled");
                    s[0] += ambient;
                    s
                })
                .collect();
            b_node = hier.pull(&leaves0, &leaf_est);

            match &tree {
                Some(t) if !t.clusters.is_empty() => {
                    cluster_candidates.push((Node::Cluster(0), Node::Cluster(0)));
                }
                _ => {
                    for &r in &roots {
                        for &s in &roots {
                            if r != s && links::facing(&hier, r, s) {
                                candidates.push((r, s));
                            }
                        }
                    }
                }
            }
        } else {
            // Elements the luminaire refinement split start from their parent's estimate.
            while b_node.len() < hier.len() {
                let i = b_node.len();
                let p = hier.elements[i].parent.expect("new elements are children");
                b_node.push(b_node[p]);
            }
        }
        let mut last: Option<(HierarchicalOperator, Vec<f64>, SolveReport)> = None;
        for cycle in 0..h.max_cycles {
            let t0 = Instant::now();
            // A level after the first starts by solving on the previous level's links
            // with the leaves of its own luminaire refinement; its cycles 1, 2, … reopen
            // the links that fail at its tolerance with those radiosities.
            if cycle > 0 {
                // The oracle reads the last solve's operator in place; only when some link
                // fails is the operator taken apart again (its hierarchy and links moved
                // back, not copied: 581 287 links on the furniture room at
                // --importance 0.5).
                let (op, _, _) = last.as_ref().expect("a solve ran in the cycle before");
                let oh = &op.hierarchy;
                factors = links::detector_factors(&ctx, oh, factors);
                let pairs: Vec<Option<(usize, usize)>> = op
                    .links
                    .par_iter()
                    .map(|l| {
                        links::needs_refinement(&ctx, oh, l, &b_node, &factors, threshold)
                            .then_some((l.recv, l.src))
                    })
                    .collect();
                if let Some(t) = &tree {
                    reopen(&mut all_cluster_links, &mut cluster_candidates, |l| {
                        clusters::needs_refinement(&ctx, t, oh, l, &b_node, threshold)
                            .then_some((l.recv, l.src))
                    });
                }
                if pairs.iter().all(Option::is_none) && cluster_candidates.is_empty() {
                    break;
                }
                let (op, _, _) = last.take().expect("a solve ran in the cycle before");
                hier = op.hierarchy;
                all_links = split_reopened(op.links, pairs, &mut candidates);
            }
            progress.begin("links", 0, "cycles");
            if let Some(t) = &tree {
                let (linked, pairs) = clusters::refine_pairs(
                    &ctx,
                    t,
                    &mut hier,
                    std::mem::take(&mut cluster_candidates),
                    &mut b_node,
                    threshold,
                );
                all_cluster_links.extend(linked);
                candidates.extend(pairs);
            }
            let pairs = links::refine_pairs(
                &ctx,
                &mut hier,
                std::mem::take(&mut candidates),
                &mut b_node,
                threshold,
            );
            let need = HierarchicalOperator::bytes_for(all_links.len() + pairs.len(), hier.len())
                + Clustering::bytes_for(all_cluster_links.len(), scene.parts.len());
            if need > limit {
                let refusal = Error::Memory {
                    needed: need,
                    available: limit,
                    message: format!(
                        "the hierarchy of {} elements and {} links needs {:.2} GiB, more than \
                         the {:.2} GiB allowed; {}",
                        hier.len(),
                        all_links.len() + pairs.len() + all_cluster_links.len(),
                        need as f64 / (1u64 << 30) as f64,
                        limit as f64 / (1u64 << 30) as f64,
                        if h.min_depth > HierOptions::default().min_depth {
                            format!("lower --min-depth (now {}) or raise --eps", h.min_depth)
                        } else {
                            "raise --eps".to_string()
                        }
                    ),
                };
                if solutions.len() >= 2 {
                    return Ok(Scheduled {
                        solutions,
                        memory_stop: Some(refusal),
                    });
                }
                return Err(refusal);
            }
            // Kept links whose source the refinement split transfer its children's
            // radiosities from now on (eq. 59).
            links::split_new_sources(&ctx, &hier, &mut all_links);
            all_links.extend(links::make_links(&ctx, &hier, &pairs));
            progress.end();
            stats.link_seconds += t0.elapsed().as_secs_f64();
            check_cancelled(progress)?;

            // Solve on the current leaves. The last cycle's factor table goes first: it is
            // not applied again, and two need not be held at once.
            if let Some(c) = last.as_mut().and_then(|l| l.0.clustering.as_mut()) {
                c.drop_table();
            }
            let clustering = tree.as_ref().map(|t| {
                Clustering::new(
                    t.clone(),
                    all_cluster_links.clone(),
                    &hier,
                    limit.saturating_sub(need),
                )
            });
            let op = HierarchicalOperator::with_clusters(
                std::mem::take(&mut hier),
                std::mem::take(&mut all_links),
                clustering,
            );
            fill_sources(&op.hierarchy, &mut source, &op.leaves);
            let b = op.leaf_vector(|e| source[e].expect("filled"));
            // From the radiosities so far (the last solve's, pulled, with new elements
            // starting from their parents'; at the first solve the estimate above): the
            // solver only removes the residual the refinement left.
            let x0 = op.leaf_vector(|e| b_node[e]);
            progress.begin("solve", 0, "iterations");
            let cycle_tol = opts.tol.max(CYCLE_TOL);
            let report = solvers::solve_from(&op, &b, &x0, opts.solver, cycle_tol, progress)?;
            progress.end();
            stats.solve_seconds += report.seconds;
            stats.iterations += report.iterations;
            stats.cycles = cycle + 1;
            let x = op.leaf_values(&report.x);
            b_node = op.hierarchy.pull(&op.leaves, &x);
            last = Some((op, b, report));
        }
        let (mut op, rhs, report) = last.expect("at least one cycle");
        // The cycles' solves stop at CYCLE_TOL; the level's answer is solved on to --tol.
        let (cycle_iterations, cycle_seconds) = (report.iterations, report.seconds);
        let report = polish(&op, &rhs, report, opts, progress)?;
        stats.iterations += report.iterations - cycle_iterations;
        stats.solve_seconds += report.seconds - cycle_seconds;
        b_node = op.hierarchy.pull(&op.leaves, &op.leaf_values(&report.x));
        let leaf_radiosity = op.leaf_values(&report.x);
        stats.elements = op.hierarchy.len();
        stats.leaves = op.leaves.len();
        stats.links = op.links.len();
        stats.full_links = op
            .links
            .iter()
            .filter(|l| matches!(l.block, links::Block::Full(_)))
            .count();
        stats.column_links = op
            .links
            .iter()
            .filter(|l| matches!(l.block, links::Block::Column(_)))
            .count();
        if let Some(c) = &op.clustering {
            stats.clusters = c.tree.clusters.len();
            stats.cluster_links = c.links.len();
        }
        stats.memory_bytes = crate::radiosity::Operator::memory_bytes(&op);
        stats.capped_links = if op.links.iter().any(|l| {
            op.hierarchy.elements[l.recv].depth >= max_depth
                && op.hierarchy.elements[l.src].depth >= max_depth
        }) {
            let factors = links::detector_factors(&ctx, &op.hierarchy, Vec::new());
            let threshold = eps * total_flux;
            op.links
                .par_iter()
                .filter(|l| {
                    links::capped_by_depth(&ctx, &op.hierarchy, l, &b_node, &factors, threshold)
                })
                .count()
        } else {
            0
        };

        let t1 = Instant::now();
        progress.begin("gather", scene.detectors.len() as u64, "detectors");
        let gather_tol = h.gather_factor * eps * total_flux / scene.total_area();
        let (detectors, gather_bound, gather_transfers) = gather(
            scene,
            &op,
            &leaf_radiosity,
            opts,
            (gather_tol, gather_depth.min(MAX_GATHER_DEPTH)),
            &mut gather_cache,
            progress,
        );
        progress.end();
        check_cancelled(progress)?;
        let gather_seconds = t1.elapsed().as_secs_f64();
        let patch_radiosity = patch_means(scene, &op, &leaf_radiosity);
        // The solution keeps its operator, not the table the solver applied it with.
        if let Some(c) = op.clustering.as_mut() {
            c.drop_table();
        }
        scene.check_finite(&patch_radiosity, "patch", "the solved radiosity")?;
        scene.check_finite(&detectors, "detector", "the solved irradiance")?;
        solutions.push(HierSolution {
            operator: op,
            leaf_radiosity,
            patch_radiosity,
            detectors,
            rhs,
            report,
            stats: stats.clone(),
            gather_seconds,
            gather_bound,
            gather_transfers,
            gather_factor: h.gather_factor,
            importance: h.importance,
            eps,
            max_depth,
        });
        if solutions.len() > 2 {
            solutions.remove(0);
        }
        level += 1;
    }
    if solutions.is_empty() {
        return Err(Error::input(
            "a hierarchical solve needs at least one level",
        ));
    }
    Ok(Scheduled {
        solutions,
        memory_stop: None,
    })
}

/// E at every detector (docs/model.md eq. 53): E_lum + Σ G_d,e B_e over a cut of the
/// element trees. Each part's tree is walked from its root; an element e whose leaves'
/// radiosities lie within Δ_e (L1 norm over I, Q, U, V) of its mean B_e, and whose
/// kernel estimate Ĝ_e = A_e / (π max(|r_d − c_e|, diam_e)²) gives Δ_e · Ĝ_e ≤ `tol`, is
/// gathered whole with B_e (its leaves share its part's exit frames, so B_e is a plain
/// Stokes vector); otherwise its children are visited, down to the leaves. Where the
/// part's visibility is in doubt, G_d,e resolves its shadow edges until ‖B_e‖₁ times
/// their penumbra P_e is at most `tol` (eq. 69: the element's whole radiosity, emission
/// included, for its spread says nothing of Θ). Returns E, the bound
/// Σ Δ_e (G_d,e)₀₀ + Σ ‖B_e‖₁ P_e of what the cut and the penumbrae may change in each
/// component (|(G ΔB)_i| ≤ G₀₀ ‖ΔB‖₁, since |G_ij| ≤ G₀₀ for a detector response), and
/// the number of element transfers gathered.
fn gather(
    scene: &Scene,
    op: &HierarchicalOperator,
    b: &[Stokes],
    opts: &Options,
    (tol, deepest): (f64, u32),
    cache: &mut [GatherCache],
    progress: &dyn Progress,
) -> (Vec<Stokes>, Vec<f64>, u64) {
    let geom = &scene.geometry;
    let hier = &op.hierarchy;
    let b_node = hier.pull(&op.leaves, b);
    // Δ_e ≥ max over the leaves l under e of ‖B_l − B_e‖₁, bottom-up (children follow
    // their parent in index order).
    let l1 = |s: Stokes| s.iter().map(|x| x.abs()).sum::<f64>();
    let mut spread = vec![0.0f64; hier.len()];
    for e in (0..hier.len()).rev() {
        if let Some(c) = hier.elements[e].children {
            spread[e] = c
                .iter()
                .map(|&ci| spread[ci] + l1(b_node[ci] - b_node[e]))
                .fold(0.0, f64::max);
        }
    }
    let gacc = Accuracy {
        max_shadow_depth: GATHER_SHADOW_DEPTH.min(opts.accuracy.max_shadow_depth),
        ..opts.accuracy
    };
    // The deepest shadow edges of eq. 69 (the dense rules' in a default solve).
    let deepest = deepest.max(gacc.max_shadow_depth);
    // Per part: whether it radiates unpolarized light only (first columns, eq. 65).
    let unpolarized: Vec<bool> = (0..scene.parts.len())
        .map(|p| scene.part_material(p).radiates_unpolarized())
        .collect();
    let per_detector = GATHER_CACHE_ENTRIES / scene.detectors.len().max(1);
    let per: Vec<(Stokes, f64, u64)> = scene
        .detectors
        .par_iter()
        .zip(cache.par_iter_mut())
        .map(|(d, cache)| {
            if progress.cancelled() {
                return (Stokes::zeros(), 0.0, 0); // discarded: solve returns Error::Cancelled
            }
            let recv = SurfacePoint {
                position: d.position,
                normal: d.normal,
                tangent: d.tangent,
                on: &d.on_parts,
            };
            // The clear test reads every part per part: skipped (visibility tested in every
            // integral) for the scenes that are clustered by default.
            let clear: Vec<bool> = if scene.parts.len() > CLUSTER_AUTO_PARTS {
                vec![false; scene.parts.len()]
            } else {
                (0..scene.parts.len())
                    .map(|p| geom.point_part_clear(d.position, d.normal, &d.on_parts, p))
                    .collect()
            };
            let response = Response::DetectorIn(scene.frame_of(d));
            let mut e = *cache.direct.get_or_insert_with(|| {
                detector_direct(scene, d, opts.polarization, &opts.accuracy)
            });
            let (mut bound, mut transfers) = (0.0, 0u64);
            // Depth first, children in order: the same cut and the same sum order for
            // any thread count.
            let mut stack: Vec<usize> = hier.roots.iter().rev().copied().collect();
            while let Some(el) = stack.pop() {
                let element = &hier.elements[el];
                let part = element.part;
                if d.on_parts.contains(&part)
                    || (b_node[el] == Stokes::zeros() && spread[el] == 0.0)
                {
                    continue;
                }
                if let Some(c) = element.children {
                    let r = element.region.centroid().distance(d.position);
                    let dist = r.max(element.region.diameter());
                    let g_est = element.area / (std::f64::consts::PI * dist * dist);
                    if spread[el] * g_est > tol {
                        stack.extend(c.iter().rev());
                        continue;
                    }
                }
                let on = [part];
                let src = Source {
                    region: element.region,
                    normal: hier.normal(el),
                    tangent: hier.tangent(el),
                    on: &on,
                    unpolarized: unpolarized[part],
                };
                // G_d,e with Θ resolved to shadow-edge depth `depth`, and its penumbra
                // (eq. 69), from the cache or integrated (None: e is wholly covered).
                let mut transfer_at = |depth: u32| -> Option<(Mueller, f64)> {
                    if let Some(t) = cache.transfers.get(&(el, depth)) {
                        return Some(*t);
                    }
                    // The element's mean radiosity leaves its exposed part only (eq. 57).
                    let uncover = links::uncover_factor(geom, &on, &element.region, element.area);
                    if uncover == 0.0 {
                        return None;
                    }
                    // Each shadow-edge depth beyond the dense rules' doubles the cells
                    // along an edge, and so the budget of the point integral.
                    let extra = depth.saturating_sub(opts.accuracy.max_shadow_depth);
                    let acc = Accuracy {
                        max_shadow_depth: depth,
                        max_cells_per_point: gacc.max_cells_per_point << extra,
                        ..gacc
                    };
                    let (g, penumbra) = point_from_source_with_penumbra(
                        &recv,
                        response,
                        opts.polarization,
                        &src,
                        geom,
                        !clear[part],
                        &acc,
                    );
                    let t = (g * uncover, penumbra * uncover);
                    if cache.transfers.len() < per_detector {
                        cache.transfers.insert((el, depth), t);
                    }
                    Some(t)
                };
                // Eq. 69: the shadow edges are resolved deeper while what their cells'
                // visibility may still change, ‖B_e‖₁ times the penumbra, exceeds `tol`
                // (the cells along an edge halve in width per level, and so does the
                // penumbra: about log₂(‖B_e‖₁ P_e / tol) levels more), down to the dense
                // rules' depth; an element that would need more is gathered from its
                // children instead, each with that depth below it, down to the leaves.
                let b1 = l1(b_node[el]);
                let mut depth = gacc.max_shadow_depth;
                let Some(mut t) = transfer_at(depth) else {
                    continue;
                };
                while b1 * t.1 > tol {
                    let want = depth as f64 + (b1 * t.1 / tol).log2().ceil().max(1.0);
                    if want > deepest as f64 && element.children.is_some() || depth >= deepest {
                        break;
                    }
                    depth = want.min(deepest as f64) as u32;
                    t = transfer_at(depth).expect("the element was not covered");
                }
                if b1 * t.1 > tol {
                    if let Some(c) = element.children {
                        stack.extend(c.iter().rev());
                        continue;
                    }
                }
                let (g, penumbra) = t;
                transfers += 1;
                bound += spread[el] * g[(0, 0)].abs() + b1 * penumbra;
                e += g * b_node[el];
            }
            progress.advance(1);
            (e, bound, transfers)
        })
        .collect();
    let transfers = per.iter().map(|x| x.2).sum();
    let bound = per.iter().map(|x| x.1).collect();
    (per.into_iter().map(|x| x.0).collect(), bound, transfers)
}

/// What one detector's gather computed at a level, for the next: the luminaires' direct
/// term and the transfer G_d,e (with its penumbra, eq. 69) of each element it gathered
/// from, at each shadow-edge depth it integrated. Both are functions of the geometry alone (elements are only ever appended, never changed), so a level that
/// gathers from the same element reads the same numbers instead of integrating again.
#[derive(Clone, Debug, Default)]
struct GatherCache {
    direct: Option<Stokes>,
    /// Per element and shadow-edge depth (eq. 69): G_d,e and its penumbra.
    transfers: std::collections::HashMap<(usize, u32), (Mueller, f64)>,
}

/// The most transfers the gather caches keep over all detectors (about 150 bytes each:
/// at most ~600 MB); beyond it the further transfers are integrated at every level. The
/// 20 480-triangle room's two levels gather about 10⁶ transfers each.
const GATHER_CACHE_ENTRIES: usize = 1 << 22;

/// Per scene patch, the mean of the leaves over it, by 4 × 4 midpoint samples of the
/// patch (each located in its part's tree): the area-weighted average of the leaves
/// inside the patch, exact when leaves are no larger than the patch's sample cells.
pub fn patch_means(scene: &Scene, op: &HierarchicalOperator, b: &[Stokes]) -> Vec<Stokes> {
    let hier = &op.hierarchy;
    scene
        .patches
        .par_iter()
        .map(|p| {
            let mut s = Stokes::zeros();
            for i in 0..4 {
                for j in 0..4 {
                    let q = p
                        .region
                        .point((i as f64 + 0.5) / 4.0, (j as f64 + 0.5) / 4.0);
                    let e = hier.locate(p.part, q);
                    let k = op.leaves.binary_search(&e).expect("located a leaf");
                    s += b[k] / 16.0;
                }
            }
            s
        })
        .collect()
}

/// The factor of the error columns ([`error_columns`]): err = ERR_FACTOR · |E(ε) − E(4ε)|.
/// With an error falling as ε^p, E(ε) − E(4ε) = (4^p − 1)·e(ε); on the paper room
/// p ≈ 0.4–0.5 was measured (e halves, or a bit less, per factor 4 in ε), p ≈ 0.7 at the
/// floor centre since split links read their children (eqs. 58–59), so 4^p − 1 ≈ 0.7–1.6
/// and a factor 2 covers p ≥ 0.29.
pub const ERR_FACTOR: f64 = 2.0;

/// [`solve`] at 4ε, refined on to ε (see the module documentation): returns the solution
/// at ε, the error columns, and the solution at 4ε.
pub fn solve_with_error(
    scene: &Scene,
    opts: &Options,
    h: &HierOptions,
    progress: &dyn Progress,
) -> Result<(HierSolution, Vec<Stokes>, HierSolution)> {
    // The 4ε solve first; the ε solve refines its hierarchy further (the links that pass
    // at ε keep their blocks), instead of linking again from the root pairs.
    let mut levels = solve_levels(scene, opts, h, &error_levels(h.eps), progress)?;
    let fine = levels.pop().expect("two levels");
    let coarse = levels.pop().expect("two levels");
    let err = level_errors(&fine, &coarse, opts.polarization);
    Ok((fine, err, coarse))
}

/// The error columns of every detector of `fine` against the level before it, `coarse`
/// ([`error_columns`] with `fine`'s gather bounds).
pub(super) fn level_errors(
    fine: &HierSolution,
    coarse: &HierSolution,
    polarization: Polarization,
) -> Vec<Stokes> {
    fine.detectors
        .iter()
        .zip(&coarse.detectors)
        .zip(&fine.gather_bound)
        .map(|((a, b), g)| error_columns(a, b, *g, polarization))
        .collect()
}

/// The error columns of one detector (docs/model.md eq. 68) from its values at ε (`fine`)
/// and 4ε (`coarse`) and its gather bound (eqs. 53 and 69; not in E(ε) − E(4ε) when both
/// gathers cut alike): I_err = [`ERR_FACTOR`] · |ΔI| + g, and Q_err = U_err = V_err =
/// [`ERR_FACTOR`] · ‖(ΔQ, ΔU, ΔV)‖ + g, the length of the polarized part of the
/// difference. Rotating the detector's frame mixes Q and U, and a retarder (a metal) mixes
/// U and V, so one component's difference alone can vanish by chance where the polarized
/// error does not; the length does not depend on the frame. Metal room, depth capped at
/// 8 × 8 per face (test `agrees_with_dense_on_the_same_finest_mesh`), against the
/// all-leaf solve: the per-component differences missed Q, U, V at 13, 4, 14 of 61
/// detectors, the length at none; I unchanged (docs/hierarchical-log.md, b884884).
/// With [`Polarization::Scalar`] (`--scalar`) Q = U = V = 0 at every level, exactly (only
/// ρ11 is transported), so their columns are 0, not the gather bound. Formed by
/// [`crate::radiosity::levels::two_level_error`], which the dense solve's error columns
/// (eq. 73) share.
pub fn error_columns(
    fine: &Stokes,
    coarse: &Stokes,
    gather_bound: f64,
    polarization: Polarization,
) -> Stokes {
    crate::radiosity::levels::two_level_error(fine, coarse, ERR_FACTOR, gather_bound, polarization)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::Silent;

    /// Eq. 68: I_err is 2|ΔI| + g; Q_err = U_err = V_err is 2‖(ΔQ, ΔU, ΔV)‖ + g, the same
    /// when the detector's frame turns by any angle (Q and U mix, eq. 6), and not zero where
    /// one component's difference is: per component, a difference that turns from Q into
    /// U would leave Q_err at 0.
    #[test]
    fn error_columns_do_not_depend_on_the_detectors_frame() {
        let coarse = Stokes::new(1.0, 0.1, -0.2, 0.01);
        let delta = Stokes::new(3e-4, 4e-4, 0.0, 1e-4);
        let g = 1e-6;
        let e = error_columns(&(coarse + delta), &coarse, g, Polarization::Polarized);
        assert!((e[0] - (2.0 * 3e-4 + g)).abs() < 1e-15);
        let length = (4e-4f64 * 4e-4 + 1e-4 * 1e-4).sqrt();
        for c in 1..4 {
            assert!((e[c] - (2.0 * length + g)).abs() < 1e-15, "{c}: {}", e[c]);
        }
        for k in 0..12 {
            let a = k as f64 * std::f64::consts::PI / 12.0;
            let r = crate::optics::stokes::Rotator::from_angle(a);
            let (f, c) = (r.apply(&(coarse + delta)), r.apply(&coarse));
            let er = error_columns(&f, &c, g, Polarization::Polarized);
            for i in 0..4 {
                assert!((er[i] - e[i]).abs() < 1e-15, "angle {a}, component {i}");
            }
        }
    }

    /// The links whose pair is None stay, in order; the others' pairs go to the
    /// candidates, in order, after those already there.
    #[test]
    fn reopened_links_leave_in_order_and_the_rest_stay() {
        let links: Vec<u32> = (0..6).collect();
        let pairs = vec![None, Some((1, 10)), None, None, Some((4, 40)), None];
        let mut candidates = vec![(9, 90)];
        let kept = split_reopened(links, pairs, &mut candidates);
        assert_eq!(kept, vec![0, 2, 3, 5]);
        assert_eq!(candidates, vec![(9, 90), (1, 10), (4, 40)]);
    }

    /// The gather caches (`GatherCache`) hold functions of the geometry only: a gather
    /// that reads the transfers a coarser cut cached gives the same detectors, bounds and
    /// counts to the bit as one that integrates them all afresh. It can fail: a cache keyed
    /// by anything less than the element (its part, say) hands one element another's G.
    #[test]
    fn a_gather_from_cached_transfers_is_the_same_to_the_bit() {
        let scene = Scene::load(
            std::path::Path::new("tests/fixtures/boulder80_room.toml"),
            &[],
        )
        .unwrap();
        let opts = Options {
            solver: crate::radiosity::solvers::SolverKind::Jacobi,
            ..Default::default()
        };
        let h = HierOptions {
            eps: 1e-3,
            ..Default::default()
        };
        let sol = solve(&scene, &opts, &h, &Silent).unwrap();
        let tol = h.gather_factor * h.eps * scene.total_flux() / scene.total_area();
        let run = |tol: f64, cache: &mut [GatherCache]| {
            gather(
                &scene,
                &sol.operator,
                &sol.leaf_radiosity,
                &opts,
                (tol, gather_depth(&opts)),
                cache,
                &Silent,
            )
        };
        let fresh = run(
            tol,
            &mut vec![GatherCache::default(); scene.detectors.len()],
        );
        let mut cache = vec![GatherCache::default(); scene.detectors.len()];
        let coarse = run(16.0 * tol, &mut cache);
        let cached: usize = cache.iter().map(|c| c.transfers.len()).sum();
        assert!(cached > 100, "{cached} transfers cached");
        // The coarser cut is another sum: the comparison is not of two equal runs.
        assert!(coarse.0 != fresh.0);
        let again = run(tol, &mut cache);
        assert!(again.0 == fresh.0, "detectors differ");
        assert!(again.1 == fresh.1, "bounds differ");
        assert_eq!(again.2, fresh.2);
    }
}
