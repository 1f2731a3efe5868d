//! How unreliable the model is for one frame configuration: roll it out and measure.
//!
//! Two things make a configuration worth demonstrating. The rollout passes where the local
//! GPs have no data: the blended predictive variance relative to the blended prior variance
//! (what [`crate::policy::StepOutput::out_of_distribution`] thresholds), averaged over the
//! rollout's rows, near 0 at the data and near 1 with none. And it misses a goal: for every
//! frame the demonstrations agree on at some progress (a goal in that frame), the goal is
//! mapped to the world by the candidate's pose, and a rollout whose closest approach stays
//! farther than the tolerance missed it. A missed goal is a failure of the skill, worth more
//! than any amount of variance, so it adds 1 plus its excess distance in data scales (at most
//! 1) to the score; the variance term orders configurations whose goals are all reached.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::SuggestError;
use crate::geometry::Pose;
use crate::model::Model;
use crate::policy::{Policy, StepOutput};
use crate::rollout::{RolloutOptions, Run, drive};
use crate::tuning::TuneConfig;

/// Phi bins the frame-local training positions are grouped in to find each frame's goal.
const GOAL_BINS: usize = 20;
/// A frame has a goal where the demonstrations' frame-local positions spread (RMS) less than
/// this share of the data scale; a frame nothing converges in has none.
const GOAL_SPREAD_SHARE: f64 = 0.25;

/// The unreliability of one configuration, and its parts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// The ranking value: `variance + sum over missed goals of (1 + min(excess / scale, 1))`.
    /// Higher is less reliable.
    pub total: f64,
    /// Mean over the rollout's rows of the blended predictive variance over the blended prior
    /// variance (0: at the data, 1: no data).
    pub variance: f64,
    /// Share of rows out of distribution (relative variance above
    /// [`crate::policy::OUT_OF_DISTRIBUTION_SHARE`]).
    pub out_of_distribution: f64,
    /// Goals the rollout did not come within tolerance of.
    pub goals_missed: usize,
    /// Goals checked (frames with a goal).
    pub goals: usize,
    /// Sum over missed goals of the closest approach beyond the tolerance, in data scales.
    pub miss_distance: f64,
    /// Steps the rollout took.
    pub steps: usize,
    /// True when phi reached 1 within the step cap.
    pub finished: bool,
}

/// Where the demonstrations agree in one frame: a goal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// The frame.
    pub frame: usize,
    /// The demonstrations' mean frame-local position there.
    pub local: Vector3<f64>,
    /// The progress (bin centre) at which they agree most.
    pub phi: f64,
    /// Closest approach that counts as reaching it (world units).
    pub tolerance: f64,
}

/// What scoring needs from a model, computed once: the policy, each frame's prior variance,
/// the goals and the data scale.
#[derive(Debug)]
pub struct Scorer {
    policy: Policy,
    prior: Vec<f64>,
    goals: Vec<Goal>,
    scale: f64,
}

impl Scorer {
    /// Prepare to score configurations for `model` (one phi-grid step per tick, the model's
    /// step cap, no settle phase).
    pub fn new(model: &Model) -> Result<Self, SuggestError> {
        let policy = RolloutOptions::default().policy(model)?;
        let prior = model
            .local_policies
            .iter()
            .map(|lp| lp.gp.output_scale * lp.gp.output_scale * lp.gp.signal_var)
            .collect();
        let scale = data_scale(model);
        let goals = goals(model, scale);
        Ok(Self { policy, prior, goals, scale })
    }

    /// The goals found in the training data, one per frame that has one.
    pub fn goals(&self) -> &[Goal] {
        &self.goals
    }

    /// The data scale: RMS distance of the demonstrated positions from their centroid.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Roll out from `start` with `frames` and score it.
    pub fn score(&self, start: &Vector3<f64>, frames: &[Pose]) -> Result<Score, SuggestError> {
        let (mut ws, mut out) = (self.policy.workspace(), self.policy.output());
        let mut poses = frames.to_vec();
        let mut positions = Vec::with_capacity(self.policy.max_steps() + 1);
        let (mut relative, mut outside) = (0.0, 0usize);
        let on_row = |p: &Vector3<f64>, _phi: f64, o: &StepOutput| {
            positions.push(*p);
            let (mut v, mut prior) = (0.0, 0.0);
            for ((a, var), pr) in o.alpha().iter().zip(o.variance()).zip(&self.prior) {
                v += a * var;
                prior += a * pr;
            }
            relative += if prior > 0.0 { (v / prior).clamp(0.0, 1.0) } else { 1.0 };
            outside += usize::from(o.out_of_distribution());
        };
        let run = Run { start: *start, min_steps: 0, options: RolloutOptions::default() };
        let summary =
            drive(&self.policy, (&mut ws, &mut out), &mut poses, |_, _| {}, &run, on_row)?;
        let rows = positions.len().max(1) as f64;
        let (mut missed, mut miss_distance) = (0, 0.0);
        for g in &self.goals {
            let Some(pose) = frames.get(g.frame) else { continue };
            let at = pose.point_to_world(&g.local);
            let closest = positions.iter().map(|p| (p - at).norm()).fold(f64::INFINITY, f64::min);
            // A NaN distance (a diverged rollout) is a miss too.
            if closest.is_nan() || closest > g.tolerance {
                missed += 1;
                miss_distance += ((closest - g.tolerance) / self.scale).min(1.0);
            }
        }
        let variance = relative / rows;
        Ok(Score {
            total: variance + missed as f64 + miss_distance,
            variance,
            out_of_distribution: outside as f64 / rows,
            goals_missed: missed,
            goals: self.goals.len(),
            miss_distance,
            steps: summary.steps,
            finished: summary.finished,
        })
    }
}

/// Score one configuration: [`Scorer::new`] then [`Scorer::score`].
pub fn score(model: &Model, start: &Vector3<f64>, frames: &[Pose]) -> Result<Score, SuggestError> {
    Scorer::new(model)?.score(start, frames)
}

/// RMS distance of the positions from their centroid: of the kept demonstrations, else of the
/// first frame's training inputs; 1 when that is zero or not finite.
fn data_scale(model: &Model) -> f64 {
    let points: Vec<Vector3<f64>> = match &model.demonstrations {
        Some(d) if !d.is_empty() => d.iter().flat_map(|d| d.positions().iter().copied()).collect(),
        _ => local_positions(model, 0).map(|(p, _)| p).collect(),
    };
    let n = points.len().max(1) as f64;
    let centre = points.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let rms = (points.iter().map(|p| (p - centre).norm_squared()).sum::<f64>() / n).sqrt();
    if rms.is_finite() && rms > 0.0 { rms } else { 1.0 }
}

/// Frame `m`'s training inputs as (frame-local position, phi).
fn local_positions(model: &Model, m: usize) -> impl Iterator<Item = (Vector3<f64>, f64)> + '_ {
    let d = model.dim + 1;
    let inputs = model.local_policies.get(m).map_or(&[][..], |l| &l.inputs[..]);
    inputs.chunks_exact(d).map(move |r| {
        let z = if model.dim == 3 { r[2] } else { 0.0 };
        (Vector3::new(r[0], r[1], z), r[d - 1])
    })
}

/// Per frame, the phi bin (after the first, where the skill starts) in which the
/// demonstrations' frame-local positions spread least; a goal when that spread is below
/// [`GOAL_SPREAD_SHARE`] of the scale. The tolerance is the one validation uses for key
/// points ([`TuneConfig::tolerance_share`] of the scale) plus twice that spread, so a goal the
/// demonstrations themselves reach loosely is not held tighter than they reach it.
fn goals(model: &Model, scale: f64) -> Vec<Goal> {
    let share = TuneConfig::default().tolerance_share;
    let mut out = Vec::new();
    for m in 0..model.frames() {
        let mut bins = vec![(Vector3::zeros(), 0.0, 0usize); GOAL_BINS];
        let bin = |phi: f64| ((phi * GOAL_BINS as f64) as usize).min(GOAL_BINS - 1);
        for (p, phi) in local_positions(model, m) {
            let b = &mut bins[bin(phi)];
            b.0 += p;
            b.2 += 1;
        }
        for (p, phi) in local_positions(model, m) {
            let b = &mut bins[bin(phi)];
            let mean = b.0 / b.2 as f64;
            b.1 += (p - mean).norm_squared();
        }
        let best = bins
            .iter()
            .enumerate()
            .skip(1)
            .filter(|(_, b)| b.2 >= 2)
            .map(|(i, b)| (i, b.0 / b.2 as f64, (b.1 / b.2 as f64).sqrt()))
            .min_by(|a, b| a.2.total_cmp(&b.2));
        if let Some((i, local, spread)) = best {
            if spread < GOAL_SPREAD_SHARE * scale {
                let phi = (i as f64 + 0.5) / GOAL_BINS as f64;
                out.push(Goal { frame: m, local, phi, tolerance: share * scale + 2.0 * spread });
            }
        }
    }
    out
}
