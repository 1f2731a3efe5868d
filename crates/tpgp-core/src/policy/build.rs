//! Building a [`Policy`] from a validated [`Model`]: everything a step needs that does not
//! depend on the state, precomputed once.

use faer::traits::pulp::Arch;

use super::Policy;
use super::kdtree::KdTree;
use super::simd::ROW_BLOCK;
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
    /// Validate `model` ([`Model::validate`], the one check) and precompute everything a step
    /// needs (scaled inducing inputs, one k-d tree per frame over the lengthscale-scaled
    /// training inputs, the attractor's inverted covariances). Each call of
    /// [`Policy::step`] then advances one phi-grid step.
    pub fn new(model: &Model) -> Result<Policy, InvalidModel> {
        model.validate()?;
        let dim = model.dim;
        let n = model.train_points();
        let frames: Vec<FramePolicy> =
            (0..model.frames()).map(|f| build_frame(model, f, n)).collect();
        // Scratch for k and Q k, padded to whole row blocks.
        let max_inducing = frames.iter().map(|f| padded(f.inducing)).max().unwrap_or(0);
        Ok(Policy {
            dim,
            frames,
            classifier: model.classifier.clone(),
            gains: model.gains,
            c_phi: model.c_phi(),
            k_corr: model.gains.k_corr.min(n),
            max_inducing,
            train_points: n,
            max_steps: model.max_steps,
            orientations: model.auxiliary.orientations.clone(),
            gripper: model.auxiliary.gripper.clone(),
            arch: Arch::new(),
            attractor: match &model.attractor {
                Some(a) => Some(CompiledAttractor::new(a, model.frames(), dim)?),
                None => None,
            },
        })
    }
}
