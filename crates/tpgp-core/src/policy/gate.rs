//! The phase gate: phi does not run past a goal the robot has not reached (issue 17, not in
//! the paper).
//!
//! Why: with frames farther apart than in any demonstration, a frame's phi_corr comes from
//! whichever of its training points are least far from the robot, as often those of the leg
//! leaving its goal as those arriving; its vote then drives phi past the goal while the robot
//! is still on its way, the classifier hands the weight to the next frame, and the goal is
//! skipped (docs/generalisation.md, "Three_frame far").
//!
//! A frame's goal is the attractor knot where its demonstrations agree most (the smallest
//! covariance trace), at that knot's phi_k; the frame is gated when the classifier gives it
//! more than half the weight there (a goal at phi 1 holds nothing). While the robot is
//! farther from the goal (placed by the frame's current pose) than [`StepGains::gate`] times
//! the knot's RMS radius (the square root of the covariance's trace), a step that would carry
//! phi past phi_k holds it there, so the classifier and the attractor stay at the goal's
//! phase, and the local GPs' step loses its component leading away from the goal (at the
//! goal's phase they predict the demonstrations' departure from it, which held the robot a
//! few units short where it arrived from a side no demonstration did). The way out: the hold
//! lasts only while that step (at the held phi, speed limit included) closes the gap at no
//! less than `min_progress` times the rate the attractor's pull alone would
//! ([`StepGains::min_progress`], [`StepGains::pull`]); where the step stands still or turns
//! away short of the goal (a target off the goal, a fixed point), phi goes on as without the
//! gate. So a robot that follows its steps is held for a bounded time (its gap shrinks by
//! that share every tick); one held back by something else (an obstacle) is held while it is.
//! Everything but one distance per gate is fixed at [`crate::policy::Policy::new`].

use nalgebra::Vector3;

use super::StepInput;
use crate::model::Model;
#[cfg(doc)]
use crate::model::StepGains;

/// Relevance above which a frame's goal is gated: the frame leads the skill there.
const LEADING_WEIGHT: f64 = 0.5;

/// One frame's goal where the phase gate holds phi, fixed at construction
/// ([`crate::policy::Policy::gates`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Gate {
    /// The frame whose goal this is.
    pub frame: usize,
    /// phi_k, the phi of the goal's knot.
    pub phi: f64,
    /// The goal in the frame's coordinates (the knot's mean; z = 0 in 2D).
    pub goal: Vector3<f64>,
    /// RMS radius of the demonstrations about the goal, sqrt(trace(S)), in world units.
    pub radius: f64,
}

/// Every gated frame's goal: none without an attractor, or with the gate, the least progress
/// or the pull at 0 (without the last two the gate would have no way out).
pub(crate) fn gates(model: &Model) -> Vec<Gate> {
    let g = &model.gains;
    let Some(a) = model.attractor.as_ref().filter(|_| g.gate > 0.0) else { return Vec::new() };
    if !(g.min_progress > 0.0 && g.pull > 0.0) {
        return Vec::new();
    }
    let (dim, knots) = (a.dim, a.knots);
    let spacing = 1.0 / (knots - 1) as f64;
    let mut weights = vec![0.0; model.frames()];
    let mut out = Vec::new();
    for (frame, fg) in a.frames.iter().enumerate() {
        let trace = |k: usize| (0..dim).map(|i| fg.cov[(k * dim + i) * dim + i]).sum::<f64>();
        let tightest = (0..knots)
            .filter(|&k| fg.informative[k])
            .min_by(|&i, &j| trace(i).total_cmp(&trace(j)));
        let Some(k) = tightest else { continue };
        let phi = k as f64 * spacing;
        model.classifier.weights(phi, &mut weights);
        // A goal at the end of the skill holds nothing: phi stops there anyway.
        if weights[frame] > LEADING_WEIGHT && phi < 1.0 {
            let mut goal = Vector3::zeros();
            goal.as_mut_slice()[..dim].copy_from_slice(&fg.mean[k * dim..(k + 1) * dim]);
            let radius = trace(k).max(0.0).sqrt();
            out.push(Gate { frame, phi, goal, radius });
        }
    }
    out.sort_by(|a, b| a.phi.total_cmp(&b.phi));
    out
}

/// The goal that holds phi this step, if any: the first gate (in phi order) that the step from
/// the input's phi (`phi`, clamped to 0..=1) to the free `next` reaches or crosses while its
/// goal is farther than `gain` radii from the input's position. Returns the held phi (the
/// gate's) and the goal in the world. Allocation-free.
pub(crate) fn binding(
    gates: &[Gate],
    gain: f64,
    dim: usize,
    input: &StepInput<'_>,
    phi: f64,
    next: f64,
) -> Option<(f64, Vector3<f64>)> {
    gates.iter().filter(|gate| phi <= gate.phi && gate.phi < next).find_map(|gate| {
        let goal = input.frames[gate.frame].point_to_world(&gate.goal);
        let reach = gain * gate.radius;
        (gap(dim, &input.position, &goal) > reach * reach).then_some((gate.phi, goal))
    })
}

/// Whether `step` brings `position` closer to `goal` by at least `share` of the gap (the
/// least closing rate that keeps a hold, [`binding`]).
pub(crate) fn closes_in(
    dim: usize,
    step: &Vector3<f64>,
    position: &Vector3<f64>,
    goal: &Vector3<f64>,
    share: f64,
) -> bool {
    // (goal - p) . step >= share |goal - p|^2: the step's component towards the goal is at
    // least share |goal - p|.
    let toward: f64 = (0..dim).map(|i| (goal[i] - position[i]) * step[i]).sum();
    toward >= share * gap(dim, position, goal)
}

/// `step` without its component leading away from `goal` (unchanged where it heads towards
/// the goal or across).
pub(crate) fn without_retreat(
    dim: usize,
    step: &Vector3<f64>,
    position: &Vector3<f64>,
    goal: &Vector3<f64>,
) -> Vector3<f64> {
    let mut to_goal = Vector3::zeros();
    for i in 0..dim {
        to_goal[i] = goal[i] - position[i];
    }
    let (along, length2) = (to_goal.dot(step), to_goal.norm_squared());
    if along >= 0.0 || length2 <= 0.0 { *step } else { step - (along / length2) * to_goal }
}

/// Squared distance over the first `dim` coordinates.
fn gap(dim: usize, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (0..dim).map(|i| (a[i] - b[i]).powi(2)).sum()
}
