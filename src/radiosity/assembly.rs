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

use crate::geom::bvh::{point_region, Geometry, Occluders};
use crate::geom::region::{Front, Region};
use crate::optics::material::Material;
use crate::optics::stokes::{Mueller, Stokes};
use crate::scene::PointSource;
pub use crate::transport::Response;
use crate::transport::{
    kernel, polygon_kernel_integral, transfer, unpolarized_transfer, Direction, Polarization,
    SurfacePoint,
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
    /// Whether the source radiates unpolarized light only (Q = U = V = 0 wherever it
    /// sends, e.g. a Lambertian element, [`Material::radiates_unpolarized`]): then the
    /// integrals form only the first column of each block (docs/model.md eq. 65) and
    /// leave the other three zero, which is exact for every Stokes vector the source can
    /// send but not a general 4×4 block. The dense method keeps `false` (its sweep basis
    /// and its exported matrix need every column); the hierarchical method sets it.
    ///
    /// [`Material::radiates_unpolarized`]: crate::optics::material::Material::radiates_unpolarized
    pub unpolarized: bool,
}

impl<'a> Source<'a> {
    /// A luminaire as a source (it lies on `on_parts`, e.g. the ceiling it is set in).
    pub fn luminaire(l: &'a crate::scene::Luminaire) -> Self {
        Source {
            region: l.region,
            normal: l.normal,
            tangent: l.tangent,
            on: &l.on_parts,
            unpolarized: false,
        }
    }

    /// A patch as a source, lying on the parts `on` (its own part).
    pub fn patch(p: &crate::scene::patch::Patch, on: &'a [usize]) -> Self {
        Source {
            region: p.region,
            normal: p.normal,
            tangent: p.tangent,
            on,
            unpolarized: false,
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
    /// Receiver-side levels added beyond [`Accuracy::max_outer_depth`] for a source whose
    /// centroid lies closer to the receiver's plane than a quarter of its diameter
    /// ([`outer_depth`]): 0 in the patch rules, [`LUMINAIRE_NEAR_PLANE_LEVELS`] in
    /// [`Accuracy::for_luminaires`].
    pub near_plane_outer_levels: u32,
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
    /// [`Accuracy::min_shadow_depth`] of a luminaire seen through occluders (at least
    /// 4⁴ = 256 cells in the dense rules, [`Accuracy::for_luminaires`]).
    pub luminaire_shadow_depth: u32,
    /// Distance/size ratios above which Gauss orders 2, 3, 4 and 6 are used; below the
    /// last one a region is split.
    pub thresholds: [f64; 4],
    /// The refinement budget of one point's source-side integral: at most this many
    /// cells are visited (a cell that would be split once it is spent is integrated
    /// whole, at order 6, and counted in [`Work`]).
    pub max_cells_per_point: u64,
    /// The refinement budget of one block (K_ij, or B_lum,i of one luminaire): the cells
    /// of all its receiver points together, shared out evenly among the points still to
    /// come (each at most [`Accuracy::max_cells_per_point`]); four times as many per
    /// receiver-side level a near luminaire adds ([`Accuracy::near_plane_outer_levels`]).
    pub max_cells_per_block: u64,
    /// Whether a cell the rules would split (distance/size ratio below the last
    /// threshold) is integrated in closed form instead, where that is exact: an
    /// unoccluded integral (no visibility test) into a depolarizing surface, over a
    /// parallelogram or triangle in full view of the point (docs/model.md eq. 67,
    /// [`polygon_kernel_integral`]). Off in the dense rules (the sweep basis wants every
    /// material integrated at the same points); on for the hierarchical links.
    pub closed_form_near_field: bool,
}

/// What the adaptive integrals did, and what their refinement budget cut short. Sums of
/// counts and a maximum, so the same whatever the number of threads.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Work {
    /// Source-side cells visited.
    pub cells: u64,
    /// The most cells one block (or one detector term) took.
    pub max_block_cells: u64,
    /// Integrals (blocks K_ij, B_lum,i, detector terms G_dj and E_lum) whose budget ran
    /// out before the rules were satisfied.
    pub exhausted: u64,
    /// The largest share of one such integral's intensity (its (0, 0) entry) that came
    /// from cells integrated whole for want of budget: a rough bound on its relative
    /// error (0 when no budget ran out).
    pub worst_unresolved: f64,
}

impl Work {
    /// Both together.
    pub fn merged(mut self, other: Work) -> Work {
        self.cells += other.cells;
        self.max_block_cells = self.max_block_cells.max(other.max_block_cells);
        self.exhausted += other.exhausted;
        self.worst_unresolved = self.worst_unresolved.max(other.worst_unresolved);
        self
    }

    /// The warning to print when some budget ran out (None otherwise).
    pub fn warning(&self, acc: &Accuracy) -> Option<String> {
        (self.exhausted > 0).then(|| {
            format!(
                "warning: the refinement budget ({} cells per point, {} per block) ran out in \
                 {} integrals; up to {:.2}% of one of them was integrated without the \
                 splitting its rules ask for, so the result may be less accurate than they \
                 aim for (~1e-5). Patches much larger than their distance to others (a coarse \
                 mesh next to an occluder, a very large luminaire, slivers) cause this: cut \
                 the surfaces finer (divisions, patch_size) or raise the budget \
                 (--cell-budget); summary.json \"integration\" has the counts",
                acc.max_cells_per_point,
                acc.max_cells_per_block,
                self.exhausted,
                100.0 * self.worst_unresolved
            )
        })
    }

    /// Records one integral of intensity `total` ((0, 0) entry) of which `unresolved`
    /// came from cells the budget left unsplit.
    fn record(&mut self, exhausted: bool, unresolved: f64, total: f64) {
        if exhausted {
            self.exhausted += 1;
            let share = if total.abs() > 0.0 {
                (unresolved / total.abs()).min(1.0)
            } else {
                0.0
            };
            self.worst_unresolved = self.worst_unresolved.max(share);
        }
    }
}

impl Accuracy {
    /// The rules for luminaires: small, bright and often partly shadowed, so their
    /// visibility is tested on at least 4^[`Accuracy::luminaire_shadow_depth`] cells (4⁴ =
    /// 256 by default).
    pub fn for_luminaires(&self) -> Accuracy {
        Accuracy {
            min_shadow_depth: self.min_shadow_depth.max(self.luminaire_shadow_depth),
            near_plane_outer_levels: self
                .near_plane_outer_levels
                .max(LUMINAIRE_NEAR_PLANE_LEVELS),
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
            near_plane_outer_levels: 0,
            max_shadow_depth: 9,
            min_shadow_depth: 0,
            shadow_probe: 2,
            luminaire_shadow_depth: 4,
            thresholds: [3.0, 1.5, 0.75, 0.4],
            // Measured (cells per point, per block): the paper room 537 / 66960 (the
            // touching pairs: 1024 receiver points), a floating box at 8 divisions
            // 5465 / 66960, a sliver triangle 7577 / 66960; 2 divisions, with their
            // 0.5 m patches next to the box, reach 182525 per block (and warn).
            max_cells_per_point: 1 << 14,
            max_cells_per_block: 1 << 17,
            closed_form_near_field: false,
        }
    }
}

/// The receiver-side levels a luminaire near a receiver's plane adds
/// ([`Accuracy::near_plane_outer_levels`]). A lamp of diameter D at height h ≪ D over a
/// surface it faces lights a footprint whose edge is a step of width ~h; with the plain
/// two levels (cells of a quarter patch, order 8) the light it puts on a 2 × 2-patch
/// unit box floor read 0.9% low at h = D/8, 16% low at h = D/100. Two more levels bring
/// it to within 0.05% at D/8 and 0.12% at D/32 (docs/model.md eq. 71). Closer than
/// [`LUMINAIRE_MIN_CLEARANCE`] the solve is refused.
pub const LUMINAIRE_NEAR_PLANE_LEVELS: u32 = 2;

/// The smallest height over a surface it faces, as a share of its diameter, at which a
/// luminaire is accepted by the deterministic solves (docs/model.md eq. 71).
pub const LUMINAIRE_MIN_CLEARANCE: f64 = 1.0 / 32.0;

/// The receiver-side depth for a source: [`Accuracy::max_outer_depth`], plus up to
/// [`Accuracy::near_plane_outer_levels`] levels, ⌈log2(D/4h)⌉, when the source's centroid
/// lies at a height h < D/4 over the receiver's plane (D the source's diameter).
fn outer_depth(recv: &Receiver, src: &Source, acc: &Accuracy) -> u32 {
    if acc.near_plane_outer_levels == 0 {
        return acc.max_outer_depth;
    }
    let d = src.region.diameter();
    let h = (src.region.centroid() - recv.region.anchor())
        .dot(recv.normal)
        .abs();
    let extra = if h < 0.25 * d {
        (0.25 * d / h.max(f64::MIN_POSITIVE))
            .log2()
            .ceil()
            .min(acc.near_plane_outer_levels as f64)
    } else {
        0.0
    };
    acc.max_outer_depth + extra as u32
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
/// of radius 0.05 read 0.24 instead of 127.3, tests/hostile_numerics.rs). With the extra levels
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
    let mut work = Work::default();
    point_from_source_counted(
        recv,
        response,
        polarization,
        src,
        geometry,
        check_visibility,
        acc,
        &mut work,
    )
}

/// [`point_from_source`] and the penumbra of its visibility integral: the (0, 0) entry,
/// taken with Θ = 1, of the cells whose Θ was left to their own points (the cells at the
/// shadow-edge depth [`Accuracy::max_shadow_depth`] and below it, and those whose split
/// the budget refused) and whose corners and Gauss points were partly hidden. The rule
/// integrates such a cell between 0 and its unoccluded integral, and so does the exact Θ,
/// so the cells' visibility can be off by at most that much in the (0, 0) entry, and in
/// any other entry of a detector transfer (|T_ij| ≤ T₀₀): what a gather from a source
/// behind an occluder adds to its error bound (docs/model.md eq. 69). 0 where Θ is not
/// tested. The transfer is the one [`point_from_source`] gives, to the bit.
pub fn point_from_source_with_penumbra(
    recv: &SurfacePoint,
    response: Response,
    polarization: Polarization,
    src: &Source,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
) -> (Mueller, f64) {
    let (m, cut) = point_shafted(
        recv,
        response,
        polarization,
        src,
        geometry,
        check_visibility,
        acc,
        true,
        &mut Work::default(),
    );
    (m, cut.penumbra)
}

/// [`point_from_source`] within the budget [`Accuracy::max_cells_per_point`], its cells
/// and any exhausted budget added to `work`.
#[allow(clippy::too_many_arguments)]
pub fn point_from_source_counted(
    recv: &SurfacePoint,
    response: Response,
    polarization: Polarization,
    src: &Source,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
    work: &mut Work,
) -> Mueller {
    point_shafted(
        recv,
        response,
        polarization,
        src,
        geometry,
        check_visibility,
        acc,
        false,
        work,
    )
    .0
}

/// The point integral with the occluders of the point's own shaft ([`shaft`]), the
/// penumbra measured where `track_penumbra`.
#[allow(clippy::too_many_arguments)]
fn point_shafted(
    recv: &SurfacePoint,
    response: Response,
    polarization: Polarization,
    src: &Source,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
    track_penumbra: bool,
    work: &mut Work,
) -> (Mueller, Cut) {
    let (occ, check_visibility) = shaft(
        geometry,
        check_visibility,
        &point_region(recv.position),
        recv.normal,
        recv.on,
        src,
    );
    point_among_counted(
        recv,
        response,
        polarization,
        src,
        geometry,
        &occ,
        check_visibility,
        acc,
        track_penumbra,
        work,
    )
}

/// [`point_from_source`] with the occluders found already for a region that holds the
/// receiving point ([`Geometry::occluders`] of that region and the source: a superset of
/// the point's own), Θ tested against them unless they are none. The luminaire
/// refinement's trial points share their element's this way.
pub fn point_from_source_among(
    recv: &SurfacePoint,
    response: Response,
    polarization: Polarization,
    src: &Source,
    geometry: &Geometry,
    occ: &Occluders,
    acc: &Accuracy,
) -> Mueller {
    point_among_counted(
        recv,
        response,
        polarization,
        src,
        geometry,
        occ,
        !occ.none(),
        acc,
        false,
        &mut Work::default(),
    )
    .0
}

#[allow(clippy::too_many_arguments)]
fn point_among_counted(
    recv: &SurfacePoint,
    response: Response,
    polarization: Polarization,
    src: &Source,
    geometry: &Geometry,
    occ: &Occluders,
    check_visibility: bool,
    acc: &Accuracy,
    track_penumbra: bool,
    work: &mut Work,
) -> (Mueller, Cut) {
    let (m, cut) = point_within(
        recv,
        response,
        polarization,
        src,
        &geometry.integration_pieces(src.on, &src.region),
        occ,
        check_visibility,
        acc,
        acc.max_cells_per_point,
        track_penumbra,
        work,
    );
    work.record(cut.exhausted, cut.unresolved, m[(0, 0)]);
    (m, cut)
}

/// Depth to which the pieces of a source cut by the receiving point's plane
/// ([`Region::front_of`], eq. 70) are always split: the triangles of the cut take the
/// collapsed Gauss rule, which the distance/size thresholds (tuned on parallelograms)
/// leave ~2e-4 off for a wall lamp across a tilted detector's horizon; split twice they
/// are within 1.2e-6 of the closed form (eq. 67 over the cut polygon).
pub const CLIPPED_SPLIT: u32 = 2;

/// Above this many pieces of a source cut by the receiving point's plane, their rays are
/// tested against the point's own shaft ([`Occluders::narrowed_to_point`]).
const CLIPPED_SHAFT_PIECES: usize = 8;

/// What may stand between a receiving region (a point as a region of zero size) and the
/// source when Θ is in doubt (`check_visibility`), and whether rays are still needed:
/// nothing (Θ = 1 throughout, no rays), a few parts (every ray of the integral tests
/// those), or every part (rays walk the BVH).
fn shaft<'g>(
    geometry: &'g Geometry,
    check_visibility: bool,
    region: &Region,
    normal: DVec3,
    on: &[usize],
    src: &Source,
) -> (Occluders<'g>, bool) {
    if !check_visibility {
        return (geometry.every_part(), false);
    }
    let occ = geometry.occluders(region, normal, on, &src.region, src.normal, src.on);
    let check = !occ.none();
    (occ, check)
}

/// What a budget cut short in one point's integral.
#[derive(Clone, Copy, Debug, Default)]
struct Cut {
    exhausted: bool,
    /// The (0, 0) contribution of the cells integrated whole for want of budget.
    unresolved: f64,
    /// Whether `penumbra` is measured (corners tested, hidden points' transfers formed).
    track: bool,
    /// The (0, 0) entry with Θ = 1 of the cells integrated with Θ per point whose
    /// corners and Gauss points were partly hidden
    /// ([`point_from_source_with_penumbra`]).
    penumbra: f64,
}

/// The integral over the source with at most `allowance` cells (cells added to `work`),
/// over `exposed`, the source's exposed pieces (`Geometry::exposed`: Θ = 0 where a solid
/// covers it, eq. 52), found once by the caller for all its receiver points.
#[allow(clippy::too_many_arguments)]
fn point_within(
    recv: &SurfacePoint,
    response: Response,
    polarization: Polarization,
    src: &Source,
    exposed: &[Region],
    occ: &Occluders,
    check_visibility: bool,
    acc: &Accuracy,
    allowance: u64,
    track_penumbra: bool,
    work: &mut Work,
) -> (Mueller, Cut) {
    let mut sum = Mueller::zeros();
    let max_depth = match response {
        Response::Detector | Response::DetectorIn(_) => detector_depth(recv, src, acc),
        Response::Surface(_) => acc.max_inner_depth,
    };
    let mut budget = allowance.max(1);
    let mut cut = Cut {
        track: track_penumbra,
        ..Cut::default()
    };
    // Only what lies in front of the receiving point's plane is integrated (eq. 70); no
    // allocation where every piece lies wholly in front.
    let mut clipped: Option<Vec<Region>> = None;
    for (i, piece) in exposed.iter().enumerate() {
        match piece.front_of(recv.position, recv.normal) {
            Front::Whole => {
                if let Some(c) = &mut clipped {
                    c.push(*piece);
                }
            }
            other => {
                let c = clipped.get_or_insert_with(|| exposed[..i].to_vec());
                if let Front::Pieces(p) = other {
                    c.extend(p);
                }
            }
        }
    }
    let first_split = if clipped.is_some() { CLIPPED_SPLIT } else { 0 };
    // A source cut by the point's plane is many pieces (a disk sector about 190, eq. 70),
    // each with its own rays: test them against the point's own shaft, a subset of the
    // receiving region's with the same Θ, which is often empty (a mesh's facet whose
    // plane crosses a ceiling lamp sees it past its neighbours, which lie behind it).
    let narrowed;
    let (occ, check_visibility) = match &clipped {
        Some(c) if check_visibility && c.len() > CLIPPED_SHAFT_PIECES => {
            narrowed = occ.narrowed_to_point(
                recv.position,
                recv.normal,
                recv.on,
                &src.region,
                src.normal,
                src.on,
            );
            (&narrowed, !narrowed.none())
        }
        _ => (occ, check_visibility),
    };
    for piece in clipped.as_deref().unwrap_or(exposed) {
        let split = first_split.max(if !check_visibility {
            0
        } else if acc.shadow_probe > acc.min_shadow_depth
            && probe_hides(recv, src, piece, occ, acc.shadow_probe)
        {
            acc.shadow_probe
        } else {
            acc.min_shadow_depth
        });
        inner(
            recv,
            response,
            polarization,
            src,
            piece,
            occ,
            check_visibility,
            acc,
            max_depth,
            split,
            0,
            &mut budget,
            &mut cut,
            &mut sum,
        );
    }
    let used = allowance.max(1) - budget;
    work.cells += used;
    work.max_block_cells = work.max_block_cells.max(used);
    (sum, cut)
}

/// Whether some point of a (2^p + 1)² grid over `region` is hidden from `recv` (see
/// [`Accuracy::shadow_probe`]). Points behind either end (k = 0) are not tested.
fn probe_hides(
    recv: &SurfacePoint,
    src: &Source,
    region: &Region,
    occ: &Occluders,
    p: u32,
) -> bool {
    let m = 1usize << p.min(8);
    let step = 1.0 / m as f64;
    (0..=m).any(|a| {
        (0..=m).any(|b| {
            let q = region.point(a as f64 * step, b as f64 * step);
            let facing =
                src.normal.dot(recv.position - q) > 0.0 && recv.normal.dot(q - recv.position) > 0.0;
            facing && !occ.visible(recv.position, recv.on, q, src.on)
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
    occ: &Occluders,
    check_visibility: bool,
    acc: &Accuracy,
    max_depth: u32,
    split: u32,
    depth: u32,
    budget: &mut u64,
    cut: &mut Cut,
    sum: &mut Mueller,
) {
    *budget = budget.saturating_sub(1);
    // Four more cells must fit in the budget for this one to be split.
    let can_split = *budget >= 4;
    let c = region.centroid();
    let d = region.diameter();
    // The cells split near frame poles do not depend on the material or the mode, so that
    // every transport mode and every material integrates at the same points (a sweep's
    // basis then reproduces separate solves to rounding).
    let ratio = if region.too_wide()
        || depth < split
        || (depth < max_depth
            && pole_cell_splits(recv, src, acc, depth, d)
            && holds_frame_pole(recv, response, src, region, c, d))
    {
        0.0
    } else {
        gap(recv.position, c, d) / d
    };
    let rule = order_for(ratio, &acc.thresholds);
    if acc.closed_form_near_field && !check_visibility && rule.is_none() {
        if let Some(col) = closed_form(recv, response, polarization, src, region) {
            for i in 0..4 {
                sum[(i, 0)] += col[i];
            }
            return;
        }
    }
    let refine = |budget: &mut u64, cut: &mut Cut, sum: &mut Mueller| {
        for sub in region.split_adaptive() {
            inner(
                recv,
                response,
                polarization,
                src,
                &sub,
                occ,
                check_visibility,
                acc,
                max_depth,
                split,
                depth + 1,
                budget,
                cut,
                sum,
            );
        }
    };
    // Whether the rules asked for a split that the budget refused.
    let mut forced = false;
    let order = match rule {
        Some(n) => n,
        None if depth >= max_depth => 6,
        None if can_split => return refine(budget, cut, sum),
        None => {
            forced = true;
            6
        }
    };
    // Every Gauss point known to see the source (no ray needed again).
    let mut all_seen = false;
    if check_visibility && depth < acc.max_shadow_depth {
        // A shadow edge crossing the cell: refine where the visibility changes, since a
        // Gauss rule cannot integrate a discontinuity.
        // The corners are tested too: an edge between a corner and the outermost Gauss
        // point would otherwise go unnoticed.
        let (mut seen, mut hidden) = (false, false);
        let mut test = |p: DVec3| {
            if occ.visible(recv.position, recv.on, p, src.on) {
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
            if can_split {
                return refine(budget, cut, sum);
            }
            forced = true;
        } else {
            all_seen = true;
        }
    }
    let check_points = check_visibility && !all_seen;
    // The penumbra of eq. 69: whether this cell's tested points (corners and Gauss points)
    // are partly hidden, and its (0, 0) integral with Θ = 1.
    let track = cut.track && check_points;
    let (mut seen_points, mut hidden_points, mut open) = (0u32, 0u32, 0.0);
    if track {
        for (s, t) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            if occ.visible(recv.position, recv.on, region.point(s, t), src.on) {
                seen_points += 1;
            } else {
                hidden_points += 1;
            }
        }
    }
    let before = sum[(0, 0)];
    let source_point = |p: DVec3| SurfacePoint {
        position: p,
        normal: src.normal,
        tangent: src.tangent,
        on: src.on,
    };
    // Where only the intensity can travel into the receiver, or only (1, 0, 0, 0) leaves
    // the source, the first column T·(1, 0, 0, 0)ᵀ is all that is formed, with no frames
    // (eq. 65; for an intensity-only receiver it is (ρ11 k, 0, 0, 0)).
    if response.intensity_only(polarization) || src.unpolarized {
        let mut col = Stokes::zeros();
        region.for_each_gauss(order, |p, w| {
            let Some((k, cos_i)) = kernel(recv, &source_point(p)) else {
                return;
            };
            if track {
                open += unpolarized_transfer(response, polarization, cos_i, k)[0] * w;
            }
            if check_points && !occ.visible(recv.position, recv.on, p, src.on) {
                hidden_points += 1;
                return;
            }
            seen_points += 1;
            col += unpolarized_transfer(response, polarization, cos_i, k) * w;
        });
        for i in 0..4 {
            sum[(i, 0)] += col[i];
        }
    } else {
        region.for_each_gauss(order, |p, w| {
            let Some(l) = response.link(recv, &source_point(p)) else {
                return;
            };
            if track {
                open += transfer(response, polarization, Direction::Forward, &l)[(0, 0)] * w;
            }
            if check_points && !occ.visible(recv.position, recv.on, p, src.on) {
                hidden_points += 1;
                return;
            }
            seen_points += 1;
            *sum += transfer(response, polarization, Direction::Forward, &l) * w;
        });
    }
    if track && seen_points > 0 && hidden_points > 0 {
        cut.penumbra += open.abs();
    }
    if forced {
        cut.exhausted = true;
        cut.unresolved += (sum[(0, 0)] - before).abs();
    }
}

/// The first column of ∫_region T dA' in closed form (eq. 67 with eq. 27's constant ρ),
/// where it is exact: a depolarizing surface receiver (ρ independent of the incidence
/// angle, no frames) and a polygon in full view of the point (visibility is the caller's:
/// only unoccluded integrals come here). None otherwise.
fn closed_form(
    recv: &SurfacePoint,
    response: Response,
    polarization: Polarization,
    src: &Source,
    region: &Region,
) -> Option<Stokes> {
    if !matches!(response, Response::Surface(m) if m.is_depolarizing()) {
        return None;
    }
    let (corners, n) = region.polygon()?;
    let f = polygon_kernel_integral(recv, src.normal, &corners[..n])?;
    Some(unpolarized_transfer(response, polarization, 1.0, f))
}

/// Cells smaller than the receiver's height over the source's plane by this factor are no
/// longer split for a frame pole beyond [`Accuracy::max_inner_depth`]
/// ([`pole_cell_splits`]).
pub const POLE_CELL_FRACTION: f64 = 128.0;

/// Whether a cell of diameter `d` at `depth` is split when it holds a frame pole: always
/// within the fixed depth [`Accuracy::max_inner_depth`], and in the extra levels of a
/// detector near the source's plane ([`detector_depth`]) only while the cell is larger
/// than h/[`POLE_CELL_FRACTION`], h the detector's height over the plane (docs/model.md
/// eq. 51's paragraph). A cell of size d ≪ h at the pole carries a share ~(d/h)² of the
/// integral, so the rotation's kink there is negligible, and the distance/size rule alone
/// decides; without this bound every cell beside the foot of a detector 1e-9 under a lamp
/// of radius 0.05 was split down to the resolution of f64 positions (1e-17 m), where
/// their centroids all round to the foot: the cells multiplied by four per level and the
/// budget ran out in the first of the disk's slices, so the detector read a quarter of
/// its irradiance.
fn pole_cell_splits(recv: &SurfacePoint, src: &Source, acc: &Accuracy, depth: u32, d: f64) -> bool {
    depth < acc.max_inner_depth
        || d * POLE_CELL_FRACTION > src.region.plane_distance(recv.position).abs()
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
    let mut work = Work::default();
    region_from_source_counted(
        recv,
        polarization,
        src,
        geometry,
        check_visibility,
        acc,
        &mut work,
    )
}

/// [`region_from_source`] within the budget [`Accuracy::max_cells_per_block`]: the
/// receiver's Gauss points are found first, and each point's source-side integral gets
/// an even share of what the points before it left (at most
/// [`Accuracy::max_cells_per_point`], at least one cell). Cells and any exhausted budget
/// are added to `work`.
pub fn region_from_source_counted(
    recv: &Receiver,
    polarization: Polarization,
    src: &Source,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
    work: &mut Work,
) -> Mueller {
    region_from_source_with_moment(
        recv,
        polarization,
        src,
        geometry,
        check_visibility,
        acc,
        work,
    )
    .0
}

/// [`region_from_source_counted`] and, from the same receiver points, the first moment of
/// the block's first column about the receiver's centroid c,
/// (1/A_recv) ∫_{recv} (x − c) ⊗ K(x)·(1, 0, 0, 0)ᵀ dA (per world axis; docs/model.md
/// eq. 66): what a hierarchical link needs to hand its receiver a slope, not only a mean.
pub fn region_from_source_with_moment(
    recv: &Receiver,
    polarization: Polarization,
    src: &Source,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
    work: &mut Work,
) -> (Mueller, [Stokes; 3]) {
    let mut moment = [Stokes::zeros(); 3];
    // Quick rejection: the source wholly behind the receiver's plane or vice versa.
    let (_, hi) = src.region.plane_extent(recv.region.anchor(), recv.normal);
    let (_, hi2) = recv.region.plane_extent(src.region.anchor(), src.normal);
    let scale = recv.region.diameter().max(src.region.diameter());
    if hi <= 1e-12 * scale || hi2 <= 1e-12 * scale {
        return (Mueller::zeros(), moment);
    }
    let (occ, check_visibility) = shaft(
        geometry,
        check_visibility,
        &recv.region,
        recv.normal,
        recv.on,
        src,
    );
    let src_c = src.region.centroid();
    let src_d = src.region.diameter();
    let recv_c = recv.region.centroid();
    // Over the receiver's exposed part only (Θ = 0 where a solid covers it, eq. 52), but
    // divided by its whole area A_i (eq. 24): a Gauss rule over the whole region would
    // weigh the covered part by whichever of its points happen to fall there.
    let mut points = Vec::new();
    let max_outer = outer_depth(recv, src, acc);
    for piece in geometry.integration_pieces(recv.on, &recv.region).iter() {
        outer(piece, src_c, src_d, acc, max_outer, 0, &mut points);
    }
    let src_exposed = geometry.integration_pieces(src.on, &src.region);
    let mut sum = Mueller::zeros();
    // Each added receiver-side level has up to four times the points, and the block's
    // budget grows with them.
    let mut left = acc.max_cells_per_block << (2 * (max_outer - acc.max_outer_depth));
    let (mut exhausted, mut unresolved) = (false, 0.0);
    let n = points.len() as u64;
    let start = work.cells;
    for (i, (p, w)) in points.into_iter().enumerate() {
        let allowance = (left / (n - i as u64)).clamp(1, acc.max_cells_per_point);
        let rp = SurfacePoint {
            position: p,
            normal: recv.normal,
            tangent: recv.tangent,
            on: recv.on,
        };
        let before = work.cells;
        let (block, cut) = point_within(
            &rp,
            Response::Surface(recv.material),
            polarization,
            src,
            &src_exposed,
            &occ,
            check_visibility,
            acc,
            allowance,
            false,
            work,
        );
        left = left.saturating_sub(work.cells - before);
        exhausted |= cut.exhausted;
        unresolved += cut.unresolved * w;
        sum += block * w;
        let d = p - recv_c;
        let col = block.column(0) * w;
        for (m, dk) in moment.iter_mut().zip(d.to_array()) {
            *m += col * dk;
        }
    }
    work.record(exhausted, unresolved, sum[(0, 0)]);
    work.max_block_cells = work.max_block_cells.max(work.cells - start);
    let area = recv.region.area();
    (sum / area, moment.map(|m| m / area))
}

/// The receiver-side rule: the Gauss points (and weights) of the receiving region, split
/// near the source.
fn outer(
    region: &Region,
    src_c: DVec3,
    src_d: f64,
    acc: &Accuracy,
    max_depth: u32,
    depth: u32,
    points: &mut Vec<(DVec3, f64)>,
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
        None if depth >= max_depth => acc.outer_leaf_order,
        None => {
            for sub in region.split_adaptive() {
                outer(&sub, src_c, src_d, acc, max_depth, depth + 1, points);
            }
            return;
        }
    };
    region.for_each_gauss(order, |p, w| points.push((p, w)));
}

/// What a photometric point source `ps` of normalized Stokes state `state` sends into a
/// point `recv` as `response` receives it (eq. 78): T·s_e·I(ω) with the kernel cos θ/d²
/// (R·s_e·I(ω)·cos θ/d² into a detector), times Θ (tested when `check_visibility`).
pub fn point_from_point_source(
    recv: &SurfacePoint,
    response: Response,
    polarization: Polarization,
    ps: &PointSource,
    state: &Stokes,
    geometry: &Geometry,
    check_visibility: bool,
) -> Stokes {
    let src = ps.surface_point();
    let Some(pl) = response.point_link(recv, &src) else {
        return Stokes::zeros();
    };
    let i = ps.intensity_toward(pl.direction);
    if i <= 0.0 {
        return Stokes::zeros();
    }
    if check_visibility && !geometry.visible(recv.position, recv.on, ps.position, &[]) {
        return Stokes::zeros();
    }
    let t = transfer(response, polarization, Direction::Forward, &pl.link);
    t * (*state * i)
}

/// The receiver-side levels a point source's region integral may add where the
/// visibility changes between a cell's Gauss points (a shadow edge crosses it), beyond
/// the distance rule's depth.
pub const POINT_SHADOW_LEVELS: u32 = 3;

/// (1/A_recv) ∫_recv T(r ← r_s)·s_e·I(ω(r))·Θ dA: a photometric point source's term
/// B_lum of a receiving region (eq. 78 integrated as eq. 24 does), over the receiver's
/// exposed pieces by the receiver-side rule of the luminaires (distance/size ratio
/// thresholds, split to [`Accuracy::max_outer_depth`] plus
/// [`Accuracy::near_plane_outer_levels`] levels), and cells whose Gauss points disagree
/// on Θ split [`POINT_SHADOW_LEVELS`] levels further.
#[allow(clippy::too_many_arguments)]
pub fn region_from_point_source(
    recv: &Receiver,
    polarization: Polarization,
    ps: &PointSource,
    state: &Stokes,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
    work: &mut Work,
) -> Stokes {
    // The source behind the receiver's plane: nothing arrives.
    if (ps.position - recv.region.anchor()).dot(recv.normal) <= 0.0 {
        return Stokes::zeros();
    }
    let max_depth = acc.max_outer_depth + acc.near_plane_outer_levels;
    let mut sum = Stokes::zeros();
    let start = work.cells;
    for piece in geometry.integration_pieces(recv.on, &recv.region).iter() {
        sum += point_source_cell(
            piece,
            recv,
            polarization,
            ps,
            state,
            geometry,
            check_visibility,
            acc,
            max_depth,
            0,
            work,
        );
    }
    work.max_block_cells = work.max_block_cells.max(work.cells - start);
    sum / recv.region.area()
}

#[allow(clippy::too_many_arguments)]
fn point_source_cell(
    region: &Region,
    recv: &Receiver,
    polarization: Polarization,
    ps: &PointSource,
    state: &Stokes,
    geometry: &Geometry,
    check_visibility: bool,
    acc: &Accuracy,
    max_depth: u32,
    depth: u32,
    work: &mut Work,
) -> Stokes {
    let c = region.centroid();
    let d = region.diameter();
    let ratio = if region.too_wide() {
        0.0
    } else {
        gap(c, ps.position, d) / d
    };
    let split = |work: &mut Work| {
        let mut s = Stokes::zeros();
        for sub in region.split_adaptive() {
            s += point_source_cell(
                &sub,
                recv,
                polarization,
                ps,
                state,
                geometry,
                check_visibility,
                acc,
                max_depth,
                depth + 1,
                work,
            );
        }
        s
    };
    let order = match order_for(ratio, &acc.thresholds) {
        Some(n) => n,
        None if depth >= max_depth => acc.outer_leaf_order,
        None => return split(work),
    };
    work.cells += 1;
    let response = Response::Surface(recv.material);
    let (mut sum, mut seen, mut hidden) = (Stokes::zeros(), 0usize, 0usize);
    region.for_each_gauss(order, |p, w| {
        let rp = SurfacePoint {
            position: p,
            normal: recv.normal,
            tangent: recv.tangent,
            on: recv.on,
        };
        let visible = !check_visibility || geometry.visible(p, recv.on, ps.position, &[]);
        if visible {
            seen += 1;
            sum += point_from_point_source(&rp, response, polarization, ps, state, geometry, false)
                * w;
        } else {
            hidden += 1;
        }
    });
    if seen > 0 && hidden > 0 && depth < max_depth + POINT_SHADOW_LEVELS {
        return split(work);
    }
    sum
}
