//! The element quadtrees: one tree per planar part, refined by [`Region::split4`].
//!
//! **Invariant (docs/model.md §10, eqs. 44–45): one exit-frame reference per part.** An
//! element has no normal or tangent of its own: it is always read through its part's
//! normal and tangent ([`Hierarchy::normal`], [`Hierarchy::tangent`]). The exit meridian
//! frame of a direction then depends only on the direction and the part, so the Stokes
//! radiosities of a parent and of its children are vectors in identical frames, and
//! push–pull is plain copying (push, eq. 45) and area-weighted summing (pull, eq. 44),
//! with no rotation. Children are stored after their parent (index order is a
//! topological order), which the pull (reverse order) and the push (forward order) use.

use crate::geom::region::Region;
use crate::optics::stokes::Stokes;
use crate::scene::Scene;
use glam::DVec3;

/// A Stokes vector's first moment about a centroid, one Stokes vector per world axis:
/// M = (1/A) ∫ (x − x_e) B(x) dA (docs/model.md eq. 59).
pub type Moment = [Stokes; 3];

/// Σ_k m_k d_k: a per-axis first moment or slope (eqs. 59, 66) applied to the offset `d`
/// (the linear field it describes, at d from its centre).
#[inline]
pub fn field_at(m: &Moment, d: DVec3) -> Stokes {
    m[0] * d.x + m[1] * d.y + m[2] * d.z
}

/// One node of a part's quadtree.
#[derive(Clone, Debug)]
pub struct Element {
    pub part: usize,
    pub region: Region,
    pub area: f64,
    pub depth: u32,
    pub parent: Option<usize>,
    /// The four children once the element is split.
    pub children: Option<[usize; 4]>,
}

/// The forest of element trees, one root per part (the default: no parts).
#[derive(Clone, Debug, Default)]
pub struct Hierarchy {
    pub elements: Vec<Element>,
    /// Root element of each part (index = part).
    pub roots: Vec<usize>,
    /// Normal and tangent of each part: the only frame reference of its elements.
    normals: Vec<DVec3>,
    tangents: Vec<DVec3>,
    /// Largest depth an element may have.
    pub max_depth: u32,
}

impl Hierarchy {
    /// One unsplit root per part of the scene.
    pub fn new(scene: &Scene, max_depth: u32) -> Hierarchy {
        let elements = scene
            .parts
            .iter()
            .enumerate()
            .map(|(i, p)| Element {
                part: i,
                region: p.region,
                area: p.region.area(),
                depth: 0,
                parent: None,
                children: None,
            })
            .collect();
        Hierarchy {
            elements,
            roots: (0..scene.parts.len()).collect(),
            normals: scene.parts.iter().map(|p| p.normal).collect(),
            tangents: scene.parts.iter().map(|p| p.tangent).collect(),
            max_depth,
        }
    }

    pub fn len(&self) -> usize {
        self.elements.len()
    }

    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }

    /// The part's normal (shared by all its elements).
    pub fn normal(&self, e: usize) -> DVec3 {
        self.normals[self.elements[e].part]
    }

    /// The part's tangent: the exit-frame reference of every element of the part.
    pub fn tangent(&self, e: usize) -> DVec3 {
        self.tangents[self.elements[e].part]
    }

    pub fn can_split(&self, e: usize) -> bool {
        let el = &self.elements[e];
        el.children.is_none() && el.depth < self.max_depth
    }

    /// Splits `e` in four (no-op when already split); returns its children.
    pub fn split(&mut self, e: usize) -> [usize; 4] {
        if let Some(c) = self.elements[e].children {
            return c;
        }
        let parent = &self.elements[e];
        let (part, depth) = (parent.part, parent.depth);
        let subs = parent.region.split4();
        let first = self.elements.len();
        for r in subs {
            self.elements.push(Element {
                part,
                region: r,
                area: r.area(),
                depth: depth + 1,
                parent: Some(e),
                children: None,
            });
        }
        let c = [first, first + 1, first + 2, first + 3];
        self.elements[e].children = Some(c);
        c
    }

    /// The leaves (the unknowns), in element order.
    pub fn leaves(&self) -> Vec<usize> {
        (0..self.len())
            .filter(|&e| self.elements[e].children.is_none())
            .collect()
    }

    /// Pull (eq. 44): the radiosity of every element from its leaves' values
    /// (`leaf_values[k]` belongs to `leaves[k]`), B_parent = Σ (A_c / A_parent) B_c.
    pub fn pull(&self, leaves: &[usize], leaf_values: &[Stokes]) -> Vec<Stokes> {
        let mut b = vec![Stokes::zeros(); self.len()];
        for (&e, v) in leaves.iter().zip(leaf_values) {
            b[e] = *v;
        }
        for e in (0..self.len()).rev() {
            if let Some(c) = self.elements[e].children {
                let a = self.elements[e].area;
                let mut s = Stokes::zeros();
                for ci in c {
                    s += b[ci] * (self.elements[ci].area / a);
                }
                b[e] = s;
            }
        }
        b
    }

    /// Per element e, W_e = Σ_c (A_c / A_e) M_c over its children c (zero for a leaf),
    /// M_c the first moment of the leaves' radiosities below c about c's centroid, from
    /// the pulled radiosities `b` (eq. 59). Leaves are uniform, so M = 0 there, and
    /// M_e = W_e + Σ_c (A_c / A_e)(x_c − x_e) B_c up the tree.
    pub fn within_moments(&self, b: &[Stokes]) -> Vec<Moment> {
        let zero = [Stokes::zeros(); 3];
        let mut full = vec![zero; self.len()];
        let mut within = vec![zero; self.len()];
        for e in (0..self.len()).rev() {
            if let Some(c) = self.elements[e].children {
                let (a, xe) = (self.elements[e].area, self.elements[e].region.centroid());
                let (mut w, mut m) = (zero, zero);
                for ci in c {
                    let ac = self.elements[ci].area / a;
                    let d = self.elements[ci].region.centroid() - xe;
                    for k in 0..3 {
                        w[k] += full[ci][k] * ac;
                        m[k] += full[ci][k] * ac + b[ci] * (ac * d[k]);
                    }
                }
                within[e] = w;
                full[e] = m;
            }
        }
        within
    }

    /// Push (eq. 45): every element's value becomes the sum of its own and its ancestors'
    /// (what an element gathered is copied, unchanged, to all its descendants).
    pub fn push(&self, gathered: &mut [Stokes]) {
        for e in 0..self.len() {
            if let Some(p) = self.elements[e].parent {
                let g = gathered[p];
                gathered[e] += g;
            }
        }
    }

    /// Push with slopes (eq. 66): element e gathered the mean `gathered[e]` and the slope
    /// `slopes[e]` (per world axis, in its part's plane); a child c receives its parent's
    /// value at its own centroid, B_p + Σ_k Γ_p,k (x_c − x_p)_k, and the parent's slope, so
    /// every leaf ends with the sum over its ancestors of their linear fields at its
    /// centroid (its mean over the leaf, the fields being linear). Flux is kept: the
    /// children's centroids weighted by their areas average to the parent's.
    pub fn push_with_slopes(&self, gathered: &mut [Stokes], slopes: &mut [Moment]) {
        for e in 0..self.len() {
            if let Some(p) = self.elements[e].parent {
                let d = self.elements[e].region.centroid() - self.elements[p].region.centroid();
                let (g, sp) = (gathered[p], slopes[p]);
                gathered[e] += g + field_at(&sp, d);
                for k in 0..3 {
                    slopes[e][k] += sp[k];
                }
            }
        }
    }

    /// The leaf of part `part`'s tree containing the point `p` of its plane (the nearest
    /// child by centroid where rounding leaves a point between children).
    pub fn locate(&self, part: usize, p: DVec3) -> usize {
        let mut e = self.roots[part];
        while let Some(c) = self.elements[e].children {
            e = c
                .into_iter()
                .find(|&ci| self.elements[ci].region.contains_planar(p, 1e-9))
                .unwrap_or_else(|| {
                    *c.iter()
                        .min_by(|&&a, &&b| {
                            let da = (self.elements[a].region.centroid() - p).length();
                            let db = (self.elements[b].region.centroid() - p).length();
                            da.total_cmp(&db)
                        })
                        .expect("four children")
                });
        }
        e
    }
}
