//! Alignment of demonstrations (paper section IV-B, appendix A): resample, find alignment
//! points with LCSS (Algorithms 1 and 2), and warp each demonstration's time onto a common
//! progress variable phi in [0, 1].
//!
//! What differs from the paper, and why:
//! - Every demonstration is first resampled uniformly in time to [`AlignConfig::samples`]
//!   points, so the match threshold and the band mean the same in every demonstration.
//! - The LCSS can be banded (Sakoe-Chiba, as in the original LCSS of Vlachos et al.); cells
//!   outside the band never match but still propagate the maximum, so every banded result is
//!   a valid common subsequence.
//! - Alignment point = *arrival*, not the paper's "most frequent index, ties -> last". The
//!   traceback of Algorithm 1 prefers the latest indices, so inside a dwell the late samples
//!   collect the most matches and "ties -> last" lands on the departure. We count, per index,
//!   the partners whose LCSS path with the sequences *or* with their time reversal (whose
//!   traceback prefers the earliest indices) contains it, which removes that bias; take the
//!   best-supported run of indices; and within it the first sample that is within a quarter of
//!   the threshold of the run's slowest sample (the dwell). The run itself begins as soon as
//!   the demonstration is within the threshold of the others, several samples early on a
//!   decelerating approach. Arrival is what the local policy must reproduce (where the motion
//!   converges); samples inside a dwell are stationary, so how their phi spreads costs nothing.
//! - Guard: a point is accepted only if it is matched by at least [`AlignConfig::min_share`]
//!   of the other demonstrations; a frame for which fewer than half the demonstrations get a
//!   point is unvisited (no knot). The paper's rule returns an arbitrary index there.
//! - Warps are piecewise linear through the knots, strictly monotone with a minimum gap; a
//!   demonstration whose points are out of order drops the fewest knots needed.

use std::ops::Range;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::demo::{DemoError, Demonstration, validate_set};

/// Largest accepted [`AlignConfig::samples`]: the DP table is `(n + 1)^2` u32 (64 MiB here).
pub const MAX_SAMPLES: usize = 4096;

/// With more demonstrations than this plus one, each demonstration is compared against this
/// many others (spread evenly over the set) instead of all of them: the cost is then linear,
/// not quadratic, in the number of demonstrations, and the vote is still over many partners.
/// All pairs of 100 demonstrations (3 frames, n = 100) take about 0.3 s, so up to 101 every
/// pair is compared.
pub const MAX_PARTNERS: usize = 100;

/// Settings of the alignment step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlignConfig {
    /// Length n every demonstration is resampled to (uniformly in time) before LCSS.
    pub samples: usize,
    /// LCSS match distance as a fraction of the median demonstration path length.
    ///
    /// The default 0.04 is about four resampled steps of travel at the average speed of a
    /// demonstration of 100 samples: large enough to absorb the centimetre-level scatter of
    /// where human demonstrations grasp, small enough that unrelated parts of two
    /// trajectories (which only cross) collect few matches.
    pub threshold: f64,
    /// Half-width of the Sakoe-Chiba band as a fraction of `samples`; 1.0 means unbanded.
    pub band: f64,
    /// Share of the other demonstrations that must match an alignment point, in (0, 1].
    pub min_share: f64,
}

impl Default for AlignConfig {
    fn default() -> Self {
        Self { samples: 100, threshold: 0.04, band: 0.3, min_share: 0.5 }
    }
}

impl AlignConfig {
    /// Check every field; the error names the offending one.
    pub fn validate(&self) -> Result<(), AlignError> {
        if !(5..=MAX_SAMPLES).contains(&self.samples) {
            return Err(AlignError::BadSamples { got: self.samples, min: 5, max: MAX_SAMPLES });
        }
        let bad = |field, value, expected| Err(AlignError::BadConfig { field, value, expected });
        if !(self.threshold.is_finite() && self.threshold > 0.0) {
            return bad("threshold", self.threshold, "a finite number > 0");
        }
        if !(self.band > 0.0 && self.band <= 1.0) {
            return bad("band", self.band, "a number in (0, 1]");
        }
        if !(self.min_share > 0.0 && self.min_share <= 1.0) {
            return bad("min_share", self.min_share, "a number in (0, 1]");
        }
        Ok(())
    }

    /// The band in samples, `None` when unbanded.
    fn band_samples(&self) -> Option<usize> {
        if self.band >= 1.0 {
            None
        } else {
            // Validated finite and in (0, 1), so the cast is in range.
            Some((self.band * self.samples as f64).round() as usize)
        }
    }
}

/// Why alignment failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AlignError {
    /// Fewer than two demonstrations.
    #[error("alignment needs at least 2 demonstrations, got {got}")]
    TooFewDemos {
        /// Number given.
        got: usize,
    },
    /// `samples` out of range.
    #[error("config field `samples` is {got}; expected an integer in [{min}, {max}]")]
    BadSamples {
        /// Value given.
        got: usize,
        /// Smallest accepted.
        min: usize,
        /// Largest accepted.
        max: usize,
    },
    /// A real-valued config field is out of range or not finite.
    #[error("config field `{field}` is {value}; expected {expected}")]
    BadConfig {
        /// Field name.
        field: &'static str,
        /// Value given.
        value: f64,
        /// What is accepted.
        expected: &'static str,
    },
    /// A demonstration, or the set, is invalid.
    #[error(transparent)]
    Demo(#[from] DemoError),
    /// Warp knots that do not describe a strictly increasing map from [0, 1].
    #[error("warp knot {index} is (phi {phi}, time {time}): {reason}")]
    BadKnot {
        /// Index of the offending knot.
        index: usize,
        /// Its phi.
        phi: f64,
        /// Its time.
        time: f64,
        /// What is wrong.
        reason: &'static str,
    },
}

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
struct Table {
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
    fn fill_rows(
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
    fn trace(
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
struct Track {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
}

impl Track {
    fn new<'a>(points: impl Iterator<Item = &'a Vector3<f64>> + Clone) -> Self {
        Self {
            x: points.clone().map(|p| p.x).collect(),
            y: points.clone().map(|p| p.y).collect(),
            z: points.map(|p| p.z).collect(),
        }
    }

    /// Push onto `hits` every `q` in `cols` within `sqrt(threshold_sq)` of `a`; `d2` is scratch.
    fn hits(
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

fn within(a: &Vector3<f64>, b: &Vector3<f64>, threshold_sq: f64) -> bool {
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

/// Linear interpolation of `values` sampled at strictly increasing `times`, at time `t`,
/// clamped to the first and last value outside the range. NaN `t` gives NaN; empty input gives
/// zero. Only the first `min(times.len(), values.len())` samples are used.
pub fn interpolate(times: &[f64], values: &[Vector3<f64>], t: f64) -> Vector3<f64> {
    let n = times.len().min(values.len());
    let (times, values) = (&times[..n], &values[..n]);
    let (Some(first), Some(last)) = (values.first(), values.last()) else {
        return Vector3::zeros();
    };
    if t.is_nan() {
        return Vector3::repeat(f64::NAN);
    }
    // Index of the first sample strictly after t.
    let k = times.partition_point(|&s| s <= t);
    if k == 0 {
        return *first;
    }
    if k == n {
        return *last;
    }
    let (t0, t1) = (times[k - 1], times[k]);
    let a = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    values[k - 1] + (values[k] - values[k - 1]) * a
}

/// `n` samples of `values` at uniformly spaced times from the first to the last of `times`
/// (linear interpolation). `n == 1` gives the first value; empty input gives an empty vector.
pub fn resample_uniform(times: &[f64], values: &[Vector3<f64>], n: usize) -> Vec<Vector3<f64>> {
    let m = times.len().min(values.len());
    let (Some(&t0), Some(&t1)) = (times[..m].first(), times[..m].last()) else {
        return Vec::new();
    };
    if n == 1 {
        return vec![values[0]];
    }
    (0..n)
        .map(|k| {
            let t = if k + 1 == n { t1 } else { t0 + (t1 - t0) * k as f64 / (n - 1) as f64 };
            interpolate(times, values, t)
        })
        .collect()
}

/// Piecewise-linear, strictly increasing map from progress phi in [0, 1] to the time (seconds)
/// of one demonstration. Serialised as its list of knots, checked again when read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Vec<(f64, f64)>", into = "Vec<(f64, f64)>")]
pub struct Warp {
    knots: Vec<(f64, f64)>,
}

impl Warp {
    /// A warp through `knots` `(phi, time)`: at least two, finite, the first at phi 0 and the
    /// last at phi 1, strictly increasing in both coordinates.
    pub fn new(knots: Vec<(f64, f64)>) -> Result<Self, AlignError> {
        let bad = |index: usize, reason| {
            let (phi, time) = knots.get(index).copied().unwrap_or((f64::NAN, f64::NAN));
            Err(AlignError::BadKnot { index, phi, time, reason })
        };
        if knots.len() < 2 {
            return bad(0, "a warp needs at least two knots");
        }
        for (index, &(phi, time)) in knots.iter().enumerate() {
            if !phi.is_finite() || !time.is_finite() {
                return bad(index, "knots must be finite");
            }
            if index > 0 {
                let (p0, t0) = knots[index - 1];
                if phi <= p0 || time <= t0 {
                    return bad(index, "knots must strictly increase in phi and time");
                }
            }
        }
        if knots[0].0 != 0.0 {
            return bad(0, "the first knot must be at phi = 0");
        }
        if knots[knots.len() - 1].0 != 1.0 {
            return bad(knots.len() - 1, "the last knot must be at phi = 1");
        }
        Ok(Self { knots })
    }

    /// The knots `(phi, time)`, strictly increasing, from `(0, t0)` to `(1, t_end)`.
    pub fn knots(&self) -> &[(f64, f64)] {
        &self.knots
    }

    /// Time (seconds) at progress `phi`, clamped to [0, 1]; NaN gives NaN.
    pub fn time_at(&self, phi: f64) -> f64 {
        piecewise(&self.knots, phi, false)
    }

    /// Progress at `time`, clamped to the demonstration's time span; NaN gives NaN.
    pub fn phi_at(&self, time: f64) -> f64 {
        piecewise(&self.knots, time, true)
    }
}

impl TryFrom<Vec<(f64, f64)>> for Warp {
    type Error = AlignError;
    fn try_from(knots: Vec<(f64, f64)>) -> Result<Self, AlignError> {
        Self::new(knots)
    }
}

impl From<Warp> for Vec<(f64, f64)> {
    fn from(w: Warp) -> Self {
        w.knots
    }
}

/// Evaluate the polyline through `knots` (increasing in both coordinates) at `x`, read as the
/// second coordinate when `inverse`.
fn piecewise(knots: &[(f64, f64)], x: f64, inverse: bool) -> f64 {
    let get = |k: &(f64, f64)| if inverse { (k.1, k.0) } else { (k.0, k.1) };
    let (Some(first), Some(last)) = (knots.first().map(get), knots.last().map(get)) else {
        return f64::NAN;
    };
    if x.is_nan() {
        return f64::NAN;
    }
    if x <= first.0 {
        return first.1;
    }
    if x >= last.0 {
        return last.1;
    }
    // first.0 < x < last.0, so 1 <= k <= len - 1 for increasing knots (clamped regardless).
    let k = knots.partition_point(|kn| get(kn).0 <= x).clamp(1, knots.len() - 1);
    let (a, b) = (get(&knots[k - 1]), get(&knots[k]));
    a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
}

/// Values of a demonstration resampled on the uniform phi grid `0, 1/(m-1), ..., 1` through
/// its warp.
pub fn resample_on_phi(
    warp: &Warp,
    times: &[f64],
    values: &[Vector3<f64>],
    m: usize,
) -> Vec<Vector3<f64>> {
    if m == 1 {
        return vec![interpolate(times, values, warp.time_at(0.0))];
    }
    (0..m).map(|k| interpolate(times, values, warp.time_at(k as f64 / (m - 1) as f64))).collect()
}

/// The aligned demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// `[demo][frame]`: the alignment point, an index into the demo resampled to `samples`
    /// points, or `None` when the guard rejected it or the frame is unvisited.
    pub points: Vec<Vec<Option<usize>>>,
    /// `[frame]`: the common phi that every demo's alignment point for that frame maps to;
    /// `None` for an unvisited frame.
    pub knot_phi: Vec<Option<f64>>,
    /// `[demo]`: its map from phi to time.
    pub warps: Vec<Warp>,
    /// Resampled length n used for LCSS.
    pub samples: usize,
    /// Absolute LCSS match distance used (`threshold` x median path length).
    pub threshold: f64,
}

/// Time of index `idx` of a demonstration resampled uniformly to `n` points.
fn index_time(times: &[f64], idx: usize, n: usize) -> f64 {
    let (t0, t1) = (times.first().copied().unwrap_or(0.0), times.last().copied().unwrap_or(0.0));
    t0 + (t1 - t0) * idx as f64 / (n - 1).max(1) as f64
}

/// The unordered pairs of demonstrations to compare, and how many partners each demonstration
/// gets: all pairs when `nd <= max + 1`, else each demonstration `i` meets `i +- k s (mod nd)`
/// for `k = 1..=max/2` with the stride `s = nd / (max + 1)` spreading partners over the set
/// (recordings in order drift; neighbours alone would be too alike).
fn partner_pairs(nd: usize, max: usize) -> (Vec<(usize, usize)>, usize) {
    if nd <= max + 1 {
        let pairs = (0..nd).flat_map(|i| (i + 1..nd).map(move |j| (i, j))).collect();
        return (pairs, nd.saturating_sub(1));
    }
    let half = (max / 2).max(1);
    let step = (nd / (max + 1)).max(1);
    // Every offset is below nd / 2 (half * step <= nd / 2 - ...), so (i, i + d) and
    // (j, j + d') never name the same unordered pair.
    let pairs = (0..nd).flat_map(|i| (1..=half).map(move |k| (i, (i + k * step) % nd))).collect();
    (pairs, 2 * half)
}

/// The best-supported run of a support profile (how many partners matched each index): the
/// contiguous indices matched by at least `required` partners with the largest total support
/// (ties to the earliest). `None` when no index reaches `required`.
fn best_run(support: &[u32], required: u32) -> Option<Range<usize>> {
    let mut best: Option<(u64, Range<usize>)> = None;
    let mut k = 0;
    while k < support.len() {
        if support[k] < required {
            k += 1;
            continue;
        }
        let start = k;
        let mut sum = 0u64;
        while k < support.len() && support[k] >= required {
            sum += u64::from(support[k]);
            k += 1;
        }
        if best.as_ref().is_none_or(|(s, _)| sum > *s) {
            best = Some((sum, start..k));
        }
    }
    best.map(|(_, run)| run)
}

/// Fraction of the match threshold within which a sample counts as arrived at the run's
/// slowest point. The run starts as soon as a demo comes within the match threshold of the
/// others, which for a slowing approach is several samples before it gets there; much smaller
/// and the noise of a dwell would hide the arrival.
const ARRIVAL_FRACTION: f64 = 0.25;

/// The arrival inside a matched run: the first sample within `r = ARRIVAL_FRACTION *
/// threshold` of the run's slowest sample (inside the dwell when there is one, the slowest
/// part of the passage when there is none). A median or mean of the run would be dragged onto
/// the approach when the dwell is short.
fn arrival(run: Range<usize>, local: &[Vector3<f64>], threshold: f64) -> Option<usize> {
    let pts = local.get(run.clone())?;
    let speed = |i: usize| {
        let a = local[i.saturating_sub(1)];
        let b = local[(i + 1).min(local.len() - 1)];
        (b - a).norm_squared()
    };
    let slowest = run.clone().min_by(|&a, &b| speed(a).total_cmp(&speed(b)))?;
    let c = local[slowest];
    let r2 = (ARRIVAL_FRACTION * threshold).powi(2);
    pts.iter().position(|p| (p - c).norm_squared() <= r2).map(|i| run.start + i)
}

/// Keep the most knots `(phi, time)` (sorted by phi) that form a strictly increasing chain
/// from `(0, t0)` to `(1, t1)` with gaps of at least `gap_phi` and `gap_t`; returns the indices
/// kept (a longest increasing subsequence, ties to the earliest).
fn monotone_subset(
    knots: &[(f64, f64)],
    (t0, t1): (f64, f64),
    gap_phi: f64,
    gap_t: f64,
) -> Vec<usize> {
    let ok = |a: (f64, f64), b: (f64, f64)| b.0 - a.0 >= gap_phi && b.1 - a.1 >= gap_t;
    let n = knots.len();
    // chain[a] = (length of the best chain ending at knot a, predecessor).
    let mut chain: Vec<Option<(usize, Option<usize>)>> = vec![None; n];
    for a in 0..n {
        if !ok((0.0, t0), knots[a]) || !ok(knots[a], (1.0, t1)) {
            continue;
        }
        let mut best = (1, None);
        for b in 0..a {
            match chain[b] {
                Some((len, _)) if ok(knots[b], knots[a]) && len + 1 > best.0 => {
                    best = (len + 1, Some(b));
                }
                _ => {}
            }
        }
        chain[a] = Some(best);
    }
    let mut end: Option<(usize, usize)> = None;
    for (a, c) in chain.iter().enumerate() {
        match c {
            Some((len, _)) if end.is_none_or(|(l, _)| *len > l) => end = Some((*len, a)),
            _ => {}
        }
    }
    let mut kept = Vec::new();
    let mut cur = end.map(|(_, a)| a);
    while let Some(a) = cur {
        kept.push(a);
        cur = chain[a].and_then(|(_, p)| p);
    }
    kept.reverse();
    kept
}

/// Align demonstrations (paper Algorithm 2 plus the warp): alignment points per demo and
/// frame, a common knot phi per visited frame, and one monotone warp phi -> time per demo.
///
/// For each frame, every demonstration (resampled to `samples` points) is moved into that
/// frame and compared by LCSS with every other (or with [`MAX_PARTNERS`] of them for large
/// sets). See the module documentation for how the point is picked and guarded.
pub fn align(demos: &[Demonstration], config: &AlignConfig) -> Result<Alignment, AlignError> {
    config.validate()?;
    if demos.len() < 2 {
        return Err(AlignError::TooFewDemos { got: demos.len() });
    }
    validate_set(demos, 2)?;
    let n = config.samples;
    let nd = demos.len();
    let nf = demos.iter().map(|d| d.frames().len()).min().unwrap_or(0);
    let band = config.band_samples();

    let resampled: Vec<Vec<Vector3<f64>>> =
        demos.iter().map(|d| resample_uniform(d.times(), d.positions(), n)).collect();
    let mut lengths: Vec<f64> = demos.iter().map(|d| d.path_length()).collect();
    lengths.sort_by(f64::total_cmp);
    let median =
        if nd % 2 == 1 { lengths[nd / 2] } else { 0.5 * (lengths[nd / 2 - 1] + lengths[nd / 2]) };
    let threshold = config.threshold * median;
    let t2 = threshold * threshold;

    let (pairs, partners) = partner_pairs(nd, MAX_PARTNERS);
    // Validated min_share in (0, 1]; at least one partner must agree.
    let required = ((config.min_share * partners as f64).ceil() as u32).max(1);

    let mut table = Table::default();
    let mut path = Vec::new();
    let mut d2 = Vec::with_capacity(n);
    let mut points = vec![vec![None; nf]; nd];
    let mut knot_phi = vec![None; nf];
    // stamp[i][j]: the last pair that counted index j of demo i, so a partner counts once per
    // index whether its forward path, its reversed path or both contain it.
    let mut support = vec![vec![0u32; n]; nd];
    let mut stamp = vec![vec![usize::MAX; n]; nd];

    for k in 0..nf {
        let local: Vec<Vec<Vector3<f64>>> = resampled
            .iter()
            .zip(demos)
            .map(|(r, d)| {
                let pose = d.frames()[k];
                r.iter().map(|p| pose.point_to_local(p)).collect()
            })
            .collect();
        let backward: Vec<Vec<Vector3<f64>>> =
            local.iter().map(|x| x.iter().rev().copied().collect()).collect();
        let tracks: Vec<Track> = local.iter().map(|x| Track::new(x.iter())).collect();
        let tracks_back: Vec<Track> = backward.iter().map(|x| Track::new(x.iter())).collect();
        support.iter_mut().for_each(|s| s.fill(0));
        stamp.iter_mut().for_each(|s| s.fill(usize::MAX));

        for (pair_id, &(a, b)) in pairs.iter().enumerate() {
            for reversed in [false, true] {
                let (xa, xb) =
                    if reversed { (&backward[a], &backward[b]) } else { (&local[a], &local[b]) };
                let close = |p: usize, q: usize| within(&xa[p], &xb[q], t2);
                let track = if reversed { &tracks_back[b] } else { &tracks[b] };
                let filled = table.fill_rows(n, n, band, |p, cols, hits| {
                    track.hits(&xa[p], cols, t2, &mut d2, hits);
                });
                if !filled {
                    continue;
                }
                for transposed in [false, true] {
                    table.trace(transposed, close, &mut path);
                    // First elements index the demo this ordered pair is about.
                    let who = if transposed { b } else { a };
                    for &(p, _) in &path {
                        let idx = if reversed { n - 1 - p } else { p };
                        if stamp[who][idx] != pair_id {
                            stamp[who][idx] = pair_id;
                            support[who][idx] += 1;
                        }
                    }
                }
            }
        }
        let picked: Vec<Option<usize>> = support
            .iter()
            .zip(&local)
            .map(|(s, x)| best_run(s, required).and_then(|run| arrival(run, x, threshold)))
            .collect();
        let found = picked.iter().filter(|p| p.is_some()).count();
        if 2 * found < nd {
            continue;
        }
        let mean =
            picked.iter().flatten().map(|&i| i as f64 / (n - 1) as f64).sum::<f64>() / found as f64;
        knot_phi[k] = Some(mean);
        for (i, p) in picked.into_iter().enumerate() {
            points[i][k] = p;
        }
    }

    let gap_phi = 1.0 / (n - 1) as f64;
    let mut warps = Vec::with_capacity(nd);
    for (i, d) in demos.iter().enumerate() {
        let times = d.times();
        let (t0, t1) = (times[0], times[times.len() - 1]);
        let mut candidates: Vec<(f64, f64)> = (0..nf)
            .filter_map(|k| {
                let phi = knot_phi[k]?;
                let idx = points[i][k]?;
                Some((phi, index_time(times, idx, n)))
            })
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let kept = monotone_subset(&candidates, (t0, t1), gap_phi, (t1 - t0) * gap_phi);
        let mut knots = Vec::with_capacity(kept.len() + 2);
        knots.push((0.0, t0));
        knots.extend(kept.iter().map(|&a| candidates[a]));
        knots.push((1.0, t1));
        warps.push(Warp::new(knots)?);
    }

    Ok(Alignment { points, knot_phi, warps, samples: n, threshold })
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
    fn best_run_and_arrival() {
        // A weak early run and a strong later one.
        let s = [0, 3, 3, 0, 0, 2, 5, 8, 8, 8, 8, 7, 8, 1, 0];
        assert_eq!(best_run(&s, 2), Some(5..13));
        assert_eq!(best_run(&s, 9), None);
        // Slowing approach to the origin along x, dwell, leave along y.
        let mut x: Vec<Vector3<f64>> =
            [1.0, 0.5, 0.25, 0.12, 0.06, 0.02].iter().map(|&v| Vector3::new(v, 0.0, 0.0)).collect();
        x.extend(std::iter::repeat_n(Vector3::zeros(), 6));
        x.extend([0.1, 0.3].iter().map(|&v| Vector3::new(0.0, v, 0.0)));
        // Threshold 0.3: run from index 2; arrival = first within 0.075 of the dwell.
        assert_eq!(arrival(2..14, &x, 0.3), Some(4));
        assert_eq!(arrival(2..14, &x, 0.01), Some(6));
    }

    #[test]
    fn partner_pairs_are_distinct_and_balanced() {
        for (nd, max) in [(2, 100), (10, 100), (10, 4), (11, 4), (50, 6), (103, 100), (500, 20)] {
            let (pairs, partners) = partner_pairs(nd, max);
            let mut seen = std::collections::HashSet::new();
            let mut count = vec![0; nd];
            for &(a, b) in &pairs {
                assert_ne!(a, b);
                assert!(seen.insert((a.min(b), a.max(b))), "pair {a},{b} twice");
                count[a] += 1;
                count[b] += 1;
            }
            assert!(count.iter().all(|&c| c == partners), "{nd} {max}: {count:?}");
            assert_eq!(partners, if nd <= max + 1 { nd - 1 } else { max });
        }
    }

    #[test]
    fn monotone_subset_drops_fewest() {
        // Middle knot is out of order in time: drop it, keep the other two.
        let knots = [(0.2, 2.0), (0.5, 1.0), (0.8, 8.0)];
        assert_eq!(monotone_subset(&knots, (0.0, 10.0), 0.01, 0.1), vec![0, 2]);
        // Too close to the ends.
        assert!(monotone_subset(&[(0.001, 5.0)], (0.0, 10.0), 0.01, 0.1).is_empty());
    }
}
