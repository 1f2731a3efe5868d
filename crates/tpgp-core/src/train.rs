//! The training pipeline (paper Fig. 2): align -> local policies -> relevance classifier.
//!
//! Deterministic for a given [`TrainConfig::seed`].

use std::time::Instant;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::align::{self, AlignConfig, AlignError, Alignment};
use crate::attractor::{Attractor, AttractorConfig, AttractorError};
use crate::classifier::{
    Classifier, ClassifierConfig, ClassifierError, RelevanceData, VarianceChange,
};
use crate::demo::{DemoError, Demonstration, validate_set};
use crate::gp::{GpError, SparseGp, SparseGpConfig};
use crate::mean::{LinearMean, MeanConfig, MeanError};
use crate::model::{Auxiliary, LocalPolicy, Model, StepGains, Timing, median};

/// How the demonstrations are shared between the local policies and the classifier.
///
/// The paper feeds the classifier local-policy predictions on demonstrations the local policies
/// were not trained on, without saying how many. [`Split::CrossFit`] uses every demonstration for
/// both: the local GPs are refitted without each fold ([`TrainConfig::fold_refit`]) to predict
/// on that fold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Split {
    /// K-fold cross-fitting; the final local policies use all demonstrations.
    CrossFit {
        /// Number of folds (clamped to the number of demonstrations).
        folds: usize,
    },
    /// The paper's disjoint split: local policies on one part, the classifier on the rest.
    Disjoint {
        /// Share of the demonstrations given to the classifier.
        classifier_share: f64,
    },
}

/// Fewest demonstrations outside a fold for [`FoldRefit::Full`]; with fewer (4 demonstrations
/// in 2 folds) the fold gets [`FoldRefit::Posterior`].
pub const MIN_FULL_REFIT_DEMOS: usize = 3;

/// What cross-fitting ([`Split::CrossFit`]) refits without each fold before predicting on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FoldRefit {
    /// Only the posterior q(u): inducing inputs and hyperparameters stay those fitted on every
    /// demonstration, the fold's included, so its predictions on the fold are optimistic.
    Posterior,
    /// Everything ([`SparseGp::refit_warm`]): inducing inputs chosen afresh on the other
    /// folds and the bound optimised there, from the full fit's hyperparameters, with
    /// `gp.max_iter / folds` iterations so that all folds together cost about one more fit.
    #[default]
    Full,
}

/// Everything that controls training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Seed for every random choice (inducing initialisation, fold assignment).
    pub seed: u64,
    /// Alignment (LCSS) settings.
    pub align: AlignConfig,
    /// Samples per demonstration on the uniform phi grid; c_phi = 1 / (phi_grid - 1).
    pub phi_grid: usize,
    /// Local-policy GP settings.
    pub gp: SparseGpConfig,
    /// Classifier settings.
    pub classifier: ClassifierConfig,
    /// Data split between local policies and classifier.
    pub split: Split,
    /// What cross-fitting refits per fold (ignored by the disjoint split).
    pub fold_refit: FoldRefit,
    /// The step gains stored in the model (how the defaults were chosen: docs/defaults.md).
    /// [`crate::tuning::train_tuned`] can choose them by validation instead.
    pub gains: StepGains,
    /// Rollout step cap as a multiple of the phi grid length.
    pub max_steps_factor: f64,
    /// Samples slower than this share of the demonstration's fast speed (the 90th percentile
    /// of its steps on the phi grid) carry no direction (dwells) and take the classifier costs
    /// of the nearest moving sample. The reference was the median speed (times 0.2) until
    /// demonstrations that rest for more than half their length showed its flaw: the median is
    /// then a resting speed and measurement noise counts as motion. 0.07 of the 90th percentile
    /// is about 0.2 of the median on demonstrations that mostly move (median / 90th percentile
    /// 0.23-0.46 on the synthetic tasks).
    pub dwell_speed_share: f64,
    /// Weight each moving sample's classifier cost by `min(1, speed / median speed)` to this
    /// power, and let the samples of the slow start keep their own costs instead of taking
    /// those of the first moving sample; 0 (the default) weighs every sample 1. A slow label's
    /// direction, and the local predictions where every demonstration still rests, say little
    /// about which frame matters.
    pub speed_weighting: f64,
    /// Train in normalised units: positions and frame origins moved so that the first
    /// demonstrated position is the origin and divided by their RMS spread, with the lengths
    /// folded back into the model. The policy is then equivariant under translations and
    /// scalings of the data (exactly so for transforms that are exact in floating point).
    /// Off by default for now: the L-BFGS path of the GP fit depends on the units (its first
    /// step is unit length in the mixed space of log hyperparameters and inducing coordinates),
    /// and the shipped defaults were chosen on the synthetic tasks in their own units (data
    /// scale about 6.5 in 2D, 0.3 in 3D); in unit RMS the held-out results move within their
    /// seed-to-seed spread, but the irrelevant-frame check of the end-to-end tests fails.
    pub normalise: bool,
    /// Give each local policy an explicit mean, linear in the frame-local position with
    /// coefficients varying over phi ([`crate::mean`]), fitted by least squares before the GP,
    /// which then models the residual. `None`: zero-mean GPs, as in the paper.
    pub mean: Option<MeanConfig>,
    /// Pull each step towards the product of the frames' Gaussians of the demonstrated
    /// positions at this phi ([`crate::attractor`]): reaches via-points the blended local
    /// policies cut. `None`: the paper's rollout.
    pub attractor: Option<AttractorConfig>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            align: AlignConfig::default(),
            phi_grid: 100,
            gp: SparseGpConfig { inducing: 100, ..SparseGpConfig::default() },
            classifier: ClassifierConfig::default(),
            split: Split::CrossFit { folds: 5 },
            fold_refit: FoldRefit::Full,
            gains: StepGains::default(),
            max_steps_factor: 3.0,
            dwell_speed_share: 0.07,
            speed_weighting: 0.0,
            normalise: false,
            mean: None,
            attractor: Some(AttractorConfig::default()),
        }
    }
}

impl TrainConfig {
    /// The paper's method as written (section IV): zero-mean local GPs, and local policies and
    /// classifier trained on disjoint halves of the demonstrations (the paper does not say how
    /// it splits; half each is the plain reading). Alignment, the variance-gradient sign and
    /// the rotation in eq. 17 stay corrected, since the paper's versions are bugs, not choices.
    /// No speed weighting of the classifier's costs, no tuning of the gains (the paper's gains
    /// are fixed), no attractor, the paper's classifier loss (no uncertainty cost, g read
    /// along the demonstration) and its warp through one knot per frame (no departure knots).
    /// Keeps the paper's tables reproducible while the default moves on.
    pub fn paper() -> Self {
        Self {
            split: Split::Disjoint { classifier_share: 0.5 },
            align: AlignConfig { departure: false, ..AlignConfig::default() },
            mean: None,
            normalise: false,
            speed_weighting: 0.0,
            attractor: None,
            gains: StepGains::paper(),
            classifier: ClassifierConfig {
                lambda_v: 0.0,
                variance_change: VarianceChange::Demonstration,
                ..ClassifierConfig::default()
            },
            ..Self::default()
        }
    }
}

/// Errors from training.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// The demonstrations are unusable.
    #[error(transparent)]
    Demo(#[from] DemoError),
    /// Alignment failed.
    #[error("alignment: {0}")]
    Align(#[from] AlignError),
    /// A local policy could not be fitted.
    #[error("local policy of frame '{frame}': {source}")]
    LocalPolicy {
        /// Frame name.
        frame: String,
        /// Cause.
        source: GpError,
    },
    /// The attractor could not be fitted.
    #[error(transparent)]
    Attractor(#[from] AttractorError),
    /// A local policy's mean function could not be fitted.
    #[error("mean function of frame '{frame}': {source}")]
    Mean {
        /// Frame name.
        frame: String,
        /// Cause.
        source: MeanError,
    },
    /// The classifier could not be trained.
    #[error("relevance classifier: {0}")]
    Classifier(#[from] ClassifierError),
    /// A training setting is out of range.
    #[error("{field} must be {expected}, got {value}")]
    Setting {
        /// The key in [`TrainConfig`] (dotted for nested settings).
        field: &'static str,
        /// What it must be.
        expected: String,
        /// The value given.
        value: String,
    },
    /// Frame names that do not match the demonstrations' frames.
    #[error(
        "{} frame names given ({}) but the demonstrations have {frames} frames",
        names.len(),
        names.join(", ")
    )]
    FrameNames {
        /// The names given.
        names: Vec<String>,
        /// Frames per demonstration.
        frames: usize,
    },
}

/// Most samples per demonstration on the phi grid: the training data and every local GP grow
/// with it (the default is 100).
pub const MAX_PHI_GRID: usize = 10_000;

/// What happened during training, for summaries and benchmarks.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrainReport {
    /// Wall time per stage, in order: ("alignment", s), ("local policy `frame`", s), ...
    pub stages: Vec<(String, f64)>,
    /// Number of demonstrations.
    pub demos: usize,
    /// Number of training samples per frame.
    pub samples: usize,
    /// Collapsed bound per training point of each frame's GP.
    pub bound_per_frame: Vec<f64>,
    /// Frames with no alignment point (no demonstration visits them).
    pub unvisited_frames: Vec<String>,
    /// Length unit of training: with [`TrainConfig::normalise`], positions and frame origins
    /// were divided by this (the RMS distance of the demonstrated positions from their
    /// centroid) before training and the model's lengths multiplied back; 1 without.
    pub data_scale: f64,
}

/// One demonstration resampled on the uniform phi grid.
struct GridDemo {
    positions: Vec<Vector3<f64>>,
    gripper: Option<Vec<f64>>,
    orientations: Option<Vec<[f64; 4]>>,
}

fn to_grid(demo: &Demonstration, alignment: &Alignment, index: usize, grid: usize) -> GridDemo {
    let warp = &alignment.warps[index];
    let times: Vec<f64> = (0..grid).map(|g| warp.time_at(g as f64 / (grid - 1) as f64)).collect();
    let positions =
        times.iter().map(|&t| align::interpolate(demo.times(), demo.positions(), t)).collect();
    let nearest = |t: f64| -> usize {
        let ts = demo.times();
        let i = ts.partition_point(|&x| x < t).min(ts.len() - 1);
        if i > 0 && (t - ts[i - 1]).abs() <= (ts[i] - t).abs() { i - 1 } else { i }
    };
    // Auxiliary channels are commands replayed as recorded: take the nearest sample, not a blend
    // (a half-closed gripper was never demonstrated).
    let gripper = demo.gripper().map(|g| times.iter().map(|&t| g[nearest(t)]).collect());
    let orientations = demo.orientations().map(|o| {
        times
            .iter()
            .map(|&t| {
                let q = o[nearest(t)].into_inner();
                [q.i, q.j, q.k, q.w]
            })
            .collect()
    });
    GridDemo { positions, gripper, orientations }
}

/// Frame-local GP inputs and outputs of a set of grid demonstrations.
struct LocalData {
    x: Vec<f64>,
    y: Vec<f64>,
    /// The mean function the outputs `y` are residuals of, when there is one.
    mean: Option<LinearMean>,
}

impl LocalData {
    /// Fit the configured mean function and replace the outputs by the residuals.
    fn with_mean(mut self, dim: usize, config: Option<&MeanConfig>) -> Result<Self, MeanError> {
        if let Some(c) = config {
            let mean = LinearMean::fit(&self.x, &self.y, dim, c)?;
            mean.subtract_from(&self.x, &mut self.y);
            self.mean = Some(mean);
        }
        Ok(self)
    }
}

fn local_data(dim: usize, grid: &[&GridDemo], demos: &[&Demonstration], frame: usize) -> LocalData {
    let mut x = Vec::new();
    let mut y = Vec::new();
    for (g, d) in grid.iter().zip(demos) {
        let pose = &d.frames()[frame];
        let n = g.positions.len();
        for i in 0..n {
            let q = pose.point_to_local(&g.positions[i]);
            // The last grid point's label is zero: at phi = 1 the skill rests.
            let dy = if i + 1 < n { g.positions[i + 1] - g.positions[i] } else { Vector3::zeros() };
            let dl = pose.vector_to_local(&dy);
            x.extend_from_slice(&q.as_slice()[..dim]);
            x.push(i as f64 / (n - 1) as f64);
            y.extend_from_slice(&dl.as_slice()[..dim]);
        }
    }
    LocalData { x, y, mean: None }
}

/// The GP settings of frame `m`'s local policy: its own seed.
fn frame_gp(config: &TrainConfig, m: usize) -> SparseGpConfig {
    SparseGpConfig {
        seed: config.gp.seed ^ config.seed.wrapping_add(m as u64),
        ..config.gp.clone()
    }
}

/// The GP settings of frame `m`'s refit without one of `folds` folds: a share of the
/// iterations, since it starts from the full fit's hyperparameters.
fn fold_gp(config: &TrainConfig, m: usize, folds: usize) -> SparseGpConfig {
    let cfg = frame_gp(config, m);
    SparseGpConfig { max_iter: cfg.max_iter.div_ceil(folds.max(1)), ..cfg }
}

/// Cosine similarity, 0 when either vector is shorter than `floor` (then it has no direction).
fn cosine(a: &Vector3<f64>, b: &Vector3<f64>, floor: f64) -> f64 {
    let na = a.norm();
    let nb = b.norm();
    if na <= floor || nb <= floor { 0.0 } else { a.dot(b) / (na * nb) }
}

/// A vector shorter than this share of a demonstration's fast step length (see
/// [`TrainConfig::dwell_speed_share`]) counts as zero in the cosine similarity: rounding, not
/// a direction.
const COSINE_FLOOR: f64 = 1e-9;

/// A variance change below this share of the local GP's prior variance counts as no change in
/// the sign g (eq. 14): neither evidence for the frame nor against it.
const VARIANCE_CHANGE_FLOOR: f64 = 1e-3;

/// The step length of a demonstration that counts as fast: its 90th percentile. Dwells may take
/// most of a demonstration (so its median is a resting step, measurement noise), but hardly 90 %.
fn fast_step(lengths: &[f64]) -> f64 {
    let mut sorted = lengths.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted.get((sorted.len().saturating_sub(1)) * 9 / 10).copied().unwrap_or(0.0)
}

/// What each frame's local policy says at each grid sample of one demonstration.
struct FrameView {
    /// Predicted displacement in the world.
    prediction: Vec<Vector3<f64>>,
    /// Predictive variance over the GP's prior variance, in [0, 1].
    uncertainty: Vec<f64>,
    /// The sign g of eq. 14 at each sample (0: no change worth the name).
    variance_sign: Vec<f64>,
}

/// Evaluate one frame's local policy (`gp` plus its mean function) along grid demonstration
/// `g` with task frames `pose`; `labels` are the demonstrated displacements.
fn frame_view(
    dim: usize,
    (gp, mean_fn): &(SparseGp, Option<LinearMean>),
    g: &GridDemo,
    pose: &crate::geometry::Pose,
    along: VarianceChange,
) -> FrameView {
    let n = g.positions.len();
    let prior = gp.signal_var * gp.output_scale * gp.output_scale;
    let mut mean = vec![0.0; dim];
    let mut grad = vec![0.0; dim + 1];
    let mut x = vec![0.0; dim + 1];
    let mut view = FrameView {
        prediction: Vec::with_capacity(n),
        uncertainty: Vec::with_capacity(n),
        variance_sign: Vec::with_capacity(n),
    };
    let mut var = Vec::with_capacity(n);
    let mut along_prediction = Vec::with_capacity(n);
    for i in 0..n {
        let q = pose.point_to_local(&g.positions[i]);
        x[..dim].copy_from_slice(&q.as_slice()[..dim]);
        x[dim] = i as f64 / (n - 1) as f64;
        let v = gp.predict_with_grad(&x, &mut mean, &mut grad);
        if let Some(f) = mean_fn {
            f.add_to(&x[..dim], x[dim], &mut mean);
        }
        let mut local = Vector3::zeros();
        local.as_mut_slice()[..dim].copy_from_slice(&mean);
        view.prediction.push(pose.vector_to_world(&local));
        view.uncertainty.push(if prior > 0.0 { (v / prior).clamp(0.0, 1.0) } else { 1.0 });
        var.push(v);
        // The change of the variance over one step along the local policy's own prediction.
        along_prediction.push((0..dim).map(|k| grad[k] * local[k]).sum::<f64>());
    }
    let sign = |change: f64| {
        if change.abs() <= VARIANCE_CHANGE_FLOOR * prior { 0.0 } else { change.signum() }
    };
    for i in 0..n {
        view.variance_sign.push(match along {
            VarianceChange::Prediction => sign(along_prediction[i]),
            // The paper's: the variance at the next training input minus this one's; no
            // change is no sign (`signum` would give +1, a penalty).
            VarianceChange::Demonstration => {
                let change = var.get(i + 1).map_or(0.0, |next| next - var[i]);
                if change == 0.0 { 0.0 } else { change.signum() }
            }
        });
    }
    view
}

/// Relevance data (eqs. 12-14) for `demos`, with one GP per frame that was not fitted on them.
fn relevance_data(
    dim: usize,
    gps: &[(SparseGp, Option<LinearMean>)],
    grid: &[&GridDemo],
    demos: &[&Demonstration],
    config: &TrainConfig,
    out: &mut RelevanceData,
) {
    let (dwell_share, speed_power) = (config.dwell_speed_share, config.speed_weighting);
    for (g, d) in grid.iter().zip(demos) {
        let n = g.positions.len();
        let labels: Vec<Vector3<f64>> =
            (0..n - 1).map(|i| g.positions[i + 1] - g.positions[i]).collect();
        let lengths: Vec<f64> = labels.iter().map(|l| l.norm()).collect();
        let fast = fast_step(&lengths);
        let mut sorted = lengths.clone();
        sorted.sort_by(f64::total_cmp);
        // Speed weighting's reference: the median, never below a tenth of the mean step.
        let mean_step = lengths.iter().sum::<f64>() / lengths.len() as f64;
        let median = sorted[sorted.len() / 2].max(0.1 * mean_step);
        let views: Vec<FrameView> = gps
            .iter()
            .enumerate()
            .map(|(m, gp)| {
                frame_view(dim, gp, g, &d.frames()[m], config.classifier.variance_change)
            })
            .collect();
        // During a dwell the label has no direction, so cosine similarity and the variance
        // change are noise. The frame that mattered on arrival still matters while the robot
        // rests there: a slow sample takes the costs of the nearest moving sample of the same
        // demonstration (the previous one, or the next for a slow start). Without this the
        // classifier has no data at the final dwell and its weights relax toward uniform there.
        let moving: Vec<bool> = lengths.iter().map(|&l| l >= dwell_share * fast).collect();
        let source = |i: usize| -> Option<usize> {
            if moving[i] {
                return Some(i);
            }
            (0..i).rev().find(|&j| moving[j]).or_else(|| (i + 1..moving.len()).find(|&j| moving[j]))
        };
        let first_moving = moving.iter().position(|&m| m);
        for i in 0..labels.len() {
            out.phi.push(i as f64 / (n - 1) as f64);
            let mut src = source(i);
            let mut w = if src.is_some() { 1.0 } else { 0.0 };
            if speed_power > 0.0 {
                let informative = (lengths[i] / median).min(1.0).powf(speed_power);
                if first_moving.is_some_and(|f| i <= f) {
                    // Starting from rest there is no earlier movement to inherit: the sample
                    // keeps its own (noisy) costs at the weight its speed earns.
                    src = Some(i);
                    w = informative;
                } else if moving[i] {
                    w = informative;
                }
            }
            out.weight.push(w);
            let j = src.unwrap_or(i);
            for v in &views {
                out.similarity.push(cosine(&v.prediction[j], &labels[j], COSINE_FLOOR * fast));
                out.variance_sign.push(v.variance_sign[j]);
                out.uncertainty.push(v.uncertainty[j]);
            }
        }
    }
}

/// The origin and length unit training works in: the first demonstrated position, and the RMS
/// distance of all demonstrated positions from their centroid. Both are computed from the
/// differences to that first position, so a translation or a power-of-two scaling of the data
/// that is exact in floating point gives bit-identical normalised data (and so a bit-identical
/// model up to the exact transform). The RMS is taken after dividing by the largest distance,
/// so it neither overflows nor underflows; a (degenerate) zero spread gives 1.
pub(crate) fn data_frame(demos: &[Demonstration]) -> (Vector3<f64>, f64) {
    let origin = demos.first().and_then(|d| d.positions().first()).copied().unwrap_or_default();
    let count = demos.iter().map(|d| d.len()).sum::<usize>().max(1) as f64;
    let offsets = || demos.iter().flat_map(|d| d.positions()).map(|p| p - origin);
    let centre = offsets().fold(Vector3::zeros(), |acc, q| acc + q / count);
    let largest = offsets().fold(0.0_f64, |m, q| m.max((q - centre).amax()));
    if !(largest > 0.0 && largest.is_finite()) {
        return (origin, 1.0);
    }
    let ms = offsets().map(|q| ((q - centre) / largest).norm_squared()).sum::<f64>() / count;
    let scale = largest * ms.sqrt();
    (origin, if scale > 0.0 && scale.is_finite() { scale } else { 1.0 })
}

/// Turn a local policy trained on positions divided by `scale` into one for the original
/// units: every spatial length (training inputs, inducing inputs, spatial lengthscales, the
/// output scale of the displacements) is multiplied by `scale`. Variances in normalised units
/// (signal, noise), the weights and the variance matrix are unit-free and stay; the predicted
/// variance then scales by `scale^2` through the output scale, as it must.
fn denormalise(lp: &mut LocalPolicy, dim: usize, scale: f64) {
    let d = dim + 1;
    for row in lp.inputs.chunks_exact_mut(d) {
        row[..dim].iter_mut().for_each(|v| *v *= scale);
    }
    let gp = &mut lp.gp;
    for row in gp.inducing.chunks_exact_mut(d) {
        row[..dim].iter_mut().for_each(|v| *v *= scale);
    }
    gp.lengthscales[..dim].iter_mut().for_each(|l| *l *= scale);
    gp.output_scale *= scale;
    // m(x) = A x + c in normalised units is A x + scale c in the original ones.
    if let Some(mean) = &mut lp.mean {
        for row in mean.weights.chunks_exact_mut(d) {
            row[dim] *= scale;
        }
    }
}

/// The demonstrations' timing: the median interval between consecutive stamps over all of
/// them, each one's duration, and the top speed over intervals of at least one grid period
/// (the median duration over `phi_grid - 1` steps) so that noise between close samples does
/// not count as speed.
fn timing(demos: &[Demonstration], phi_grid: usize) -> Timing {
    let intervals: Vec<f64> =
        demos.iter().flat_map(|d| d.times().windows(2).map(|w| w[1] - w[0])).collect();
    let durations: Vec<f64> =
        demos.iter().map(|d| d.times().last().copied().unwrap_or(0.0) - d.times()[0]).collect();
    let window = median(&durations) / (phi_grid.max(2) - 1) as f64;
    let mut top_speed = 0.0f64;
    for d in demos {
        let (t, p) = (d.times(), d.positions());
        let mut j = 0;
        for i in 0..t.len() {
            while j < t.len() && t[j] - t[i] < window {
                j += 1;
            }
            if j == t.len() {
                break;
            }
            top_speed = top_speed.max((p[j] - p[i]).norm() / (t[j] - t[i]));
        }
    }
    Timing { sample_period: median(&intervals), durations, top_speed }
}

/// The policy set's grid orientations relative to each frame, frame by frame
/// ([`Auxiliary::orientations`]): `R_m^-1 q` with demonstration i's pose of frame m.
fn frame_orientations(
    frames: usize,
    policy_set: &[usize],
    grid: &[GridDemo],
    demos: &[Demonstration],
) -> Vec<[f64; 4]> {
    let mut out = Vec::new();
    for m in 0..frames {
        for &i in policy_set {
            let inverse = demos[i].frames()[m].rotation.inverse();
            for q in grid[i].orientations.iter().flatten() {
                let world = nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]);
                let local = inverse * nalgebra::UnitQuaternion::new_unchecked(world);
                out.push([local.i, local.j, local.k, local.w]);
            }
        }
    }
    out
}

/// Default frame names `frame1`, `frame2`, ... for `n` frames.
pub fn default_frame_names(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("frame{i}")).collect()
}

fn check_config(c: &TrainConfig) -> Result<(), TrainError> {
    let bad = |field, expected: &str, value: String| {
        Err(TrainError::Setting { field, expected: expected.into(), value })
    };
    if c.phi_grid < 10 {
        return bad("phi_grid", "at least 10", c.phi_grid.to_string());
    }
    if c.phi_grid > MAX_PHI_GRID {
        return bad("phi_grid", &format!("at most {MAX_PHI_GRID}"), c.phi_grid.to_string());
    }
    let g = &c.gains;
    for (name, v) in [
        ("gains.p_v", g.p_v),
        ("gains.p_phi", g.p_phi),
        ("gains.confidence", g.confidence),
        ("gains.pull", g.pull),
        ("speed_weighting", c.speed_weighting),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(name, "finite and >= 0", v.to_string());
        }
    }
    for (name, v) in
        [("gains.feedforward", g.feedforward), ("gains.relevance_floor", g.relevance_floor)]
    {
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return bad(name, "in 0..=1", v.to_string());
        }
    }
    if g.k_corr == 0 {
        return bad("gains.k_corr", "at least 1", "0".into());
    }
    if !(c.max_steps_factor.is_finite() && c.max_steps_factor >= 1.0) {
        return bad("max_steps_factor", ">= 1", c.max_steps_factor.to_string());
    }
    // The model file refuses a larger step cap, so training must not write one.
    let steps = c.max_steps_factor * c.phi_grid as f64;
    if steps.ceil() > crate::model::MAX_STEPS as f64 {
        return bad(
            "max_steps_factor",
            &format!(
                "at most {} for phi_grid {} (the step cap of a model is {})",
                crate::model::MAX_STEPS / c.phi_grid,
                c.phi_grid,
                crate::model::MAX_STEPS
            ),
            c.max_steps_factor.to_string(),
        );
    }
    match c.split {
        Split::CrossFit { folds } if folds < 2 => {
            bad("split.cross_fit.folds", ">= 2", folds.to_string())
        }
        Split::Disjoint { classifier_share }
            if !(classifier_share > 0.0 && classifier_share < 1.0) =>
        {
            bad("split.disjoint.classifier_share", "in (0, 1)", classifier_share.to_string())
        }
        _ => Ok(()),
    }
}

/// A training stage about to start, for progress displays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stage<'a> {
    /// Zero-based index of the stage.
    pub index: usize,
    /// Number of stages (alignment, one local policy per frame, classifier, and tuning in
    /// [`crate::tuning::train_tuned`]).
    pub total: usize,
    /// Its name, as in [`TrainReport::stages`].
    pub name: &'a str,
}

/// Train a TPGP model on `demos` whose frames are named `frame_names` (in pose order).
///
/// With [`TrainConfig::normalise`] units do not matter: training runs on copies of the
/// demonstrations moved so that the first demonstrated position is the origin and divided by
/// the RMS spread of the positions ([`TrainReport::data_scale`]), and the
/// learned lengths are multiplied back into the model. Demonstrations offset by a translation
/// or scaled by a factor (positions and frame origins alike) therefore give the same policy up
/// to that transform, except for rounding, and every threshold of training (alignment match
/// distance, dwell speed, noise floor, jitter) is relative to the data.
pub fn train(
    demos: &[Demonstration],
    frame_names: &[String],
    config: &TrainConfig,
) -> Result<(Model, TrainReport), TrainError> {
    train_with_progress(demos, frame_names, config, &mut |_| {})
}

/// [`train`], calling `progress` as each stage starts.
pub fn train_with_progress(
    demos: &[Demonstration],
    frame_names: &[String],
    config: &TrainConfig,
    progress: &mut dyn FnMut(Stage<'_>),
) -> Result<(Model, TrainReport), TrainError> {
    validate_set(demos, 2)?;
    check_config(config)?;
    let dim = demos[0].dim();
    let frames = demos[0].frames().len();
    if frame_names.len() != frames {
        return Err(TrainError::FrameNames { names: frame_names.to_vec(), frames });
    }
    let (centre, data_scale) =
        if config.normalise { data_frame(demos) } else { (Vector3::zeros(), 1.0) };
    let normalised: Vec<Demonstration>;
    let demos = if config.normalise {
        normalised = demos.iter().map(|d| d.normalised(&centre, data_scale)).collect();
        &normalised[..]
    } else {
        demos
    };
    let mut report = TrainReport { demos: demos.len(), data_scale, ..Default::default() };
    let total = frames + 2;
    progress(Stage { index: 0, total, name: "alignment" });
    let mut clock = Instant::now();
    let mut lap = |report: &mut TrainReport, name: String| {
        report.stages.push((name, clock.elapsed().as_secs_f64()));
        clock = Instant::now();
    };

    let alignment = align::align(demos, &config.align)?;
    report.unvisited_frames = alignment
        .knot_phi
        .iter()
        .zip(frame_names)
        .filter(|(k, _)| k.is_none())
        .map(|(_, n)| n.clone())
        .collect();
    let grid: Vec<GridDemo> =
        (0..demos.len()).map(|i| to_grid(&demos[i], &alignment, i, config.phi_grid)).collect();
    lap(&mut report, "alignment".into());

    // Which demonstrations train the local policies and which feed the classifier.
    let mut order: Vec<usize> = (0..demos.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(config.seed));
    let (policy_set, folds): (Vec<usize>, Vec<Vec<usize>>) = match config.split {
        Split::CrossFit { folds } => {
            let k = folds.min(demos.len());
            let f = (0..k).map(|j| order.iter().skip(j).step_by(k).copied().collect()).collect();
            ((0..demos.len()).collect(), f)
        }
        Split::Disjoint { classifier_share } => {
            let n_c = ((demos.len() as f64 * classifier_share).round() as usize)
                .clamp(1, demos.len() - 1);
            let held: Vec<usize> = order[..n_c].to_vec();
            let mut rest: Vec<usize> = order[n_c..].to_vec();
            rest.sort_unstable();
            (rest, vec![held])
        }
    };
    let pick = |set: &[usize]| -> (Vec<&GridDemo>, Vec<&Demonstration>) {
        (set.iter().map(|&i| &grid[i]).collect(), set.iter().map(|&i| &demos[i]).collect())
    };

    let (pg, pd) = pick(&policy_set);
    let mut local_policies = Vec::with_capacity(frames);
    for (m, name) in frame_names.iter().enumerate() {
        let stage = format!("local policy {name}");
        progress(Stage { index: 1 + m, total, name: &stage });
        let data = local_data(dim, &pg, &pd, m)
            .with_mean(dim, config.mean.as_ref())
            .map_err(|source| TrainError::Mean { frame: name.clone(), source })?;
        let gp = SparseGp::fit(&data.x, &data.y, dim + 1, dim, &frame_gp(config, m))
            .map_err(|source| TrainError::LocalPolicy { frame: name.clone(), source })?;
        report.bound_per_frame.push(gp.bound_per_point);
        local_policies.push(LocalPolicy { gp, inputs: data.x, mean: data.mean });
        lap(&mut report, stage);
    }
    report.samples = local_policies.first().map_or(0, |l| l.inputs.len() / (dim + 1));

    progress(Stage { index: frames + 1, total, name: "classifier" });
    let mut relevance = RelevanceData::default();
    for fold in &folds {
        let (fg, fd) = pick(fold);
        let gps: Vec<(SparseGp, Option<LinearMean>)> = match config.split {
            Split::CrossFit { .. } => {
                let rest: Vec<usize> =
                    policy_set.iter().copied().filter(|i| !fold.contains(i)).collect();
                let (rg, rd) = pick(&rest);
                // Too few demonstrations outside the fold to place inducing inputs and fit
                // hyperparameters on: refit the posterior only there.
                let refit = if rest.len() < MIN_FULL_REFIT_DEMOS {
                    FoldRefit::Posterior
                } else {
                    config.fold_refit
                };
                local_policies
                    .iter()
                    .enumerate()
                    .map(|(m, lp)| {
                        let frame = || frame_names[m].clone();
                        let data = local_data(dim, &rg, &rd, m)
                            .with_mean(dim, config.mean.as_ref())
                            .map_err(|source| TrainError::Mean { frame: frame(), source })?;
                        let gp = match refit {
                            FoldRefit::Posterior => lp.gp.refit(&data.x, &data.y),
                            FoldRefit::Full => {
                                lp.gp.refit_warm(&data.x, &data.y, &fold_gp(config, m, folds.len()))
                            }
                        }
                        .map_err(|source| TrainError::LocalPolicy { frame: frame(), source })?;
                        Ok((gp, data.mean))
                    })
                    .collect::<Result<_, TrainError>>()?
            }
            Split::Disjoint { .. } => {
                local_policies.iter().map(|lp| (lp.gp.clone(), lp.mean.clone())).collect()
            }
        };
        relevance_data(dim, &gps, &fg, &fd, config, &mut relevance);
    }
    let classifier = Classifier::fit(&relevance, frames, &config.classifier)?;
    lap(&mut report, "classifier".into());

    let policy_grid: Vec<&GridDemo> = policy_set.iter().map(|&i| &grid[i]).collect();
    let auxiliary = Auxiliary {
        gripper: demos[0].gripper().map(|_| {
            policy_grid.iter().flat_map(|g| g.gripper.clone().unwrap_or_default()).collect()
        }),
        orientations: demos[0]
            .orientations()
            .map(|_| frame_orientations(frames, &policy_set, &grid, demos)),
    };
    if config.normalise {
        for lp in &mut local_policies {
            denormalise(lp, dim, data_scale);
        }
    }
    let gains = config.gains;
    // From the local policies' inputs in the original units (after `denormalise`).
    let attractor = match &config.attractor {
        Some(a) => {
            let inputs: Vec<&[f64]> =
                local_policies.iter().map(|lp| lp.inputs.as_slice()).collect();
            Some(Attractor::fit(&inputs, dim, a)?)
        }
        None => None,
    };
    let model = Model {
        dim,
        frame_names: frame_names.to_vec(),
        local_policies,
        classifier,
        gains,
        phi_grid: config.phi_grid,
        // Speeds in the original units, as every other length of the model.
        timing: Timing {
            top_speed: timing(demos, config.phi_grid).top_speed * data_scale,
            ..timing(demos, config.phi_grid)
        },
        max_steps: (config.max_steps_factor * config.phi_grid as f64).ceil() as usize,
        auxiliary,
        attractor,
        // Set by whoever knows the sources (the CLI, the Python binding).
        provenance: None,
    };
    Ok((model, report))
}
