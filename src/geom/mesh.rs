//! The stored mesh layout of a part: how its region was cut into patches, the mapping
//! between a patch's index and its cell, and the patch containing a point in O(1).
//!
//! The cut and the numbering are those of [`Region::grid`]:
//!
//! - a parallelogram origin + s·e1 + t·e2 is cut into n1 × n2 parallelograms; cell
//!   (i, j) (i along e1, j along e2) is patch j·n1 + i;
//! - a triangle v0 + u·e1 + v·e2 is cut into n² triangles; row j (along e2) holds, for
//!   i = 0 .. n − j, the upright triangle (i, j) and, if i + j + 1 < n, the flipped one
//!   beside it, so that cell (i, j, flipped) is patch (2nj − j²) + 2i + flipped. A mesh
//!   face left whole ("one patch per face") is the case n = 1;
//! - a disk sector is cut into rings × sectors (rings of equal area, sectors of equal
//!   angle); cell (ring, sector) is patch ring·sectors + sector.

use crate::geom::region::Region;
use glam::DVec3;
use std::f64::consts::PI;
use std::ops::Range;

/// How a part is cut into patches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// A parallelogram cut n1 (along e1) × n2 (along e2).
    Grid { n1: usize, n2: usize },
    /// A triangle cut into n² triangles (n = 1: the triangle itself).
    Triangles { n: usize },
    /// A disk sector cut into rings (equal area) × sectors (equal angle).
    Polar { rings: usize, sectors: usize },
}

/// The cell of one patch in its part's [`Layout`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cell {
    /// Grid: along e1. Triangles: along e1. Polar: the ring (from the centre).
    pub i: usize,
    /// Grid: along e2. Triangles: the row along e2. Polar: the sector (from th0).
    pub j: usize,
    /// Triangles only: the flipped triangle of the pair (i, j).
    pub flipped: bool,
}

/// What [`PatchLayout::locate`] needs, precomputed from the part's region.
#[derive(Clone, Copy, Debug)]
enum Frame {
    /// origin and the dual basis (a1, a2) of the edges (e1, e2): q·a1 = s, q·a2 = t.
    Affine { origin: DVec3, a1: DVec3, a2: DVec3 },
    /// Centre, in-plane axes, r0², the area step of the rings, th0 and the angle step.
    Polar {
        center: DVec3,
        u: DVec3,
        v: DVec3,
        a0: f64,
        da: f64,
        th0: f64,
        dth: f64,
    },
}

/// The stored layout of one part: its [`Layout`], where its patches start in the scene's
/// patch list (they are contiguous), and what locating a point needs.
#[derive(Clone, Debug)]
pub struct PatchLayout {
    pub layout: Layout,
    /// Index of the part's first patch: its patches are `first .. first + len()`.
    pub first: usize,
    frame: Frame,
}

/// The dual basis (a1, a2) of (e1, e2) in their plane: ai·ej = δij.
pub fn dual_basis(e1: DVec3, e2: DVec3) -> (DVec3, DVec3) {
    let (a, b, c) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let det = a * c - b * b;
    ((e1 * c - e2 * b) / det, (e2 * a - e1 * b) / det)
}

/// The cell of coordinate x (in cell units) among n, clamped to 0 .. n − 1.
#[inline]
fn cell(x: f64, n: usize) -> usize {
    if x <= 0.0 {
        0
    } else {
        (x as usize).min(n - 1)
    }
}

impl Layout {
    /// The layout that fits `region` with `n1` × `n2` divisions, as [`Region::grid`]
    /// reads them (triangles use n1 only; sectors n1 rings × n2 sectors).
    pub fn for_region(region: &Region, n1: usize, n2: usize) -> Layout {
        let (n1, n2) = (n1.max(1), n2.max(1));
        match region {
            Region::Parallelogram { .. } => Layout::Grid { n1, n2 },
            Region::Triangle { .. } => Layout::Triangles { n: n1 },
            Region::Sector { .. } => Layout::Polar {
                rings: n1,
                sectors: n2,
            },
        }
    }

    /// The number of patches.
    pub fn len(&self) -> usize {
        match *self {
            Layout::Grid { n1, n2 } => n1 * n2,
            Layout::Triangles { n } => n * n,
            Layout::Polar { rings, sectors } => rings * sectors,
        }
    }

    /// Never: every layout has at least one patch.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The (part-local) index of a cell.
    pub fn index(&self, c: Cell) -> usize {
        match *self {
            Layout::Grid { n1, .. } => c.j * n1 + c.i,
            Layout::Triangles { n } => 2 * n * c.j - c.j * c.j + 2 * c.i + c.flipped as usize,
            Layout::Polar { sectors, .. } => c.i * sectors + c.j,
        }
    }

    /// The cell of a (part-local) index `k < len()`.
    pub fn cell(&self, k: usize) -> Cell {
        debug_assert!(k < self.len());
        match *self {
            Layout::Grid { n1, .. } => Cell {
                i: k % n1,
                j: k / n1,
                flipped: false,
            },
            Layout::Triangles { n } => {
                // Row j starts at n² − (n − j)²: the largest such start ≤ k.
                let rest = n * n - k; // > (n − j − 1)², ≤ (n − j)²
                let mut m = (rest as f64).sqrt().ceil() as usize;
                while m * m < rest {
                    m += 1;
                }
                while m > 0 && (m - 1) * (m - 1) >= rest {
                    m -= 1;
                }
                let j = n - m;
                let r = k - (2 * n * j - j * j);
                Cell {
                    i: r / 2,
                    j,
                    flipped: r % 2 == 1,
                }
            }
            Layout::Polar { sectors, .. } => Cell {
                i: k / sectors,
                j: k % sectors,
                flipped: false,
            },
        }
    }
}

impl PatchLayout {
    /// The layout of a part with `region`, cut as `layout`, whose first patch is `first`.
    /// Panics if the layout does not fit the kind of region.
    pub fn new(region: &Region, layout: Layout, first: usize) -> PatchLayout {
        let frame = match (*region, layout) {
            (Region::Parallelogram { origin, e1, e2 }, Layout::Grid { .. })
            | (Region::Triangle { v0: origin, e1, e2 }, Layout::Triangles { .. }) => {
                let (a1, a2) = dual_basis(e1, e2);
                Frame::Affine { origin, a1, a2 }
            }
            (
                Region::Sector {
                    center,
                    u,
                    v,
                    r0,
                    r1,
                    th0,
                    th1,
                },
                Layout::Polar { rings, sectors },
            ) => Frame::Polar {
                center,
                u,
                v,
                a0: r0 * r0,
                da: (r1 * r1 - r0 * r0) / rings as f64,
                th0,
                dth: (th1 - th0) / sectors as f64,
            },
            (r, l) => panic!("layout {l:?} does not fit region {r:?}"),
        };
        PatchLayout {
            layout,
            first,
            frame,
        }
    }

    /// The patches of `region` in layout order (index k is patch `first + k`).
    pub fn cut(region: &Region, layout: Layout) -> Vec<Region> {
        match layout {
            Layout::Grid { n1, n2 } => region.grid(n1, n2),
            Layout::Triangles { n } => region.grid(n, n),
            Layout::Polar { rings, sectors } => region.grid(rings, sectors),
        }
    }

    /// The number of patches of the part.
    pub fn len(&self) -> usize {
        self.layout.len()
    }

    /// Never: every part has at least one patch.
    pub fn is_empty(&self) -> bool {
        self.layout.is_empty()
    }

    /// The scene indices of the part's patches.
    pub fn patches(&self) -> Range<usize> {
        self.first..self.first + self.len()
    }

    /// The scene index of the patch at `cell`.
    pub fn index(&self, c: Cell) -> usize {
        self.first + self.layout.index(c)
    }

    /// The cell of the part's patch with scene index `patch`.
    pub fn cell(&self, patch: usize) -> Cell {
        self.layout.cell(patch - self.first)
    }

    /// The scene index of the patch that contains `p`, a point of the part (in its
    /// plane; points just outside, by rounding, go to the nearest cell). O(1).
    #[inline]
    pub fn locate(&self, p: DVec3) -> usize {
        self.first + self.locate_local(p)
    }

    #[inline]
    fn locate_local(&self, p: DVec3) -> usize {
        match (self.frame, self.layout) {
            (Frame::Affine { origin, a1, a2 }, Layout::Grid { n1, n2 }) => {
                let q = p - origin;
                let i = cell(q.dot(a1) * n1 as f64, n1);
                let j = cell(q.dot(a2) * n2 as f64, n2);
                j * n1 + i
            }
            (Frame::Affine { origin, a1, a2 }, Layout::Triangles { n }) => {
                let q = p - origin;
                let (x, y) = (q.dot(a1) * n as f64, q.dot(a2) * n as f64);
                let j = cell(y, n);
                let mut i = cell(x, n);
                if i + j > n - 1 {
                    i = n - 1 - j;
                }
                let flipped = (x - i as f64) + (y - j as f64) > 1.0 && i + j + 1 < n;
                self.layout.index(Cell { i, j, flipped })
            }
            (
                Frame::Polar {
                    center,
                    u,
                    v,
                    a0,
                    da,
                    th0,
                    dth,
                },
                Layout::Polar { rings, sectors },
            ) => {
                let q = p - center;
                let (x, y) = (q.dot(u), q.dot(v));
                let i = cell((x * x + y * y - a0) / da, rings);
                let mut th = y.atan2(x);
                while th < th0 {
                    th += 2.0 * PI;
                }
                let j = cell((th - th0) / dth, sectors);
                i * sectors + j
            }
            _ => unreachable!("frame and layout are built together"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::region::disk;

    fn shapes() -> Vec<(Region, Vec<Layout>)> {
        let quad = Region::Parallelogram {
            origin: DVec3::new(0.1, -0.2, 0.3),
            e1: DVec3::new(1.0, 0.2, 0.0),
            e2: DVec3::new(0.3, 0.0, 0.8),
        };
        let tri = Region::Triangle {
            v0: DVec3::new(0.0, 0.0, 3.0),
            e1: DVec3::new(1.0, 0.0, 0.0),
            e2: DVec3::new(0.2, 0.9, 0.2),
        };
        let d = disk(
            DVec3::new(0.0, 0.0, 5.0),
            DVec3::new(0.2, 0.1, 1.0).normalize(),
            0.5,
            DVec3::X,
        );
        let annulus = Region::Sector {
            center: DVec3::ZERO,
            u: DVec3::X,
            v: DVec3::Y,
            r0: 0.2,
            r1: 1.0,
            th0: 0.5,
            th1: 2.0,
        };
        let grids = vec![
            Layout::Grid { n1: 1, n2: 1 },
            Layout::Grid { n1: 5, n2: 5 },
            Layout::Grid { n1: 3, n2: 7 },
        ];
        let tris = vec![
            Layout::Triangles { n: 1 },
            Layout::Triangles { n: 2 },
            Layout::Triangles { n: 5 },
        ];
        let polar = vec![
            Layout::Polar {
                rings: 1,
                sectors: 1,
            },
            Layout::Polar {
                rings: 3,
                sectors: 12,
            },
            Layout::Polar {
                rings: 2,
                sectors: 5,
            },
        ];
        vec![
            (quad, grids),
            (tri, tris),
            (d, polar.clone()),
            (annulus, polar),
        ]
    }

    #[test]
    fn index_and_cell_are_inverse() {
        for (_, layouts) in shapes() {
            for l in layouts {
                for k in 0..l.len() {
                    assert_eq!(l.index(l.cell(k)), k, "{l:?} {k}");
                }
            }
        }
    }

    #[test]
    fn layout_counts_match_the_cut() {
        for (r, layouts) in shapes() {
            for l in layouts {
                assert_eq!(PatchLayout::cut(&r, l).len(), l.len(), "{l:?}");
            }
        }
    }

    #[test]
    fn locate_of_each_patch_centroid_returns_that_patch() {
        for (r, layouts) in shapes() {
            for l in layouts {
                let first = 17;
                let pl = PatchLayout::new(&r, l, first);
                for (k, p) in PatchLayout::cut(&r, l).iter().enumerate() {
                    assert_eq!(pl.locate(p.centroid()), first + k, "{r:?} {l:?}");
                    assert_eq!(pl.cell(first + k), l.cell(k));
                }
            }
        }
    }

    #[test]
    fn locate_finds_the_containing_patch_of_random_points() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for (r, layouts) in shapes() {
            for l in layouts {
                let pl = PatchLayout::new(&r, l, 0);
                let cut = PatchLayout::cut(&r, l);
                for _ in 0..2000 {
                    let x = r.point(uniform(), uniform());
                    let k = pl.locate(x);
                    assert!(
                        cut[k].contains_planar(x, 1e-9),
                        "{l:?}: {x} not in patch {k}"
                    );
                }
            }
        }
    }
}
