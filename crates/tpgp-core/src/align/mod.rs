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
//! - A second knot at the *departure* (the end of the dwell, the paper's "ties -> last") when
//!   the demonstrations rest at a frame ([`AlignConfig::departure`]): without it the time from
//!   one arrival to the next is stretched linearly, so at a phi just after an arrival some
//!   demonstrations still rest there and others are already on their way. The local policies
//!   then learn a blend of resting and leaving at that phi, and the classifier's labels at the
//!   hand-over are noise (a frame no demonstration visits won there, issue 17).
//! - Guard: a point is accepted only if it is matched by at least [`AlignConfig::min_share`]
//!   of the other demonstrations; a frame for which fewer than half the demonstrations get a
//!   point is unvisited (no knot). The paper's rule returns an arbitrary index there.
//! - Warps are piecewise linear through the knots, strictly monotone with a minimum gap; a
//!   demonstration whose points are out of order drops the fewest knots needed.

use std::ops::Range;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::demo::{DemoError, Demonstration, validate_set};

mod lcss;
mod warp;

pub use lcss::{Lcss, lcss, lcss_points};
use lcss::{Table, Track, within};
pub use warp::{Warp, interpolate, resample_on_phi, resample_uniform};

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
    /// Also pin the departure from each visited frame (the end of its dwell) to a common phi,
    /// when the demonstrations dwell there (module docs); false warps through arrivals only.
    pub departure: bool,
}

impl Default for AlignConfig {
    fn default() -> Self {
        Self { samples: 100, threshold: 0.04, band: 0.3, min_share: 0.5, departure: true }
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

/// The aligned demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// `[demo][frame]`: the alignment point, an index into the demo resampled to `samples`
    /// points, or `None` when the guard rejected it or the frame is unvisited.
    pub points: Vec<Vec<Option<usize>>>,
    /// `[frame]`: the common phi that every demo's alignment point for that frame maps to;
    /// `None` for an unvisited frame.
    pub knot_phi: Vec<Option<f64>>,
    /// `[demo][frame]`: the departure (end of the dwell) as an index like `points`, `None`
    /// where there is no alignment point; equal to the point when the demo does not rest.
    #[serde(default)]
    pub departures: Vec<Vec<Option<usize>>>,
    /// `[frame]`: the common phi of the departures, when [`AlignConfig::departure`] is set and
    /// the demonstrations rest at the frame for at least two grid steps on average.
    #[serde(default)]
    pub departure_phi: Vec<Option<f64>>,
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

/// Arrival and departure inside a matched run: the first and the last sample within `r =
/// ARRIVAL_FRACTION * threshold` of the run's slowest sample (inside the dwell when there is
/// one, the slowest part of the passage when there is none). A median or mean of the run would
/// be dragged onto the approach when the dwell is short.
fn rest_ends(run: Range<usize>, local: &[Vector3<f64>], threshold: f64) -> Option<(usize, usize)> {
    let pts = local.get(run.clone())?;
    let speed = |i: usize| {
        let a = local[i.saturating_sub(1)];
        let b = local[(i + 1).min(local.len() - 1)];
        (b - a).norm_squared()
    };
    let slowest = run.clone().min_by(|&a, &b| speed(a).total_cmp(&speed(b)))?;
    let c = local[slowest];
    let r2 = (ARRIVAL_FRACTION * threshold).powi(2);
    let near = |p: &Vector3<f64>| (p - c).norm_squared() <= r2;
    Some((run.start + pts.iter().position(near)?, run.start + pts.iter().rposition(near)?))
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
    let mut departures = vec![vec![None; nf]; nd];
    let mut departure_phi = vec![None; nf];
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
        let ends: Vec<Option<(usize, usize)>> = support
            .iter()
            .zip(&local)
            .map(|(s, x)| best_run(s, required).and_then(|run| rest_ends(run, x, threshold)))
            .collect();
        let picked: Vec<Option<usize>> = ends.iter().map(|e| e.map(|(a, _)| a)).collect();
        let found = picked.iter().filter(|p| p.is_some()).count();
        if 2 * found < nd {
            continue;
        }
        let mean =
            picked.iter().flatten().map(|&i| i as f64 / (n - 1) as f64).sum::<f64>() / found as f64;
        knot_phi[k] = Some(mean);
        let left = ends.iter().flatten().map(|&(_, d)| d as f64 / (n - 1) as f64).sum::<f64>()
            / found as f64;
        // A rest shorter than two grid steps on average is a passage: one knot is enough.
        if config.departure && left - mean >= 2.0 / (n - 1) as f64 {
            departure_phi[k] = Some(left);
        }
        for (i, e) in ends.iter().enumerate() {
            departures[i][k] = e.map(|(_, d)| d);
        }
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
            .chain((0..nf).filter_map(|k| {
                let phi = departure_phi[k]?;
                let idx = departures[i][k]?;
                Some((phi, index_time(times, idx, n)))
            }))
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let kept = monotone_subset(&candidates, (t0, t1), gap_phi, (t1 - t0) * gap_phi);
        let mut knots = Vec::with_capacity(kept.len() + 2);
        knots.push((0.0, t0));
        knots.extend(kept.iter().map(|&a| candidates[a]));
        knots.push((1.0, t1));
        warps.push(Warp::new(knots)?);
    }

    Ok(Alignment { points, knot_phi, departures, departure_phi, warps, samples: n, threshold })
}

#[cfg(test)]
mod tests {
    use super::*;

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
        // Departure = the last sample of the dwell (index 11; 12 is 0.1 away).
        assert_eq!(rest_ends(2..14, &x, 0.3), Some((4, 11)));
        assert_eq!(rest_ends(2..14, &x, 0.01), Some((6, 11)));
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
