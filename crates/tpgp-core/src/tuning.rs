//! Rollout gains chosen by leave-demonstrations-out validation on the training demonstrations
//! (issue 8, item 3).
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
use crate::model::StepGains;
use crate::rollout::{RolloutOptions, rollout};
use crate::train::{TrainConfig, TrainError, train};

/// Settings of the validation search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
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

fn check(t: &TuneConfig) -> Result<(), TrainError> {
    let bad = |m: String| Err(TrainError::Config(format!("tune: {m}")));
    if t.folds < 2 {
        return bad(format!("folds must be >= 2, got {}", t.folds));
    }
    if t.p_v.is_empty() || t.p_phi.is_empty() || t.k_corr.is_empty() {
        return bad("the p_v, p_phi and k_corr grids must not be empty".into());
    }
    if let Some(v) = t.p_v.iter().chain(&t.p_phi).find(|v| !(v.is_finite() && **v >= 0.0)) {
        return bad(format!("gains must be finite and >= 0, got {v}"));
    }
    if t.k_corr.contains(&0) {
        return bad("k_corr candidates must be at least 1".into());
    }
    for (name, v) in [("tolerance_share", t.tolerance_share), ("frechet_weight", t.frechet_weight)]
    {
        if !(v.is_finite() && v > 0.0) {
            return bad(format!("{name} must be finite and > 0, got {v}"));
        }
    }
    Ok(())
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
/// The fold models are trained with `config` minus the search itself.
pub(crate) fn tune_gains(
    demos: &[Demonstration],
    frame_names: &[String],
    config: &TrainConfig,
    t: &TuneConfig,
    alignment: &Alignment,
    scale: f64,
) -> Result<TuneReport, TrainError> {
    check(t)?;
    let clock = Instant::now();
    let grid = candidates(&config.gains, t);
    let k = t.folds.min(demos.len());
    // Every fold model needs at least two demonstrations to train on.
    if demos.len() < 3 {
        return Err(TrainError::Config(format!(
            "tune: validation needs at least 3 demonstrations, got {}",
            demos.len()
        )));
    }
    let mut order: Vec<usize> = (0..demos.len()).collect();
    // A different stream from the cross-fitting folds of training.
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(config.seed ^ 0x7475_6e65));
    let inner = TrainConfig { tune: None, normalise: false, ..config.clone() };
    let mut total = vec![0.0; grid.len()];
    let mut reached = vec![0usize; grid.len()];
    let scale = if scale.is_finite() && scale > 0.0 { scale } else { 1.0 };
    for j in 0..k {
        let held: Vec<usize> = order.iter().skip(j).step_by(k).copied().collect();
        let rest: Vec<Demonstration> =
            order.iter().filter(|i| !held.contains(i)).map(|&i| demos[i].clone()).collect();
        let (mut model, _) = train(&rest, frame_names, &inner)?;
        for (c, gains) in grid.iter().enumerate() {
            model.gains.p_v = gains.p_v;
            model.gains.p_phi = gains.p_phi;
            model.gains.k_corr = gains.k_corr;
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

    #[test]
    fn a_demonstration_reproduced_exactly_has_zero_loss() {
        let set = crate::synth::generate(crate::synth::Task::TwoFrame, 4, 0, 5).unwrap();
        let alignment = align::align(&set.train, &Default::default()).unwrap();
        let t = TuneConfig::default();
        for (i, d) in set.train.iter().enumerate() {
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
            assert!(matches!(check(&t), Err(TrainError::Config(_))), "{t:?}");
        }
    }
}
