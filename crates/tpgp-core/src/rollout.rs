//! Executing a learned skill (paper section IV-E, eqs. 16-19): offline rollouts.
//!
//! [`rollout`] runs the real-time [`Policy`] itself, so an offline rollout and a controller
//! calling [`Policy::step`] every tick produce the same numbers ([`rollout_moving`] does the
//! same while the frames move, with each tick's poses). Both are [`drive`], the one step
//! loop, which allocates nothing itself. The straightforward reference the policy is tested
//! against is `tpgp_core::testing::step_naive` (feature `testing`). One step, for the current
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
use crate::model::{InvalidModel, Model};
use crate::policy::{Policy, PolicyError, StepError, StepInput, StepOutput, Workspace};

/// Most values a collected rollout may hold (rows times the values of a row, counting each
/// row's two per-frame vectors as 6 values of bookkeeping): about 100 MB, whatever a model or
/// an option asks for. At 1 kHz a 3D two-frame skill may run about 8 minutes.
pub const MAX_ROLLOUT_VALUES: usize = 10_000_000;

/// Errors from rolling out a model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RolloutError {
    /// A 2D model got a start off the plane.
    #[error("the model is 2D but the start has z = {z}")]
    NotPlanarStart {
        /// The start's z.
        z: f64,
    },
    /// A 2D model got a frame pose that is not planar.
    #[error("the model is 2D but the pose of frame {frame} is not planar (z = 0, yaw only)")]
    NotPlanarFrame {
        /// Frame index.
        frame: usize,
    },
    /// The model cannot be stepped.
    #[error("invalid model: {0}")]
    Model(#[from] InvalidModel),
    /// A step was refused (non-finite input, wrong number of poses, ...).
    #[error("step: {0}")]
    Step(#[from] StepError),
    /// The control period is out of range.
    #[error(
        "control period is {dt:?} s; expected a number > 0 and at most the skill's duration, {max:?} s"
    )]
    Period {
        /// The period asked for.
        dt: f64,
        /// The median demonstration's duration.
        max: f64,
    },
    /// The step cap and settle steps allow a rollout longer than [`MAX_ROLLOUT_VALUES`] holds.
    #[error(
        "a rollout of up to {rows} rows (step cap, hold and settle steps) of {per_row} values \
         each exceeds the limit of {max} values; lower the step cap, the settle steps or the rate"
    )]
    TooLong {
        /// Rows the options allow.
        rows: u128,
        /// Values per row.
        per_row: usize,
        /// [`MAX_ROLLOUT_VALUES`].
        max: usize,
    },
}

impl From<PolicyError> for RolloutError {
    fn from(e: PolicyError) -> Self {
        match e {
            PolicyError::Model(m) => RolloutError::Model(m),
            PolicyError::Period { dt, max } => RolloutError::Period { dt, max },
        }
    }
}

/// The settle phase: once phi reaches 1, hold it there and keep stepping until the displacement
/// is small, so a rollout that arrives late still converges instead of stopping short.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settle {
    /// Stop settling when the step is shorter than this (world units per phi-grid step, so
    /// that it means the same speed at every control rate).
    pub tolerance: f64,
    /// At most this many settle steps (ticks).
    pub max_steps: usize,
}

/// Options of an offline rollout.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RolloutOptions {
    /// Step cap in ticks (default: the model's `max_steps`, converted to ticks of the period).
    pub max_steps: Option<usize>,
    /// Optional settle phase after phi reaches 1.
    pub settle: Option<Settle>,
    /// Control period dt in seconds ([`Policy::with_period`]); default one phi-grid step per
    /// tick ([`Policy::new`]).
    pub period: Option<f64>,
}

impl RolloutOptions {
    /// The policy these options step: [`Policy::with_period`] or [`Policy::new`].
    pub fn policy(&self, model: &Model) -> Result<Policy, RolloutError> {
        Ok(match self.period {
            Some(dt) => Policy::with_period(model, dt)?,
            None => Policy::new(model)?,
        })
    }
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
    /// Seconds between rows (the control period); row i is at time i times this.
    pub period: f64,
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

/// How a [`drive`] ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutSummary {
    /// Steps taken (the final evaluation, which moves nothing, not counted).
    pub steps: usize,
    /// Position after the last step.
    pub position: Vector3<f64>,
    /// phi after the last step.
    pub phi: f64,
    /// True when phi reached 1 (false: the step cap stopped it).
    pub finished: bool,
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
    let same = |_: usize, poses: &mut [Pose]| {
        for (p, f) in poses.iter_mut().zip(frames) {
            *p = *f;
        }
    };
    if frames.len() != model.frames() {
        // Reported by the step's own check, before any pose is copied.
        let got = frames.len();
        return Err(StepError::WrongFrameCount { expected: model.frames(), got }.into());
    }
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
    let policy = options.policy(model)?;
    check_size(&policy, model, min_steps, options)?;
    let mut poses = vec![Pose::identity(); model.frames()];
    frames_at(0, &mut poses);
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let mut traj = Trajectory { period: policy.period(), ..Trajectory::default() };
    let on_row = |p: &Vector3<f64>, phi: f64, o: &StepOutput| traj.push(*p, phi, o);
    let run = Run { start: *start, min_steps, options: *options };
    drive(&policy, (&mut ws, &mut out), &mut poses, frames_at, &run, on_row)?;
    Ok(traj)
}

/// What [`drive`] runs: the start, the least number of steps (see [`rollout_moving`]) and the
/// options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Run {
    /// Start position (world).
    pub start: Vector3<f64>,
    /// Keep stepping with phi held at 1 until this many steps have run.
    pub min_steps: usize,
    /// Step cap and settle phase.
    pub options: RolloutOptions,
}

/// The one step loop (eq. 19), allocation-free, behind [`rollout`] and [`rollout_moving`]:
/// from `run.start` with phi = 0, step with the poses `frames_at(tick, poses)` writes for each
/// tick after 0 (`poses` holds tick 0's when called), move by each displacement, until phi >= 1
/// or the step cap; then the `min_steps` hold and the settle phase; then one final evaluation
/// at the end state, so every row has weights and variances. `on_row` sees each row: the
/// position and phi a step started from and its output. Every tick's input is checked as the
/// step checks it, plus planarity for a 2D model.
pub fn drive(
    policy: &Policy,
    (ws, out): (&mut Workspace, &mut StepOutput),
    poses: &mut [Pose],
    mut frames_at: impl FnMut(usize, &mut [Pose]),
    run: &Run,
    mut on_row: impl FnMut(&Vector3<f64>, f64, &StepOutput),
) -> Result<RolloutSummary, RolloutError> {
    let options = &run.options;
    let cap = options.max_steps.unwrap_or(policy.max_steps());
    let mut p = run.start;
    let mut phi = 0.0;
    let mut steps = 0;
    let mut tick = 0;
    // One row: the poses of this tick, checked, then the step from (p, phi); returns the
    // step's displacement and new phi.
    let mut row = |p: &Vector3<f64>, phi: f64| -> Result<(Vector3<f64>, f64), RolloutError> {
        if tick > 0 {
            frames_at(tick, poses);
        }
        let input = StepInput { position: *p, frames: poses, phi };
        policy.check_input(&input)?;
        check_planar(policy.dim(), p, poses)?;
        policy.step(ws, &input, out)?;
        on_row(p, phi, out);
        tick += 1;
        Ok((out.displacement(), out.phi()))
    };
    while phi < 1.0 && steps < cap {
        let (d, next) = row(&p, phi)?;
        p += d;
        phi = next;
        steps += 1;
    }
    let finished = phi >= 1.0;
    while steps < run.min_steps.min(cap) {
        phi = 1.0;
        p += row(&p, phi)?.0;
        steps += 1;
    }
    if let Some(settle) = options.settle {
        phi = 1.0;
        for _ in 0..settle.max_steps {
            let d = row(&p, phi)?.0;
            p += d;
            steps += 1;
            if d.norm() < settle.tolerance * policy.grid_steps_per_tick() {
                break;
            }
        }
    }
    row(&p, phi)?;
    Ok(RolloutSummary { steps, position: p, phi, finished })
}

/// Refuse options whose longest rollout would hold more than [`MAX_ROLLOUT_VALUES`].
fn check_size(
    policy: &Policy,
    model: &Model,
    min_steps: usize,
    options: &RolloutOptions,
) -> Result<(), RolloutError> {
    let cap = options.max_steps.unwrap_or(policy.max_steps()) as u128;
    let settle = options.settle.map_or(0, |s| s.max_steps) as u128;
    let rows = cap.max(min_steps as u128) + settle + 1;
    let aux = usize::from(model.auxiliary.gripper.is_some())
        + 4 * usize::from(model.auxiliary.orientations.is_some());
    let per_row = model.dim + 1 + 2 * model.frames() + aux + 6;
    if rows * per_row as u128 > MAX_ROLLOUT_VALUES as u128 {
        return Err(RolloutError::TooLong { rows, per_row, max: MAX_ROLLOUT_VALUES });
    }
    Ok(())
}

/// A 2D model's start and frames must lie in the plane (z = 0, yaw-only rotations).
fn check_planar(dim: usize, position: &Vector3<f64>, frames: &[Pose]) -> Result<(), RolloutError> {
    if dim != 2 {
        return Ok(());
    }
    if position.z != 0.0 {
        return Err(RolloutError::NotPlanarStart { z: position.z });
    }
    match frames.iter().position(|f| !f.is_planar(1e-9)) {
        Some(frame) => Err(RolloutError::NotPlanarFrame { frame }),
        None => Ok(()),
    }
}
