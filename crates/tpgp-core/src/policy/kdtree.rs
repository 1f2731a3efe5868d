//! An exact k-nearest-neighbour index over the lengthscale-scaled training inputs of one frame.
//!
//! Built once at model load; a query allocates nothing (the sorted candidate list lives in
//! the caller's workspace, the traversal stack on the call stack) and visits every node at
//! most once, so its work is bounded by the tree size. Depth first, nearer child first; each
//! leaf is one contiguous block of coordinate columns (plus the points' values and indices),
//! so its distances are one vectorised pass. Exactness, including ties, is part of the contract: the result is the first `k`
//! training points in the order (squared scaled distance, training index), the same set a
//! full scan sorted that way returns. Two things make that hold in floating point:
//! - a point's distance is always computed the same way (sum over coordinates in index order
//!   of `(q_c - y_c)^2`), in the tree and in any brute force;
//! - a subtree's lower bound is the distance to its tight bounding box computed in the same
//!   coordinate order; rounding is monotone, so the bound never exceeds the computed distance
//!   of a point inside, and a subtree is skipped only when its bound is *strictly* worse than
//!   the current k-th candidate (an equal bound may still hide a tie with a lower index).

/// Points per leaf. Leaves are full (only the last one may be short), so a leaf scan is a
/// fixed-length loop over coordinate columns that the compiler vectorises.
pub(crate) const LEAF_SIZE: usize = 16;

/// Largest point dimension (3 spatial coordinates + phi).
pub(crate) const MAX_DIM: usize = 4;

/// Marks an internal node in [`Node::leaf`].
const NO_LEAF: usize = usize::MAX;

/// Traversal stack size: one entry per tree level, and halving splits keep the depth far
/// below this for any N that fits in memory.
const MAX_DEPTH: usize = 64;

#[derive(Debug, Clone, Copy)]
struct Node {
    /// Tight bounding box of this node's points (first D entries used).
    lo: [f64; MAX_DIM],
    hi: [f64; MAX_DIM],
    /// Internal nodes: the right child (the left child is the next node, preorder).
    right: usize,
    /// Leaves: index in [`KdTree::leaves`]; [`NO_LEAF`] for internal nodes.
    leaf: usize,
    /// Leaves: number of real points (the rest is padding).
    len: usize,
}

/// The points of one leaf by coordinate, with their values and training indices: one
/// contiguous block, so a visit streams a few adjacent cache lines.
#[derive(Debug, Clone)]
#[repr(C, align(64))]
struct Leaf {
    /// Coordinate c of the i-th point at `[c][i]` (first D columns used).
    cols: [[f64; LEAF_SIZE]; MAX_DIM],
    /// The value each point carries (phi for the policy).
    value: [f64; LEAF_SIZE],
    /// Training index of each point (padding: `usize::MAX`).
    index: [usize; LEAF_SIZE],
}

/// One candidate of a k-NN query: squared scaled distance, training index and the value the
/// point carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Neighbour {
    /// Squared distance in lengthscale-scaled space.
    pub dist2: f64,
    /// Row of the training sample in [`crate::model::LocalPolicy::inputs`].
    pub index: usize,
    /// The point's value given to [`KdTree::build`].
    pub value: f64,
}

impl Neighbour {
    /// No candidate: what an unused slot holds.
    pub(crate) const EMPTY: Neighbour =
        Neighbour { dist2: f64::INFINITY, index: usize::MAX, value: 0.0 };

    /// Strict order (distance, then index): ties go to the lower index.
    #[inline(always)]
    fn before(&self, other: &Neighbour) -> bool {
        self.dist2 < other.dist2 || (self.dist2 == other.dist2 && self.index < other.index)
    }
}

/// Squared distance between two scaled points, summed over coordinates in index order.
#[cfg(test)]
fn dist2(a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for (x, y) in a.iter().zip(b) {
        let d = x - y;
        s += d * d;
    }
    s
}

/// k-d tree over N points of dimension D <= [`MAX_DIM`] (row-major, already scaled).
#[derive(Debug, Clone)]
pub(crate) struct KdTree {
    dim: usize,
    /// The points in leaf order; the short last leaf is padded with zeros that are never
    /// offered.
    leaves: Vec<Leaf>,
    /// Preorder: a node's left child follows it.
    nodes: Vec<Node>,
    depth: usize,
}

impl KdTree {
    /// Build over `points` (N x `dim`, row-major), point i carrying `values[i]` (0 where
    /// `values` is short). Returns an empty tree (every query finds nothing) unless
    /// 1 <= `dim` <= [`MAX_DIM`].
    pub(crate) fn build(points: &[f64], dim: usize, values: &[f64]) -> KdTree {
        let valid = (1..=MAX_DIM).contains(&dim);
        let n = if valid { points.len() / dim } else { 0 };
        let mut order: Vec<usize> = (0..n).collect();
        let mut tree = KdTree { dim, leaves: Vec::new(), nodes: Vec::new(), depth: 0 };
        if n > 0 {
            tree.build_node(points, &mut order, 0, 1);
        }
        let empty = Leaf {
            cols: [[0.0; LEAF_SIZE]; MAX_DIM],
            value: [0.0; LEAF_SIZE],
            index: [usize::MAX; LEAF_SIZE],
        };
        tree.leaves = vec![empty; n.div_ceil(LEAF_SIZE)];
        for (slot, &i) in order.iter().enumerate() {
            let leaf = &mut tree.leaves[slot / LEAF_SIZE];
            let lane = slot % LEAF_SIZE;
            for c in 0..dim {
                leaf.cols[c][lane] = points[i * dim + c];
            }
            leaf.value[lane] = values.get(i).copied().unwrap_or(0.0);
            leaf.index[lane] = i;
        }
        tree
    }

    /// Recursively build the node over `order` (which sits at `start` in the final
    /// permutation, a multiple of [`LEAF_SIZE`]); returns the node id.
    fn build_node(
        &mut self,
        points: &[f64],
        order: &mut [usize],
        start: usize,
        depth: usize,
    ) -> usize {
        let dim = self.dim;
        self.depth = self.depth.max(depth);
        let id = self.nodes.len();
        // Tight bounding box of this node's points.
        let mut lo = [f64::INFINITY; MAX_DIM];
        let mut hi = [f64::NEG_INFINITY; MAX_DIM];
        for &i in order.iter() {
            for c in 0..dim {
                let v = points[i * dim + c];
                lo[c] = lo[c].min(v);
                hi[c] = hi[c].max(v);
            }
        }
        let leaf = if order.len() <= LEAF_SIZE { start / LEAF_SIZE } else { NO_LEAF };
        self.nodes.push(Node { lo, hi, right: 0, leaf, len: order.len() });
        if leaf != NO_LEAF {
            return id;
        }
        let mut axis = 0;
        for c in 1..dim {
            if hi[c] - lo[c] > hi[axis] - lo[axis] {
                axis = c;
            }
        }
        // Split near the median but on a leaf boundary, so that every leaf but the last is
        // full.
        let mid = order.len().div_ceil(LEAF_SIZE) / 2 * LEAF_SIZE;
        order.select_nth_unstable_by(mid, |&a, &b| {
            points[a * dim + axis].total_cmp(&points[b * dim + axis]).then(a.cmp(&b))
        });
        let (left_ids, right_ids) = order.split_at_mut(mid);
        self.build_node(points, left_ids, start, depth + 1);
        let right = self.build_node(points, right_ids, start + mid, depth + 1);
        self.nodes[id].right = right;
        id
    }

    /// Number of indexed points.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.leaves.iter().flat_map(|l| l.index).filter(|&i| i != usize::MAX).count()
    }

    /// Depth of the tree (levels a query descends).
    #[cfg(test)]
    pub(crate) fn depth(&self) -> usize {
        self.depth
    }

    /// The `best.len()` nearest points to `q` (scaled, length D), sorted by (distance,
    /// index) into `best`. When there are fewer points than `best.len()`, the tail is left
    /// as [`Neighbour::EMPTY`]; returns how many entries are real.
    ///
    /// Always inlined, so that inside a SIMD dispatch (`pulp::Arch::dispatch`) the leaf
    /// scans are compiled, and vectorised, for that instruction set.
    #[inline(always)]
    pub(crate) fn nearest(&self, q: &[f64], best: &mut [Neighbour]) -> usize {
        if best.is_empty() || self.nodes.is_empty() || q.len() != self.dim {
            return 0;
        }
        let filled = match self.dim {
            1 => self.search::<1>(q, best),
            2 => self.search::<2>(q, best),
            3 => self.search::<3>(q, best),
            4 => self.search::<4>(q, best),
            _ => 0,
        };
        for slot in best.iter_mut().skip(filled) {
            *slot = Neighbour::EMPTY;
        }
        filled
    }

    /// Squared distance from `q` to node `id`'s bounding box, in coordinate order (a
    /// coordinate inside the box adds an exact 0).
    #[inline(always)]
    fn box_dist2<const D: usize>(&self, id: usize, q: &[f64; D]) -> f64 {
        let Some(node) = self.nodes.get(id) else { return f64::INFINITY };
        let mut s = 0.0;
        for ((x, l), h) in q.iter().zip(&node.lo).zip(&node.hi) {
            let d = (l - x).max(x - h).max(0.0);
            s += d * d;
        }
        s
    }

    /// Depth-first, nearer child first, with an explicit stack; `best[..filled]` stays
    /// sorted. Returns how many candidates were found.
    #[inline(always)]
    fn search<const D: usize>(&self, q: &[f64], best: &mut [Neighbour]) -> usize {
        let mut qa = [0.0; D];
        qa.copy_from_slice(&q[..D]);
        let q = &qa;
        let k = best.len();
        let mut filled = 0;
        let mut worst = f64::INFINITY;
        let mut stack = [(0usize, 0.0f64); MAX_DEPTH];
        let mut sp = 0;
        let (mut id, mut bound) = (0, self.box_dist2(0, q));
        loop {
            // A subtree is skipped only when strictly worse: an equal bound may hide a tie
            // with a lower index.
            if bound <= worst {
                let Some(node) = self.nodes.get(id) else { break };
                if node.leaf == NO_LEAF {
                    let (l, r) = (id + 1, node.right);
                    let (bl, br) = (self.box_dist2(l, q), self.box_dist2(r, q));
                    let (near, nb, far, fb) =
                        if bl <= br { (l, bl, r, br) } else { (r, br, l, bl) };
                    if fb <= worst && sp < MAX_DEPTH {
                        stack[sp] = (far, fb);
                        sp += 1;
                    }
                    (id, bound) = (near, nb);
                    continue;
                }
                let Some(leaf) = self.leaves.get(node.leaf) else { break };
                // Distances of the whole leaf, column by column: per point the same sum in
                // coordinate order as a full scan computes.
                let mut d2 = [0.0f64; LEAF_SIZE];
                for (col, &qc) in leaf.cols.iter().zip(q) {
                    for (s, y) in d2.iter_mut().zip(col) {
                        let t = qc - y;
                        *s += t * t;
                    }
                }
                let points = d2.iter().zip(&leaf.index).zip(&leaf.value).take(node.len);
                for ((&dist2, &index), &value) in points {
                    if dist2 <= worst {
                        let c = Neighbour { dist2, index, value };
                        filled = offer(best, filled, c);
                        if filled == k {
                            worst = best[k - 1].dist2;
                        }
                    }
                }
            }
            if sp == 0 {
                break;
            }
            sp -= 1;
            (id, bound) = stack[sp];
        }
        filled
    }
}

/// Insert `c` into the sorted `best[..filled]` (dropping the last when full and `c` comes
/// before it); returns the new fill.
#[inline(always)]
fn offer(best: &mut [Neighbour], filled: usize, c: Neighbour) -> usize {
    let k = best.len();
    let (mut i, filled) = if filled < k {
        (filled, filled + 1)
    } else if k > 0 && c.before(&best[k - 1]) {
        (k - 1, k)
    } else {
        return filled;
    };
    while i > 0 && c.before(&best[i - 1]) {
        best[i] = best[i - 1];
        i -= 1;
    }
    best[i] = c;
    filled
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brute(points: &[f64], dim: usize, q: &[f64], k: usize) -> Vec<Neighbour> {
        let mut all: Vec<Neighbour> = points
            .chunks_exact(dim)
            .enumerate()
            .map(|(index, p)| Neighbour { dist2: dist2(q, p), index, value: index as f64 })
            .collect();
        all.sort_by(|a, b| a.dist2.total_cmp(&b.dist2).then(a.index.cmp(&b.index)));
        all.truncate(k);
        all
    }

    #[test]
    fn matches_brute_force_with_ties() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for &(n, dim, k, grid) in
            &[(500, 3, 10, false), (700, 4, 7, true), (5, 3, 10, false), (1, 2, 1, false)]
        {
            // On a coarse grid many points coincide or sit symmetrically: exact ties.
            let coord = |rng: &mut ChaCha8Rng| {
                let v: f64 = rng.random_range(-1.0..1.0);
                if grid { (v * 3.0).round() / 3.0 } else { v }
            };
            let points: Vec<f64> = (0..n * dim).map(|_| coord(&mut rng)).collect();
            let values: Vec<f64> = (0..n).map(|i| i as f64).collect();
            let tree = KdTree::build(&points, dim, &values);
            assert_eq!(tree.len(), n);
            let mut heap = vec![Neighbour::EMPTY; k];
            for _ in 0..300 {
                let q: Vec<f64> = (0..dim).map(|_| coord(&mut rng) * 1.3).collect();
                let got = tree.nearest(&q, &mut heap);
                let want = brute(&points, dim, &q, k);
                assert_eq!(got, want.len());
                assert_eq!(&heap[..got], &want[..]);
            }
        }
    }

    #[test]
    fn depth_is_logarithmic() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let points: Vec<f64> = (0..10_000 * 4).map(|_| rng.random::<f64>()).collect();
        let tree = KdTree::build(&points, 4, &[]);
        assert!(tree.depth() <= 12, "depth {}", tree.depth());
    }
}
