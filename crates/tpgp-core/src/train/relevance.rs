//! The classifier's self-supervised data (paper eqs. 12-14): how well each frame's local
//! policy, fitted without a demonstration, predicts that demonstration's motion.

use nalgebra::Vector3;

use super::TrainConfig;
use super::grid::GridDemo;
use crate::classifier::{RelevanceData, VarianceChange};
use crate::demo::Demonstration;
use crate::gp::SparseGp;
use crate::mean::LinearMean;

/// Cosine similarity, 0 when either vector is shorter than `floor` (then it has no direction).
fn cosine(a: &Vector3<f64>, b: &Vector3<f64>, floor: f64) -> f64 {
    let na = a.norm();
    let nb = b.norm();
    if na <= floor || nb <= floor { 0.0 } else { a.dot(b) / (na * nb) }
}

/// A vector shorter than this share of a demonstration's fast step length (see
/// [`TrainConfig::dwell_speed_share`]) counts as zero in the cosine similarity: rounding, not
/// a direction.
const COSINE_FLOOR: f64 = 1e-9;

/// A variance change below this share of the local GP's prior variance counts as no change in
/// the sign g (eq. 14): neither evidence for the frame nor against it.
const VARIANCE_CHANGE_FLOOR: f64 = 1e-3;

/// The step length of a demonstration that counts as fast: its 90th percentile. Dwells may take
/// most of a demonstration (so its median is a resting step, measurement noise), but hardly 90 %.
fn fast_step(lengths: &[f64]) -> f64 {
    let mut sorted = lengths.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted.get((sorted.len().saturating_sub(1)) * 9 / 10).copied().unwrap_or(0.0)
}

/// What each frame's local policy says at each grid sample of one demonstration.
struct FrameView {
    /// Predicted displacement in the world.
    prediction: Vec<Vector3<f64>>,
    /// Predictive variance over the GP's prior variance, in [0, 1].
    uncertainty: Vec<f64>,
    /// The sign g of eq. 14 at each sample (0: no change worth the name).
    variance_sign: Vec<f64>,
}

/// Evaluate one frame's local policy (`gp` plus its mean function) along grid demonstration
/// `g` with task frames `pose`; `labels` are the demonstrated displacements.
fn frame_view(
    dim: usize,
    (gp, mean_fn): &(SparseGp, Option<LinearMean>),
    g: &GridDemo,
    pose: &crate::geometry::Pose,
    along: VarianceChange,
) -> FrameView {
    let n = g.positions.len();
    let prior = gp.signal_var * gp.output_scale * gp.output_scale;
    let mut mean = vec![0.0; dim];
    let mut grad = vec![0.0; dim + 1];
    let mut x = vec![0.0; dim + 1];
    let mut view = FrameView {
        prediction: Vec::with_capacity(n),
        uncertainty: Vec::with_capacity(n),
        variance_sign: Vec::with_capacity(n),
    };
    let mut var = Vec::with_capacity(n);
    let mut along_prediction = Vec::with_capacity(n);
    for i in 0..n {
        let q = pose.point_to_local(&g.positions[i]);
        x[..dim].copy_from_slice(&q.as_slice()[..dim]);
        x[dim] = i as f64 / (n - 1) as f64;
        let v = gp.predict_with_grad(&x, &mut mean, &mut grad);
        if let Some(f) = mean_fn {
            f.add_to(&x[..dim], x[dim], &mut mean);
        }
        let mut local = Vector3::zeros();
        local.as_mut_slice()[..dim].copy_from_slice(&mean);
        view.prediction.push(pose.vector_to_world(&local));
        view.uncertainty.push(if prior > 0.0 { (v / prior).clamp(0.0, 1.0) } else { 1.0 });
        var.push(v);
        // The change of the variance over one step along the local policy's own prediction.
        along_prediction.push((0..dim).map(|k| grad[k] * local[k]).sum::<f64>());
    }
    let sign = |change: f64| {
        if change.abs() <= VARIANCE_CHANGE_FLOOR * prior { 0.0 } else { change.signum() }
    };
    for i in 0..n {
        view.variance_sign.push(match along {
            // No change worth the name reads as staying as certain as the frame is, -(1 - u):
            // a frame already certain cannot get more certain, and 0 there let a less certain
            // frame whose variance falls (its prediction points into its data) win with the
            // full -1 (pick_place: the place frame during the approach to the object).
            VarianceChange::Prediction => match sign(along_prediction[i]) {
                0.0 => -(1.0 - view.uncertainty[i]),
                g => g,
            },
            // The paper's: the variance at the next training input minus this one's; no
            // change is no sign (`signum` would give +1, a penalty).
            VarianceChange::Demonstration => {
                let change = var.get(i + 1).map_or(0.0, |next| next - var[i]);
                if change == 0.0 { 0.0 } else { change.signum() }
            }
        });
    }
    view
}

/// Relevance data (eqs. 12-14) for `demos`, with one GP per frame that was not fitted on them.
pub(super) fn relevance_data(
    dim: usize,
    gps: &[(SparseGp, Option<LinearMean>)],
    grid: &[&GridDemo],
    demos: &[&Demonstration],
    config: &TrainConfig,
    out: &mut RelevanceData,
) {
    let (dwell_share, speed_power) = (config.dwell_speed_share, config.speed_weighting);
    for (g, d) in grid.iter().zip(demos) {
        let n = g.positions.len();
        let labels: Vec<Vector3<f64>> =
            (0..n - 1).map(|i| g.positions[i + 1] - g.positions[i]).collect();
        let lengths: Vec<f64> = labels.iter().map(|l| l.norm()).collect();
        let fast = fast_step(&lengths);
        let mut sorted = lengths.clone();
        sorted.sort_by(f64::total_cmp);
        // Speed weighting's reference: the median, never below a tenth of the mean step.
        let mean_step = lengths.iter().sum::<f64>() / lengths.len() as f64;
        let median = sorted[sorted.len() / 2].max(0.1 * mean_step);
        let views: Vec<FrameView> = gps
            .iter()
            .enumerate()
            .map(|(m, gp)| {
                frame_view(dim, gp, g, &d.frames()[m], config.classifier.variance_change)
            })
            .collect();
        // During a dwell the label has no direction, so cosine similarity and the variance
        // change are noise. The frame that mattered on arrival still matters while the robot
        // rests there: a slow sample takes the costs of the nearest moving sample of the same
        // demonstration (the previous one, or the next for a slow start). Without this the
        // classifier has no data at the final dwell and its weights relax toward uniform there.
        let moving: Vec<bool> = lengths.iter().map(|&l| l >= dwell_share * fast).collect();
        let source = |i: usize| -> Option<usize> {
            if moving[i] {
                return Some(i);
            }
            (0..i).rev().find(|&j| moving[j]).or_else(|| (i + 1..moving.len()).find(|&j| moving[j]))
        };
        let first_moving = moving.iter().position(|&m| m);
        for i in 0..labels.len() {
            out.phi.push(i as f64 / (n - 1) as f64);
            let mut src = source(i);
            let mut w = if src.is_some() { 1.0 } else { 0.0 };
            if speed_power > 0.0 {
                let informative = (lengths[i] / median).min(1.0).powf(speed_power);
                if first_moving.is_some_and(|f| i <= f) {
                    // Starting from rest there is no earlier movement to inherit: the sample
                    // keeps its own (noisy) costs at the weight its speed earns.
                    src = Some(i);
                    w = informative;
                } else if moving[i] {
                    w = informative;
                }
            }
            out.weight.push(w);
            let j = src.unwrap_or(i);
            for v in &views {
                out.similarity.push(cosine(&v.prediction[j], &labels[j], COSINE_FLOOR * fast));
                out.variance_sign.push(v.variance_sign[j]);
                out.uncertainty.push(v.uncertainty[j]);
            }
        }
    }
}
