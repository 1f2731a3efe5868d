//! Building a [`Policy`] from a validated [`Model`]: everything a step needs that does not
//! depend on the state, precomputed once.

use faer::traits::pulp::Arch;

use super::kdtree::KdTree;
use super::simd::ROW_BLOCK;
use super::{Policy, PolicyError};
use crate::attractor::CompiledAttractor;
use crate::mean::LinearMean;
use crate::model::{InvalidModel, Model};

/// One frame's local policy, precomputed for stepping.
#[derive(Debug, Clone)]
pub(super) struct FramePolicy {
    /// Number of inducing points M.
    pub(super) inducing: usize,
    pub(super) signal_var: f64,
    pub(super) output_scale: f64,
    /// ARD lengthscales (D).
    pub(super) lengthscales: Vec<f64>,
    /// Inducing inputs divided by the lengthscales, by coordinate: D columns of M (column
    /// layouts make every pass over the inducing points a plain vector loop).
    pub(super) inducing_cols: Vec<f64>,
    /// Mean weights by output: dim columns of M.
    pub(super) weight_cols: Vec<f64>,
    /// The symmetrised variance matrix (Q + Q^T) / 2 in the upper row-block panels of
    /// [`block_panels`].
    pub(super) var_panels: Vec<f64>,
    /// Training inputs divided by the lengthscales, each carrying its (unscaled) phi.
    pub(super) tree: KdTree,
    /// Explicit mean function added to the GP mean.
    pub(super) mean: Option<LinearMean>,
}

impl FramePolicy {
    /// The GP's prior variance in physical units, `output_scale^2 signal_var`.
    pub(super) fn prior_variance(&self) -> f64 {
        self.output_scale * self.output_scale * self.signal_var
    }
}

/// M rounded up to whole row blocks of the symmetric matrix-vector product.
pub(super) fn padded(m: usize) -> usize {
    m.div_ceil(ROW_BLOCK) * ROW_BLOCK
}

/// The symmetrised variance matrix (Q + Q^T) / 2 as the row-block panels the step's
/// symmetric product reads, zero-padded to [`padded`]`(m)` rows: per block of B rows, their
/// full B x B diagonal block, then their entries right of it. (The validator has refused a
/// clearly asymmetric Q; a trained one is symmetric up to rounding.)
fn block_panels(m: usize, q: &[f64]) -> Vec<f64> {
    let entry = |j: usize, l: usize| -> f64 {
        if j >= m || l >= m { 0.0 } else { 0.5 * (q[j * m + l] + q[l * m + j]) }
    };
    let mp = padded(m);
    let b = ROW_BLOCK;
    let blocks = mp / b;
    let mut panels = Vec::with_capacity(b * b * (blocks + blocks * blocks.saturating_sub(1) / 2));
    for j in (0..mp).step_by(b) {
        for r in j..j + b {
            for c in j..j + b {
                panels.push(entry(r, c));
            }
        }
        for r in j..j + b {
            for c in j + b..mp {
                panels.push(entry(r, c));
            }
        }
    }
    panels
}

fn build_frame(model: &Model, frame: usize, n: usize) -> FramePolicy {
    let dim = model.dim;
    let d = dim + 1;
    let lp = &model.local_policies[frame];
    let gp = &lp.gp;
    let m = gp.inducing.len() / d;
    let scale = |rows: &[f64]| -> Vec<f64> {
        rows.chunks_exact(d)
            .flat_map(|r| r.iter().zip(&gp.lengthscales).map(|(x, l)| x / l))
            .collect()
    };
    let scaled_inputs = scale(&lp.inputs);
    let train_phi: Vec<f64> = lp.inputs.chunks_exact(d).map(|r| r[dim]).take(n).collect();
    let scaled_inducing = scale(&gp.inducing);
    let columns = |rows: &[f64], width: usize| -> Vec<f64> {
        (0..width).flat_map(|c| rows.chunks_exact(width).map(move |r| r[c])).collect()
    };
    FramePolicy {
        inducing: m,
        signal_var: gp.signal_var,
        output_scale: gp.output_scale,
        lengthscales: gp.lengthscales.clone(),
        inducing_cols: columns(&scaled_inducing, d),
        weight_cols: columns(&gp.weights, dim),
        var_panels: block_panels(m, &gp.var_matrix),
        tree: KdTree::build(&scaled_inputs, d, &train_phi),
        mean: lp.mean.clone(),
    }
}

impl Policy {
    /// A policy stepping one phi-grid step per call ([`Model::grid_period`] seconds): the
    /// paper's rollout, and the cheapest offline one. A controller uses
    /// [`Policy::with_period`] with its own period. See [`Policy::with_period`] for the rest.
    pub fn new(model: &Model) -> Result<Policy, InvalidModel> {
        model.validate()?;
        Ok(Self::build(model, model.grid_period()))
    }

    /// A policy for a controller that calls [`Policy::step`] every `dt` seconds (0.001 at
    /// 1 kHz). The time base is fixed at construction, not per call, so that the step's
    /// scaling is precomputed and one policy is one skill at one rate. Every rate of the step
    /// scales with dt: one tick covers dt / [`Model::grid_period`] phi-grid steps of
    /// displacement, progress, progress correction, attractor pull and variance correction
    /// (one Euler step of length dt of the skill's dynamics), so the skill lasts as long at
    /// any rate as when it was demonstrated, and no tick moves farther than
    /// [`Model::speed_limit`] times dt.
    ///
    /// Validates `model` ([`Model::validate`], the one check) and precomputes everything a
    /// step needs (scaled inducing inputs, one k-d tree per frame over the lengthscale-scaled
    /// training inputs, the attractor's inverted covariances, the phase gate's goals).
    pub fn with_period(model: &Model, dt: f64) -> Result<Policy, PolicyError> {
        model.validate()?;
        let max = model.timing.duration();
        if !(dt.is_finite() && dt > 0.0 && dt <= max) {
            return Err(PolicyError::Period { dt, max });
        }
        Ok(Self::build(model, dt))
    }

    /// Build from a validated model for period `dt`.
    fn build(model: &Model, dt: f64) -> Policy {
        let dim = model.dim;
        let n = model.train_points();
        let frames: Vec<FramePolicy> =
            (0..model.frames()).map(|f| build_frame(model, f, n)).collect();
        // Scratch for k and Q k, padded to whole row blocks.
        let max_inducing = frames.iter().map(|f| padded(f.inducing)).max().unwrap_or(0);
        let grid_period = model.grid_period();
        let tick = dt / grid_period;
        let gripper = model.auxiliary.gripper.clone();
        let levels = gripper.as_ref().map_or((0.0, 0.0), |g| {
            g.iter().fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(*v), hi.max(*v)))
        });
        Policy {
            dim,
            frames,
            classifier: model.classifier.clone(),
            gains: model.gains,
            c_phi: model.c_phi(),
            period: dt,
            tick,
            max_step: model.speed_limit() * dt,
            max_correction: model.speed_limit() * grid_period,
            k_corr: model.gains.k_corr.min(n),
            max_inducing,
            train_points: n,
            // The model's cap in grid steps, in ticks; bounded because validation bounds both.
            max_steps: (model.max_steps as f64 / tick).ceil().min(1e15) as usize,
            orientations: model.auxiliary.orientations.clone(),
            gripper,
            gripper_levels: levels,
            arch: Arch::new(),
            // Validation compiled it once already; it cannot fail here.
            attractor: model
                .attractor
                .as_ref()
                .and_then(|a| CompiledAttractor::new(a, model.frames(), dim).ok()),
            gates: super::gate::gates(model),
        }
    }
}
