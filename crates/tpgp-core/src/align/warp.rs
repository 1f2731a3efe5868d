//! Time warps: each demonstration's map from progress phi to time, and resampling through it.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::AlignError;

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
