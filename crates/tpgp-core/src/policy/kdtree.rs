//! An exact k-nearest-neighbour index over the lengthscale-scaled training inputs of one frame.
//!
//! Built once at model load; a query allocates nothing (the candidate heap lives in the
//! caller's workspace) and visits every node at most once, so its work is bounded by the tree
//! size. Exactness, including ties, is part of the contract: the result is the first `k`
//! training points in the order (squared scaled distance, training index), the same set a
//! full scan sorted that way returns. Two things make that hold in floating point:
//! - a point's distance is always computed the same way (sum over coordinates in index order
//!   of `(q_c - y_c)^2`), in the tree and in any brute force;
//! - a subtree's lower bound is the distance to its tight bounding box computed in the same
//!   coordinate order; rounding is monotone, so the bound never exceeds the computed distance
//!   of a point inside, and a subtree is skipped only when its bound is *strictly* worse than
//!   the current k-th candidate (an equal bound may still hide a tie with a lower index).

/// Points per leaf; small enough that a leaf scan is cheap, large enough to keep the tree shallow.
const LEAF_SIZE: usize = 12;

/// Marks a leaf in [`Node::left`].
const NO_CHILD: usize = usize::MAX;

#[derive(Debug, Clone, Copy)]
struct Node {
    /// Range of this node's points in the permuted arrays.
    start: usize,
    end: usize,
    /// Children (internal nodes only).
    left: usize,
    right: usize,
}

/// One candidate of a k-NN query: squared scaled distance and training index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Neighbour {
    /// Squared distance in lengthscale-scaled space.
    pub dist2: f64,
    /// Row of the training sample in [`crate::model::LocalPolicy::inputs`].
    pub index: usize,
}

impl Neighbour {
    const EMPTY: Neighbour = Neighbour { dist2: f64::INFINITY, index: usize::MAX };

    /// Strict order (distance, then index): ties go to the lower index.
    #[inline]
    fn before(&self, other: &Neighbour) -> bool {
        self.dist2 < other.dist2 || (self.dist2 == other.dist2 && self.index < other.index)
    }
}

/// Squared distance between two scaled points, summed over coordinates in index order.
#[inline]
pub(crate) fn dist2(a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for (x, y) in a.iter().zip(b) {
        let d = x - y;
        s += d * d;
    }
    s
}

/// k-d tree over N points of dimension D (row-major, already scaled).
#[derive(Debug, Clone)]
pub(crate) struct KdTree {
    dim: usize,
    /// Points permuted into leaf order, N x D.
    points: Vec<f64>,
    /// Original training index of each permuted point.
    index: Vec<usize>,
    nodes: Vec<Node>,
    /// Per node: D lower bounds then D upper bounds.
    bounds: Vec<f64>,
    depth: usize,
}

impl KdTree {
    /// Build over `points` (N x `dim`, row-major). `dim` must be at least 1.
    pub(crate) fn build(points: &[f64], dim: usize) -> KdTree {
        let n = points.len() / dim.max(1);
        let mut order: Vec<usize> = (0..n).collect();
        let mut tree = KdTree {
            dim,
            points: Vec::with_capacity(n * dim),
            index: Vec::with_capacity(n),
            nodes: Vec::new(),
            bounds: Vec::new(),
            depth: 0,
        };
        if n > 0 {
            tree.build_node(points, &mut order, 0, 1);
        }
        for &i in &order {
            tree.points.extend_from_slice(&points[i * dim..(i + 1) * dim]);
            tree.index.push(i);
        }
        tree
    }

    /// Recursively build the node over `order` (which sits at `start` in the final
    /// permutation); returns the node id.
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
        self.nodes.push(Node { start, end: start + order.len(), left: NO_CHILD, right: NO_CHILD });
        // Tight bounding box of this node's points.
        let mut lo = vec![f64::INFINITY; dim];
        let mut hi = vec![f64::NEG_INFINITY; dim];
        for &i in order.iter() {
            for c in 0..dim {
                let v = points[i * dim + c];
                lo[c] = lo[c].min(v);
                hi[c] = hi[c].max(v);
            }
        }
        self.bounds.extend_from_slice(&lo);
        self.bounds.extend_from_slice(&hi);
        if order.len() <= LEAF_SIZE {
            return id;
        }
        let mut axis = 0;
        for c in 1..dim {
            if hi[c] - lo[c] > hi[axis] - lo[axis] {
                axis = c;
            }
        }
        let mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&a, &b| {
            points[a * dim + axis].total_cmp(&points[b * dim + axis]).then(a.cmp(&b))
        });
        let (left_ids, right_ids) = order.split_at_mut(mid);
        let left = self.build_node(points, left_ids, start, depth + 1);
        let right = self.build_node(points, right_ids, start + mid, depth + 1);
        self.nodes[id].left = left;
        self.nodes[id].right = right;
        id
    }

    /// Number of indexed points.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.index.len()
    }

    /// Depth of the tree (recursion depth of a query).
    #[cfg(test)]
    pub(crate) fn depth(&self) -> usize {
        self.depth
    }

    /// Squared distance from `q` to node `id`'s bounding box, in coordinate order.
    #[inline]
    fn box_dist2(&self, id: usize, q: &[f64]) -> f64 {
        let b = &self.bounds[id * 2 * self.dim..(id + 1) * 2 * self.dim];
        let (lo, hi) = b.split_at(self.dim);
        let mut s = 0.0;
        for ((x, l), h) in q.iter().zip(lo).zip(hi) {
            let d = if x < l {
                x - l
            } else if x > h {
                x - h
            } else {
                0.0
            };
            s += d * d;
        }
        s
    }

    /// The `heap.len()` nearest points to `q` (scaled, length D), sorted by (distance,
    /// index) into `heap`. When there are fewer points than `heap.len()`, the tail is
    /// left as empty candidates (infinite distance, index `usize::MAX`); returns how many
    /// entries are real.
    pub(crate) fn nearest(&self, q: &[f64], heap: &mut [Neighbour]) -> usize {
        let k = heap.len();
        if k == 0 || self.nodes.is_empty() || q.len() != self.dim {
            return 0;
        }
        let mut state = Search { heap, filled: 0 };
        let root_bound = self.box_dist2(0, q);
        self.search(0, root_bound, q, &mut state);
        let filled = state.filled;
        for slot in state.heap.iter_mut().skip(filled) {
            *slot = Neighbour::EMPTY;
        }
        // Heap sort of the filled part: ascending (distance, index).
        let heap = &mut state.heap[..filled];
        for end in (1..heap.len()).rev() {
            heap.swap(0, end);
            sift_down(&mut heap[..end], 0);
        }
        filled
    }

    fn search(&self, id: usize, bound: f64, q: &[f64], state: &mut Search<'_>) {
        if state.full() && bound > state.worst().dist2 {
            return;
        }
        let node = self.nodes[id];
        if node.left == NO_CHILD {
            let (start, end) = (node.start, node.end);
            let pts = &self.points[start * self.dim..end * self.dim];
            for (row, &index) in pts.chunks_exact(self.dim).zip(&self.index[start..end]) {
                state.offer(Neighbour { dist2: dist2(q, row), index });
            }
            return;
        }
        let (l, r) = (node.left, node.right);
        let (bl, br) = (self.box_dist2(l, q), self.box_dist2(r, q));
        if bl <= br {
            self.search(l, bl, q, state);
            self.search(r, br, q, state);
        } else {
            self.search(r, br, q, state);
            self.search(l, bl, q, state);
        }
    }
}

/// A bounded max-heap of candidates, worst on top.
struct Search<'a> {
    heap: &'a mut [Neighbour],
    filled: usize,
}

impl Search<'_> {
    #[inline]
    fn full(&self) -> bool {
        self.filled == self.heap.len()
    }

    #[inline]
    fn worst(&self) -> Neighbour {
        self.heap[0]
    }

    #[inline]
    fn offer(&mut self, c: Neighbour) {
        if self.filled < self.heap.len() {
            let mut i = self.filled;
            self.heap[i] = c;
            self.filled += 1;
            while i > 0 {
                let parent = (i - 1) / 2;
                if self.heap[parent].before(&self.heap[i]) {
                    self.heap.swap(parent, i);
                    i = parent;
                } else {
                    break;
                }
            }
        } else if c.before(&self.heap[0]) {
            self.heap[0] = c;
            sift_down(self.heap, 0);
        }
    }
}

/// Restore the max-heap property below `i`.
fn sift_down(heap: &mut [Neighbour], mut i: usize) {
    let n = heap.len();
    loop {
        let (l, r) = (2 * i + 1, 2 * i + 2);
        let mut largest = i;
        if l < n && heap[largest].before(&heap[l]) {
            largest = l;
        }
        if r < n && heap[largest].before(&heap[r]) {
            largest = r;
        }
        if largest == i {
            return;
        }
        heap.swap(i, largest);
        i = largest;
    }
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
            .map(|(index, p)| Neighbour { dist2: dist2(q, p), index })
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
            let tree = KdTree::build(&points, dim);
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
        let tree = KdTree::build(&points, 4);
        assert!(tree.depth() <= 12, "depth {}", tree.depth());
    }
}
