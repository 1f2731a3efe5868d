//! Training with the rollout gains chosen by leave-demonstrations-out validation on the
//! training demonstrations: [`train_tuned`] wraps [`crate::train`], which knows nothing of it.
//!
//! The demonstrations are split into K folds. For each fold a model is trained on the other
//! folds and, for every candidate `(p_v, p_phi, k_corr)` of a grid, rolled out from each
//! held-out demonstration's start with that demonstration's frames. The gains change only the
//! rollout, not the fit, so one model per fold serves the whole grid. Each rollout is scored
//! against its demonstration without knowing the task's goals: the key points are where the
//! demonstration is at its alignment points (where it visits each frame, from the alignment of
//! the full set) and where it ends. The loss of a rollout is
//!
//! `1{key points not reached in order} + frechet_weight * (Frechet + final error) / scale`
//!
//! with the tolerance and `scale` relative to the RMS spread of the demonstrated positions, and
//! the candidate with the lowest mean loss wins (the configured gains on ties). Nothing here
//! looks at test configurations.

use std::time::Instant;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::align::{self, Alignment};
use crate::demo::Demonstration;
use crate::metrics::{final_error, frechet, ordered_success};
use crate::model::{Model, StepGains};
use crate::rollout::{RolloutOptions, rollout};
use crate::train::{
    Stage, TrainConfig, TrainError, TrainReport, data_frame, train, train_with_progress,
};

/// Training settings plus the validation search of the gains: what `tpgp train --config`
/// reads. In JSON the search is the key `tune` beside [`TrainConfig`]'s own keys (one flat
/// object, as before the search moved out of training).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TunedConfig {
    /// Everything training itself uses.
    pub train: TrainConfig,
    /// Choose the rollout gains by K-fold leave-demonstrations-out validation on the
    /// training demonstrations; `None` keeps [`TrainConfig::gains`].
    pub tune: Option<TuneConfig>,
}

impl Serialize for TunedConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        // Flattening serialises fine (it is only reading that cannot refuse unknown keys
        // through a flattened struct, hence the hand-written `Deserialize` below).
        #[derive(Serialize)]
        struct Flat<'a> {
            #[serde(flatten)]
            train: &'a TrainConfig,
            tune: &'a Option<TuneConfig>,
        }
        Flat { train: &self.train, tune: &self.tune }.serialize(s)
    }
}

impl<'de> Deserialize<'de> for TunedConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut value = serde_json::Value::deserialize(d)?;
        let tune = match value.as_object_mut().and_then(|m| m.remove("tune")) {
            None | Some(serde_json::Value::Null) => None,
            Some(t) => Some(TuneConfig::deserialize(t).map_err(D::Error::custom)?),
        };
        let train = TrainConfig::deserialize(value).map_err(D::Error::custom)?;
        Ok(Self { train, tune })
    }
}

impl From<TrainConfig> for TunedConfig {
    fn from(train: TrainConfig) -> Self {
        Self { train, tune: None }
    }
}

/// Errors of [`train_tuned`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TuneError {
    /// Training failed (the final model or a fold's).
    #[error(transparent)]
    Train(#[from] TrainError),
    /// A setting of the search is out of range.
    #[error("tune: {field} must be {expected}, got {value}")]
    Setting {
        /// The key in [`TuneConfig`].
        field: &'static str,
        /// What it must be.
        expected: &'static str,
        /// The value given.
        value: String,
    },
    /// Validation needs demonstrations to hold out and at least two to train each fold on.
    #[error("tune: validation needs at least 3 demonstrations, got {got}")]
    TooFewDemonstrations {
        /// Demonstrations given.
        got: usize,
    },
}

/// Settings of the validation search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuneConfig {
    /// Number of folds K (clamped to the number of demonstrations); at least 2.
    pub folds: usize,
    /// Candidate variance-minimisation gains p_v.
    pub p_v: Vec<f64>,
    /// Candidate progress-correction gains p_phi.
    pub p_phi: Vec<f64>,
    /// Candidate neighbour counts k for phi_corr.
    pub k_corr: Vec<usize>,
    /// A key point counts as reached within this share of the data scale (the RMS distance of
    /// the demonstrated positions from their centroid). 0.075 is the planar tasks' goal
    /// tolerance (0.5) over their data scale (about 6.5).
    pub tolerance_share: f64,
    /// Weight of the shape terms (Frechet distance and final error, in data scales) against a
    /// missed key point.
    pub frechet_weight: f64,
}

impl Default for TuneConfig {
    fn default() -> Self {
        Self {
            folds: 5,
            p_v: vec![0.0, 1.0, 2.0, 4.0],
            p_phi: vec![5.0, 10.0, 20.0],
            k_corr: vec![5, 10, 20],
            tolerance_share: 0.075,
            frechet_weight: 0.5,
        }
    }
}

/// What the validation search found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TuneReport {
    /// The chosen gains (stored in the model).
    pub gains: StepGains,
    /// Mean validation loss of the configured gains.
    pub configured_loss: f64,
    /// Mean validation loss of the chosen gains.
    pub chosen_loss: f64,
    /// Share of held-out demonstrations reached in order with the configured gains.
    pub configured_success: f64,
    /// The same with the chosen gains.
    pub chosen_success: f64,
    /// Candidates evaluated.
    pub candidates: usize,
    /// Folds used.
    pub folds: usize,
    /// Wall time of the search, seconds.
    pub seconds: f64,
}

fn check(t: &TuneConfig) -> Result<(), TuneError> {
    let bad = |field, expected, value: String| Err(TuneError::Setting { field, expected, value });
    if t.folds < 2 {
        return bad("folds", ">= 2", t.folds.to_string());
    }
    for (field, empty) in
        [("p_v", t.p_v.is_empty()), ("p_phi", t.p_phi.is_empty()), ("k_corr", t.k_corr.is_empty())]
    {
        if empty {
            return bad(field, "a non-empty grid", "[]".into());
        }
    }
    for (field, grid) in [("p_v", &t.p_v), ("p_phi", &t.p_phi)] {
        if let Some(v) = grid.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return bad(field, "finite and >= 0", v.to_string());
        }
    }
    if t.k_corr.contains(&0) {
        return bad("k_corr", "at least 1", "0".into());
    }
    for (field, v) in [("tolerance_share", t.tolerance_share), ("frechet_weight", t.frechet_weight)]
    {
        if !(v.is_finite() && v > 0.0) {
            return bad(field, "finite and > 0", v.to_string());
        }
    }
    Ok(())
}

/// Store the searched gains of `gains` (p_v, p_phi, k_corr; the rest is the configuration's,
/// as in the model already) in `model`.
fn set_gains(model: &mut Model, gains: &StepGains) {
    let g = &mut model.gains;
    (g.p_v, g.p_phi, g.k_corr) = (gains.p_v, gains.p_phi, gains.k_corr);
}

/// [`crate::train::train_with_progress`], then, when `config.tune` is set, the validation
/// search of the rollout gains, whose choice the model stores; its report comes third. The
/// search is one more stage for `progress` and in [`TrainReport::stages`] ("tuning").
pub fn train_tuned(
    demos: &[Demonstration],
    frame_names: &[String],
    config: &TunedConfig,
    progress: &mut dyn FnMut(Stage<'_>),
) -> Result<(Model, TrainReport, Option<TuneReport>), TuneError> {
    let Some(t) = &config.tune else {
        let (model, report) = train_with_progress(demos, frame_names, &config.train, progress)?;
        return Ok((model, report, None));
    };
    check(t)?;
    let (mut model, mut report) =
        train_with_progress(demos, frame_names, &config.train, &mut |s| {
            progress(Stage { total: s.total + 1, ..s })
        })?;
    let stages = report.stages.len();
    progress(Stage { index: stages, total: stages + 1, name: "tuning" });
    let clock = Instant::now();
    // The search runs in the units training works in (normalised ones with `normalise`), on
    // the alignment training computed (alignment is deterministic, so this is the same one).
    let normalised: Vec<Demonstration>;
    let demos = if config.train.normalise {
        let (centre, scale) = data_frame(demos);
        normalised = demos.iter().map(|d| d.normalised(&centre, scale)).collect();
        &normalised[..]
    } else {
        demos
    };
    let alignment = align::align(demos, &config.train.align).map_err(TrainError::from)?;
    let (_, scale) = data_frame(demos);
    let found = tune_gains(demos, frame_names, &config.train, t, &alignment, scale)?;
    set_gains(&mut model, &found.gains);
    report.stages.push(("tuning".into(), clock.elapsed().as_secs_f64()));
    Ok((model, report, Some(found)))
}

/// The key points of demonstration `index`: its positions at its alignment points, in the
/// order of the frames' common phi, then its last position.
fn key_points(demo: &Demonstration, alignment: &Alignment, index: usize) -> Vec<Vector3<f64>> {
    let times = demo.times();
    let (t0, t1) = (times.first().copied().unwrap_or(0.0), times.last().copied().unwrap_or(0.0));
    let n = alignment.samples.max(2);
    let mut visits: Vec<(f64, usize)> = alignment
        .points
        .get(index)
        .map(|p| {
            p.iter()
                .zip(&alignment.knot_phi)
                .filter_map(|(point, knot)| Some(((*knot)?, (*point)?)))
                .collect()
        })
        .unwrap_or_default();
    visits.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut keys: Vec<Vector3<f64>> = visits
        .iter()
        .map(|&(_, idx)| {
            let t = t0 + (t1 - t0) * idx as f64 / (n - 1) as f64;
            align::interpolate(times, demo.positions(), t)
        })
        .collect();
    keys.extend(demo.positions().last().copied());
    keys
}

/// Loss and success of one reproduction `path` of `demo`.
fn loss(
    path: &[Vector3<f64>],
    demo: &Demonstration,
    keys: &[Vector3<f64>],
    scale: f64,
    t: &TuneConfig,
) -> (f64, bool) {
    let success = ordered_success(path, keys, t.tolerance_share * scale);
    let end = demo.positions().last().map_or(f64::INFINITY, |g| final_error(path, g));
    // A diverging rollout is a failure; cap its shape terms so one of them does not outweigh
    // every other held-out demonstration.
    let shape = ((frechet(path, demo.positions()) + end) / scale).min(4.0);
    (f64::from(u8::from(!success)) + t.frechet_weight * shape, success)
}

/// The candidate gains of `t`, the configured ones first (they win ties).
fn candidates(configured: &StepGains, t: &TuneConfig) -> Vec<StepGains> {
    let mut out = vec![*configured];
    for &p_v in &t.p_v {
        for &p_phi in &t.p_phi {
            for &k_corr in &t.k_corr {
                let g = StepGains { p_v, p_phi, k_corr, ..*configured };
                if g != *configured {
                    out.push(g);
                }
            }
        }
    }
    out
}

/// Choose the rollout gains for `demos` (in the units training works in) by K-fold
/// validation; `alignment` is the alignment of all of `demos` and `scale` their data scale.
/// The fold models are trained with `config` in the units given (no normalisation).
fn tune_gains(
    demos: &[Demonstration],
    frame_names: &[String],
    config: &TrainConfig,
    t: &TuneConfig,
    alignment: &Alignment,
    scale: f64,
) -> Result<TuneReport, TuneError> {
    let clock = Instant::now();
    let grid = candidates(&config.gains, t);
    let k = t.folds.min(demos.len());
    // Every fold model needs at least two demonstrations to train on.
    if demos.len() < 3 {
        return Err(TuneError::TooFewDemonstrations { got: demos.len() });
    }
    let mut order: Vec<usize> = (0..demos.len()).collect();
    // A different stream from the cross-fitting folds of training.
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(config.seed ^ 0x7475_6e65));
    let inner = TrainConfig { normalise: false, ..config.clone() };
    let mut total = vec![0.0; grid.len()];
    let mut reached = vec![0usize; grid.len()];
    let scale = if scale.is_finite() && scale > 0.0 { scale } else { 1.0 };
    for j in 0..k {
        let held: Vec<usize> = order.iter().skip(j).step_by(k).copied().collect();
        let rest: Vec<Demonstration> =
            order.iter().filter(|i| !held.contains(i)).map(|&i| demos[i].clone()).collect();
        let (mut model, _) = train(&rest, frame_names, &inner)?;
        for (c, gains) in grid.iter().enumerate() {
            set_gains(&mut model, gains);
            for &i in &held {
                let d = &demos[i];
                let keys = key_points(d, alignment, i);
                let path = d
                    .positions()
                    .first()
                    .and_then(|s| rollout(&model, s, d.frames(), &RolloutOptions::default()).ok())
                    .map(|r| r.positions)
                    .unwrap_or_default();
                let (l, ok) = loss(&path, d, &keys, scale, t);
                total[c] += l / demos.len() as f64;
                reached[c] += usize::from(ok);
            }
        }
    }
    let mut best = 0;
    for c in 1..grid.len() {
        if total[c] < total[best] {
            best = c;
        }
    }
    let share = |c: usize| reached[c] as f64 / demos.len() as f64;
    Ok(TuneReport {
        gains: grid[best],
        configured_loss: total[0],
        chosen_loss: total[best],
        configured_success: share(0),
        chosen_success: share(best),
        candidates: grid.len(),
        folds: k,
        seconds: clock.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_put_the_configured_gains_first_once() {
        let t = TuneConfig::default();
        let configured = StepGains::default();
        let c = candidates(&configured, &t);
        assert_eq!(c[0], configured);
        assert_eq!(c.iter().filter(|g| **g == configured).count(), 1);
        // The default gains lie on the default grid, so the grid is not enlarged.
        assert_eq!(c.len(), t.p_v.len() * t.p_phi.len() * t.k_corr.len());
        let off = StepGains { p_v: 3.0, ..configured };
        assert_eq!(candidates(&off, &t).len(), c.len() + 1);
    }

    /// Four demonstrations from the origin to frame 1, a dwell, then to frame 2 and a dwell;
    /// the frames move from one demonstration to the next.
    fn two_frame_set() -> Vec<Demonstration> {
        use crate::geometry::Pose;
        (0..4)
            .map(|i| {
                let f = f64::from(i);
                let frames = [(3.0, 1.0 + 0.5 * f), (6.0, -1.0 - 0.4 * f)];
                let mut path = Vec::new();
                let mut from = Vector3::zeros();
                for &(x, y) in &frames {
                    let to = Vector3::new(x, y, 0.0);
                    path.extend((1..=40).map(|k| from + (to - from) * (f64::from(k) / 40.0)));
                    path.extend(std::iter::repeat_n(to, 10));
                    from = to;
                }
                let poses = frames.iter().map(|&(x, y)| Pose::planar(x, y, 0.3 * f).unwrap());
                Demonstration::uniform(2, 0.02, path, poses.collect()).unwrap()
            })
            .collect()
    }

    #[test]
    fn a_demonstration_reproduced_exactly_has_zero_loss() {
        let demos = two_frame_set();
        let alignment = align::align(&demos, &Default::default()).unwrap();
        let t = TuneConfig::default();
        for (i, d) in demos.iter().enumerate() {
            let keys = key_points(d, &alignment, i);
            // Two visited frames and the end.
            assert_eq!(keys.len(), 3);
            assert_eq!(loss(d.positions(), d, &keys, 6.5, &t), (0.0, true));
            // Standing at the start misses every key point and ends far away.
            let still = vec![d.positions()[0]; 5];
            let (l, ok) = loss(&still, d, &keys, 6.5, &t);
            assert!(!ok && l > 1.0, "{l}");
        }
    }

    #[test]
    fn rejects_bad_grids() {
        let bad = [
            TuneConfig { folds: 1, ..Default::default() },
            TuneConfig { p_v: vec![], ..Default::default() },
            TuneConfig { p_phi: vec![f64::NAN], ..Default::default() },
            TuneConfig { k_corr: vec![0], ..Default::default() },
            TuneConfig { tolerance_share: 0.0, ..Default::default() },
        ];
        for t in bad {
            assert!(matches!(check(&t), Err(TuneError::Setting { .. })), "{t:?}");
        }
    }
}
