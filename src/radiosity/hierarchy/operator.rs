//! The hierarchy as an [`Operator`] over the leaf unknowns: A x = x − K_h x, where
//! K_h x = push(gather(pull(x))): pull the leaves' radiosities up the trees (eq. 44),
//! gather over the links into every element, push what each element gathered down to its
//! leaves (eq. 45). The iterative solvers take it unchanged.

use super::clusters::Clustering;
use super::elements::{field_at, Hierarchy, Moment};
use super::links::Link;
use crate::optics::stokes::Stokes;
use crate::radiosity::operator::Operator;
use nalgebra::{Matrix4, Vector4};
use rayon::prelude::*;

pub struct HierarchicalOperator {
    pub hierarchy: Hierarchy,
    /// Leaf k is element `leaves[k]`.
    pub leaves: Vec<usize>,
    /// Links sorted by receiver; the links into element e are
    /// `links[offsets[e]..offsets[e + 1]]`.
    pub links: Vec<Link>,
    offsets: Vec<usize>,
    /// The cluster tree and the links with a cluster at an end (intensity only,
    /// docs/model.md eqs. 60–63); `None` for an unclustered hierarchy.
    pub clustering: Option<Clustering>,
}

/// Sorts `items` by `key`, moving each item once: the unstable parallel sort runs on
/// (key, index) pairs, and the items are then moved along the cycles of the permutation.
/// Sorting the links (about 330 bytes each) in place moved them many times over: the
/// sort was 7% of the CPU time of the furniture room at `--importance 0.5`. The index
/// breaks ties, so equal keys keep their order (a stable sort); the links' (recv, src)
/// are unique anyway.
fn sort_moving_once<T, K>(items: &mut [T], key: impl Fn(&T) -> K + Sync)
where
    T: Copy + Sync,
    K: Ord + Send,
{
    let mut keys: Vec<(K, usize)> = items
        .par_iter()
        .enumerate()
        .map(|(i, t)| (key(t), i))
        .collect();
    keys.par_sort_unstable();
    // Position k takes the item now at from[k]; a position done is marked from[k] = k.
    let mut from: Vec<usize> = keys.into_iter().map(|(_, i)| i).collect();
    for start in 0..items.len() {
        if from[start] == start {
            continue;
        }
        let first = items[start];
        let mut k = start;
        loop {
            let f = from[k];
            from[k] = k;
            if f == start {
                items[k] = first;
                break;
            }
            items[k] = items[f];
            k = f;
        }
    }
}

impl HierarchicalOperator {
    pub fn new(hierarchy: Hierarchy, links: Vec<Link>) -> HierarchicalOperator {
        Self::with_clusters(hierarchy, links, None)
    }

    /// An operator whose links include the cluster links of `clustering`.
    pub fn with_clusters(
        hierarchy: Hierarchy,
        mut links: Vec<Link>,
        clustering: Option<Clustering>,
    ) -> HierarchicalOperator {
        sort_moving_once(&mut links, |l| (l.recv, l.src));
        debug_assert!(
            links
                .windows(2)
                .all(|w| (w[0].recv, w[0].src) < (w[1].recv, w[1].src)),
            "two links join the same pair"
        );
        let ne = hierarchy.len();
        let mut offsets = vec![0usize; ne + 1];
        for l in &links {
            offsets[l.recv + 1] += 1;
        }
        for e in 0..ne {
            offsets[e + 1] += offsets[e];
        }
        let leaves = hierarchy.leaves();
        HierarchicalOperator {
            hierarchy,
            leaves,
            links,
            offsets,
            clustering,
        }
    }

    pub fn links_into(&self, e: usize) -> &[Link] {
        &self.links[self.offsets[e]..self.offsets[e + 1]]
    }

    /// The leaves' Stokes vectors of a flat unknown vector.
    pub fn leaf_values(&self, x: &[f64]) -> Vec<Stokes> {
        x.chunks_exact(4).map(Stokes::from_column_slice).collect()
    }

    /// The flat unknown vector holding `value_of(e)` for each leaf element e, in leaf
    /// order (the inverse of [`HierarchicalOperator::leaf_values`]).
    pub fn leaf_vector(&self, value_of: impl Fn(usize) -> Stokes) -> Vec<f64> {
        let mut v = Vec::with_capacity(4 * self.leaves.len());
        for &e in &self.leaves {
            v.extend(value_of(e).iter());
        }
        v
    }

    /// K_h x per leaf: pull, gather, push.
    pub fn transport(&self, x: &[f64]) -> Vec<Stokes> {
        let b = self.hierarchy.pull(&self.leaves, &self.leaf_values(x));
        let w = self.hierarchy.within_moments(&b);
        let (mut g, mut slopes): (Vec<Stokes>, Vec<Moment>) = (0..self.hierarchy.len())
            .into_par_iter()
            .map(|e| {
                let mut s = Stokes::zeros();
                let mut m = [Stokes::zeros(); 3];
                for l in self.links_into(e) {
                    let v = l.source_value(&self.hierarchy, &b, &w);
                    s += l.block.apply(&v);
                    for (mk, gk) in m.iter_mut().zip(&l.recv_slope) {
                        *mk += gk * v[0];
                    }
                }
                (s, m)
            })
            .unzip();
        if let Some(c) = &self.clustering {
            c.gather_push(&self.hierarchy, &b, &mut g);
        }
        self.hierarchy.push_with_slopes(&mut g, &mut slopes);
        self.leaves.iter().map(|&e| g[e]).collect()
    }

    /// The area-weighted mean of the leaves below `e` and their first moment about e's
    /// centroid (eq. 59; zero at a leaf).
    fn subtree_stats(
        &self,
        e: usize,
        x: &[f64],
        leaf_of: &dyn Fn(usize) -> usize,
    ) -> (Stokes, Moment) {
        let h = &self.hierarchy;
        match h.elements[e].children {
            None => {
                let k = leaf_of(e);
                (
                    Stokes::from_column_slice(&x[4 * k..4 * k + 4]),
                    [Stokes::zeros(); 3],
                )
            }
            Some(c) => {
                let xe = h.elements[e].region.centroid();
                let (mut s, mut m) = (Stokes::zeros(), [Stokes::zeros(); 3]);
                for ci in c {
                    let a = h.elements[ci].area / h.elements[e].area;
                    let d = h.elements[ci].region.centroid() - xe;
                    let (bc, mc) = self.subtree_stats(ci, x, leaf_of);
                    s += bc * a;
                    for k in 0..3 {
                        m[k] += mc[k] * a + bc * (a * d[k]);
                    }
                }
                (s, m)
            }
        }
    }

    /// Bytes per link and per element, for the memory estimate.
    pub fn bytes_for(links: usize, elements: usize) -> u64 {
        (links * std::mem::size_of::<Link>()
            + elements
                * (std::mem::size_of::<super::elements::Element>()
                    + 2 * std::mem::size_of::<Stokes>()
                    + 3 * std::mem::size_of::<Moment>()
                    + 2 * std::mem::size_of::<usize>())) as u64
    }
}

impl Operator for HierarchicalOperator {
    fn name(&self) -> &'static str {
        "hierarchical"
    }

    fn nrows(&self) -> usize {
        4 * self.leaves.len()
    }

    fn apply(&self, x: &[f64], y: &mut [f64]) {
        let g = self.transport(x);
        for (k, gk) in g.iter().enumerate() {
            for c in 0..4 {
                y[4 * k + c] = x[4 * k + c] - gk[c];
            }
        }
    }

    /// No element links to its own part: the diagonal blocks are the identity.
    fn block_diagonal(&self) -> Vec<Matrix4<f64>> {
        vec![Matrix4::identity(); self.leaves.len()]
    }

    /// Gathers over the links into leaf i and its ancestors, the sources' radiosities
    /// pulled from `x` on the fly (correct, but far slower than one `apply` per sweep:
    /// prefer jacobi or bicgstab with this operator).
    fn block_row_times(&self, i: usize, x: &[f64]) -> Vector4<f64> {
        let leaf_of = |e: usize| {
            self.leaves
                .binary_search(&e)
                .expect("a leaf element is in the leaf list")
        };
        let mut g = Stokes::zeros();
        let mut e = Some(self.leaves[i]);
        let x_leaf = self.hierarchy.elements[self.leaves[i]].region.centroid();
        while let Some(el) = e {
            let d = x_leaf - self.hierarchy.elements[el].region.centroid();
            for l in self.links_into(el) {
                let h = &self.hierarchy;
                let within = || {
                    let mut w = [Stokes::zeros(); 3];
                    for ci in h.elements[l.src].children.into_iter().flatten() {
                        let a = h.elements[ci].area / h.elements[l.src].area;
                        let mc = self.subtree_stats(ci, x, &leaf_of).1;
                        for k in 0..3 {
                            w[k] += mc[k] * a;
                        }
                    }
                    w
                };
                let v = l.source_value_with(h, |e| self.subtree_stats(e, x, &leaf_of).0, within);
                g += l.block.apply(&v);
                g += field_at(&l.recv_slope, d) * v[0];
            }
            e = self.hierarchy.elements[el].parent;
        }
        if let Some(c) = &self.clustering {
            let b_of = |e: usize| self.subtree_stats(e, x, &leaf_of).0[0];
            g[0] += c.row(&self.hierarchy, self.leaves[i], &b_of);
        }
        Vector4::from_column_slice(&x[4 * i..4 * i + 4]) - g
    }

    fn memory_bytes(&self) -> u64 {
        Self::bytes_for(self.links.len(), self.hierarchy.len())
            + self.clustering.as_ref().map_or(0, |c| {
                Clustering::bytes_for(c.links.len(), c.tree.order.len()) + c.table_bytes_used()
            })
    }
}

#[cfg(test)]
mod tests {
    use super::sort_moving_once;
    use rand::seq::SliceRandom;
    use rand::SeedableRng;

    /// The permutation's cycles put every item where the sort of its key says (several
    /// cycles, fixed points, one long cycle), equal keys in their old order: against the
    /// standard library's stable sort on a key with ties (13 values), which it can only
    /// match if every item moved to its own place.
    #[test]
    fn sorting_by_moving_once_gives_the_sorted_order() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        for n in [0usize, 1, 2, 3, 17, 1000] {
            let mut items: Vec<(u32, u32)> = (0..n as u32).map(|i| (i % 13, i)).collect();
            items.shuffle(&mut rng);
            let mut want = items.clone();
            want.sort_by_key(|t| t.0);
            sort_moving_once(&mut items, |t| t.0);
            assert_eq!(items, want, "n = {n}");
        }
        // Already sorted, and reversed (one cycle per pair).
        let mut items: Vec<u64> = (0..100).collect();
        sort_moving_once(&mut items, |&t| t);
        assert_eq!(items, (0..100).collect::<Vec<_>>());
        items.reverse();
        sort_moving_once(&mut items, |&t| t);
        assert_eq!(items, (0..100).collect::<Vec<_>>());
    }
}
