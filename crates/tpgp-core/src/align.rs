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
//!   collect the most matches and "ties -> last" lands on the departure. We count the matches
//!   of the LCSS of the sequences *and* of their time reversal (whose traceback prefers the
//!   earliest indices), which removes that bias, and take the first index of the best-supported
//!   run. Arrival is what the local policy has to reproduce (it is where the motion converges);
//!   samples inside a dwell are stationary, so how their phi spreads costs nothing.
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
pub const MAX_PARTNERS: usize = 20;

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

/// Result of an LCSS: its length and the matched index pairs.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Lcss {
    /// Number of matched pairs.
    pub length: usize,
    /// Matched `(i, j)` (0-based, index into the first and second sequence), strictly
    /// increasing in both.
    pub path: Vec<(usize, usize)>,
}

/// Flag bit of a DP cell whose pair matched; the low bits hold the LCSS length, which never
/// reaches 2^31 for a table that fits in memory.
const MATCHED: u32 = 1 << 31;

/// The LCSS dynamic-programming table, kept between pairs so it is allocated once.
#[derive(Debug, Default)]
struct Table {
    cells: Vec<u32>,
    nx: usize,
    ny: usize,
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
        self.nx = 0;
        self.ny = 0;
        self.cells.clear();
        let Some(size) = (nx + 1).checked_mul(ny + 1) else { return false };
        if self.cells.try_reserve(size).is_err() {
            return false;
        }
        self.cells.resize(size, 0);
        self.nx = nx;
        self.ny = ny;
        let w = ny + 1;
        // In integers: |p ny - q nx| <= band nx  <=>  |p ny / nx - q| <= band.
        let reach = band.map(|b| (b as u128) * (nx as u128));
        for i in 1..=nx {
            let p = (i - 1) as u128 * ny as u128;
            for j in 1..=ny {
                let in_band = reach.is_none_or(|r| p.abs_diff((j - 1) as u128 * nx as u128) <= r);
                let cell = if in_band && matches(i - 1, j - 1) {
                    ((self.cells[(i - 1) * w + j - 1] & !MATCHED) + 1) | MATCHED
                } else {
                    let up = self.cells[(i - 1) * w + j] & !MATCHED;
                    let left = self.cells[i * w + j - 1] & !MATCHED;
                    up.max(left)
                };
                self.cells[i * w + j] = cell;
            }
        }
        true
    }

    fn value(&self, i: usize, j: usize) -> u32 {
        self.cells[i * (self.ny + 1) + j] & !MATCHED
    }

    fn matched(&self, i: usize, j: usize) -> bool {
        self.cells[i * (self.ny + 1) + j] & MATCHED != 0
    }

    /// LCSS length of the filled table.
    fn length(&self) -> usize {
        if self.cells.is_empty() { 0 } else { self.value(self.nx, self.ny) as usize }
    }

    /// Traceback (Algorithm 1, lines 19-30) into `path`, increasing.
    ///
    /// With `transposed`, trace the table as if it had been filled for `(Y, X)`: the table of
    /// LCSS(Y, X) is the transpose of that of LCSS(X, Y) (the band is symmetric when
    /// `nx == ny`), and only the tie rule of the traceback differs. Pairs are then `(j, i)`.
    fn trace(&self, transposed: bool, path: &mut Vec<(usize, usize)>) {
        path.clear();
        if self.cells.is_empty() {
            return;
        }
        let (mut i, mut j) = (self.nx, self.ny);
        while i > 0 && j > 0 {
            if self.matched(i, j) {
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
/// allocated the result is empty.
pub fn lcss(
    nx: usize,
    ny: usize,
    band: Option<usize>,
    matches: impl FnMut(usize, usize) -> bool,
) -> Lcss {
    let mut table = Table::default();
    table.fill(nx, ny, band, matches);
    let mut path = Vec::new();
    table.trace(false, &mut path);
    Lcss { length: table.length(), path }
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
/// of one demonstration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    let k = knots.partition_point(|kn| get(kn).0 <= x);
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

/// Offsets of the partners of each demonstration: all others for small sets, else
/// `MAX_PARTNERS` spread evenly (`+-s, +-2s, ...`), so the partner relation is symmetric and
/// every unordered pair is filled once.
fn partner_offsets(nd: usize) -> Vec<usize> {
    if nd <= MAX_PARTNERS + 1 {
        return (1..nd).collect();
    }
    let half = MAX_PARTNERS / 2;
    let step = (nd / (MAX_PARTNERS + 1)).max(1);
    // Offsets d and nd - d are the same unordered pairs seen from either end; keep d <= nd/2
    // and let the pair loop use both directions.
    (1..=half).map(|k| k * step).collect()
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
/// densest point. The run starts as soon as a demo comes within the match threshold of the others,
/// which for a slowing approach is several samples before it gets there.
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

    let offsets = partner_offsets(nd);
    let partners = if nd <= MAX_PARTNERS + 1 { nd - 1 } else { 2 * offsets.len() };
    // Validated min_share in (0, 1]; at least one partner must agree.
    let required = ((config.min_share * partners as f64).ceil() as u32).max(1);

    let mut table = Table::default();
    let mut path = Vec::new();
    let mut points = vec![vec![None; nf]; nd];
    let mut knot_phi = vec![None; nf];
    // covered[i][j]: stamp of the last (pair, direction) that marked index j of demo i, so a
    // partner counts once per index however many of its paths contain it.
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
        support.iter_mut().for_each(|s| s.fill(0));
        stamp.iter_mut().for_each(|s| s.fill(usize::MAX));

        let mut pairs: Vec<(usize, usize)> = Vec::new();
        for i in 0..nd {
            for &d in &offsets {
                let j = (i + d) % nd;
                // For the full set, each unordered pair once; for the strided subset, offsets
                // stay below nd/2 so (i, i+d) never repeats as (j, j+d').
                if nd <= MAX_PARTNERS + 1 && j < i {
                    continue;
                }
                pairs.push((i, j));
            }
        }
        for (pair_id, &(a, b)) in pairs.iter().enumerate() {
            let (xa, xb) = (&local[a], &local[b]);
            for reversed in [false, true] {
                let filled = if reversed {
                    table.fill(n, n, band, |p, q| within(&xa[n - 1 - p], &xb[n - 1 - q], t2))
                } else {
                    table.fill(n, n, band, |p, q| within(&xa[p], &xb[q], t2))
                };
                if !filled {
                    continue;
                }
                for transposed in [false, true] {
                    table.trace(transposed, &mut path);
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
            t.trace(true, &mut path);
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
    fn monotone_subset_drops_fewest() {
        // Middle knot is out of order in time: drop it, keep the other two.
        let knots = [(0.2, 2.0), (0.5, 1.0), (0.8, 8.0)];
        assert_eq!(monotone_subset(&knots, (0.0, 10.0), 0.01, 0.1), vec![0, 2]);
        // Too close to the ends.
        assert!(monotone_subset(&[(0.001, 5.0)], (0.0, 10.0), 0.01, 0.1).is_empty());
    }
}
