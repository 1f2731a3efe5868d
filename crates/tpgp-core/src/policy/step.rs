//! One step of the combined skill: the input and output of a tick, and [`Policy::step`].

use nalgebra::Vector3;

use super::gate;
use super::simd::FrameStep;
use super::{MAX_INPUT, Policy, StepError, Workspace};
use crate::attractor::AttractorGains;
use crate::classifier::normalise_log_weights;
use crate::geometry::Pose;

/// Below this the variance gradient names no direction (far from data it underflows).
const MIN_GRADIENT: f64 = 1e-300;

/// Input of one step.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// Current position in the world frame (z ignored for a 2D model).
    pub position: Vector3<f64>,
    /// Current pose of every task frame, in the model's frame order (they may move between
    /// steps).
    pub frames: &'a [Pose],
    /// Current progress phi; the step returns the next one in [`StepOutput::phi`].
    pub phi: f64,
}

/// Result of one step; create it with [`Policy::output`] and reuse it (fixed capacity).
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    pub(super) displacement: Vector3<f64>,
    pub(super) phi: f64,
    pub(super) alpha: Vec<f64>,
    pub(super) variance: Vec<f64>,
    pub(super) phi_corr: Vec<f64>,
    pub(super) nearest: usize,
    pub(super) std: f64,
    pub(super) out_of_distribution: bool,
    pub(super) orientation: Option<[f64; 4]>,
    pub(super) gripper: Option<f64>,
}

/// Share of the prior variance above which a state counts as out of distribution
/// ([`StepOutput::out_of_distribution`]): there the local GPs know less than half of what they
/// know at their data, and the step is mostly the variance correction and the attractor.
pub const OUT_OF_DISTRIBUTION_SHARE: f64 = 0.5;

/// Gripper hysteresis: the command changes only when the vote (0 = open, 1 = closed, see
/// [`StepOutput::gripper`]) crosses 0.5 by more than this, so it cannot flip every tick.
pub const GRIPPER_HYSTERESIS: f64 = 0.25;

impl StepOutput {
    /// Displacement for this tick in the world frame (eq. 17; z = 0 for a 2D model).
    pub fn displacement(&self) -> Vector3<f64> {
        self.displacement
    }
    /// The new progress phi (eq. 18), in [0, 1]; pass it to the next step.
    pub fn phi(&self) -> f64 {
        self.phi
    }
    /// Blended predictive standard deviation of the displacement, `sqrt(sum_m alpha_m
    /// Sigma_m)` with the (blended) relevance weights, in world units: how unsure the skill is
    /// here. A controller can slow down as it grows.
    pub fn std(&self) -> f64 {
        self.std
    }
    /// True when the blended variance is above [`OUT_OF_DISTRIBUTION_SHARE`] of the blended
    /// prior variance: the state is far from every demonstration in the frames that matter
    /// now, and a controller may want to stop or hand over.
    pub fn out_of_distribution(&self) -> bool {
        self.out_of_distribution
    }
    /// Relevance weight of each frame at the input phi.
    pub fn alpha(&self) -> &[f64] {
        &self.alpha
    }
    /// Predictive (latent) variance of each frame's local policy, physical units.
    pub fn variance(&self) -> &[f64] {
        &self.variance
    }
    /// phi_corr of each frame: mean phi of the most correlated training points.
    pub fn phi_corr(&self) -> &[f64] {
        &self.phi_corr
    }
    /// Training index of the sample nearest to the state in the most relevant frame.
    pub fn nearest_training_point(&self) -> usize {
        self.nearest
    }
    /// Commanded orientation `[qx, qy, qz, qw]` in the world, when the model has
    /// orientations: per frame, the sign-aligned mean of the `k_corr` most correlated training
    /// samples' orientations relative to that frame, rotated by the frame's current pose; then
    /// the frames' predictions averaged (sign-aligned, normalised) with weights alpha_m times
    /// the consistency of their samples (the mean's length), so the frame whose
    /// demonstrations agree on the orientation decides it, as in a product of Gaussians.
    pub fn orientation(&self) -> Option<[f64; 4]> {
        self.orientation
    }
    /// Gripper command, when the model has a gripper channel: the smallest or the largest
    /// demonstrated value, never one in between. The vote is the relevance-weighted mean over
    /// frames of the `k_corr` most correlated samples' values, scaled to 0..=1; the command
    /// changes only when the vote passes 0.5 by [`GRIPPER_HYSTERESIS`]. The step reads the
    /// previous command from this output (the one state a step keeps, so the gripper cannot
    /// chatter): reuse one output across ticks; a fresh one starts at the vote's side of 0.5.
    pub fn gripper(&self) -> Option<f64> {
        self.gripper
    }
}

impl Policy {
    /// Check a step's input: finite values and one pose per frame. A rollout runs the same
    /// check.
    pub fn check_input(&self, input: &StepInput<'_>) -> Result<(), StepError> {
        for (axis, &value) in input.position.iter().enumerate() {
            if !value.is_finite() {
                return Err(StepError::NonFinitePosition { axis, value });
            }
        }
        if !input.phi.is_finite() {
            return Err(StepError::NonFinitePhi { value: input.phi });
        }
        if input.frames.len() != self.frames.len() {
            return Err(StepError::WrongFrameCount {
                expected: self.frames.len(),
                got: input.frames.len(),
            });
        }
        for (frame, pose) in input.frames.iter().enumerate() {
            let t = pose.translation;
            let q = pose.rotation.quaternion();
            let parts = [
                ("x", t.x),
                ("y", t.y),
                ("z", t.z),
                ("qx", q.i),
                ("qy", q.j),
                ("qz", q.k),
                ("qw", q.w),
            ];
            if let Some(&(what, value)) = parts.iter().find(|(_, v)| !v.is_finite()) {
                return Err(StepError::NonFiniteFrame { frame, what, value });
            }
        }
        Ok(())
    }

    /// The classifier's relevance weights at phi ([`crate::classifier::Classifier::weights`],
    /// allocation-free with the workspace's kernel buffer).
    fn relevance(&self, phi: f64, kernel: &mut [f64], alpha: &mut [f64]) {
        self.classifier.weights_into(phi, kernel, alpha);
    }

    /// One control tick: see the [module documentation](crate::policy) for its parts.
    ///
    /// Never allocates, locks or panics; the work is bounded by the model's sizes. Invalid
    /// input (non-finite values, wrong number of frame poses, a workspace or output from a
    /// policy of other sizes) returns an error and leaves the workspace usable.
    pub fn step(
        &self,
        ws: &mut Workspace,
        input: &StepInput<'_>,
        out: &mut StepOutput,
    ) -> Result<(), StepError> {
        self.check_scratch(ws, out)?;
        self.check_input(input)?;
        let dim = self.dim;
        // Progress lives in [0, 1]: the classifier, the attractor and phi_corr know nothing
        // beyond it.
        let phi = input.phi.clamp(0.0, 1.0);
        let g = &self.gains;
        self.relevance(phi, &mut ws.relevance_kernel, &mut out.alpha);
        let p_v = g.p_v * variance_fade(phi, g.variance_fade);
        // The skill is over at phi = 1 (StepGains::hold_at_end): no local GP step.
        let over = g.hold_at_end && phi >= 1.0;

        for (m, (fp, pose)) in self.frames.iter().zip(input.frames).enumerate() {
            let local = pose.point_to_local(&input.position);
            let mut x = [0.0; MAX_INPUT];
            x[..dim].copy_from_slice(&local.as_slice()[..dim]);
            x[dim] = phi;
            let mut xs = [0.0; MAX_INPUT];
            for ((s, v), l) in xs.iter_mut().zip(&x).zip(&fp.lengthscales) {
                *s = v / l;
            }
            let xs = &xs[..dim + 1];

            let (mut pred, found) = self.arch.dispatch(FrameStep {
                fp,
                dim,
                xs,
                kernel: &mut ws.kernel,
                qk: &mut ws.qk,
                heap: &mut ws.heap,
            });
            if let Some(mean) = &fp.mean {
                mean.add_to(&x[..dim], phi, &mut pred.mean);
            }
            // Only the variance above the floor asks for a correction (StepGains::variance_floor).
            let excess = (pred.variance - g.variance_floor * fp.prior_variance()).max(0.0);
            let v = variance_correction(dim, p_v, excess, &pred.grad, self.max_correction);
            let mut local_d = Vector3::zeros();
            if !over {
                for i in 0..dim {
                    local_d[i] = pred.mean[i] + v[i];
                }
            }
            ws.frame_displacement[m] = pose.vector_to_world(&local_d);
            out.variance[m] = pred.variance;

            let mut sum = 0.0;
            for nb in &ws.heap[..found] {
                sum += nb.value;
            }
            let phi_corr = sum / found.max(1) as f64;
            out.phi_corr[m] = phi_corr;
            ws.nearest[m] = ws.heap.first().map_or(0, |nb| nb.index);
            let neighbours = &ws.heap[..found];
            if let Some(o) = &self.orientations {
                let local = &o[m * self.train_points..(m + 1) * self.train_points];
                ws.frame_orientation[m] = frame_orientation(pose, local, neighbours);
            }
            if let Some(gr) = &self.gripper {
                let total: f64 = neighbours.iter().map(|nb| gr[nb.index]).sum();
                ws.gripper_vote[m] = total / found.max(1) as f64;
            }
        }
        if g.confidence > 0.0 {
            for ((a, fp), v) in out.alpha.iter_mut().zip(&self.frames).zip(&out.variance) {
                let prior = fp.prior_variance();
                *a = confidence_log_weight(*a, prior, *v, g.confidence, g.confidence_cap);
            }
            normalise_log_weights(&mut out.alpha);
        }
        let mut displacement = Vector3::zeros();
        let mut dphi_sum = 0.0;
        let least = g.min_progress - 1.0;
        for m in 0..self.frames.len() {
            displacement += out.alpha[m] * ws.frame_displacement[m];
            let mut lag = out.phi_corr[m] - phi;
            if g.monotone_phi && g.p_phi * lag < least {
                // The vote p_phi lag raised to min_progress - 1 (StepGains::monotone_phi);
                // written on the lag so that an unbounded vote keeps the paper's arithmetic
                // bit for bit.
                lag = least / g.p_phi;
            }
            dphi_sum += out.alpha[m] * g.p_phi * self.c_phi * lag;
        }
        // One tick is `tick` grid steps of every rate (Policy::with_period).
        displacement *= self.tick;
        let free_phi = (phi + self.tick * (self.c_phi + dphi_sum)).clamp(0.0, 1.0);
        let held = gate::binding(&self.gates, g.gate, dim, input, phi, free_phi);
        let blended = displacement;
        displacement = self.finish_displacement(input, &out.alpha, (phi, free_phi), &blended);
        let mut new_phi = free_phi;
        if let Some((at, goal)) = held {
            // Held at the goal's phase (the gate module): the local GPs' step without its part
            // leading away from the goal, and only while the step closes in on it.
            let towards = gate::without_retreat(dim, &blended, &input.position, &goal);
            let step = self.finish_displacement(input, &out.alpha, (phi, at), &towards);
            let share = g.min_progress * g.pull * self.tick;
            if gate::closes_in(dim, &step, &input.position, &goal, share) {
                (new_phi, displacement) = (at, step);
            }
        }

        let (mut var, mut prior) = (0.0, 0.0);
        for ((a, v), fp) in out.alpha.iter().zip(&out.variance).zip(&self.frames) {
            var += a * v;
            prior += a * fp.prior_variance();
        }
        out.std = var.max(0.0).sqrt();
        out.out_of_distribution = var > OUT_OF_DISTRIBUTION_SHARE * prior;

        // The training sample nearest in the most relevant frame (first on ties).
        let mut best = 0;
        for (m, a) in out.alpha.iter().enumerate() {
            if *a > out.alpha[best] {
                best = m;
            }
        }
        out.nearest = ws.nearest.get(best).copied().unwrap_or(0);
        if self.orientations.is_some() {
            out.orientation = Some(blend_orientations(&out.alpha, &ws.frame_orientation));
        }
        if self.gripper.is_some() {
            let vote: f64 = out.alpha.iter().zip(&ws.gripper_vote).map(|(a, v)| a * v).sum();
            out.gripper = Some(self.gripper_command(vote, out.gripper));
        }

        if let Some(&value) = displacement.iter().find(|v| !v.is_finite()) {
            return Err(StepError::NonFiniteResult { what: "displacement", value });
        }
        if !new_phi.is_finite() {
            return Err(StepError::NonFiniteResult { what: "phi", value: new_phi });
        }
        out.displacement = displacement;
        out.phi = new_phi;
        Ok(())
    }

    /// The blended local GPs' displacement `blended` (already scaled to the tick) made the
    /// tick's step: the attractor's pull and feedforward from phi to the new phi (`phis`),
    /// then the speed limit.
    fn finish_displacement(
        &self,
        input: &StepInput<'_>,
        alpha: &[f64],
        phis: (f64, f64),
        blended: &Vector3<f64>,
    ) -> Vector3<f64> {
        let g = &self.gains;
        let mut displacement = *blended;
        if let Some(a) = &self.attractor {
            let gains = AttractorGains {
                pull: g.pull * self.tick,
                feedforward: g.feedforward,
                relevance_floor: g.relevance_floor,
            };
            displacement = a.apply(&gains, input.frames, phis, alpha, &input.position, blended);
        }
        if self.dim == 2 {
            displacement.z = 0.0;
        }
        let length = displacement.norm();
        if length > self.max_step {
            displacement *= self.max_step / length;
        }
        displacement
    }

    /// The `out.len()` training points of `frame` most correlated with the local GP input
    /// `x` = (frame-local position, phi): nearest in lengthscale-scaled distance, ascending,
    /// ties to the lower index. Writes their training indices and returns how many there are
    /// (fewer than `out.len()` only when N is smaller). Allocation-free; uses `ws` for
    /// scratch, at most k_corr neighbours per call.
    pub fn nearest_training_points(
        &self,
        ws: &mut Workspace,
        frame: usize,
        x: &[f64],
        out: &mut [usize],
    ) -> Result<usize, StepError> {
        let expected = self.sizes();
        let got = (ws.nearest.len(), ws.kernel.len().min(ws.qk.len()), ws.heap.len());
        if got != expected {
            return Err(StepError::Mismatch { what: "workspace", got, expected });
        }
        let Some(fp) = self.frames.get(frame) else {
            return Err(StepError::NoSuchFrame { frame, frames: self.frames.len() });
        };
        if x.len() != self.dim + 1 {
            return Err(StepError::InputLength { expected: self.dim + 1, got: x.len() });
        }
        let mut xs = [0.0; MAX_INPUT];
        for (axis, ((s, v), l)) in xs.iter_mut().zip(x).zip(&fp.lengthscales).enumerate() {
            if !v.is_finite() {
                return Err(StepError::NonFinitePosition { axis, value: *v });
            }
            *s = v / l;
        }
        let k = out.len().min(ws.heap.len());
        let (tree, xs, heap) = (&fp.tree, &xs[..self.dim + 1], &mut ws.heap[..k]);
        let found = self.arch.dispatch(|| tree.nearest(xs, heap));
        for (o, nb) in out.iter_mut().zip(&ws.heap[..found]) {
            *o = nb.index;
        }
        Ok(found)
    }
}

/// `ln(alpha) + beta ln(prior / variance)`: a relevance weight times its frame's relative
/// precision to the power beta, in logs. The variance is floored at `prior / cap`
/// ([`crate::model::StepGains::confidence_cap`]; without a cap at 1e-12 of the prior, so a GP
/// that interpolates exactly cannot claim infinite certainty).
pub(crate) fn confidence_log_weight(
    alpha: f64,
    prior: f64,
    variance: f64,
    beta: f64,
    cap: f64,
) -> f64 {
    let floor = if cap > 0.0 { prior / cap } else { prior * 1e-12 };
    alpha.ln() + beta * (prior / variance.max(floor)).ln()
}

impl Policy {
    /// The gripper's command for `vote` (blended mean of sample values) given the previous
    /// command ([`StepOutput::gripper`]).
    fn gripper_command(&self, vote: f64, previous: Option<f64>) -> f64 {
        let (open, closed) = self.gripper_levels;
        let range = closed - open;
        if range <= 0.0 {
            return open;
        }
        let u = (vote - open) / range;
        let was_closed = match previous {
            Some(p) => p == closed,
            None => u >= 0.5,
        };
        let threshold =
            if was_closed { 0.5 - GRIPPER_HYSTERESIS } else { 0.5 + GRIPPER_HYSTERESIS };
        if u > threshold { closed } else { open }
    }
}

/// One frame's orientation prediction in the world: the sign-aligned mean of the neighbours'
/// frame-relative quaternions `local`, normalised and rotated by the frame's rotation, with the
/// mean's length before normalising (1 when they all agree).
fn frame_orientation(
    pose: &Pose,
    local: &[[f64; 4]],
    neighbours: &[super::kdtree::Neighbour],
) -> ([f64; 4], f64) {
    let mut sum = [0.0; 4];
    let Some(first) = neighbours.first().map(|nb| local[nb.index]) else { return (sum, 0.0) };
    for nb in neighbours {
        let q = local[nb.index];
        let sign = if dot4(&q, &first) < 0.0 { -1.0 } else { 1.0 };
        for (s, v) in sum.iter_mut().zip(&q) {
            *s += sign * v;
        }
    }
    let norm = dot4(&sum, &sum).sqrt();
    if norm <= f64::MIN_POSITIVE {
        return (first, 0.0);
    }
    let q = nalgebra::Quaternion::new(sum[3], sum[0], sum[1], sum[2]) / norm;
    let world = pose.rotation.into_inner() * q;
    ([world.i, world.j, world.k, world.w], norm / neighbours.len() as f64)
}

/// The relevance- and consistency-weighted, sign-aligned mean of the frames' orientations,
/// normalised (the frame of largest weight sets the sign).
fn blend_orientations(alpha: &[f64], frames: &[([f64; 4], f64)]) -> [f64; 4] {
    let weight = |m: usize| alpha[m] * frames[m].1;
    let lead = (0..frames.len()).fold(0, |b, m| if weight(m) > weight(b) { m } else { b });
    let reference = frames[lead].0;
    let mut sum = [0.0; 4];
    for (m, (q, _)) in frames.iter().enumerate() {
        let w = if dot4(q, &reference) < 0.0 { -weight(m) } else { weight(m) };
        for (s, v) in sum.iter_mut().zip(q) {
            *s += w * v;
        }
    }
    let norm = dot4(&sum, &sum).sqrt();
    if norm > f64::MIN_POSITIVE && norm.is_finite() { sum.map(|v| v / norm) } else { reference }
}

fn dot4(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

/// The share of p_v left at phi (StepGains::variance_fade): 1 until `1 - fade`, then down to 0
/// at phi = 1.
#[inline]
fn variance_fade(phi: f64, fade: f64) -> f64 {
    if fade > 0.0 { ((1.0 - phi) / fade).clamp(0.0, 1.0) } else { 1.0 }
}

/// v = -p_v sqrt(var) g / |g| (eq. 10 with the true gradient), zero when |g| is negligible,
/// its length at most `max` (far from data sqrt(var) is the prior's).
#[inline]
fn variance_correction(dim: usize, p_v: f64, variance: f64, grad: &[f64; 3], max: f64) -> [f64; 3] {
    let c = grad.iter().take(dim).fold(0.0f64, |c, g| c.max(g.abs()));
    let mut v = [0.0; 3];
    if !c.is_finite() || c <= MIN_GRADIENT {
        return v;
    }
    let mut h = [0.0; 3];
    let mut norm2 = 0.0;
    for (hi, gi) in h.iter_mut().zip(grad).take(dim) {
        *hi = gi / c;
        norm2 += *hi * *hi;
    }
    let (length, norm) = ((p_v * variance.sqrt()).min(max), norm2.sqrt());
    for (vi, hi) in v.iter_mut().zip(&h).take(dim) {
        *vi = -length * hi / norm;
    }
    v
}
