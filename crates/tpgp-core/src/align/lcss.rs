//! The longest common subsequence of two point sequences (paper Algorithm 1), optionally
//! banded; the table is kept between pairs so that aligning a set allocates it once.

use std::ops::Range;

use nalgebra::Vector3;

/// Whether element pair `(p, q)` lies inside the band: `|p ny / nx - q| <= band`, in
/// integers `|p ny - q nx| <= band nx`.
fn in_band(p: usize, q: usize, nx: usize, ny: usize, band: Option<usize>) -> bool {
    band.is_none_or(|b| {
        (p as u128 * ny as u128).abs_diff(q as u128 * nx as u128) <= b as u128 * nx as u128
    })
}

/// Columns `lo..hi` of row `p` inside the band (see [`in_band`]).
fn band_columns(p: usize, nx: usize, ny: usize, band: Option<usize>) -> (usize, usize) {
    let Some(b) = band else { return (0, ny) };
    if nx == ny {
        // The common case needs no division (which for u128 costs more than a row of cells).
        return (p.saturating_sub(b).min(ny), p.saturating_add(b).saturating_add(1).min(ny));
    }
    let (centre, reach, nx128) = (p as u128 * ny as u128, b as u128 * nx as u128, nx as u128);
    let lo = if centre > reach { (centre - reach).div_ceil(nx128) } else { 0 };
    let hi = (centre + reach) / nx128 + 1;
    // Both are at most about ny + band, so they fit back into usize.
    let fit = |v: u128| usize::try_from(v).unwrap_or(usize::MAX).min(ny);
    (fit(lo), fit(hi))
}

/// Result of an LCSS: its length and the matched index pairs.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Lcss {
    /// Number of matched pairs.
    pub length: usize,
    /// Matched `(i, j)` (0-based, index into the first and second sequence), strictly
    /// increasing in both.
    pub path: Vec<(usize, usize)>,
}

/// The LCSS dynamic-programming table, kept between pairs so it is allocated once.
#[derive(Debug, Default)]
pub(super) struct Table {
    cells: Vec<u32>,
    /// Scratch: the matching columns of the current row.
    hits: Vec<usize>,
    nx: usize,
    ny: usize,
    band: Option<usize>,
}

impl Table {
    /// Fill for sequences of lengths `nx`, `ny` (Algorithm 1, lines 5-16). Returns false,
    /// leaving an empty table, when it cannot be allocated.
    fn fill(
        &mut self,
        nx: usize,
        ny: usize,
        band: Option<usize>,
        mut matches: impl FnMut(usize, usize) -> bool,
    ) -> bool {
        self.fill_rows(nx, ny, band, |p, cols, hits| hits.extend(cols.filter(|&q| matches(p, q))))
    }

    /// [`Table::fill`] with the matches given a row at a time: `row_hits(p, cols, hits)` pushes
    /// onto `hits`, in increasing order, every `q` in `cols` for which element `p` of X matches
    /// element `q` of Y (so a caller can test a whole row at once).
    pub(super) fn fill_rows(
        &mut self,
        nx: usize,
        ny: usize,
        band: Option<usize>,
        mut row_hits: impl FnMut(usize, Range<usize>, &mut Vec<usize>),
    ) -> bool {
        let Some(size) = (nx + 1).checked_mul(ny + 1) else {
            self.clear();
            return false;
        };
        if self.cells.len() != size {
            self.clear();
            if self.cells.try_reserve(size).is_err() {
                return false;
            }
            self.cells.resize(size, 0);
        }
        (self.nx, self.ny, self.band) = (nx, ny, band);
        let w = ny + 1;
        // Every cell but row 0 and column 0 is overwritten below.
        self.cells[..w].fill(0);
        let mut hits = std::mem::take(&mut self.hits);
        for i in 1..=nx {
            let (lo, hi) = band_columns(i - 1, nx, ny, band);
            hits.clear();
            row_hits(i - 1, lo..hi, &mut hits);
            let (done, rest) = self.cells.split_at_mut(i * w);
            let prev = &done[(i - 1) * w..];
            let cur = &mut rest[..w];
            cur[0] = 0;
            // Cell j holds the prefixes of lengths (i, j): elements (i - 1, j - 1). Off a match
            // L[i][j] = max(L[i-1][j], L[i][j-1]); rows never decrease along j and grow by at
            // most one per row, so that is max(L[i-1][j], value at the last match of this row)
            // and only the matches need a sequential step.
            let mut last = 0;
            let mut from = 1;
            for &q in &hits {
                let j = q + 1;
                for (c, &u) in cur[from..j].iter_mut().zip(&prev[from..j]) {
                    *c = u.max(last);
                }
                last = prev[j - 1] + 1;
                cur[j] = last;
                from = j + 1;
            }
            for (c, &u) in cur[from..].iter_mut().zip(&prev[from..]) {
                *c = u.max(last);
            }
        }
        self.hits = hits;
        true
    }

    fn clear(&mut self) {
        self.cells.clear();
        (self.nx, self.ny) = (0, 0);
    }

    fn value(&self, i: usize, j: usize) -> u32 {
        self.cells[i * (self.ny + 1) + j]
    }

    /// LCSS length of the filled table.
    fn length(&self) -> usize {
        if self.cells.is_empty() { 0 } else { self.value(self.nx, self.ny) as usize }
    }

    /// Traceback (Algorithm 1, lines 19-30) into `path`, increasing; `matches` must be the
    /// predicate the table was filled with (re-evaluated on the path, as the paper does).
    ///
    /// With `transposed`, trace the table as if it had been filled for `(Y, X)`: the table of
    /// LCSS(Y, X) is the transpose of that of LCSS(X, Y) (the band is symmetric when
    /// `nx == ny`), and only the tie rule of the traceback differs. Pairs are then `(j, i)`.
    pub(super) fn trace(
        &self,
        transposed: bool,
        mut matches: impl FnMut(usize, usize) -> bool,
        path: &mut Vec<(usize, usize)>,
    ) {
        path.clear();
        if self.cells.is_empty() {
            return;
        }
        let (mut i, mut j) = (self.nx, self.ny);
        while i > 0 && j > 0 {
            if in_band(i - 1, j - 1, self.nx, self.ny, self.band) && matches(i - 1, j - 1) {
                path.push(if transposed { (j - 1, i - 1) } else { (i - 1, j - 1) });
                i -= 1;
                j -= 1;
            } else if transposed {
                // Up in the transposed table is left here.
                if self.value(i, j - 1) > self.value(i - 1, j) {
                    j -= 1;
                } else {
                    i -= 1;
                }
            } else if self.value(i - 1, j) > self.value(i, j - 1) {
                i -= 1;
            } else {
                j -= 1;
            }
        }
        path.reverse();
    }
}

/// Longest common subsequence of two sequences of lengths `nx`, `ny` (paper Algorithm 1).
///
/// `matches(i, j)` says whether element `i` of the first and `j` of the second are similar.
/// With `band = Some(b)`, pairs with `|i ny / nx - j| > b` never match (but the table still
/// propagates the maximum through them), so the result is still a valid common subsequence;
/// `None` is the paper's full algorithm. The traceback steps diagonally on a match, else up
/// if `L[i-1][j] > L[i][j-1]`, else left. Memory is `(nx + 1)(ny + 1)` u32; if that cannot be
/// allocated the result is empty. `matches` is called once per cell inside the band and again
/// along the traceback.
pub fn lcss(
    nx: usize,
    ny: usize,
    band: Option<usize>,
    mut matches: impl FnMut(usize, usize) -> bool,
) -> Lcss {
    let mut table = Table::default();
    table.fill(nx, ny, band, &mut matches);
    let mut path = Vec::new();
    table.trace(false, &mut matches, &mut path);
    Lcss { length: table.length(), path }
}

/// A point sequence stored by coordinate, so the distances from one point to a run of them
/// vectorise.
#[derive(Debug, Default)]
pub(super) struct Track {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
}

impl Track {
    pub(super) fn new<'a>(points: impl Iterator<Item = &'a Vector3<f64>> + Clone) -> Self {
        Self {
            x: points.clone().map(|p| p.x).collect(),
            y: points.clone().map(|p| p.y).collect(),
            z: points.map(|p| p.z).collect(),
        }
    }

    /// Push onto `hits` every `q` in `cols` within `sqrt(threshold_sq)` of `a`; `d2` is scratch.
    pub(super) fn hits(
        &self,
        a: &Vector3<f64>,
        cols: Range<usize>,
        threshold_sq: f64,
        d2: &mut Vec<f64>,
        hits: &mut Vec<usize>,
    ) {
        let (Some(x), Some(y), Some(z)) =
            (self.x.get(cols.clone()), self.y.get(cols.clone()), self.z.get(cols.clone()))
        else {
            return;
        };
        let len = x.len().min(y.len()).min(z.len());
        d2.clear();
        d2.resize(len, 0.0);
        let (x, y, z, d) = (&x[..len], &y[..len], &z[..len], &mut d2[..len]);
        for k in 0..len {
            let (dx, dy, dz) = (a.x - x[k], a.y - y[k], a.z - z[k]);
            d[k] = dx * dx + dy * dy + dz * dz;
        }
        for (k, &v) in d.iter().enumerate() {
            if v <= threshold_sq {
                hits.push(cols.start + k);
            }
        }
    }
}

pub(super) fn within(a: &Vector3<f64>, b: &Vector3<f64>, threshold_sq: f64) -> bool {
    (a - b).norm_squared() <= threshold_sq
}

/// LCSS of two point sequences; points match when their Euclidean distance is at most
/// `threshold`.
pub fn lcss_points(
    x: &[Vector3<f64>],
    y: &[Vector3<f64>],
    threshold: f64,
    band: Option<usize>,
) -> Lcss {
    let t2 = threshold * threshold;
    lcss(x.len(), y.len(), band, |i, j| within(&x[i], &y[j], t2))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Plain O(nx ny) LCSS length for cross-checking.
    fn brute_length(nx: usize, ny: usize, m: &dyn Fn(usize, usize) -> bool) -> usize {
        let mut l = vec![vec![0usize; ny + 1]; nx + 1];
        for i in 1..=nx {
            for j in 1..=ny {
                l[i][j] = if m(i - 1, j - 1) {
                    l[i - 1][j - 1] + 1
                } else {
                    l[i - 1][j].max(l[i][j - 1])
                };
            }
        }
        l[nx][ny]
    }

    #[test]
    fn transposed_trace_equals_swapped_lcss() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            let n = rng.random_range(1..25);
            let x: Vec<u8> = (0..n).map(|_| rng.random_range(0..4)).collect();
            let y: Vec<u8> = (0..n).map(|_| rng.random_range(0..4)).collect();
            let band = if rng.random_bool(0.5) { Some(rng.random_range(0..n)) } else { None };
            let mut t = Table::default();
            assert!(t.fill(n, n, band, |i, j| x[i] == y[j]));
            let mut path = Vec::new();
            t.trace(true, |i, j| x[i] == y[j], &mut path);
            let swapped = lcss(n, n, band, |i, j| y[i] == x[j]);
            assert_eq!(path, swapped.path);
            if band.is_none() {
                assert_eq!(t.length(), brute_length(n, n, &|i, j| x[i] == y[j]));
            }
        }
    }

    #[test]
    fn lcss_band_of_n_equals_unbanded_and_paths_are_valid() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..100 {
            let nx = rng.random_range(0..40);
            let ny = rng.random_range(0..40);
            let x: Vec<u8> = (0..nx).map(|_| rng.random_range(0..3)).collect();
            let y: Vec<u8> = (0..ny).map(|_| rng.random_range(0..3)).collect();
            let m = |i: usize, j: usize| x[i] == y[j];
            let full = lcss(nx, ny, None, m);
            assert_eq!(lcss(nx, ny, Some(nx.max(ny)), m), full);
            assert_eq!(full.length, brute_length(nx, ny, &m));
            // A banded result is a valid common subsequence inside the band, no longer than full.
            let b = rng.random_range(0..10);
            let banded = lcss(nx, ny, Some(b), m);
            assert!(banded.length <= full.length);
            for r in [&full, &banded] {
                assert_eq!(r.path.len(), r.length);
                assert!(r.path.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 < w[1].1));
                assert!(r.path.iter().all(|&(i, j)| m(i, j)));
            }
            for &(i, j) in &banded.path {
                assert!((i as f64 * ny as f64 / nx as f64 - j as f64).abs() <= b as f64 + 1e-9);
            }
        }
    }
}
