//! Executing a learned skill (paper section IV-E, eqs. 16-19): the straightforward reference step
//! and offline rollouts.
//!
//! [`step`] is written for clarity and allocates: it is the reference the real-time
//! [`crate::policy::Policy`] is tested against (to 1e-12 up to the cancellation in
//! `s^2 - k^T Q k`). [`rollout`] runs the real-time policy itself, so an offline rollout and a
//! controller calling [`Policy::step`] every tick produce the same numbers. One step, for the
//! current world position `p`, frame poses `T_m = (t_m, R_m)` and progress `phi`:
//!
//! 1. `alpha = softmax(f(phi))` from the relevance classifier (eq. 16);
//! 2. per frame, the local input `x_m = (R_m^T (p - t_m), phi)`; the local GP's mean `mu_m`,
//!    latent variance `Sigma_m` and its true spatial gradient `g_m`;
//! 3. variance minimisation `v_m = -p_v sqrt(Sigma_m) g_m / |g_m|` (eq. 10 with the sign that
//!    actually lowers the variance; eq. 8 has it flipped), zero when `|g_m|` vanishes;
//! 4. `d = sum_m alpha_m R_m (mu_m + v_m)` (eq. 17 plus the rotation back to the world it omits);
//! 5. `phi_corr_m`: mean phi of the `k` training inputs of frame `m` nearest to `x_m` in
//!    lengthscale-scaled distance (the most correlated ones for an SE kernel);
//! 6. `dphi = c_phi + sum_m alpha_m p_phi c_phi (phi_corr_m - phi)` (eq. 18).

use nalgebra::{UnitQuaternion, Vector3};

use crate::geometry::Pose;
use crate::model::Model;
use crate::policy::{Policy, PolicyError, StepError, StepInput, StepOutput};

/// Errors from stepping or rolling out a model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RolloutError {
    /// The number of frame poses differs from the model's frames.
    #[error("the model has {expected} frames ({names}) but {got} poses were given")]
    FrameCount {
        /// Frames of the model.
        expected: usize,
        /// Poses given.
        got: usize,
        /// The model's frame names.
        names: String,
    },
    /// A non-finite input value.
    #[error("{what} is not finite ({value})")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// A 2D model got a 3D position or a non-planar frame.
    #[error("the model is 2D but {0}")]
    NotPlanar(String),
    /// The model cannot be stepped (inconsistent sizes or values).
    #[error("invalid model: {0}")]
    Model(#[from] PolicyError),
    /// A step was refused.
    #[error("step: {0}")]
    Step(#[from] StepError),
}

/// Result of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// World-frame displacement for this step (eq. 17); z = 0 in 2D.
    pub displacement: Vector3<f64>,
    /// Progress after this step (eq. 18).
    pub phi: f64,
    /// Relevance weight of each frame at the input phi.
    pub alpha: Vec<f64>,
    /// Latent predictive variance of each local policy (physical units).
    pub variance: Vec<f64>,
    /// Orientation of the most correlated training sample, when the model has orientations.
    pub orientation: Option<UnitQuaternion<f64>>,
    /// Gripper value of the most correlated training sample, when the model has a gripper.
    pub gripper: Option<f64>,
}

/// Squared lengthscale-scaled distance between a GP input and a training input row.
fn scaled_dist2(x: &[f64], row: &[f64], lengthscales: &[f64]) -> f64 {
    x.iter().zip(row).zip(lengthscales).map(|((a, b), l)| ((a - b) / l).powi(2)).sum()
}

/// Indices of the `k` rows of `inputs` (row length `x.len()`) nearest to `x` in scaled
/// distance, nearest first; ties go to the lower index. A full scan: this is the reference.
pub fn nearest_training_points(
    inputs: &[f64],
    x: &[f64],
    lengthscales: &[f64],
    k: usize,
) -> Vec<usize> {
    let width = x.len();
    let mut d: Vec<(f64, usize)> = inputs
        .chunks_exact(width)
        .enumerate()
        .map(|(i, row)| (scaled_dist2(x, row, lengthscales), i))
        .collect();
    d.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    d.into_iter().take(k).map(|(_, i)| i).collect()
}

/// Check that the poses and position fit the model.
pub fn check_inputs(
    model: &Model,
    position: &Vector3<f64>,
    frames: &[Pose],
    phi: f64,
) -> Result<(), RolloutError> {
    if frames.len() != model.frames() {
        return Err(RolloutError::FrameCount {
            expected: model.frames(),
            got: frames.len(),
            names: model.frame_names.join(", "),
        });
    }
    for v in position.iter() {
        if !v.is_finite() {
            return Err(RolloutError::NonFinite { what: "position", value: *v });
        }
    }
    if !phi.is_finite() {
        return Err(RolloutError::NonFinite { what: "phi", value: phi });
    }
    for f in frames {
        for v in f.translation.iter().chain(f.rotation.coords.iter()) {
            if !v.is_finite() {
                return Err(RolloutError::NonFinite { what: "frame pose", value: *v });
            }
        }
    }
    if model.dim == 2 {
        if position.z != 0.0 {
            return Err(RolloutError::NotPlanar(format!("the position has z = {}", position.z)));
        }
        if let Some(i) = frames.iter().position(|f| !f.is_planar(1e-9)) {
            return Err(RolloutError::NotPlanar(format!(
                "frame '{}' is not a planar pose",
                model.frame_names.get(i).map_or("?", String::as_str)
            )));
        }
    }
    Ok(())
}

/// Variance-minimisation vector (eq. 10, correct sign) from the spatial variance gradient.
///
/// Scales by the largest component before normalising: far from the data `|g|` underflows and
/// `g / |g|` would be 0/0. Returns zero when the gradient carries no direction.
pub fn variance_correction(p_v: f64, variance: f64, grad: &[f64], out: &mut [f64]) {
    let c = grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
    out.iter_mut().for_each(|o| *o = 0.0);
    if !(c.is_finite() && c > 1e-300) || p_v == 0.0 {
        return;
    }
    let norm = grad.iter().map(|g| (g / c).powi(2)).sum::<f64>().sqrt();
    let s = -p_v * variance.max(0.0).sqrt() / norm;
    for (o, g) in out.iter_mut().zip(grad) {
        *o = s * (g / c);
    }
}

/// One reference step of the learned skill (see the module docs).
pub fn step(
    model: &Model,
    position: &Vector3<f64>,
    frames: &[Pose],
    phi: f64,
) -> Result<Step, RolloutError> {
    check_inputs(model, position, frames, phi)?;
    let dim = model.dim;
    let m = model.frames();
    let g = &model.gains;
    let mut alpha = vec![0.0; m];
    model.classifier.weights(phi, &mut alpha);
    let mut variance = vec![0.0; m];
    let mut displacement = Vector3::zeros();
    let mut dphi = g.c_phi;
    let mut x = vec![0.0; dim + 1];
    let mut mean = vec![0.0; dim];
    let mut grad = vec![0.0; dim + 1];
    let mut v = vec![0.0; dim];
    let mut best_frame = 0;
    for (f, (lp, pose)) in model.local_policies.iter().zip(frames).enumerate() {
        let q = pose.point_to_local(position);
        x[..dim].copy_from_slice(&q.as_slice()[..dim]);
        x[dim] = phi;
        let var = lp.gp.predict_with_grad(&x, &mut mean, &mut grad);
        variance[f] = var;
        variance_correction(g.p_v, var, &grad[..dim], &mut v);
        let mut local = Vector3::zeros();
        for i in 0..dim {
            local[i] = mean[i] + v[i];
        }
        displacement += alpha[f] * pose.vector_to_world(&local);
        let near = nearest_training_points(&lp.inputs, &x, &lp.gp.lengthscales, g.k_corr);
        if !near.is_empty() {
            let phi_corr = near.iter().map(|&i| lp.inputs[i * (dim + 1) + dim]).sum::<f64>()
                / near.len() as f64;
            dphi += alpha[f] * g.p_phi * g.c_phi * (phi_corr - phi);
        }
        if alpha[f] > alpha[best_frame] {
            best_frame = f;
        }
    }
    let (mut orientation, mut gripper) = (None, None);
    let aux = &model.auxiliary;
    if aux.orientations.is_some() || aux.gripper.is_some() {
        let lp = &model.local_policies[best_frame];
        let q = frames[best_frame].point_to_local(position);
        x[..dim].copy_from_slice(&q.as_slice()[..dim]);
        x[dim] = phi;
        if let Some(&n) = nearest_training_points(&lp.inputs, &x, &lp.gp.lengthscales, 1).first() {
            orientation = aux.orientations.as_ref().and_then(|o| o.get(n)).map(|q| {
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]))
            });
            gripper = aux.gripper.as_ref().and_then(|gr| gr.get(n)).copied();
        }
    }
    Ok(Step { displacement, phi: phi + dphi, alpha, variance, orientation, gripper })
}

/// The settle phase: once phi reaches 1, hold it there and keep stepping until the displacement
/// is small, so a rollout that arrives late still converges instead of stopping short.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settle {
    /// Stop settling when the step is shorter than this (world units).
    pub tolerance: f64,
    /// At most this many settle steps.
    pub max_steps: usize,
}

/// Options of an offline rollout.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RolloutOptions {
    /// Step cap (default: the model's `max_steps`).
    pub max_steps: Option<usize>,
    /// Optional settle phase after phi reaches 1.
    pub settle: Option<Settle>,
}

/// A generated trajectory: row `i` is the state before step `i` (row 0 is the start).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// World positions.
    pub positions: Vec<Vector3<f64>>,
    /// Progress.
    pub phi: Vec<f64>,
    /// Relevance weights per row.
    pub alpha: Vec<Vec<f64>>,
    /// Local-policy variances per row.
    pub variance: Vec<Vec<f64>>,
    /// Gripper command per row, when the model has one.
    pub gripper: Option<Vec<f64>>,
    /// Orientation command per row, when the model has one.
    pub orientations: Option<Vec<UnitQuaternion<f64>>>,
}

impl Trajectory {
    fn push(&mut self, position: Vector3<f64>, phi: f64, s: &StepOutput) {
        self.positions.push(position);
        self.phi.push(phi);
        self.alpha.push(s.alpha().to_vec());
        self.variance.push(s.variance().to_vec());
        if let Some(gr) = s.gripper() {
            self.gripper.get_or_insert_with(Vec::new).push(gr);
        }
        if let Some([x, y, z, w]) = s.orientation() {
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
            self.orientations.get_or_insert_with(Vec::new).push(q);
        }
    }
}

/// Roll the skill out from `start` with fixed frame poses (eq. 19) until phi >= 1 or the step
/// cap, then optionally settle. Row `i` is the state before step `i`; the final row is where the
/// rollout stopped. Runs the real-time [`Policy`] on one workspace.
pub fn rollout(
    model: &Model,
    start: &Vector3<f64>,
    frames: &[Pose],
    options: &RolloutOptions,
) -> Result<Trajectory, RolloutError> {
    check_inputs(model, start, frames, 0.0)?;
    let policy = Policy::new(model)?;
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let cap = options.max_steps.unwrap_or(model.max_steps);
    let mut traj = Trajectory::default();
    let mut p = *start;
    let mut phi = 0.0;
    let mut steps = 0;
    while phi < 1.0 && steps < cap {
        policy.step(&mut ws, &StepInput { position: p, frames, phi }, &mut out)?;
        traj.push(p, phi, &out);
        p += out.displacement();
        phi = out.phi();
        steps += 1;
    }
    if let Some(settle) = options.settle {
        phi = 1.0;
        for _ in 0..settle.max_steps {
            policy.step(&mut ws, &StepInput { position: p, frames, phi }, &mut out)?;
            traj.push(p, phi, &out);
            p += out.displacement();
            if out.displacement().norm() < settle.tolerance {
                break;
            }
        }
    }
    // The final state: evaluate once more so every row has weights and variances.
    policy.step(&mut ws, &StepInput { position: p, frames, phi }, &mut out)?;
    traj.push(p, phi, &out);
    Ok(traj)
}
