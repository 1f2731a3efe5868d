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
//! 4. displacement d = sum_m alpha_m R_m (mu_m + v_m) (eq. 17 with the rotation back to the
//!    world that the paper omits); with confidence-weighted blending (`gains.confidence` =
//!    beta > 0, off in the paper) alpha_m is first replaced by alpha_m (S_m / Sigma_m)^beta,
//!    renormalised, where S_m is the GP's prior variance, and that alpha is used from here on;
//!    when the model has an attractor (the default training adds one, the paper has none), d
//!    also gets gain (x* - p), x* the alpha-weighted product of the frames' Gaussians of the
//!    demonstrated positions at phi ([`crate::attractor`]);
//! 5. phi_corr_m = mean phi of the `k_corr` training inputs most correlated with x, i.e. nearest
//!    in lengthscale-scaled distance (exact, ties to the lower training index);
//! 6. new phi = phi + c_phi (1 + sum_m alpha_m v_m) with each frame's vote
//!    v_m = p_phi (phi_corr_m - phi) (eq. 18); with `gains.monotone_phi` (the default
//!    training's, not the paper's) v_m is raised to at least -1, so phi never decreases and a
//!    frame whose data are all far from x cannot hold the progress back against the others;
//! 7. when the model has them, orientation and gripper of the training sample nearest to x in
//!    the most relevant frame (section VI).
//!
//! # Example
//! ```
//! use tpgp_core::policy::{Policy, StepInput, Vector3, random_frames, random_model};
//!
//! let model = random_model(2, 2, 30, 400, 1);
//! let frames = random_frames(2, 2, 1);
//! let policy = Policy::new(&model).unwrap();
//! let mut ws = policy.workspace();
//! let mut out = policy.output();
//! let mut p = Vector3::new(0.1, -0.2, 0.0);
//! let mut phi = 0.0;
//! for _ in 0..10 {
//!     policy.step(&mut ws, &StepInput { position: p, frames: &frames, phi }, &mut out).unwrap();
//!     p += out.displacement();
//!     phi = out.phi();
//! }
//! assert!(phi > 0.0);
//! ```

mod kdtree;
mod naive;
mod random;

/// The position and displacement type of a step, re-exported so a controller need not depend
/// on the same nalgebra version itself.
pub use nalgebra::Vector3;

use faer::traits::pulp::{Arch, Simd, WithSimd};

use crate::attractor::CompiledAttractor;
use crate::classifier::Classifier;
use crate::geometry::Pose;
use crate::mean::LinearMean;
use crate::model::{Gains, Model};
use kdtree::{KdTree, Neighbour};

#[doc(hidden)]
pub use naive::{NaiveStep, step_naive};
#[doc(hidden)]
pub use random::{random_frames, random_model, random_training_positions};

/// Largest GP input dimension: 3 spatial coordinates + phi.
const MAX_INPUT: usize = 4;

/// Below this the variance gradient names no direction (far from data it underflows).
const MIN_GRADIENT: f64 = 1e-300;

/// Why a [`Model`] cannot be turned into a [`Policy`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// The model's spatial dimension is neither 2 nor 3.
    #[error("model dimension is {dim}; expected 2 or 3")]
    UnsupportedDim {
        /// The offending dimension.
        dim: usize,
    },
    /// The model has no frames.
    #[error("model has no task frames; expected at least one")]
    NoFrames,
    /// A per-frame collection does not have one entry per frame.
    #[error("model has {expected} frame names but {what} has {got} entries")]
    FrameCount {
        /// Which collection.
        what: &'static str,
        /// Number of frame names.
        expected: usize,
        /// Entries found.
        got: usize,
    },
    /// An array has the wrong length for the model's sizes.
    #[error("{what} of frame {frame} has length {got}; expected {expected}")]
    Shape {
        /// Frame index (0 for model-wide arrays).
        frame: usize,
        /// Which array.
        what: &'static str,
        /// Length found.
        got: usize,
        /// Length expected.
        expected: usize,
    },
    /// A parameter is NaN or infinite.
    #[error("{what}[{index}] of frame {frame} is {value}; expected a finite number")]
    NonFinite {
        /// Frame index (0 for model-wide parameters).
        frame: usize,
        /// Which parameter.
        what: &'static str,
        /// Position in the array.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A lengthscale is not positive.
    #[error("{what}[{index}] of frame {frame} is {value}; expected a positive lengthscale")]
    NonPositiveLengthscale {
        /// Frame index.
        frame: usize,
        /// Which lengthscale.
        what: &'static str,
        /// Input dimension.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The model has no training points, so phi_corr is undefined.
    #[error("model has no training points; phi_corr needs at least one")]
    NoTrainingPoints,
    /// Frames disagree on the number of training points.
    #[error("frame {frame} has {got} training points but frame 0 has {expected}")]
    TrainPoints {
        /// Frame index.
        frame: usize,
        /// Its number of points.
        got: usize,
        /// Frame 0's number.
        expected: usize,
    },
    /// A local policy's mean function has the wrong dimension or non-finite coefficients.
    #[error("the mean function of frame {frame} is malformed (wrong dimension or non-finite)")]
    BadMean {
        /// Frame index.
        frame: usize,
    },
    /// The model's attractor is malformed.
    #[error("model attractor")]
    BadAttractor(#[from] crate::attractor::AttractorError),
    /// The confidence-weighting exponent is negative or not finite.
    #[error("gains.confidence is {value}; expected a finite value >= 0")]
    BadConfidence {
        /// The exponent.
        value: f64,
    },
    /// A local GP has no inducing points.
    #[error("local GP of frame {frame} has no inducing points")]
    NoInducing {
        /// Frame index.
        frame: usize,
    },
    /// The variance matrix is not symmetric.
    #[error(
        "gp var_matrix of frame {frame} is not symmetric: entry ({row}, {col}) is {a} but \
         ({col}, {row}) is {b}"
    )]
    AsymmetricVarMatrix {
        /// Frame index.
        frame: usize,
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// Q[row, col].
        a: f64,
        /// Q[col, row].
        b: f64,
    },
    /// `k_corr` is zero.
    #[error("gains.k_corr is 0; expected at least 1 training point for phi_corr")]
    ZeroKCorr,
}

/// Why one step was refused. The workspace stays usable after any of these; the output's
/// contents are then unspecified.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// A position coordinate is NaN or infinite.
    #[error("position[{axis}] is {value}; expected a finite number")]
    NonFinitePosition {
        /// Coordinate (0 = x).
        axis: usize,
        /// The offending value.
        value: f64,
    },
    /// phi is NaN or infinite.
    #[error("phi is {value}; expected a finite number")]
    NonFinitePhi {
        /// The offending value.
        value: f64,
    },
    /// Not one pose per model frame.
    #[error("got {got} frame poses; the model has {expected} frames")]
    WrongFrameCount {
        /// Frames of the model.
        expected: usize,
        /// Poses given.
        got: usize,
    },
    /// A frame pose has a NaN or infinite component.
    #[error("pose of frame {frame} has {what} = {value}; expected a finite number")]
    NonFiniteFrame {
        /// Frame index.
        frame: usize,
        /// Component ("x", "qw", ...).
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The workspace or output was made by a policy of different sizes.
    #[error(
        "{what} was made for sizes {got:?} (frames, inducing, k_corr); this policy needs {expected:?}; \
         create it with this policy's workspace()/output()"
    )]
    Mismatch {
        /// "workspace" or "output".
        what: &'static str,
        /// Sizes it has.
        got: (usize, usize, usize),
        /// Sizes this policy needs.
        expected: (usize, usize, usize),
    },
    /// A frame index past the model's frames.
    #[error("frame index {frame} is out of range; the model has {frames} frames")]
    NoSuchFrame {
        /// The index given.
        frame: usize,
        /// Frames of the model.
        frames: usize,
    },
    /// A local GP input of the wrong length.
    #[error("a local input has {got} values; expected {expected} (frame-local position, phi)")]
    InputLength {
        /// dim + 1.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// Finite input produced a non-finite result (input far outside any sensible range).
    #[error("the step produced a non-finite {what} ({value}); is the input in range?")]
    NonFiniteResult {
        /// Which result.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
}

/// One frame's local policy, precomputed for stepping.
#[derive(Debug, Clone)]
struct FramePolicy {
    /// Number of inducing points M.
    inducing: usize,
    signal_var: f64,
    output_scale: f64,
    /// ARD lengthscales (D).
    lengthscales: Vec<f64>,
    /// Inducing inputs divided by the lengthscales, by coordinate: D columns of M (column
    /// layouts make every pass over the inducing points a plain vector loop).
    inducing_cols: Vec<f64>,
    /// Mean weights by output: dim columns of M.
    weight_cols: Vec<f64>,
    /// The symmetrised variance matrix (Q + Q^T) / 2 in the upper row-block panels of
    /// [`block_panels`].
    var_panels: Vec<f64>,
    /// Training inputs divided by the lengthscales, each carrying its (unscaled) phi.
    tree: KdTree,
    /// Explicit mean function added to the GP mean.
    mean: Option<LinearMean>,
}

/// What a frame's GP says at one input.
struct LocalPrediction {
    mean: [f64; 3],
    variance: f64,
    grad: [f64; 3],
}

/// The immutable, shareable stepping policy built from a [`Model`].
#[derive(Debug, Clone)]
pub struct Policy {
    dim: usize,
    frames: Vec<FramePolicy>,
    classifier: Classifier,
    gains: Gains,
    /// `min(gains.k_corr, N)`.
    k_corr: usize,
    max_inducing: usize,
    train_points: usize,
    max_steps: usize,
    orientations: Option<Vec<[f64; 4]>>,
    gripper: Option<Vec<f64>>,
    /// SIMD level of this CPU, detected once at construction.
    arch: Arch,
    /// The pull towards the demonstrated positions, when the model has one.
    attractor: Option<CompiledAttractor>,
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
}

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
    displacement: Vector3<f64>,
    phi: f64,
    alpha: Vec<f64>,
    variance: Vec<f64>,
    phi_corr: Vec<f64>,
    nearest: usize,
    orientation: Option<[f64; 4]>,
    gripper: Option<f64>,
}

impl StepOutput {
    /// Displacement for this tick in the world frame (eq. 17; z = 0 for a 2D model).
    pub fn displacement(&self) -> Vector3<f64> {
        self.displacement
    }
    /// The new progress phi (eq. 18); pass it to the next step.
    pub fn phi(&self) -> f64 {
        self.phi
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
    /// Orientation `[qx, qy, qz, qw]` of that sample, when the model has orientations.
    pub fn orientation(&self) -> Option<[f64; 4]> {
        self.orientation
    }
    /// Gripper value of that sample, when the model has a gripper channel.
    pub fn gripper(&self) -> Option<f64> {
        self.gripper
    }
}

/// How a [`Policy::rollout_into`] ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RolloutSummary {
    /// Steps taken.
    pub steps: usize,
    /// Position after the last step.
    pub position: Vector3<f64>,
    /// phi after the last step.
    pub phi: f64,
    /// True when phi reached 1 (false: the step cap stopped it).
    pub finished: bool,
}

fn check_finite(frame: usize, what: &'static str, values: &[f64]) -> Result<(), PolicyError> {
    match values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((index, &value)) => Err(PolicyError::NonFinite { frame, what, index, value }),
        None => Ok(()),
    }
}

fn check_len(
    frame: usize,
    what: &'static str,
    got: usize,
    expected: usize,
) -> Result<(), PolicyError> {
    if got == expected { Ok(()) } else { Err(PolicyError::Shape { frame, what, got, expected }) }
}

fn check_lengthscales(frame: usize, what: &'static str, values: &[f64]) -> Result<(), PolicyError> {
    check_finite(frame, what, values)?;
    match values.iter().enumerate().find(|(_, v)| **v <= 0.0) {
        Some((index, &value)) => {
            Err(PolicyError::NonPositiveLengthscale { frame, what, index, value })
        }
        None => Ok(()),
    }
}

fn validate_classifier(c: &Classifier, frames: usize) -> Result<(), PolicyError> {
    if c.frames != frames {
        return Err(PolicyError::FrameCount {
            what: "classifier",
            expected: frames,
            got: c.frames,
        });
    }
    check_len(0, "classifier coefficients", c.coefficients.len(), frames * c.inducing.len())?;
    check_finite(0, "classifier inducing", &c.inducing)?;
    check_finite(0, "classifier coefficients", &c.coefficients)?;
    check_finite(0, "classifier signal_var", &[c.signal_var])?;
    check_lengthscales(0, "classifier lengthscale", &[c.lengthscale])
}

/// Relative asymmetry accepted in a variance matrix (it is symmetric in exact arithmetic).
const SYMMETRY_TOL: f64 = 1e-6;

/// M rounded up to whole row blocks of [`SymMatVec`].
fn padded(m: usize) -> usize {
    m.div_ceil(ROW_BLOCK) * ROW_BLOCK
}

/// The symmetrised variance matrix (Q + Q^T) / 2 as the row-block panels [`SymMatVec`]
/// reads, zero-padded to [`padded`]`(m)` rows. The step's gradient assumes a symmetric Q; a
/// trained one is, up to rounding, and a clearly asymmetric one is an error.
fn block_panels(frame: usize, m: usize, q: &[f64]) -> Result<Vec<f64>, PolicyError> {
    let scale = q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let entry = |j: usize, l: usize| -> Result<f64, PolicyError> {
        if j >= m || l >= m {
            return Ok(0.0);
        }
        let (a, b) = (q[j * m + l], q[l * m + j]);
        if (a - b).abs() > SYMMETRY_TOL * scale {
            let (row, col) = (j.min(l), j.max(l));
            let (a, b) = (q[row * m + col], q[col * m + row]);
            return Err(PolicyError::AsymmetricVarMatrix { frame, row, col, a, b });
        }
        Ok(0.5 * (a + b))
    };
    let mp = padded(m);
    let b = ROW_BLOCK;
    let blocks = mp / b;
    let mut panels = Vec::with_capacity(b * b * (blocks + blocks * blocks.saturating_sub(1) / 2));
    for j in (0..mp).step_by(b) {
        // The full (symmetric) B x B diagonal block, then the B rows right of it.
        for r in j..j + b {
            for c in j..j + b {
                panels.push(entry(r, c)?);
            }
        }
        for r in j..j + b {
            for c in j + b..mp {
                panels.push(entry(r, c)?);
            }
        }
    }
    Ok(panels)
}

fn build_frame(model: &Model, frame: usize, n: usize) -> Result<FramePolicy, PolicyError> {
    let dim = model.dim;
    let d = dim + 1;
    let lp = &model.local_policies[frame];
    let gp = &lp.gp;
    check_len(frame, "gp input_dim", gp.input_dim, d)?;
    check_len(frame, "gp output_dim", gp.output_dim, dim)?;
    check_len(frame, "gp lengthscales", gp.lengthscales.len(), d)?;
    check_lengthscales(frame, "gp lengthscales", &gp.lengthscales)?;
    check_finite(frame, "gp signal_var", &[gp.signal_var])?;
    check_finite(frame, "gp output_scale", &[gp.output_scale])?;
    let m = gp.inducing.len() / d;
    if m == 0 {
        return Err(PolicyError::NoInducing { frame });
    }
    check_len(frame, "gp inducing", gp.inducing.len(), m * d)?;
    check_len(frame, "gp weights", gp.weights.len(), m * dim)?;
    check_len(frame, "gp var_matrix", gp.var_matrix.len(), m * m)?;
    check_finite(frame, "gp inducing", &gp.inducing)?;
    check_finite(frame, "gp weights", &gp.weights)?;
    check_finite(frame, "gp var_matrix", &gp.var_matrix)?;
    check_finite(frame, "inputs", &lp.inputs)?;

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
    Ok(FramePolicy {
        inducing: m,
        signal_var: gp.signal_var,
        output_scale: gp.output_scale,
        lengthscales: gp.lengthscales.clone(),
        inducing_cols: columns(&scaled_inducing, d),
        weight_cols: columns(&gp.weights, dim),
        var_panels: block_panels(frame, m, &gp.var_matrix)?,
        tree: KdTree::build(&scaled_inputs, d, &train_phi),
        mean: match &lp.mean {
            Some(mean) if mean.dim == dim && mean.validate().is_ok() => Some(mean.clone()),
            Some(_) => return Err(PolicyError::BadMean { frame }),
            None => None,
        },
    })
}

impl Policy {
    /// Validate `model` and precompute everything a step needs (scaled inducing inputs, one
    /// k-d tree per frame over the lengthscale-scaled training inputs).
    pub fn new(model: &Model) -> Result<Policy, PolicyError> {
        let dim = model.dim;
        if dim != 2 && dim != 3 {
            return Err(PolicyError::UnsupportedDim { dim });
        }
        let frames = model.frames();
        if frames == 0 {
            return Err(PolicyError::NoFrames);
        }
        if model.local_policies.len() != frames {
            return Err(PolicyError::FrameCount {
                what: "local_policies",
                expected: frames,
                got: model.local_policies.len(),
            });
        }
        validate_classifier(&model.classifier, frames)?;
        let g = &model.gains;
        check_finite(0, "gains (p_v, p_phi, c_phi)", &[g.p_v, g.p_phi, g.c_phi])?;
        if !(g.confidence.is_finite() && g.confidence >= 0.0) {
            return Err(PolicyError::BadConfidence { value: g.confidence });
        }
        if g.k_corr == 0 {
            return Err(PolicyError::ZeroKCorr);
        }
        let d = dim + 1;
        let n = model.train_points();
        if n == 0 {
            return Err(PolicyError::NoTrainingPoints);
        }
        for (frame, lp) in model.local_policies.iter().enumerate() {
            check_len(frame, "inputs", lp.inputs.len(), n * d).map_err(|_| {
                PolicyError::TrainPoints { frame, got: lp.inputs.len() / d, expected: n }
            })?;
        }
        if let Some(o) = &model.auxiliary.orientations {
            check_len(0, "auxiliary orientations", o.len(), n)?;
            check_finite(0, "auxiliary orientations", o.as_flattened())?;
        }
        if let Some(gr) = &model.auxiliary.gripper {
            check_len(0, "auxiliary gripper", gr.len(), n)?;
            check_finite(0, "auxiliary gripper", gr)?;
        }
        let frame_policies =
            (0..frames).map(|f| build_frame(model, f, n)).collect::<Result<Vec<_>, _>>()?;
        // Scratch for k and Q k, padded to whole row blocks.
        let max_inducing = frame_policies.iter().map(|f| padded(f.inducing)).max().unwrap_or(0);
        Ok(Policy {
            dim,
            frames: frame_policies,
            classifier: model.classifier.clone(),
            gains: model.gains,
            k_corr: g.k_corr.min(n),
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
    /// The model's default step cap for a rollout.
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }
    /// The rollout gains.
    pub fn gains(&self) -> Gains {
        self.gains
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

    fn check_input(&self, input: &StepInput<'_>) -> Result<(), StepError> {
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

    /// The classifier's relevance weights at phi, as [`Classifier::weights`] computes them
    /// (the same operations in the same order, so bit for bit) but with its kernel over phi
    /// evaluated once rather than once per frame.
    fn relevance(&self, phi: f64, kernel: &mut [f64], alpha: &mut [f64]) {
        let c = &self.classifier;
        let m = c.inducing.len();
        let inv = 1.0 / (2.0 * c.lengthscale * c.lengthscale);
        for (e, z) in kernel.iter_mut().zip(&c.inducing) {
            let d = phi - z;
            *e = (-d * d * inv).exp();
        }
        for (f, a) in alpha.iter_mut().enumerate() {
            let coefficients = c.coefficients.get(f * m..(f + 1) * m).unwrap_or(&[]);
            let mut s = 0.0;
            for (e, b) in kernel.iter().zip(coefficients) {
                s += c.signal_var * e * b;
            }
            *a = s;
        }
        normalise_log_weights(alpha);
    }

    /// One control tick: see the [module documentation](self) for the seven parts.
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
        let phi = input.phi;
        let g = &self.gains;
        self.relevance(phi, &mut ws.relevance_kernel, &mut out.alpha);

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
            let v = variance_correction(dim, g.p_v, pred.variance, &pred.grad);
            let mut local_d = Vector3::zeros();
            for i in 0..dim {
                local_d[i] = pred.mean[i] + v[i];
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
        }
        if g.confidence > 0.0 {
            let prior = |fp: &FramePolicy| fp.output_scale * fp.output_scale * fp.signal_var;
            for ((a, fp), v) in out.alpha.iter_mut().zip(&self.frames).zip(&out.variance) {
                *a = confidence_log_weight(*a, prior(fp), *v, g.confidence);
            }
            normalise_log_weights(&mut out.alpha);
        }
        let mut displacement = Vector3::zeros();
        let mut dphi_sum = 0.0;
        for m in 0..self.frames.len() {
            displacement += out.alpha[m] * ws.frame_displacement[m];
            let mut lag = out.phi_corr[m] - phi;
            if g.monotone_phi && g.p_phi * lag < -1.0 {
                // The vote p_phi lag raised to -1 (Gains::monotone_phi); written on the lag
                // so that an unbounded vote keeps the paper's arithmetic bit for bit.
                lag = -1.0 / g.p_phi;
            }
            dphi_sum += out.alpha[m] * g.p_phi * g.c_phi * lag;
        }
        let new_phi = phi + (g.c_phi + dphi_sum);
        if let Some(a) = &self.attractor {
            displacement =
                a.apply(input.frames, phi, new_phi, &out.alpha, &input.position, &displacement);
        }
        if dim == 2 {
            displacement.z = 0.0;
        }

        // Auxiliary channels from the most relevant frame (first on ties).
        let mut best = 0;
        for (m, a) in out.alpha.iter().enumerate() {
            if *a > out.alpha[best] {
                best = m;
            }
        }
        let nearest = ws.nearest.get(best).copied().unwrap_or(0);
        out.nearest = nearest;
        out.orientation = self.orientations.as_ref().and_then(|o| o.get(nearest).copied());
        out.gripper = self.gripper.as_ref().and_then(|gr| gr.get(nearest).copied());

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

    /// Offline trajectory generation (eq. 19) on one workspace: start at `start` with phi = 0,
    /// step with fixed `frames`, move by each displacement, until phi >= 1 or `max_steps`
    /// steps. `on_step` sees the position each step started from and its output.
    ///
    /// Allocation-free like [`Policy::step`]; returns where it ended.
    pub fn rollout_into<F: FnMut(&Vector3<f64>, &StepOutput)>(
        &self,
        ws: &mut Workspace,
        out: &mut StepOutput,
        start: Vector3<f64>,
        frames: &[Pose],
        max_steps: usize,
        mut on_step: F,
    ) -> Result<RolloutSummary, StepError> {
        let mut position = start;
        let mut phi = 0.0;
        let mut steps = 0;
        while steps < max_steps && phi < 1.0 {
            self.step(ws, &StepInput { position, frames, phi }, out)?;
            on_step(&position, out);
            position += out.displacement;
            phi = out.phi;
            steps += 1;
        }
        Ok(RolloutSummary { steps, position, phi, finished: phi >= 1.0 })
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

/// One frame's share of a step, run under one SIMD dispatch so that every loop in it is
/// compiled for the CPU's vector width: the local GP prediction and the k-NN query.
struct FrameStep<'a> {
    fp: &'a FramePolicy,
    dim: usize,
    /// Scaled local input, length dim + 1.
    xs: &'a [f64],
    kernel: &'a mut [f64],
    qk: &'a mut [f64],
    heap: &'a mut [Neighbour],
}

impl WithSimd for FrameStep<'_> {
    type Output = (LocalPrediction, usize);

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> Self::Output {
        let FrameStep { fp, dim, xs, kernel, qk, heap } = self;
        let pred = fp.predict(simd, dim, xs, kernel, qk);
        let found = fp.tree.nearest(xs, heap);
        (pred, found)
    }
}

impl FramePolicy {
    /// Mean, latent variance and its gradient over the spatial inputs at the scaled input
    /// `xs`. Sums over inducing points are SIMD partial sums (see [`SymMatVec`] for the
    /// rounding this implies).
    #[inline(always)]
    fn predict<S: Simd>(
        &self,
        simd: S,
        dim: usize,
        xs: &[f64],
        kernel: &mut [f64],
        qk: &mut [f64],
    ) -> LocalPrediction {
        let mp = padded(self.inducing).min(kernel.len()).min(qk.len());
        let m = self.inducing.min(mp);
        let (kernel, qk) = (&mut kernel[..mp], &mut qk[..mp]);
        // Squared scaled distances, kept in qk until the matvec overwrites it.
        let r2 = &mut qk[..m];
        r2.fill(0.0);
        for (col, x) in self.inducing_cols.chunks_exact(m).zip(xs) {
            for (r, z) in r2.iter_mut().zip(col) {
                let t = x - z;
                *r += t * t;
            }
        }
        kernel_from_dist2(self.signal_var, r2, &mut kernel[..m]);
        // The padding rows of Q are zero; a zero k there keeps them out of every sum.
        kernel[m..].fill(0.0);
        // qk = Q k (= Q^T k: Q is symmetric).
        SymMatVec { panels: &self.var_panels, k: kernel, out: qk }.with_simd(simd);
        let (kernel, qk) = (&kernel[..m], &qk[..m]);
        let mut mean = [0.0; 3];
        for (mo, w) in mean.iter_mut().zip(self.weight_cols.chunks_exact(m)) {
            *mo = self.output_scale * dot(simd, kernel, w);
        }
        let kqk = dot(simd, kernel, qk);
        let os2 = self.output_scale * self.output_scale;
        let variance = (os2 * (self.signal_var - kqk)).max(0.0);
        // d var / d x_i = -2 os^2 sum_l qk_l dk_l/dx_i with dk_l/dx_i = -k_l (x_i - z_li) / l_i^2,
        // and (x_i - z_li) / l_i^2 = (xs_i - zs_li) / l_i.
        let mut grad = [0.0; 3];
        for (((gi, x), col), l) in grad
            .iter_mut()
            .zip(xs)
            .zip(self.inducing_cols.chunks_exact(m))
            .zip(&self.lengthscales)
            .take(dim)
        {
            *gi = 2.0 * os2 * weighted_offset_sum(simd, kernel, qk, *x, col) / l;
        }
        LocalPrediction { mean, variance, grad }
    }
}

/// `sum_i a_i b_i` in SIMD partial sums (two accumulators to hide the add latency).
#[inline(always)]
fn dot<S: Simd>(simd: S, a: &[f64], b: &[f64]) -> f64 {
    let (ah, at) = S::as_simd_f64s(a);
    let (bh, bt) = S::as_simd_f64s(b);
    let mut acc = [simd.splat_f64s(0.0); 2];
    let (ah2, ah1) = (ah.chunks_exact(2), ah.chunks_exact(2).remainder());
    let bh1 = bh.chunks_exact(2).remainder();
    for (x, y) in ah2.zip(bh.chunks_exact(2)) {
        acc[0] = simd.mul_add_e_f64s(x[0], y[0], acc[0]);
        acc[1] = simd.mul_add_e_f64s(x[1], y[1], acc[1]);
    }
    for (x, y) in ah1.iter().zip(bh1) {
        acc[0] = simd.mul_add_e_f64s(*x, *y, acc[0]);
    }
    let mut s = simd.reduce_sum_f64s(simd.add_f64s(acc[0], acc[1]));
    for (x, y) in at.iter().zip(bt) {
        s += x * y;
    }
    s
}

/// `sum_l k_l q_l (x - z_l)` in SIMD partial sums: the variance gradient along one axis.
#[inline(always)]
fn weighted_offset_sum<S: Simd>(simd: S, k: &[f64], q: &[f64], x: f64, z: &[f64]) -> f64 {
    let (kh, kt) = S::as_simd_f64s(k);
    let (qh, qt) = S::as_simd_f64s(q);
    let (zh, zt) = S::as_simd_f64s(z);
    let xv = simd.splat_f64s(x);
    let mut acc = simd.splat_f64s(0.0);
    for ((kv, qv), zv) in kh.iter().zip(qh).zip(zh) {
        acc = simd.mul_add_e_f64s(simd.mul_f64s(*kv, *qv), simd.sub_f64s(xv, *zv), acc);
    }
    let mut s = simd.reduce_sum_f64s(acc);
    for ((kv, qv), zv) in kt.iter().zip(qt).zip(zt) {
        s += kv * qv * (x - zv);
    }
    s
}

/// Below this exponent [`exp_nonpositive`]'s scaling by 2^n would leave the normal range;
/// such (far, tiny) kernel values come from the standard library's `exp` instead.
const EXP_FAST_MIN: f64 = -708.0;

/// `k_j = s2 exp(-r2_j / 2)`. A plain loop over [`exp_nonpositive`], which the compiler
/// vectorises (the libm call it replaces cannot be), then a pass that recomputes the rare
/// values below [`EXP_FAST_MIN`] (37 lengthscales from the inducing point, subnormal or 0)
/// with `f64::exp`.
#[inline(always)]
fn kernel_from_dist2(s2: f64, r2: &[f64], k: &mut [f64]) {
    for (kj, r) in k.iter_mut().zip(r2) {
        *kj = s2 * exp_nonpositive((-0.5 * r).max(EXP_FAST_MIN));
    }
    for (kj, r) in k.iter_mut().zip(r2) {
        let x = -0.5 * r;
        if x < EXP_FAST_MIN {
            *kj = s2 * x.exp();
        }
    }
}

/// `exp(x)` for `EXP_FAST_MIN <= x <= 0` within 2 ulp (a test checks it against `f64::exp`):
/// x = n ln2 + r with |r| <= ln2 / 2 (n by the round-to-integer trick of adding 1.5 2^52,
/// ln2 split in two so that n ln2_hi is exact), exp(r) by its Taylor series to degree 13
/// (truncation below 1e-17), times 2^n built from its bits. Branch-free, so vectorisable.
#[inline(always)]
fn exp_nonpositive(x: f64) -> f64 {
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52
    // ln 2 = LN2_HI + LN2_LO, LN2_HI with 21 trailing zero bits (fdlibm's split).
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    // 1 / i! for i = 13 down to 2.
    const C: [f64; 12] = [
        1.0 / 6_227_020_800.0,
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
    ];
    let t = x * std::f64::consts::LOG2_E + ROUND;
    let n = t - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let mut p = C[0];
    for c in &C[1..] {
        p = p.mul_add(r, *c);
    }
    p = p.mul_add(r, 1.0);
    p = p.mul_add(r, 1.0);
    // t's low mantissa bits hold n in two's complement; n + 1023 is the biased exponent.
    let scale = f64::from_bits(t.to_bits().wrapping_add(1023) << 52);
    p * scale
}

/// `ln(alpha) + beta ln(prior / variance)`: a relevance weight times its frame's relative
/// precision to the power beta, in logs. The variance is floored at 1e-12 of the prior so a
/// GP that interpolates exactly cannot claim infinite certainty.
pub(crate) fn confidence_log_weight(alpha: f64, prior: f64, variance: f64, beta: f64) -> f64 {
    alpha.ln() + beta * (prior / variance.max(prior * 1e-12)).ln()
}

/// Softmax in place: log weights (or the classifier's scores) into weights summing to 1,
/// shifted by the largest so nothing overflows. The largest is finite: classifier scores are,
/// and a confidence log weight is finite for the positive alpha that the largest score gets.
pub(crate) fn normalise_log_weights(w: &mut [f64]) {
    let max = w.iter().fold(f64::NEG_INFINITY, |m, v| m.max(*v));
    let mut total = 0.0;
    for v in w.iter_mut() {
        *v = (*v - max).exp();
        total += *v;
    }
    for v in w.iter_mut() {
        *v /= total;
    }
}

/// v = -p_v sqrt(var) g / |g| (eq. 10 with the true gradient), zero when |g| is negligible.
#[inline]
fn variance_correction(dim: usize, p_v: f64, variance: f64, grad: &[f64; 3]) -> [f64; 3] {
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
    let (sigma, norm) = (variance.sqrt(), norm2.sqrt());
    for (vi, hi) in v.iter_mut().zip(&h).take(dim) {
        *vi = -p_v * sigma * hi / norm;
    }
    v
}

/// `out = Q k` for a symmetric Q stored as the upper row-block panels of [`block_panels`],
/// reading each stored entry once. Panel j holds rows j..j+B: their full B x B diagonal
/// block, then their entries right of it. One pass over those B rows adds `k_r Q[r, c]` to
/// every later `out[c]` and collects `out[r]`'s own `Q[r, c..] . k[c..]`, so each load and
/// store of `out` carries B rows. About half the memory traffic and arithmetic of the full
/// matrix, and those are what bound this step.
///
/// `k` and `out` have the padded length (a multiple of B); k is zero in the padding. Runs
/// inside the step's SIMD dispatch (AVX2 and FMA where present). Multiply-adds are fused
/// where the CPU has FMA and the dot products are summed in SIMD partial sums, so the last
/// bits can differ between CPUs of different SIMD width (relative 1e-16, far inside the
/// 1e-12 the reference tests ask for).
struct SymMatVec<'a> {
    panels: &'a [f64],
    k: &'a [f64],
    out: &'a mut [f64],
}

/// Rows handled together by [`SymMatVec`].
const ROW_BLOCK: usize = 4;

impl WithSimd for SymMatVec<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        const B: usize = ROW_BLOCK;
        let SymMatVec { panels, k, out } = self;
        let mp = k.len().min(out.len()) / B * B;
        let (k, out) = (&k[..mp], &mut out[..mp]);
        out.fill(0.0);
        let mut rest = panels;
        for j in (0..mp).step_by(B) {
            let cols = mp - j - B;
            let Some((diag, tail)) = rest.split_at_checked(B * B) else { return };
            let Some((right, tail)) = tail.split_at_checked(B * cols) else { return };
            rest = tail;
            let (k_head, k_right) = k[j..].split_at(B);
            let (o_head, o_right) = out[j..].split_at_mut(B);
            let kb: [f64; B] = core::array::from_fn(|b| k_head[b]);
            let mut dots = [0.0; B];
            for (d, row) in dots.iter_mut().zip(diag.chunks_exact(B)) {
                for (q, kc) in row.iter().zip(&kb) {
                    *d += q * kc;
                }
            }
            if cols > 0 {
                let rows: [&[f64]; B] = core::array::from_fn(|b| &right[b * cols..(b + 1) * cols]);
                let q_simd: [(&[S::f64s], &[f64]); B] =
                    core::array::from_fn(|b| S::as_simd_f64s(rows[b]));
                let kv: [S::f64s; B] = core::array::from_fn(|b| simd.splat_f64s(kb[b]));
                let (k_vec, k_tail) = S::as_simd_f64s(k_right);
                let (o_vec, o_tail) = S::as_mut_simd_f64s(o_right);
                let mut acc = [simd.splat_f64s(0.0); B];
                for (c, (o, kk)) in o_vec.iter_mut().zip(k_vec).enumerate() {
                    let mut v = *o;
                    for b in 0..B {
                        let q = q_simd[b].0[c];
                        v = simd.mul_add_e_f64s(kv[b], q, v);
                        acc[b] = simd.mul_add_e_f64s(q, *kk, acc[b]);
                    }
                    *o = v;
                }
                for (c, (o, kk)) in o_tail.iter_mut().zip(k_tail).enumerate() {
                    for b in 0..B {
                        let q = q_simd[b].1[c];
                        *o += kb[b] * q;
                        dots[b] += q * kk;
                    }
                }
                for (d, a) in dots.iter_mut().zip(acc) {
                    *d += simd.reduce_sum_f64s(a);
                }
            }
            for (o, d) in o_head.iter_mut().zip(dots) {
                *o += d;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Distance in units in the last place of `b`.
    fn ulps(a: f64, b: f64) -> f64 {
        let ulp = f64::from_bits(b.to_bits() + 1) - b;
        (a - b).abs() / ulp
    }

    #[test]
    fn fast_exp_is_within_two_ulp_of_std() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut xs: Vec<f64> = (0..200_000).map(|_| rng.random_range(EXP_FAST_MIN..=0.0)).collect();
        // Dense near 0 (where the kernel lives) and at the edges of the reduction.
        xs.extend((0..100_000).map(|_| -rng.random_range(0.0..1.0f64).powi(4) * 20.0));
        let half_ln2 = 0.5 * std::f64::consts::LN_2;
        for n in 0..1022 {
            for dx in [-1e-12, 0.0, 1e-12] {
                xs.push((-(n as f64) * std::f64::consts::LN_2 - half_ln2 + dx).max(EXP_FAST_MIN));
            }
        }
        xs.extend([0.0, -0.0, -1e-300, -5e-324, EXP_FAST_MIN, -1.0, -0.5]);
        let mut worst = 0.0f64;
        for &x in &xs {
            let (got, want) = (exp_nonpositive(x), x.exp());
            worst = worst.max(ulps(got, want));
            assert!(ulps(got, want) <= 2.0, "exp({x:e}) = {got:e}, std {want:e}");
        }
        assert!(worst > 0.0, "suspiciously exact: is the fast path used?");
    }

    #[test]
    fn kernel_values_far_away_come_from_std_exp() {
        // Squared distances past 2 * 708: subnormal and zero kernel values.
        let r2 = [0.0, 3.0, 1415.9, 1416.1, 1450.0, 1489.0, 1500.0, 1e6, f64::MAX];
        let mut k = [0.0; 9];
        kernel_from_dist2(1.7, &r2, &mut k);
        for (kj, r) in k.iter().zip(&r2) {
            let want = 1.7 * (-0.5 * r).exp();
            assert!(ulps(*kj, want) <= 2.0, "r2 {r}: {kj:e} vs {want:e}");
            if *r > 1416.0 {
                assert_eq!(*kj, want);
            }
        }
        assert!(k[5] > 0.0 && k[5] < f64::MIN_POSITIVE && k[7] == 0.0);
    }
}
