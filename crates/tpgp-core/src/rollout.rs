//! Executing a learned skill (paper section IV-E, eqs. 16-19): offline rollouts.
//!
//! [`rollout`] runs the real-time [`Policy`] itself, so an offline rollout and a controller
//! calling [`Policy::step`] every tick produce the same numbers ([`rollout_moving`] does the
//! same while the frames move, with each tick's poses); the straightforward reference
//! the policy is tested against is [`crate::policy::step_naive`]. One step, for the current
//! world position `p`, frame poses `T_m = (t_m, R_m)` and progress `phi`:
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
    #[error("invalid model")]
    Model(#[from] PolicyError),
    /// A step was refused.
    #[error("step")]
    Step(#[from] StepError),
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
    // Checked here so that the copy below never sees a wrong count.
    check_inputs(model, start, frames, 0.0)?;
    let same = |_: usize, poses: &mut [Pose]| {
        for (p, f) in poses.iter_mut().zip(frames) {
            *p = *f;
        }
    };
    rollout_moving(model, start, same, 0, options)
}

/// [`rollout`] while the frames move: before step `i`, and for the final row, the poses are
/// what `frames_at(i, poses)` writes for tick `i` (the row index), so each step sees the poses
/// of its own tick only, as a controller reading its sensors would, and nothing of where the
/// frames go next. `poses` holds the model's number of frames and the previous tick's poses
/// (identity poses before tick 0).
///
/// When phi reaches 1 before `min_steps` steps have run, the rollout keeps stepping with phi
/// held at 1 until it has (never beyond the step cap): a controller keeps following a frame
/// that is still moving instead of stopping where the frame was when the progress ran out.
/// The settle phase, if any, comes after. With poses that do not change and `min_steps` 0 this
/// is exactly [`rollout`].
pub fn rollout_moving(
    model: &Model,
    start: &Vector3<f64>,
    mut frames_at: impl FnMut(usize, &mut [Pose]),
    min_steps: usize,
    options: &RolloutOptions,
) -> Result<Trajectory, RolloutError> {
    let mut poses = vec![Pose::identity(); model.frames()];
    frames_at(0, &mut poses);
    check_inputs(model, start, &poses, 0.0)?;
    let policy = Policy::new(model)?;
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let cap = options.max_steps.unwrap_or(model.max_steps);
    let mut traj = Trajectory::default();
    let mut p = *start;
    let mut phi = 0.0;
    let mut steps = 0;
    // Poses for the tick of the next row; tick 0's are already in place.
    let mut at_tick = |tick: usize, poses: &mut [Pose]| -> Result<(), RolloutError> {
        if tick > 0 {
            frames_at(tick, poses);
            check_poses(model, poses)?;
        }
        Ok(())
    };
    while phi < 1.0 && steps < cap {
        at_tick(traj.positions.len(), &mut poses)?;
        policy.step(&mut ws, &StepInput { position: p, frames: &poses, phi }, &mut out)?;
        traj.push(p, phi, &out);
        p += out.displacement();
        phi = out.phi();
        steps += 1;
    }
    while steps < min_steps.min(cap) {
        phi = 1.0;
        at_tick(traj.positions.len(), &mut poses)?;
        policy.step(&mut ws, &StepInput { position: p, frames: &poses, phi }, &mut out)?;
        traj.push(p, phi, &out);
        p += out.displacement();
        steps += 1;
    }
    if let Some(settle) = options.settle {
        phi = 1.0;
        for _ in 0..settle.max_steps {
            at_tick(traj.positions.len(), &mut poses)?;
            policy.step(&mut ws, &StepInput { position: p, frames: &poses, phi }, &mut out)?;
            traj.push(p, phi, &out);
            p += out.displacement();
            if out.displacement().norm() < settle.tolerance {
                break;
            }
        }
    }
    // The final state: evaluate once more so every row has weights and variances.
    at_tick(traj.positions.len(), &mut poses)?;
    policy.step(&mut ws, &StepInput { position: p, frames: &poses, phi }, &mut out)?;
    traj.push(p, phi, &out);
    Ok(traj)
}

/// The frame checks of [`check_inputs`] alone (for poses that change between ticks).
fn check_poses(model: &Model, frames: &[Pose]) -> Result<(), RolloutError> {
    let origin = Vector3::zeros();
    check_inputs(model, &origin, frames, 0.0)
}
