//! The comparison method of the paper (section V-C): a task-parameterised Gaussian mixture
//! model (TP-GMM, Calinon 2016, "A tutorial on task-parameterized movement learning and
//! retrieval") with Gaussian mixture regression, tracked by a finite-horizon LQR
//! ("TPGMM-LQR").
//!
//! **Data.** For every demonstration the progress is `t = (time - t_0) / T` in `[0, 1]` (`T`
//! its duration) and the velocity `v = dx/dt` is taken *per unit of progress* by central
//! differences (one-sided at the ends), so demonstrations of different durations and sample
//! rates give comparable velocities. In frame `j` (origin `o_j`, rotation `R_j`) a sample is
//! the datapoint `[t, R_j^T (x - o_j), R_j^T v]` of dimension `D = 1 + 2 dim`.
//! With [`TpGmmConfig::start_frame`] the start position (with world axes) is one more frame,
//! appended after the task frames; it is supplied by [`TpGmm::reproduce`]'s `start`.
//!
//! **Fit.** EM over all frames jointly ([`gmm`]): each component has a Gaussian per frame and
//! its responsibility uses the product of the per-frame likelihoods. Initialisation by
//! equal progress bins (deterministic) or seeded k-means. The diagonal regulariser is
//! relative: `reg` times the pooled variance of each coordinate kind (progress, position,
//! velocity), so one default serves drawings and metres alike.
//!
//! **Reproduction** in a new frame configuration: every component's frame Gaussians are moved
//! to the world with `A_j = blockdiag(1, R_j, R_j)`, `b_j = (0, o_j, 0)` and multiplied
//! ([`gaussian::product`]), giving one world GMM over `[t, x, v]`. GMR on `t` over a uniform
//! grid of `steps` points gives a reference mean and covariance of `[x, v]` per step
//! ([`Reproduction::Gmr`] returns the mean positions as they are). [`Reproduction::Lqr`]
//! tracks that reference with a double integrator (state `[x, v]`, control the acceleration
//! per unit progress squared, step `1 / (steps - 1)`), state cost the precision of the GMR
//! position (of the whole `[x, v]` with [`TpGmmConfig::track_velocity`]) and control cost
//! `control_cost / s_x^2` (`s_x^2` the pooled position variance, again so the setting is
//! unit-free), starting at the given start with zero velocity ([`lqr`]).
//!
//! **Moving frames** ([`TpGmm::reproduce_moving`]): by receding horizon. Every few ticks the
//! frame Gaussians are moved with the poses of that tick, the reference for the rest of the
//! grid is recomputed and the LQR re-solved from the current state over the remaining horizon;
//! in between, the last plan's feedback law runs. The method never sees a future pose.
//!
//! The paper's implementation decodes the component sequence with an HMM (Viterbi on a
//! training demonstration) before the LQR; this one uses time-driven GMR, the standard
//! TP-GMM retrieval of Calinon's tutorial, which needs no demonstration at run time.

pub mod file;
mod fit;
pub mod gaussian;
pub mod gmm;
pub mod lqr;
mod reproduce;

pub use file::{AnyModel, TpGmmModel};

use nalgebra::{DMatrix, DVector, Vector3};
use serde::{Deserialize, Serialize};

use gaussian::Gaussian;
use tpgp_core::demo::{DemoError, Demonstration, validate_set};
use tpgp_core::geometry::Pose;

/// Fewest demonstrations [`TpGmm::fit`] accepts: frame relevance is learnt from how the
/// demonstrations vary, which one alone cannot show.
pub const MIN_DEMOS: usize = 2;

/// What went wrong fitting or reproducing a TP-GMM.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BaselineError {
    /// The demonstrations are unusable.
    #[error("demonstrations: {0}")]
    Demo(#[from] DemoError),
    /// A configuration value is out of range.
    #[error("TP-GMM config: {field} = {value} is invalid; expected {expected}")]
    Config {
        /// The field of [`TpGmmConfig`].
        field: &'static str,
        /// Its value.
        value: String,
        /// What is allowed.
        expected: &'static str,
    },
    /// Wrong number of frame poses for the model.
    #[error("the TP-GMM has {expected} task frames but {got} poses were given")]
    FrameCount {
        /// Task frames of the model.
        expected: usize,
        /// Poses given.
        got: usize,
    },
    /// A NaN or infinite input.
    #[error("{what} is not finite ({value})")]
    NonFinite {
        /// Which input.
        what: String,
        /// The offending value.
        value: f64,
    },
    /// A 2D model got a point off the plane or a non-planar frame.
    #[error("the TP-GMM is 2D but {0}")]
    NotPlanar(String),
    /// EM left a component with (almost) no data.
    #[error(
        "EM: component {component} has weight {weight:.3e} (< 1 point) at iteration {iteration}; use fewer components or init = time_bins"
    )]
    EmptyComponent {
        /// Component index.
        component: usize,
        /// Its summed responsibility.
        weight: f64,
        /// EM iteration.
        iteration: usize,
    },
    /// A covariance was singular even after regularisation.
    #[error(
        "EM: covariance of component {component} in frame {frame} is not positive definite at iteration {iteration}; raise reg"
    )]
    SingularCovariance {
        /// Component index.
        component: usize,
        /// Frame index.
        frame: usize,
        /// EM iteration.
        iteration: usize,
    },
    /// A datapoint had zero likelihood under every component.
    #[error(
        "EM: point {point} has zero likelihood under every component at iteration {iteration}; raise reg or use fewer components"
    )]
    NonFiniteLikelihood {
        /// Datapoint index (demonstrations concatenated).
        point: usize,
        /// EM iteration.
        iteration: usize,
    },
    /// A matrix that must be symmetric positive definite is not.
    #[error("{what} is not positive definite; raise reg (or control_cost for the LQR)")]
    NotPositiveDefinite {
        /// Which matrix.
        what: String,
    },
    /// A (deserialised) model is inconsistent.
    #[error("invalid TP-GMM model: {0}")]
    InvalidModel(String),
    /// A violated internal invariant (a bug, reported rather than hidden).
    #[error("internal error: {0}")]
    Internal(String),
}

/// How EM is initialised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// Component `k` starts from the points with progress in `[k / K, (k + 1) / K)`.
    #[default]
    TimeBins,
    /// k-means++ (seeded by [`TpGmmConfig::seed`]) on the standardised datapoints of all frames.
    KMeans,
}

/// How a trajectory is produced from the world GMM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reproduction {
    /// The GMR mean positions over the progress grid.
    Gmr,
    /// An LQR tracking the GMR reference from the start position (TPGMM-LQR).
    #[default]
    Lqr,
}

/// Settings of [`TpGmm::fit`]; every field has a default (`#[serde(default)]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TpGmmConfig {
    /// Number of mixture components K.
    pub components: usize,
    /// Relative diagonal regulariser (times the pooled variance of each coordinate kind).
    pub reg: f64,
    /// Most EM iterations.
    pub max_iter: usize,
    /// EM stops when the penalised log-likelihood per datapoint rises by less than this.
    pub tol: f64,
    /// Initialisation.
    pub init: Init,
    /// Seed of the k-means initialisation.
    pub seed: u64,
    /// Relative LQR control cost (see the module notes).
    pub control_cost: f64,
    /// Steps of a reproduction; `None`: the mean number of samples of the demonstrations.
    pub steps: Option<usize>,
    /// Add the start position as one more frame (world axes).
    pub start_frame: bool,
    /// Let the LQR track the GMR velocity too (state cost the full `[x, v]` precision). Off:
    /// only the position precision weighs, which follows the reference more closely because
    /// the GMR velocity mean is not the derivative of the position mean where demonstrations
    /// are out of step.
    pub track_velocity: bool,
}

/// Defaults: 12 components, `reg = 1e-4`, `control_cost = 1e-7`, time-bin initialisation,
/// the start frame, position-only tracking, `tol = 1e-4`; how they were chosen (on dev seeds)
/// is in docs/defaults.md.
impl Default for TpGmmConfig {
    fn default() -> Self {
        Self {
            components: 12,
            reg: 1e-4,
            max_iter: 200,
            tol: 1e-4,
            init: Init::TimeBins,
            seed: 0,
            control_cost: 1e-7,
            steps: None,
            start_frame: true,
            track_velocity: false,
        }
    }
}

impl TpGmmConfig {
    /// Check every field's range.
    pub fn validate(&self) -> Result<(), BaselineError> {
        let bad =
            |field, value: String, expected| Err(BaselineError::Config { field, value, expected });
        if self.components == 0 {
            return bad("components", "0".into(), "at least 1");
        }
        if !(self.reg.is_finite() && self.reg >= 0.0) {
            return bad("reg", self.reg.to_string(), "a finite value >= 0 (e.g. 1e-3)");
        }
        if self.max_iter == 0 {
            return bad("max_iter", "0".into(), "at least 1");
        }
        if !(self.tol.is_finite() && self.tol >= 0.0) {
            return bad("tol", self.tol.to_string(), "a finite value >= 0");
        }
        if !(self.control_cost.is_finite() && self.control_cost > 0.0) {
            return bad("control_cost", self.control_cost.to_string(), "a finite value > 0");
        }
        if let Some(n) = self.steps {
            if n < 2 {
                return bad("steps", n.to_string(), "at least 2 (or unset)");
            }
        }
        Ok(())
    }
}

/// One component's Gaussian in one frame, flat for the model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameGaussian {
    /// Mean over `[t, x, v]` in frame coordinates (length D).
    pub mean: Vec<f64>,
    /// Covariance, row-major D x D.
    pub cov: Vec<f64>,
}

/// How EM went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitInfo {
    /// EM iterations run.
    pub iterations: usize,
    /// Whether the tolerance was met before `max_iter`.
    pub converged: bool,
    /// Data log-likelihood after each iteration.
    pub log_likelihood: Vec<f64>,
    /// Penalised log-likelihood (what EM maximises; non-decreasing) after each iteration.
    pub objective: Vec<f64>,
}

/// A fitted TP-GMM.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TpGmm {
    dim: usize,
    frames: usize,
    start_frame: bool,
    steps: usize,
    control_cost: f64,
    track_velocity: bool,
    /// Pooled variance of positions (frame coordinates), the unit of the control cost.
    position_scale: f64,
    priors: Vec<f64>,
    /// `components[k][j]`, j over the task frames then the start frame.
    components: Vec<Vec<FrameGaussian>>,
    fit: FitInfo,
}

/// A GMR reference over the progress grid, in world coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Progress of each step, `i / (steps - 1)`.
    pub progress: Vec<f64>,
    /// Conditional mean of `[x, v]` (length `2 dim`) per step.
    pub mean: Vec<DVector<f64>>,
    /// Conditional covariance of `[x, v]` per step.
    pub cov: Vec<DMatrix<f64>>,
}

impl Reference {
    /// The mean positions as world points (z = 0 in 2D).
    pub fn positions(&self) -> Vec<Vector3<f64>> {
        let dim = self.mean.first().map_or(0, |m| m.len() / 2);
        self.mean.iter().map(|m| to_point(m, dim)).collect()
    }
}

fn to_point(v: &DVector<f64>, dim: usize) -> Vector3<f64> {
    let mut p = Vector3::zeros();
    for i in 0..dim.min(3) {
        p[i] = v[i];
    }
    p
}

fn check_finite(what: impl Fn() -> String, value: f64) -> Result<(), BaselineError> {
    if value.is_finite() { Ok(()) } else { Err(BaselineError::NonFinite { what: what(), value }) }
}

/// The pose of the start frame: the start position with world axes.
fn start_pose(start: &Vector3<f64>) -> Pose {
    Pose { translation: *start, rotation: nalgebra::UnitQuaternion::identity() }
}

/// `dim x dim` block of a pose's rotation.
fn rotation_block(pose: &Pose, dim: usize) -> DMatrix<f64> {
    let r = pose.rotation_matrix();
    DMatrix::from_fn(dim, dim, |i, j| r[(i, j)])
}

impl TpGmm {
    /// Spatial dimension (2 or 3).
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Number of task frames (poses [`TpGmm::reproduce`] expects), not counting the start frame.
    pub fn frames(&self) -> usize {
        self.frames
    }
    /// Whether the start position is an extra frame.
    pub fn has_start_frame(&self) -> bool {
        self.start_frame
    }
    /// Number of mixture components.
    pub fn components(&self) -> usize {
        self.priors.len()
    }
    /// Default number of reproduction steps.
    pub fn steps(&self) -> usize {
        self.steps
    }
    /// Mixing weights.
    pub fn priors(&self) -> &[f64] {
        &self.priors
    }
    /// How EM went.
    pub fn fit_info(&self) -> &FitInfo {
        &self.fit
    }
    /// Component `k` in frame `j` (task frames, then the start frame) as a Gaussian over
    /// `[t, x, v]` in that frame's coordinates.
    pub fn frame_gaussian(&self, k: usize, j: usize) -> Option<Gaussian> {
        let g = self.components.get(k)?.get(j)?;
        let d = g.mean.len();
        Some(Gaussian {
            mean: DVector::from_column_slice(&g.mean),
            cov: DMatrix::from_row_slice(d, d, &g.cov),
        })
    }

    /// Check sizes and values, e.g. after deserialising.
    pub fn validate(&self) -> Result<(), BaselineError> {
        let bad = |m: String| Err(BaselineError::InvalidModel(m));
        if self.dim != 2 && self.dim != 3 {
            return bad(format!("dimension {} (expected 2 or 3)", self.dim));
        }
        if self.frames == 0 {
            return bad("no task frames".into());
        }
        if self.steps < 2 {
            return bad(format!("steps = {} (expected >= 2)", self.steps));
        }
        if !(self.control_cost.is_finite() && self.control_cost > 0.0) {
            return bad(format!("control_cost = {} (expected finite > 0)", self.control_cost));
        }
        if !(self.position_scale.is_finite() && self.position_scale > 0.0) {
            return bad(format!("position_scale = {} (expected finite > 0)", self.position_scale));
        }
        if self.priors.is_empty() || self.priors.len() != self.components.len() {
            return bad(format!(
                "{} priors for {} components (expected equal, at least 1)",
                self.priors.len(),
                self.components.len()
            ));
        }
        if self.priors.iter().any(|p| !(p.is_finite() && *p >= 0.0))
            || (self.priors.iter().sum::<f64>() - 1.0).abs() > 1e-6
        {
            return bad("priors must be finite, >= 0 and sum to 1".into());
        }
        let d = 1 + 2 * self.dim;
        let nf = self.frames + self.start_frame as usize;
        for (k, per_frame) in self.components.iter().enumerate() {
            if per_frame.len() != nf {
                return bad(format!("component {k} has {} frames, expected {nf}", per_frame.len()));
            }
            for (j, g) in per_frame.iter().enumerate() {
                if g.mean.len() != d || g.cov.len() != d * d {
                    return bad(format!(
                        "component {k}, frame {j}: mean {} / covariance {} values, expected {d} / {}",
                        g.mean.len(),
                        g.cov.len(),
                        d * d
                    ));
                }
                if g.mean.iter().chain(&g.cov).any(|v| !v.is_finite()) {
                    return bad(format!("component {k}, frame {j} has a non-finite value"));
                }
                let cov = DMatrix::from_row_slice(d, d, &g.cov);
                let asym = (&cov - cov.transpose()).abs().max();
                if asym > 1e-9 * cov.abs().max().max(1.0) {
                    return bad(format!("component {k}, frame {j}: covariance is not symmetric"));
                }
                if nalgebra::Cholesky::new(cov).is_none() {
                    return bad(format!(
                        "component {k}, frame {j}: covariance is not positive definite"
                    ));
                }
            }
        }
        Ok(())
    }
}
