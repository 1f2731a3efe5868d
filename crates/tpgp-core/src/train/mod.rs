//! The training pipeline (paper Fig. 2): align -> local policies -> relevance classifier.
//!
//! Deterministic for a given [`TrainConfig::seed`].

use std::time::Instant;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

mod grid;
mod incremental;
mod normalise;
mod relevance;

use crate::align::{self, AlignConfig, AlignError};
use crate::attractor::{Attractor, AttractorConfig, AttractorError};
use crate::classifier::{
    Classifier, ClassifierConfig, ClassifierError, RelevanceData, VarianceChange,
};
use crate::demo::{DemoError, Demonstration, validate_set};
use crate::gp::{GpError, SparseGp, SparseGpConfig};
use crate::mean::{MeanConfig, MeanError};
use crate::model::{Auxiliary, LocalPolicy, Model, StepGains, Timing};
use crate::parallel;
use grid::{GridDemo, frame_orientations, local_data, timing, to_grid};
pub use incremental::{WARM_MAX_ITER, WarmStart, add_demonstrations, train_warm};
pub(crate) use normalise::data_frame;
use normalise::denormalise;
use relevance::relevance_data;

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
    /// Everything ([`SparseGp::refit_warm`]): inducing inputs chosen afresh by k-means++ on
    /// the other folds and the bound optimised there over the hyperparameters, from the full
    /// fit's, with `gp.max_iter / folds` iterations so that all folds together cost less than
    /// one more fit.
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
    /// are fixed), no attractor, the paper's classifier (no uncertainty cost, g read along
    /// the demonstration, no per-frame constant, no offset for a frame without a goal) and its
    /// warp through one knot per frame (no departure knots).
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
                bias_var: 0.0,
                unvisited_offset: 0.0,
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
    /// A model to continue from that does not fit the demonstrations.
    #[error("the model to continue from has {what} {model}, but the demonstrations have {demos}")]
    WarmMismatch {
        /// Which property.
        what: &'static str,
        /// The model's.
        model: usize,
        /// The demonstrations'.
        demos: usize,
    },
    /// A model to add demonstrations to that does not keep its own.
    #[error(
        "the model keeps no training demonstrations (written by an older tpgp or with them \
         removed), so demonstrations cannot be added to it; train on all of them instead"
    )]
    NoKeptDemonstrations,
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
    /// Wall time per stage, in order: ("alignment", s), ("local policy `frame`", s) per frame
    /// (each fit's own time; the fits run side by side on several cores), ("classifier", s).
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

/// The GP settings of frame `m`'s local policy: its own seed.
fn frame_gp(config: &TrainConfig, m: usize) -> SparseGpConfig {
    SparseGpConfig {
        seed: config.gp.seed ^ config.seed.wrapping_add(m as u64),
        ..config.gp.clone()
    }
}

/// The GP settings of frame `m`'s refit without one of `folds` folds: a share of the
/// iterations, since it starts from the full fit's hyperparameters, and the inducing inputs
/// kept where k-means++ puts them on the other folds (docs/defaults.md: moving them in so few
/// iterations made the held-out costs, and the classifier, worse).
fn fold_gp(config: &TrainConfig, m: usize, folds: usize) -> SparseGpConfig {
    let cfg = frame_gp(config, m);
    SparseGpConfig { max_iter: cfg.max_iter.div_ceil(folds.max(1)), learn_inducing: false, ..cfg }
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
    if !(c.speed_weighting.is_finite() && c.speed_weighting >= 0.0) {
        return bad("speed_weighting", "finite and >= 0", c.speed_weighting.to_string());
    }
    // The gains go into the model file as they are: the ranges are the file's (validate.rs),
    // so that training never writes a model the loader refuses.
    let g = &c.gains;
    let (gain, cap) = (crate::model::MAX_GAIN, crate::model::MAX_CONFIDENCE_CAP);
    for (name, v, range, expected) in [
        ("gains.p_v", g.p_v, 0.0..=gain, "in 0..=1000"),
        ("gains.variance_floor", g.variance_floor, 0.0..=1.0, "in 0..=1"),
        ("gains.variance_fade", g.variance_fade, 0.0..=1.0, "in 0..=1"),
        ("gains.p_phi", g.p_phi, 0.0..=gain, "in 0..=1000"),
        ("gains.confidence", g.confidence, 0.0..=gain, "in 0..=1000"),
        ("gains.confidence_cap", g.confidence_cap, 0.0..=cap, "in 0..=1e12"),
        ("gains.min_progress", g.min_progress, 0.0..=1.0, "in 0..=1"),
        ("gains.gate", g.gate, 0.0..=gain, "in 0..=1000"),
        ("gains.pull", g.pull, 0.0..=1.0, "in 0..=1"),
        ("gains.feedforward", g.feedforward, 0.0..=1.0, "in 0..=1"),
        ("gains.relevance_floor", g.relevance_floor, 0.0..=1.0, "in 0..=1"),
        ("gains.speed_margin", g.speed_margin, 1e-3..=gain, "in 0.001..=1000"),
    ] {
        if !(v.is_finite() && range.contains(&v)) {
            return bad(name, expected, v.to_string());
        }
    }
    if g.k_corr == 0 {
        return bad("gains.k_corr", "at least 1", "0".into());
    }
    // The classifier is the last stage: a bad setting must not cost the ones before it.
    c.classifier.check()?;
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
    /// Number of stages (alignment, the local policies, the classifier, and tuning in
    /// [`crate::tuning::train_tuned`]).
    pub total: usize,
    /// Its name ([`TrainReport::stages`] times each local policy on its own).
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
    train_from(demos, frame_names, config, None, progress)
}

/// [`train_with_progress`], with every local GP started from `warm`'s when given
/// ([`WarmStart`]).
fn train_from(
    demos: &[Demonstration],
    frame_names: &[String],
    config: &TrainConfig,
    warm: Option<&WarmStart<'_>>,
    progress: &mut dyn FnMut(Stage<'_>),
) -> Result<(Model, TrainReport), TrainError> {
    validate_set(demos, 2)?;
    check_config(config)?;
    let dim = demos[0].dim();
    let frames = demos[0].frames().len();
    if frame_names.len() != frames {
        return Err(TrainError::FrameNames { names: frame_names.to_vec(), frames });
    }
    if let Some(w) = warm {
        w.check(dim, frames)?;
    }
    // A warm start re-optimises briefly: its budget replaces the cold fit's.
    let warm_config;
    let config = match warm {
        Some(w) => {
            warm_config = w.config(config);
            &warm_config
        }
        None => config,
    };
    // The model keeps the demonstrations as given (before any normalisation).
    let given = demos;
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
    let total = 3;
    progress(Stage { index: 0, total, name: "alignment" });
    let clock = Instant::now();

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
    report.stages.push(("alignment".into(), clock.elapsed().as_secs_f64()));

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
    // The frames' local policies are independent fits: one per core.
    progress(Stage { index: 1, total, name: "local policies" });
    let indexed: Vec<(usize, &String)> = frame_names.iter().enumerate().collect();
    let fitted = parallel::map(&indexed, |&(m, name)| -> Result<(LocalPolicy, f64), TrainError> {
        let clock = Instant::now();
        let data = local_data(dim, &pg, &pd, m)
            .with_mean(dim, config.mean.as_ref())
            .map_err(|source| TrainError::Mean { frame: name.clone(), source })?;
        let gp_config = frame_gp(config, m);
        let gp = match warm {
            Some(w) => w.fit(m, &data.x, &data.y, &gp_config, data_scale),
            None => SparseGp::fit(&data.x, &data.y, dim + 1, dim, &gp_config),
        }
        .map_err(|source| TrainError::LocalPolicy { frame: name.clone(), source })?;
        let seconds = clock.elapsed().as_secs_f64();
        Ok((LocalPolicy { gp, inputs: data.x, mean: data.mean }, seconds))
    });
    let mut local_policies = Vec::with_capacity(frames);
    for (result, name) in fitted.into_iter().zip(frame_names) {
        let (lp, seconds): (LocalPolicy, f64) = result?;
        report.bound_per_frame.push(lp.gp.bound_per_point);
        // Each frame's own fit time (the fits overlap in time).
        report.stages.push((format!("local policy {name}"), seconds));
        local_policies.push(lp);
    }
    report.samples = local_policies.first().map_or(0, |l| l.inputs.len() / (dim + 1));

    progress(Stage { index: 2, total, name: "classifier" });
    let clock = Instant::now();
    // Each fold's local GPs, refitted without it (cross-fitting) or the policies' own
    // (disjoint split): every (fold, frame) pair is an independent fit.
    let pairs: Vec<(usize, usize)> =
        (0..folds.len()).flat_map(|f| (0..frames).map(move |m| (f, m))).collect();
    let refits = parallel::map(&pairs, |&(f, m)| -> Result<_, TrainError> {
        let lp = &local_policies[m];
        let Split::CrossFit { .. } = config.split else {
            return Ok((lp.gp.clone(), lp.mean.clone()));
        };
        let rest: Vec<usize> =
            policy_set.iter().copied().filter(|i| !folds[f].contains(i)).collect();
        let (rg, rd) = pick(&rest);
        // Too few demonstrations outside the fold to place inducing inputs and fit
        // hyperparameters on: refit the posterior only there.
        let refit = if rest.len() < MIN_FULL_REFIT_DEMOS {
            FoldRefit::Posterior
        } else {
            config.fold_refit
        };
        let frame = || frame_names[m].clone();
        let data = local_data(dim, &rg, &rd, m)
            .with_mean(dim, config.mean.as_ref())
            .map_err(|source| TrainError::Mean { frame: frame(), source })?;
        let gp = match refit {
            FoldRefit::Posterior => lp.gp.refit(&data.x, &data.y),
            FoldRefit::Full => {
                let cfg = fold_gp(config, m, folds.len());
                let cfg = match warm {
                    Some(w) => w.fold_config(cfg),
                    None => cfg,
                };
                lp.gp.refit_warm(&data.x, &data.y, &cfg)
            }
        }
        .map_err(|source| TrainError::LocalPolicy { frame: frame(), source })?;
        Ok((gp, data.mean))
    });
    let mut refits = refits.into_iter();
    let mut relevance = RelevanceData::default();
    for fold in &folds {
        let gps = refits.by_ref().take(frames).collect::<Result<Vec<_>, _>>()?;
        let (fg, fd) = pick(fold);
        relevance_data(dim, &gps, &fg, &fd, config, &mut relevance);
    }
    // A frame the alignment finds no goal in starts below the others (ClassifierConfig docs).
    if alignment.knot_phi.iter().any(Option::is_none) {
        let below = -config.classifier.unvisited_offset;
        relevance.prior_offset =
            alignment.knot_phi.iter().map(|k| if k.is_none() { below } else { 0.0 }).collect();
    }
    let classifier = Classifier::fit(&relevance, frames, &config.classifier)?;
    report.stages.push(("classifier".into(), clock.elapsed().as_secs_f64()));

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
        demonstrations: Some(given.to_vec()),
    };
    Ok((model, report))
}
