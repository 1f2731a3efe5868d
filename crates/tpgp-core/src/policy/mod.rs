//! The real-time policy: one allocation-free step of the combined skill (paper eqs. 10, 16-18)
//! for a controller that calls it every tick.
//!
//! [`Policy`] is built once from a [`Model`] (validation, lengthscale-scaled inducing inputs,
//! one exact k-nearest-neighbour index per frame for phi_corr) and is immutable, so one policy
//! can be shared by many threads. Each thread owns a [`Workspace`] (every scratch buffer, sized
//! at construction) and a [`StepOutput`]; [`Policy::step`] then never allocates, takes no lock,
//! and does work bounded by the model's sizes (M inducing points and N training points per
//! frame).
//!
//! Progress phi is passed in and the new phi handed back rather than kept in the workspace: the
//! workspace stays pure scratch, so a controller can restart, rewind or share a skill without
//! resetting hidden state.
//!
//! # One step
//! Given the world position p, the current frame poses T_m = (t_m, R_m) and phi:
//! 1. relevance alpha = softmax of the classifier at phi;
//! 2. per frame, the local input x = (R_m^T (p - t_m), phi); the local GP's mean mu_m, latent
//!    variance Sigma_m (physical units, clamped at 0) and its true gradient g_m over the spatial
//!    inputs (the paper's eq. 8 has the sign flipped);
//! 3. variance correction v_m = -p_v sqrt(Sigma_m) g_m / |g_m|, zero when |g_m| is negligible
//!    (g is divided by its largest component first, so far from data it does not underflow);
//!    with `gains.variance_floor` = f > 0 (off in the default training and the paper) Sigma_m
//!    there is replaced by max(Sigma_m - f S_m, 0), S_m the GP's prior variance, so that at
//!    its data, where a GP knows the motion, the correction is 0; with `gains.variance_fade`
//!    = w > 0 (the default training's 0.1, off in the paper) p_v is scaled by
//!    min((1 - phi) / w, 1), so the correction fades out over the last share w of the phase
//!    and the attractor alone settles the end; with `gains.hold_at_end` (the default
//!    training's, not the paper's) mu_m + v_m is 0 at phi = 1: the skill is over and only the
//!    attractor's pull (step 4) holds the robot at the end;
//! 4. displacement d = sum_m alpha_m R_m (mu_m + v_m) (eq. 17 with the rotation back to the
//!    world that the paper omits); with confidence-weighted blending (`gains.confidence` =
//!    beta > 0, off in the paper) alpha_m is first replaced by alpha_m (S_m / Sigma_m)^beta,
//!    renormalised, where S_m is the GP's prior variance and Sigma_m is floored at
//!    S_m / `gains.confidence_cap`, and that alpha is used from here on;
//!    when the model has an attractor (the default training adds one, the paper has none), d
//!    also gets gain (x* - p), x* the alpha-weighted product of the frames' Gaussians of the
//!    demonstrated positions at phi ([`crate::attractor`]);
//! 5. phi_corr_m = mean phi of the `k_corr` training inputs most correlated with x, i.e. nearest
//!    in lengthscale-scaled distance (exact, ties to the lower training index);
//! 6. new phi = phi + c_phi (1 + sum_m alpha_m v_m) with each frame's vote
//!    v_m = p_phi (phi_corr_m - phi) (eq. 18); with `gains.monotone_phi` (the default
//!    training's, not the paper's) v_m is raised to at least `gains.min_progress` - 1, so phi
//!    never decreases, never stops for good (min_progress > 0), and a frame whose data are all
//!    far from x cannot hold the progress back against the others; with a phase gate
//!    (`gains.gate` > 0, the default training's, not the paper's) phi waits at a leading
//!    frame's goal until the robot is near it, for as long as the step closes in on it, and
//!    the local GPs' step does not lead away from it meanwhile (the `gate` module);
//! 7. time and limits: every rate above is per phi-grid step; one tick covers
//!    dt / [`Model::grid_period`] grid steps of them ([`Policy::with_period`]; [`Policy::new`]
//!    steps one grid step per call), phi is clamped to [0, 1] (in and out), each frame's
//!    variance correction to the speed limit times the grid period, and the displacement to
//!    the speed limit times dt ([`Model::speed_limit`]);
//! 8. confidence: the blended predictive standard deviation and an out-of-distribution flag
//!    ([`StepOutput::std`], [`StepOutput::out_of_distribution`]);
//! 9. when the model has them, orientation blended from each frame's demonstrated
//!    orientations relative to it ([`StepOutput::orientation`]) and a gripper command voted by
//!    the most correlated samples with hysteresis ([`StepOutput::gripper`]).
//!
//! # Example
//! ```
//! use tpgp_core::policy::{Policy, StepInput, Vector3};
//! use tpgp_core::testing::{random_frames, random_model};
//!
//! let model = random_model(2, 2, 30, 400, 1);
//! let frames = random_frames(2, 2, 1);
//! // A controller at 1 kHz: every rate of the step scales with the period.
//! let policy = Policy::with_period(&model, 0.001).unwrap();
//! let mut ws = policy.workspace();
//! let mut out = policy.output();
//! let mut p = Vector3::new(0.1, -0.2, 0.0);
//! let mut phi = 0.0;
//! for _ in 0..10 {
//!     policy.step(&mut ws, &StepInput { position: p, frames: &frames, phi }, &mut out).unwrap();
//!     if out.out_of_distribution() {
//!         // far from every demonstration: a controller may slow down or stop here
//!     }
//!     p += out.displacement();
//!     phi = out.phi();
//! }
//! assert!(phi > 0.0);
//! ```

mod build;
mod error;
mod gate;
mod kdtree;
mod simd;
mod step;

/// The position and displacement type of a step, re-exported so a controller need not depend
/// on the same nalgebra version itself.
pub use nalgebra::Vector3;

pub use error::{PolicyError, StepError};
pub use gate::Gate;
pub use step::{GRIPPER_HYSTERESIS, OUT_OF_DISTRIBUTION_SHARE, StepInput, StepOutput};

use faer::traits::pulp::Arch;

use crate::attractor::CompiledAttractor;
use crate::classifier::Classifier;
#[cfg(doc)]
use crate::model::Model;
use crate::model::StepGains;
use build::FramePolicy;
use kdtree::Neighbour;

/// Largest GP input dimension: 3 spatial coordinates + phi.
const MAX_INPUT: usize = 4;

/// The immutable, shareable stepping policy built from a [`Model`].
#[derive(Debug, Clone)]
pub struct Policy {
    dim: usize,
    frames: Vec<FramePolicy>,
    classifier: Classifier,
    gains: StepGains,
    /// Progress per phi-grid step without correction.
    c_phi: f64,
    /// The control period dt (s): the time one call of [`Policy::step`] covers.
    period: f64,
    /// Phi-grid steps per tick, dt over the grid period: every rate in the step is per grid
    /// step and is scaled by it.
    tick: f64,
    /// Longest step of one tick, the speed limit times dt.
    max_step: f64,
    /// Longest variance correction of one frame per grid step: the speed limit times the
    /// grid period (far from data sqrt(Sigma) is the prior's, which says nothing of speed).
    max_correction: f64,
    /// `min(gains.k_corr, N)`.
    k_corr: usize,
    max_inducing: usize,
    train_points: usize,
    max_steps: usize,
    /// Frame-relative orientations, `frames x N` ([`crate::model::Auxiliary::orientations`]).
    orientations: Option<Vec<[f64; 4]>>,
    gripper: Option<Vec<f64>>,
    /// The gripper's open and closed values (smallest and largest demonstrated).
    gripper_levels: (f64, f64),
    /// SIMD level of this CPU, detected once at construction.
    arch: Arch,
    /// The pull towards the demonstrated positions, when the model has one.
    attractor: Option<CompiledAttractor>,
    /// The phase gate's goals (`gains.gate`), one per gated frame, in phi order.
    gates: Vec<Gate>,
}

/// Scratch of one thread stepping a [`Policy`]; create it with [`Policy::workspace`].
#[derive(Debug, Clone)]
pub struct Workspace {
    /// k(x, Z), length M.
    kernel: Vec<f64>,
    /// Q k(x, Z), length M.
    qk: Vec<f64>,
    /// k-NN candidates, length k_corr.
    heap: Vec<Neighbour>,
    /// Nearest training index per frame.
    nearest: Vec<usize>,
    /// The classifier's kernel at phi, one value per classifier inducing point.
    relevance_kernel: Vec<f64>,
    /// Each frame's displacement rotated to the world, before blending.
    frame_displacement: Vec<Vector3<f64>>,
    /// Each frame's orientation prediction in the world and how consistent its neighbours
    /// are (length of their sign-aligned mean quaternion, 0..=1).
    frame_orientation: Vec<([f64; 4], f64)>,
    /// Each frame's gripper vote, the mean of its most correlated samples' values.
    gripper_vote: Vec<f64>,
}

impl Policy {
    /// Spatial dimension (2 or 3).
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Number of task frames.
    pub fn frames(&self) -> usize {
        self.frames.len()
    }
    /// Number of training points N.
    pub fn train_points(&self) -> usize {
        self.train_points
    }
    /// The model's default step cap for a rollout, in ticks of this policy's period (the
    /// model's cap is in phi-grid steps).
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }
    /// The control period dt (s) one step covers.
    pub fn period(&self) -> f64 {
        self.period
    }
    /// Phi-grid steps one tick covers: the period over [`Model::grid_period`] (1 for
    /// [`Policy::new`]).
    pub fn grid_steps_per_tick(&self) -> f64 {
        self.tick
    }
    /// The speed limit (world units per second): no step moves farther than this times dt.
    pub fn speed_limit(&self) -> f64 {
        self.max_step / self.period
    }
    /// The phase gate's goals in phi order (`gains.gate`; empty when it is off, when the least
    /// progress or the pull is 0, or when the model has no attractor).
    pub fn gates(&self) -> &[Gate] {
        &self.gates
    }
    /// The step gains.
    pub fn gains(&self) -> StepGains {
        self.gains
    }
    /// The progress of one uncorrected phi-grid step, c_phi (one tick advances phi by
    /// c_phi dt / grid period).
    pub fn c_phi(&self) -> f64 {
        self.c_phi
    }

    /// A workspace with every scratch buffer a step needs (allocates; do it before the loop).
    pub fn workspace(&self) -> Workspace {
        Workspace {
            kernel: vec![0.0; self.max_inducing],
            qk: vec![0.0; self.max_inducing],
            heap: vec![Neighbour::EMPTY; self.k_corr],
            nearest: vec![0; self.frames.len()],
            relevance_kernel: vec![0.0; self.classifier.inducing.len()],
            frame_displacement: vec![Vector3::zeros(); self.frames.len()],
            frame_orientation: vec![([0.0; 4], 0.0); self.frames.len()],
            gripper_vote: vec![0.0; self.frames.len()],
        }
    }

    /// An output of this policy's sizes (allocates; do it before the loop).
    pub fn output(&self) -> StepOutput {
        let m = self.frames.len();
        StepOutput {
            displacement: Vector3::zeros(),
            phi: 0.0,
            alpha: vec![0.0; m],
            variance: vec![0.0; m],
            phi_corr: vec![0.0; m],
            nearest: 0,
            std: 0.0,
            out_of_distribution: false,
            orientation: None,
            gripper: None,
        }
    }

    fn sizes(&self) -> (usize, usize, usize) {
        (self.frames.len(), self.max_inducing, self.k_corr)
    }

    fn check_scratch(&self, ws: &Workspace, out: &StepOutput) -> Result<(), StepError> {
        let expected = self.sizes();
        let got = (ws.nearest.len(), ws.kernel.len().min(ws.qk.len()), ws.heap.len());
        if got != expected
            || ws.relevance_kernel.len() != self.classifier.inducing.len()
            || ws.frame_displacement.len() != self.frames.len()
            || ws.frame_orientation.len() != self.frames.len()
            || ws.gripper_vote.len() != self.frames.len()
        {
            return Err(StepError::Mismatch { what: "workspace", got, expected });
        }
        let got = (out.alpha.len(), out.variance.len(), out.phi_corr.len());
        if got != (expected.0, expected.0, expected.0) {
            return Err(StepError::Mismatch {
                what: "output",
                got,
                expected: (expected.0, expected.0, expected.0),
            });
        }
        Ok(())
    }
}
