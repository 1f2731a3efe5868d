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
pub mod gaussian;
pub mod gmm;
pub mod lqr;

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

/// Defaults chosen on validation seeds 1-3 of the synthetic tasks (two_frame, three_frame,
/// letter, pick_place; 10 training demonstrations, 20 held-out configurations), not on the
/// seeds of the shipped sets: 12 components (pick-and-place needs about 12, fewer than 8
/// fail it), `reg = 1e-4`, `control_cost = 1e-7`, time-bin initialisation (seeded k-means
/// mixes progress and fails most held-out configurations), the start frame, and position-only
/// tracking (velocity tracking lags the reference by about 0.2 units at the goals);
/// `tol = 1e-4` gave the same results as 1e-6 in half the EM iterations.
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

/// The datapoints of every demonstration in every frame, and the progress of each.
struct Prepared {
    data: Vec<DMatrix<f64>>,
    progress: Vec<f64>,
}

fn prepare(demos: &[Demonstration], dim: usize, start_frame: bool) -> Prepared {
    let n: usize = demos.iter().map(Demonstration::len).sum();
    let frames = demos[0].frames().len() + start_frame as usize;
    let d = 1 + 2 * dim;
    let mut data = vec![DMatrix::zeros(n, d); frames];
    let mut progress = Vec::with_capacity(n);
    let mut row = 0;
    for demo in demos {
        let times = demo.times();
        let x = demo.positions();
        let (t0, duration) = (times[0], times[times.len() - 1] - times[0]);
        let t: Vec<f64> = times.iter().map(|s| (s - t0) / duration).collect();
        let last = t.len() - 1;
        let mut poses = demo.frames().to_vec();
        if start_frame {
            poses.push(start_pose(&x[0]));
        }
        for i in 0..=last {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(last));
            let v = (x[b] - x[a]) / (t[b] - t[a]);
            for (j, pose) in poses.iter().enumerate() {
                let xl = pose.point_to_local(&x[i]);
                let vl = pose.vector_to_local(&v);
                data[j][(row, 0)] = t[i];
                for c in 0..dim {
                    data[j][(row, 1 + c)] = xl[c];
                    data[j][(row, 1 + dim + c)] = vl[c];
                }
            }
            progress.push(t[i]);
            row += 1;
        }
    }
    Prepared { data, progress }
}

/// Population variance of column `c` of `x`.
fn column_variance(x: &DMatrix<f64>, c: usize) -> f64 {
    let col = x.column(c);
    let mean = col.mean();
    col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / col.len() as f64
}

/// Pooled variances: progress, position (mean over frames and axes), velocity.
fn pooled_scales(data: &[DMatrix<f64>], dim: usize) -> [f64; 3] {
    let t = column_variance(&data[0], 0);
    let mean_over = |offset: usize| {
        let total: f64 =
            data.iter().flat_map(|x| (0..dim).map(move |c| column_variance(x, offset + c))).sum();
        total / (data.len() * dim) as f64
    };
    [t, mean_over(1), mean_over(1 + dim)]
}

impl TpGmm {
    /// Fit a TP-GMM to demonstrations that share dimension and frame count.
    pub fn fit(demos: &[Demonstration], config: &TpGmmConfig) -> Result<TpGmm, BaselineError> {
        config.validate()?;
        validate_set(demos, MIN_DEMOS)?;
        let dim = demos[0].dim();
        let task_frames = demos[0].frames().len();
        let prepared = prepare(demos, dim, config.start_frame);
        let [st, sx, sv] = pooled_scales(&prepared.data, dim);
        for (what, v) in [("progress", st), ("position", sx), ("velocity", sv)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(BaselineError::InvalidModel(format!(
                    "the pooled {what} variance of the demonstrations is {v}; they must vary"
                )));
            }
        }
        let d = 1 + 2 * dim;
        let reg = DVector::from_fn(d, |i, _| {
            config.reg
                * match i {
                    0 => st,
                    i if i <= dim => sx,
                    _ => sv,
                }
        });
        let k = config.components;
        let n = prepared.progress.len();
        if k > n {
            return Err(BaselineError::Config {
                field: "components",
                value: k.to_string(),
                expected: "no more than the total number of samples",
            });
        }
        let labels = match config.init {
            Init::TimeBins => gmm::time_bin_labels(&prepared.progress, k),
            Init::KMeans => {
                gmm::kmeans_labels(&kmeans_features(&prepared.data, dim), k, config.seed, 100)
            }
        };
        let init = gmm::hard_responsibilities(&labels, k);
        let settings = gmm::EmSettings { reg, max_iter: config.max_iter, tol: config.tol };
        let mix = gmm::em(&prepared.data, &init, &settings)?;
        let steps = config.steps.unwrap_or_else(|| {
            let mean = demos.iter().map(|d| d.len()).sum::<usize>() as f64 / demos.len() as f64;
            (mean.round() as usize).max(2)
        });
        let components = mix
            .components
            .iter()
            .map(|per_frame| {
                per_frame
                    .iter()
                    .map(|g| FrameGaussian {
                        mean: g.mean.iter().copied().collect(),
                        cov: g.cov.transpose().iter().copied().collect(),
                    })
                    .collect()
            })
            .collect();
        let model = TpGmm {
            dim,
            frames: task_frames,
            start_frame: config.start_frame,
            steps,
            control_cost: config.control_cost,
            track_velocity: config.track_velocity,
            position_scale: sx,
            priors: mix.priors,
            components,
            fit: FitInfo {
                iterations: mix.iterations,
                converged: mix.converged,
                log_likelihood: mix.log_likelihood,
                objective: mix.objective,
            },
        };
        model.validate()?;
        Ok(model)
    }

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

    fn check_inputs(&self, start: &Vector3<f64>, frames: &[Pose]) -> Result<(), BaselineError> {
        if frames.len() != self.frames {
            return Err(BaselineError::FrameCount { expected: self.frames, got: frames.len() });
        }
        for (i, v) in start.iter().enumerate() {
            check_finite(|| format!("start[{i}]"), *v)?;
        }
        if self.dim == 2 && start.z != 0.0 {
            return Err(BaselineError::NotPlanar(format!("the start has z = {}", start.z)));
        }
        for (j, f) in frames.iter().enumerate() {
            for v in f.translation.iter().chain(f.rotation.coords.iter()) {
                check_finite(|| format!("frame pose {j}"), *v)?;
            }
            if self.dim == 2 && !f.is_planar(1e-9) {
                return Err(BaselineError::NotPlanar(format!(
                    "frame {j} is not a planar (yaw-only, z = 0) pose"
                )));
            }
        }
        Ok(())
    }

    /// The world GMM over `[t, x, v]` for a frame configuration: per component, the product of
    /// its frame Gaussians moved to the world. Returns `(priors, components)`.
    pub fn world_gmm(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
    ) -> Result<(Vec<f64>, Vec<Gaussian>), BaselineError> {
        self.check_inputs(start, frames)?;
        let dim = self.dim;
        let d = 1 + 2 * dim;
        let mut poses = frames.to_vec();
        if self.start_frame {
            poses.push(start_pose(start));
        }
        let maps: Vec<(DMatrix<f64>, DVector<f64>)> = poses
            .iter()
            .map(|p| {
                let r = rotation_block(p, dim);
                let mut a = DMatrix::zeros(d, d);
                a[(0, 0)] = 1.0;
                a.view_mut((1, 1), (dim, dim)).copy_from(&r);
                a.view_mut((1 + dim, 1 + dim), (dim, dim)).copy_from(&r);
                let mut b = DVector::zeros(d);
                for c in 0..dim {
                    b[1 + c] = p.translation[c];
                }
                (a, b)
            })
            .collect();
        let mut world = Vec::with_capacity(self.components());
        for k in 0..self.components() {
            let factors: Vec<Gaussian> = maps
                .iter()
                .enumerate()
                .map(|(j, (a, b))| {
                    self.frame_gaussian(k, j)
                        .map(|g| g.transform(a, b))
                        .ok_or_else(|| BaselineError::InvalidModel(format!("no component {k}/{j}")))
                })
                .collect::<Result<_, _>>()?;
            world.push(gaussian::product(&factors)?);
        }
        Ok((self.priors.clone(), world))
    }

    /// GMR of `[x, v]` on progress over `steps` uniform points in `[0, 1]`.
    pub fn reference(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
        steps: usize,
    ) -> Result<Reference, BaselineError> {
        if steps < 2 {
            return Err(BaselineError::Config {
                field: "steps",
                value: steps.to_string(),
                expected: "at least 2",
            });
        }
        let (priors, world) = self.world_gmm(start, frames)?;
        let mut out = Reference {
            progress: Vec::with_capacity(steps),
            mean: Vec::with_capacity(steps),
            cov: Vec::with_capacity(steps),
        };
        for i in 0..steps {
            let t = i as f64 / (steps - 1) as f64;
            let (g, _) = gaussian::gmr(&priors, &world, &DVector::from_element(1, t))?;
            out.progress.push(t);
            out.mean.push(g.mean);
            out.cov.push(g.cov);
        }
        Ok(out)
    }

    /// Reproduce the skill from `start` (zero velocity) for the task frames `frames`, with the
    /// model's default number of steps.
    pub fn reproduce(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
        method: Reproduction,
    ) -> Result<Vec<Vector3<f64>>, BaselineError> {
        self.reproduce_steps(start, frames, method, self.steps)
    }

    /// [`TpGmm::reproduce`] over `steps` points.
    pub fn reproduce_steps(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
        method: Reproduction,
        steps: usize,
    ) -> Result<Vec<Vector3<f64>>, BaselineError> {
        let reference = self.reference(start, frames, steps)?;
        match method {
            Reproduction::Gmr => Ok(reference.positions()),
            Reproduction::Lqr => self.track(start, &reference),
        }
    }

    /// Track a reference with the LQR of the module notes, from `start` at rest.
    pub fn track(
        &self,
        start: &Vector3<f64>,
        reference: &Reference,
    ) -> Result<Vec<Vector3<f64>>, BaselineError> {
        let dim = self.dim;
        let steps = reference.mean.len();
        if steps < 2 || reference.cov.len() != steps {
            return Err(BaselineError::Internal(format!(
                "reference of {steps} means and {} covariances",
                reference.cov.len()
            )));
        }
        let dt = 1.0 / (steps - 1) as f64;
        let (a, b) = lqr::double_integrator(dim, dt);
        let q = self.state_weights(reference)?;
        let r = self.control_weight();
        let sol = lqr::track(&a, &b, &q, &reference.mean, &r, &self.rest_state(start))?;
        Ok(sol.states.iter().map(|s| to_point(s, dim)).collect())
    }

    /// TPGMM-LQR for frames that move during the reproduction, by receding horizon.
    ///
    /// The reproduction has the model's `steps` ticks, tick `i` at progress `i / (steps - 1)`
    /// (the time base of [`TpGmm::reproduce`]). At tick 0 and every `replan_every` ticks after,
    /// `frames_at(i, poses)` gives the frame poses of tick `i` (only those: nothing of where the
    /// frames will go), the GMR reference for the remaining ticks is recomputed from the world
    /// GMM of those poses (with the start frame where the reproduction started), and the LQR
    /// is re-solved over the remaining horizon; until the next re-plan the state follows that
    /// plan's feedback law `u = k_i - K_i x`. The plan assumes the frames stay where they were
    /// last seen. `poses` holds the model's number of task frames and the last poses written
    /// (identity poses before tick 0).
    ///
    /// With poses that never change this is [`TpGmm::reproduce`] with [`Reproduction::Lqr`]
    /// (up to rounding: the GMR of each re-plan is [`gaussian::ScalarGmr`]), whatever
    /// `replan_every`: the tail of the backward Riccati pass does not depend on the steps
    /// before it, so re-planning from a state on the optimal trajectory continues it.
    pub fn reproduce_moving(
        &self,
        start: &Vector3<f64>,
        mut frames_at: impl FnMut(usize, &mut [Pose]),
        replan_every: usize,
    ) -> Result<Vec<Vector3<f64>>, BaselineError> {
        if replan_every == 0 {
            return Err(BaselineError::Config {
                field: "replan_every",
                value: "0".into(),
                expected: "at least 1 tick",
            });
        }
        let (dim, n) = (self.dim, self.steps);
        if n < 2 {
            return Err(BaselineError::InvalidModel(format!("steps = {n} (expected >= 2)")));
        }
        let (a, b) = lqr::double_integrator(dim, 1.0 / (n - 1) as f64);
        let r = self.control_weight();
        let mut poses = vec![Pose::identity(); self.frames];
        let mut x = self.rest_state(start);
        let mut states = Vec::with_capacity(n);
        let mut law: Option<(usize, lqr::LqrPlan)> = None;
        for i in 0..n - 1 {
            if i % replan_every == 0 || law.is_none() {
                frames_at(i, &mut poses);
                let reference = self.reference_tail(start, &poses, i)?;
                let q = self.state_weights(&reference)?;
                law = Some((i, lqr::plan(&a, &b, &q, &reference.mean, &r)?));
            }
            let u = law
                .as_ref()
                .and_then(|(from, plan)| plan.control(i - from, &x))
                .ok_or_else(|| BaselineError::Internal(format!("no LQR control at tick {i}")))?;
            let next = &a * &x + &b * &u;
            states.push(to_point(&x, dim));
            x = next;
        }
        states.push(to_point(&x, dim));
        Ok(states)
    }

    /// The reference of [`TpGmm::reference`] over the model's `steps`, from step `from` on,
    /// with the GMR prepared once for the whole tail ([`gaussian::ScalarGmr`]).
    fn reference_tail(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
        from: usize,
    ) -> Result<Reference, BaselineError> {
        let (priors, world) = self.world_gmm(start, frames)?;
        let gmr = gaussian::ScalarGmr::new(&priors, &world)?;
        let n = self.steps;
        let mut out = Reference {
            progress: Vec::with_capacity(n - from),
            mean: Vec::with_capacity(n - from),
            cov: Vec::with_capacity(n - from),
        };
        for j in from..n {
            let t = j as f64 / (n - 1) as f64;
            let g = gmr.at(t)?;
            out.progress.push(t);
            out.mean.push(g.mean);
            out.cov.push(g.cov);
        }
        Ok(out)
    }

    /// LQR state weights: the precision of the GMR position (or of `[x, v]`) per step.
    fn state_weights(&self, reference: &Reference) -> Result<Vec<DMatrix<f64>>, BaselineError> {
        let dim = self.dim;
        reference
            .cov
            .iter()
            .enumerate()
            .map(|(i, c)| {
                if !self.track_velocity {
                    let cx = c.view((0, 0), (dim, dim)).into_owned();
                    let p = gaussian::spd_inverse(&cx, &format!("GMR covariance at step {i}"))?;
                    let mut q = DMatrix::zeros(2 * dim, 2 * dim);
                    q.view_mut((0, 0), (dim, dim)).copy_from(&p);
                    Ok(q)
                } else {
                    gaussian::spd_inverse(c, &format!("GMR covariance at step {i}"))
                }
            })
            .collect()
    }

    /// LQR control weight (see the module notes).
    fn control_weight(&self) -> DMatrix<f64> {
        DMatrix::identity(self.dim, self.dim) * (self.control_cost / self.position_scale)
    }

    /// The state `[start, 0]`.
    fn rest_state(&self, start: &Vector3<f64>) -> DVector<f64> {
        let mut x0 = DVector::zeros(2 * self.dim);
        for c in 0..self.dim {
            x0[c] = start[c];
        }
        x0
    }
}

/// Features for k-means: progress once, then position and velocity in every frame, each
/// column divided by its standard deviation (progress then up-weighted).
fn kmeans_features(data: &[DMatrix<f64>], dim: usize) -> DMatrix<f64> {
    let n = data[0].nrows();
    let cols = 1 + data.len() * 2 * dim;
    let mut f = DMatrix::zeros(n, cols);
    f.column_mut(0).copy_from(&data[0].column(0));
    for (j, x) in data.iter().enumerate() {
        for c in 0..2 * dim {
            f.column_mut(1 + j * 2 * dim + c).copy_from(&x.column(1 + c));
        }
    }
    for c in 0..cols {
        let s = column_variance(&f, c).sqrt();
        // Progress weighs as much as all the spatial columns together: the retrieval is
        // driven by progress, so clusters must stay local in it.
        let w = if c == 0 { ((cols - 1) as f64).sqrt() } else { 1.0 };
        if s > 0.0 {
            f.column_mut(c).scale_mut(w / s);
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Task, generate};

    fn fitted(task: Task) -> (TpGmm, crate::synth::TaskSet) {
        let set = generate(task, 10, 2, 7).unwrap();
        (TpGmm::fit(&set.train, &TpGmmConfig::default()).unwrap(), set)
    }

    #[test]
    fn receding_horizon_with_frames_at_rest_is_the_one_shot_reproduction() {
        let (gmm, set) = fitted(Task::TwoFrame);
        let d = &set.test[0];
        let start = d.positions()[0];
        let once = gmm.reproduce(&start, d.frames(), Reproduction::Lqr).unwrap();
        let scale = once.iter().map(|p| p.norm()).fold(0.0, f64::max);
        for every in [1, 7, gmm.steps() + 3] {
            let mut ticks = Vec::new();
            let at_rest = |i: usize, poses: &mut [Pose]| {
                ticks.push(i);
                poses.copy_from_slice(d.frames());
            };
            let moving = gmm.reproduce_moving(&start, at_rest, every).unwrap();
            assert_eq!(moving.len(), once.len());
            let worst = moving.iter().zip(&once).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
            assert!(worst <= 1e-9 * scale, "every {every}: {worst:e}");
            // The poses are asked for at the re-planning ticks only, in order.
            let expect: Vec<usize> = (0..gmm.steps() - 1).step_by(every).collect();
            assert_eq!(ticks, expect);
        }
        assert!(matches!(
            gmm.reproduce_moving(&start, |_, _| {}, 0),
            Err(BaselineError::Config { field: "replan_every", .. })
        ));
    }

    #[test]
    fn receding_horizon_follows_a_moving_frame_that_the_one_shot_plan_misses() {
        let (gmm, set) = fitted(Task::TwoFrame);
        let last = (gmm.steps() - 1) as f64;
        for (d, shift) in
            set.test.iter().zip([Vector3::new(3.0, -2.0, 0.0), Vector3::new(-4.0, 0.0, 0.0)])
        {
            let start = d.positions()[0];
            // Frame 2 slides by `shift` and turns by 0.5 rad over the first 80 % of the
            // progress, then rests.
            let moved = |t: f64| {
                let s = (t / 0.8).min(1.0);
                let mut f = d.frames().to_vec();
                f[1].translation += shift * s;
                f[1].rotation =
                    nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5 * s)
                        * f[1].rotation;
                f
            };
            let rest = moved(1.0);
            let goal = rest[1].translation;
            // Planned once with the poses of tick 0: ends where the frame was, not where it is.
            let frozen = gmm.reproduce(&start, d.frames(), Reproduction::Lqr).unwrap();
            let missed = (frozen[frozen.len() - 1] - goal).norm();
            assert!(missed > 2.0, "{missed}");
            let follow =
                |i: usize, poses: &mut [Pose]| poses.copy_from_slice(&moved(i as f64 / last));
            let path = gmm.reproduce_moving(&start, follow, 5).unwrap();
            let reached = (path[path.len() - 1] - goal).norm();
            // Planned once with the final poses known from the start (not allowed, but the
            // yardstick of how well this model can do on that configuration).
            let oracle = gmm.reproduce(&start, &rest, Reproduction::Lqr).unwrap();
            let oracle = (oracle[oracle.len() - 1] - goal).norm();
            assert!(reached < 0.2 * set.tolerance, "{reached} (frozen {missed})");
            assert!((reached - oracle).abs() < 0.1 * set.tolerance, "{reached} vs {oracle}");
        }
    }

    #[test]
    fn bad_poses_mid_reproduction_are_refused() {
        let (gmm, set) = fitted(Task::TwoFrame);
        let d = &set.test[0];
        let bad = |i: usize, poses: &mut [Pose]| {
            poses.copy_from_slice(d.frames());
            if i >= 10 {
                poses[1].translation.x = f64::NAN;
            }
        };
        let e = gmm.reproduce_moving(&d.positions()[0], bad, 5).unwrap_err();
        assert!(matches!(e, BaselineError::NonFinite { .. }), "{e}");
    }
}
