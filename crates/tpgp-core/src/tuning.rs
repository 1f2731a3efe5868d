//! Training with its configuration chosen by leave-demonstrations-out validation on the
//! training demonstrations: [`train_tuned`] wraps [`crate::train`], which knows nothing of it.
//!
//! The candidates are structural variants of the configuration ([`Variant`]: the split, the
//! additions to the paper on or off), each with a grid of rollout gains. The demonstrations
//! are split into K folds. For each variant and fold a model is trained on the other folds and,
//! for every candidate `(p_v, p_phi, k_corr)` of the grid, rolled out from each held-out
//! demonstration's start with that demonstration's frames. The gains change only the rollout,
//! not the fit, so one model per variant and fold serves the whole grid. Each rollout is scored
//! against its demonstration without knowing the task's goals: the key points are where the
//! demonstration is at its alignment points (where it visits each frame, from the alignment of
//! the full set) and where it ends. The loss of a rollout is
//!
//! `1{key points not reached in order} + frechet_weight * (Frechet + final error) / scale`
//!
//! with the tolerance and `scale` relative to the RMS spread of the demonstrated positions. The
//! configured variant with its own gains stays unless a candidate's mean loss is lower by more
//! than [`TuneConfig::margin_se`] standard errors of the paired per-demonstration difference;
//! among those that are, the lowest mean loss wins. (Plain lowest mean loss picked, on
//! data/two_frame, a variant 0.4 % better in validation that reached 16 of 20 held-out
//! configurations where the configured one reaches 20; docs/defaults.md.) The winner is then
//! trained on every
//! demonstration. Nothing here looks at test configurations.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::align::{self, AlignConfig, Alignment};
use crate::classifier::ClassifierConfig;
use crate::demo::Demonstration;
use crate::metrics::{final_error, frechet, ordered_success};
use crate::model::{Model, StepGains};
use crate::parallel;
use crate::rollout::{RolloutOptions, rollout};
use crate::train::{
    Split, Stage, TrainConfig, TrainError, TrainReport, data_frame, train, train_with_progress,
};

/// Training settings plus the validation search of the gains: what `tpgp train --config`
/// reads. In JSON the search is the key `tune` beside [`TrainConfig`]'s own keys (one flat
/// object, as before the search moved out of training).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TunedConfig {
    /// Everything training itself uses.
    pub train: TrainConfig,
    /// Choose the rollout gains by K-fold leave-demonstrations-out validation on the
    /// training demonstrations; `None` keeps [`TrainConfig::gains`].
    pub tune: Option<TuneConfig>,
}

impl Serialize for TunedConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        // Flattening serialises fine (it is only reading that cannot refuse unknown keys
        // through a flattened struct, hence the hand-written `Deserialize` below).
        #[derive(Serialize)]
        struct Flat<'a> {
            #[serde(flatten)]
            train: &'a TrainConfig,
            tune: &'a Option<TuneConfig>,
        }
        Flat { train: &self.train, tune: &self.tune }.serialize(s)
    }
}

impl<'de> Deserialize<'de> for TunedConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut value = serde_json::Value::deserialize(d)?;
        let tune = match value.as_object_mut().and_then(|m| m.remove("tune")) {
            None | Some(serde_json::Value::Null) => None,
            Some(t) => Some(TuneConfig::deserialize(t).map_err(D::Error::custom)?),
        };
        let train = TrainConfig::deserialize(value).map_err(D::Error::custom)?;
        Ok(Self { train, tune })
    }
}

impl From<TrainConfig> for TunedConfig {
    fn from(train: TrainConfig) -> Self {
        Self { train, tune: None }
    }
}

/// Errors of [`train_tuned`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TuneError {
    /// Training failed (the final model or a fold's).
    #[error(transparent)]
    Train(#[from] TrainError),
    /// A setting of the search is out of range.
    #[error("tune: {field} must be {expected}, got {value}")]
    Setting {
        /// The key in [`TuneConfig`].
        field: &'static str,
        /// What it must be.
        expected: &'static str,
        /// The value given.
        value: String,
    },
    /// Validation needs demonstrations to hold out and at least two to train each fold on.
    #[error("tune: validation needs at least 3 demonstrations, got {got}")]
    TooFewDemonstrations {
        /// Demonstrations given.
        got: usize,
    },
    /// No variant could be trained on every fold.
    #[error("tune: no variant could be trained on every validation fold (the first: {first})")]
    NoVariant {
        /// Why the first variant could not.
        first: String,
    },
}

/// A structural variant of the configured training: one candidate of the validation search
/// besides the gains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// The configuration as given.
    #[default]
    AsConfigured,
    /// The paper's disjoint split (half the demonstrations for the classifier) instead of the
    /// configured one.
    Disjoint,
    /// Without the additions to the paper ([`without_additions`]).
    NoAdditions,
    /// Both: with the default configuration, the paper's method ([`TrainConfig::paper`]).
    DisjointNoAdditions,
}

impl Variant {
    /// Every variant, the configured one first.
    pub const ALL: [Variant; 4] = [
        Variant::AsConfigured,
        Variant::Disjoint,
        Variant::NoAdditions,
        Variant::DisjointNoAdditions,
    ];

    /// The training configuration of this variant of `config`.
    pub fn apply(self, config: &TrainConfig) -> TrainConfig {
        let disjoint =
            |c: TrainConfig| TrainConfig { split: Split::Disjoint { classifier_share: 0.5 }, ..c };
        match self {
            Variant::AsConfigured => config.clone(),
            Variant::Disjoint => disjoint(config.clone()),
            Variant::NoAdditions => without_additions(config),
            Variant::DisjointNoAdditions => disjoint(without_additions(config)),
        }
    }

    /// A short name for tables.
    pub fn label(self) -> &'static str {
        match self {
            Variant::AsConfigured => "as configured",
            Variant::Disjoint => "disjoint split",
            Variant::NoAdditions => "no additions",
            Variant::DisjointNoAdditions => "disjoint, no additions",
        }
    }
}

/// `config` without what this implementation adds to the paper's method (as
/// [`TrainConfig::paper`] leaves it out): departure knots, the attractor, the mean function,
/// speed weighting, the classifier's uncertainty cost, per-frame constant, offset for a frame
/// without a goal and variance change read along the rollout, and the step's additions to the
/// paper's gains. The split is kept.
pub fn without_additions(config: &TrainConfig) -> TrainConfig {
    let paper = TrainConfig::paper();
    TrainConfig {
        align: AlignConfig { departure: paper.align.departure, ..config.align.clone() },
        mean: paper.mean,
        speed_weighting: paper.speed_weighting,
        attractor: paper.attractor,
        gains: StepGains {
            p_v: config.gains.p_v,
            p_phi: config.gains.p_phi,
            k_corr: config.gains.k_corr,
            ..paper.gains
        },
        classifier: ClassifierConfig {
            lambda_v: paper.classifier.lambda_v,
            bias_var: paper.classifier.bias_var,
            unvisited_offset: paper.classifier.unvisited_offset,
            variance_change: paper.classifier.variance_change,
            ..config.classifier.clone()
        },
        ..config.clone()
    }
}

/// Settings of the validation search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuneConfig {
    /// Number of folds K (clamped to the number of demonstrations); at least 2.
    pub folds: usize,
    /// Structural variants to compare (each trained K times); the first wins ties.
    pub variants: Vec<Variant>,
    /// Candidate variance-minimisation gains p_v.
    pub p_v: Vec<f64>,
    /// Candidate progress-correction gains p_phi.
    pub p_phi: Vec<f64>,
    /// Candidate neighbour counts k for phi_corr.
    pub k_corr: Vec<usize>,
    /// A key point counts as reached within this share of the data scale (the RMS distance of
    /// the demonstrated positions from their centroid). 0.075 is the planar tasks' goal
    /// tolerance (0.5) over their data scale (about 6.5).
    pub tolerance_share: f64,
    /// Weight of the shape terms (Frechet distance and final error, in data scales) against a
    /// missed key point.
    pub frechet_weight: f64,
    /// A candidate replaces the configured variant with its own gains only if its mean loss is
    /// lower by more than this many standard errors of the paired per-demonstration difference.
    pub margin_se: f64,
}

impl Default for TuneConfig {
    /// The gains search alone, on the configuration as given.
    fn default() -> Self {
        Self {
            folds: 5,
            variants: vec![Variant::AsConfigured],
            p_v: vec![0.0, 1.0, 2.0, 4.0],
            p_phi: vec![5.0, 10.0, 20.0],
            k_corr: vec![5, 10, 20],
            tolerance_share: 0.075,
            frechet_weight: 0.5,
            margin_se: 2.0,
        }
    }
}

impl TuneConfig {
    /// What `tpgp train` does without `--config`: every [`Variant`] with a grid of 27 gains, in
    /// 3 folds, so that the search trains 12 models on two thirds of the demonstrations each.
    /// (p_v = 4, on the default grid, was never the best of a variant on the shipped sets.)
    pub fn selection() -> Self {
        Self {
            folds: 3,
            variants: Variant::ALL.to_vec(),
            p_v: vec![0.0, 1.0, 2.0],
            ..Self::default()
        }
    }
}

/// One variant's line of the validation table.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VariantScore {
    /// The variant.
    pub variant: Variant,
    /// Mean validation loss with the variant's own gains.
    pub own_loss: f64,
    /// Share of held-out demonstrations reached in order with them.
    pub own_success: f64,
    /// The variant's best gains on the grid.
    pub best_gains: StepGains,
    /// Mean validation loss with them.
    pub best_loss: f64,
    /// Share of held-out demonstrations reached in order with them.
    pub best_success: f64,
    /// Mean per-demonstration loss of the best gains minus that of the reference (the first
    /// variant with its own gains).
    pub best_difference: f64,
    /// Standard error of that paired difference.
    pub best_difference_se: f64,
    /// Why the variant could not be trained on some fold (its scores are then void and it is
    /// not chosen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failed: Option<String>,
}

/// What the validation search found (recorded in the model's provenance).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuneReport {
    /// The chosen variant (the model is trained with [`Variant::apply`] of the configuration).
    pub variant: Variant,
    /// The chosen gains (stored in the model).
    pub gains: StepGains,
    /// Mean validation loss of the configured variant and gains.
    pub configured_loss: f64,
    /// Mean validation loss of the chosen ones.
    pub chosen_loss: f64,
    /// Share of held-out demonstrations reached in order with the configured variant and gains.
    pub configured_success: f64,
    /// The same with the chosen ones.
    pub chosen_success: f64,
    /// Gains candidates per variant.
    pub candidates: usize,
    /// Folds used.
    pub folds: usize,
    /// Held-out demonstrations (each held out once per variant).
    pub demos: usize,
    /// One line per variant, in the order searched.
    pub table: Vec<VariantScore>,
    /// Wall time of the search, seconds.
    pub seconds: f64,
}

impl TuneReport {
    /// The configuration the chosen model is trained with: the chosen variant of `configured`
    /// with the chosen gains. Given as `--config`, it trains the same model without a search.
    pub fn config(&self, configured: &TrainConfig) -> TrainConfig {
        let variant = self.variant.apply(configured);
        TrainConfig { gains: self.gains, ..variant }
    }
}

fn check(t: &TuneConfig) -> Result<(), TuneError> {
    let bad = |field, expected, value: String| Err(TuneError::Setting { field, expected, value });
    if t.folds < 2 {
        return bad("folds", ">= 2", t.folds.to_string());
    }
    for (field, empty) in [
        ("variants", t.variants.is_empty()),
        ("p_v", t.p_v.is_empty()),
        ("p_phi", t.p_phi.is_empty()),
        ("k_corr", t.k_corr.is_empty()),
    ] {
        if empty {
            return bad(field, "a non-empty list", "[]".into());
        }
    }
    for (field, grid) in [("p_v", &t.p_v), ("p_phi", &t.p_phi)] {
        if let Some(v) = grid.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return bad(field, "finite and >= 0", v.to_string());
        }
    }
    if t.k_corr.contains(&0) {
        return bad("k_corr", "at least 1", "0".into());
    }
    for (field, v) in [("tolerance_share", t.tolerance_share), ("frechet_weight", t.frechet_weight)]
    {
        if !(v.is_finite() && v > 0.0) {
            return bad(field, "finite and > 0", v.to_string());
        }
    }
    if !(t.margin_se.is_finite() && t.margin_se >= 0.0) {
        return bad("margin_se", "finite and >= 0", t.margin_se.to_string());
    }
    Ok(())
}

/// Store the searched gains of `gains` (p_v, p_phi, k_corr; the rest is the configuration's,
/// as in the model already) in `model`.
fn set_gains(model: &mut Model, gains: &StepGains) {
    let g = &mut model.gains;
    (g.p_v, g.p_phi, g.k_corr) = (gains.p_v, gains.p_phi, gains.k_corr);
}

/// [`crate::train::train_with_progress`], preceded, when `config.tune` is set, by the
/// validation search of the variant and the rollout gains; the model is trained with the
/// chosen variant and stores the chosen gains, and the search's report comes third. The search
/// is one stage per variant and fold for `progress` and one ("validation") in
/// [`TrainReport::stages`], before training's own.
pub fn train_tuned(
    demos: &[Demonstration],
    frame_names: &[String],
    config: &TunedConfig,
    progress: &mut dyn FnMut(Stage<'_>),
) -> Result<(Model, TrainReport, Option<TuneReport>), TuneError> {
    let Some(t) = &config.tune else {
        let (model, report) = train_with_progress(demos, frame_names, &config.train, progress)?;
        return Ok((model, report, None));
    };
    check(t)?;
    // Every fold model needs at least two demonstrations to train on.
    if demos.len() < 3 {
        return Err(TuneError::TooFewDemonstrations { got: demos.len() });
    }
    let clock = Instant::now();
    // The search runs in the units training works in (normalised ones with `normalise`), on
    // the alignment training computes (alignment is deterministic, so this is the same one).
    let normalised: Vec<Demonstration>;
    let units = if config.train.normalise {
        let (centre, scale) = data_frame(demos);
        normalised = demos.iter().map(|d| d.normalised(&centre, scale)).collect();
        &normalised[..]
    } else {
        demos
    };
    let alignment = align::align(units, &config.train.align).map_err(TrainError::from)?;
    let (_, scale) = data_frame(units);
    // Training's own stages follow the search's; their count is known once it has run.
    let search_stages = t.variants.len() * t.folds.min(demos.len());
    let found = search(units, frame_names, &config.train, t, &alignment, scale, &mut |i| {
        progress(Stage { index: i, total: search_stages + 1, name: "validation" })
    })?;
    let searched = clock.elapsed().as_secs_f64();
    let chosen = found.config(&config.train);
    let (model, mut report) = train_with_progress(demos, frame_names, &chosen, &mut |s| {
        progress(Stage { index: search_stages + s.index, total: search_stages + s.total, ..s })
    })?;
    report.stages.insert(0, ("validation".into(), searched));
    Ok((model, report, Some(found)))
}

/// The key points of demonstration `index`: its positions at its alignment points, in the
/// order of the frames' common phi, then its last position.
fn key_points(demo: &Demonstration, alignment: &Alignment, index: usize) -> Vec<Vector3<f64>> {
    let times = demo.times();
    let (t0, t1) = (times.first().copied().unwrap_or(0.0), times.last().copied().unwrap_or(0.0));
    let n = alignment.samples.max(2);
    let mut visits: Vec<(f64, usize)> = alignment
        .points
        .get(index)
        .map(|p| {
            p.iter()
                .zip(&alignment.knot_phi)
                .filter_map(|(point, knot)| Some(((*knot)?, (*point)?)))
                .collect()
        })
        .unwrap_or_default();
    visits.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut keys: Vec<Vector3<f64>> = visits
        .iter()
        .map(|&(_, idx)| {
            let t = t0 + (t1 - t0) * idx as f64 / (n - 1) as f64;
            align::interpolate(times, demo.positions(), t)
        })
        .collect();
    keys.extend(demo.positions().last().copied());
    keys
}

/// Loss and success of one reproduction `path` of `demo`.
fn loss(
    path: &[Vector3<f64>],
    demo: &Demonstration,
    keys: &[Vector3<f64>],
    scale: f64,
    t: &TuneConfig,
) -> (f64, bool) {
    let success = ordered_success(path, keys, t.tolerance_share * scale);
    let end = demo.positions().last().map_or(f64::INFINITY, |g| final_error(path, g));
    // A diverging rollout is a failure; cap its shape terms so one of them does not outweigh
    // every other held-out demonstration.
    let shape = ((frechet(path, demo.positions()) + end) / scale).min(4.0);
    (f64::from(u8::from(!success)) + t.frechet_weight * shape, success)
}

/// The candidate gains of `t` for a variant whose own gains are `own`, those first (they win
/// ties).
fn candidates(own: &StepGains, t: &TuneConfig) -> Vec<StepGains> {
    let mut out = vec![*own];
    for &p_v in &t.p_v {
        for &p_phi in &t.p_phi {
            for &k_corr in &t.k_corr {
                let g = StepGains { p_v, p_phi, k_corr, ..*own };
                if g != *own {
                    out.push(g);
                }
            }
        }
    }
    out
}

/// Per gains candidate, `(demonstration, loss, reached)` for each held-out demonstration of one
/// (variant, fold) model.
type FoldScores = Vec<Vec<(usize, f64, bool)>>;

/// Per gains candidate, every demonstration's loss and whether it reached its key points.
type VariantScores = (Vec<Vec<f64>>, Vec<Vec<bool>>);

/// Mean of `a - b` and its standard error, over paired entries.
fn paired_difference(a: &[f64], b: &[f64]) -> (f64, f64) {
    let n = a.len().min(b.len());
    if n == 0 {
        return (0.0, 0.0);
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let mean = d.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, 0.0);
    }
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, (var / n as f64).sqrt())
}

fn search(
    demos: &[Demonstration],
    frame_names: &[String],
    config: &TrainConfig,
    t: &TuneConfig,
    alignment: &Alignment,
    scale: f64,
    done: &mut dyn FnMut(usize),
) -> Result<TuneReport, TuneError> {
    let clock = Instant::now();
    let k = t.folds.min(demos.len());
    let mut order: Vec<usize> = (0..demos.len()).collect();
    // A different stream from the cross-fitting folds of training.
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(config.seed ^ 0x7475_6e65));
    let scale = if scale.is_finite() && scale > 0.0 { scale } else { 1.0 };
    let keys: Vec<Vec<Vector3<f64>>> =
        demos.iter().enumerate().map(|(i, d)| key_points(d, alignment, i)).collect();
    let variants: Vec<(Variant, TrainConfig, Vec<StepGains>)> = t
        .variants
        .iter()
        .map(|&v| {
            let c = TrainConfig { normalise: false, ..v.apply(config) };
            let grid = candidates(&c.gains, t);
            (v, c, grid)
        })
        .collect();
    let jobs: Vec<(usize, usize)> =
        (0..variants.len()).flat_map(|v| (0..k).map(move |j| (v, j))).collect();
    let fold = |&(v, j): &(usize, usize)| -> Result<FoldScores, TuneError> {
        let (_, inner, grid) = &variants[v];
        let held: Vec<usize> = order.iter().skip(j).step_by(k).copied().collect();
        let rest: Vec<Demonstration> =
            order.iter().filter(|i| !held.contains(i)).map(|&i| demos[i].clone()).collect();
        let (mut model, _) = train(&rest, frame_names, inner)?;
        let mut scores = vec![Vec::with_capacity(held.len()); grid.len()];
        for (gains, score) in grid.iter().zip(&mut scores) {
            set_gains(&mut model, gains);
            for &i in &held {
                let d = &demos[i];
                let path = d
                    .positions()
                    .first()
                    .and_then(|s| rollout(&model, s, d.frames(), &RolloutOptions::default()).ok())
                    .map(|r| r.positions)
                    .unwrap_or_default();
                let (l, ok) = loss(&path, d, &keys[i], scale, t);
                score.push((i, l, ok));
            }
        }
        Ok(scores)
    };
    // Every job on the workers at once (their costs differ: batches would leave cores idle);
    // this thread only reports how many are done, a few times a second.
    let finished = AtomicUsize::new(0);
    let results = std::thread::scope(|scope| {
        let work = scope.spawn(|| {
            parallel::map(&jobs, |job| {
                let r = fold(job);
                finished.fetch_add(1, Ordering::Relaxed);
                r
            })
        });
        let mut heard = 0;
        while !work.is_finished() {
            let now = finished.load(Ordering::Relaxed);
            if now != heard {
                heard = now;
                done(now);
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        work.join().unwrap_or_else(|e| std::panic::resume_unwind(e))
    });
    done(jobs.len());
    // Per variant: each candidate's loss and success on every demonstration, or why a fold
    // failed.
    let n = demos.len();
    let mut scored: Vec<Result<VariantScores, String>> = Vec::new();
    let mut results = results.into_iter();
    for (_, _, grid) in &variants {
        let mut losses = vec![vec![0.0; n]; grid.len()];
        let mut reached = vec![vec![false; n]; grid.len()];
        let mut failed = None;
        for fold in results.by_ref().take(k) {
            match fold {
                Ok(fold) => {
                    for (c, per_demo) in fold.into_iter().enumerate() {
                        for (i, l, ok) in per_demo {
                            (losses[c][i], reached[c][i]) = (l, ok);
                        }
                    }
                }
                Err(e) => failed = failed.or(Some(e.to_string())),
            }
        }
        scored.push(failed.map_or(Ok((losses, reached)), Err));
    }
    // The reference is the first variant that trained on every fold, with its own gains; a
    // candidate replaces it only when better by more than `margin_se` standard errors of the
    // paired difference, so that a tie within the noise of a few held-out demonstrations keeps
    // the configuration as given.
    let Some(reference) = scored.iter().position(Result::is_ok) else {
        let first = scored.into_iter().find_map(Result::err).unwrap_or_default();
        return Err(TuneError::NoVariant { first });
    };
    let reference_losses = match &scored[reference] {
        Ok((losses, _)) => losses[0].clone(),
        Err(_) => Vec::new(),
    };
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len().max(1) as f64;
    let share = |x: &[bool]| x.iter().filter(|&&b| b).count() as f64 / x.len().max(1) as f64;
    let mut chosen = (reference, 0, mean(&reference_losses));
    let mut table = Vec::with_capacity(variants.len());
    for (v, ((variant, _, grid), result)) in variants.iter().zip(&scored).enumerate() {
        let (losses, reached) = match result {
            Ok(r) => r,
            Err(why) => {
                table.push(VariantScore {
                    variant: *variant,
                    best_gains: grid[0],
                    failed: Some(why.clone()),
                    ..VariantScore::default()
                });
                continue;
            }
        };
        let mut b = 0;
        for c in 0..grid.len() {
            let (l, (diff, se)) =
                (mean(&losses[c]), paired_difference(&losses[c], &reference_losses));
            if l < mean(&losses[b]) {
                b = c;
            }
            if diff < -t.margin_se * se && l < chosen.2 {
                chosen = (v, c, l);
            }
        }
        let (diff, se) = paired_difference(&losses[b], &reference_losses);
        table.push(VariantScore {
            variant: *variant,
            own_loss: mean(&losses[0]),
            own_success: share(&reached[0]),
            best_gains: grid[b],
            best_loss: mean(&losses[b]),
            best_success: share(&reached[b]),
            best_difference: diff,
            best_difference_se: se,
            failed: None,
        });
    }
    let (v, c, chosen_loss) = chosen;
    let chosen_success = match &scored[v] {
        Ok((_, reached)) => share(&reached[c]),
        Err(_) => 0.0,
    };
    let configured = &table[reference];
    Ok(TuneReport {
        variant: variants[v].0,
        gains: variants[v].2[c],
        configured_loss: configured.own_loss,
        chosen_loss,
        configured_success: configured.own_success,
        chosen_success,
        candidates: variants[0].2.len(),
        folds: k,
        demos: demos.len(),
        table,
        seconds: clock.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_put_the_configured_gains_first_once() {
        let t = TuneConfig::default();
        let configured = StepGains::default();
        let c = candidates(&configured, &t);
        assert_eq!(c[0], configured);
        assert_eq!(c.iter().filter(|g| **g == configured).count(), 1);
        // The default gains lie on the default grid, so the grid is not enlarged.
        assert_eq!(c.len(), t.p_v.len() * t.p_phi.len() * t.k_corr.len());
        let off = StepGains { p_v: 3.0, ..configured };
        assert_eq!(candidates(&off, &t).len(), c.len() + 1);
    }

    /// Four demonstrations from the origin to frame 1, a dwell, then to frame 2 and a dwell;
    /// the frames move from one demonstration to the next.
    fn two_frame_set() -> Vec<Demonstration> {
        use crate::geometry::Pose;
        (0..4)
            .map(|i| {
                let f = f64::from(i);
                let frames = [(3.0, 1.0 + 0.5 * f), (6.0, -1.0 - 0.4 * f)];
                let mut path = Vec::new();
                let mut from = Vector3::zeros();
                for &(x, y) in &frames {
                    let to = Vector3::new(x, y, 0.0);
                    path.extend((1..=40).map(|k| from + (to - from) * (f64::from(k) / 40.0)));
                    path.extend(std::iter::repeat_n(to, 10));
                    from = to;
                }
                let poses = frames.iter().map(|&(x, y)| Pose::planar(x, y, 0.3 * f).unwrap());
                Demonstration::uniform(2, 0.02, path, poses.collect()).unwrap()
            })
            .collect()
    }

    #[test]
    fn a_demonstration_reproduced_exactly_has_zero_loss() {
        let demos = two_frame_set();
        let alignment = align::align(&demos, &Default::default()).unwrap();
        let t = TuneConfig::default();
        for (i, d) in demos.iter().enumerate() {
            let keys = key_points(d, &alignment, i);
            // Two visited frames and the end.
            assert_eq!(keys.len(), 3);
            assert_eq!(loss(d.positions(), d, &keys, 6.5, &t), (0.0, true));
            // Standing at the start misses every key point and ends far away.
            let still = vec![d.positions()[0]; 5];
            let (l, ok) = loss(&still, d, &keys, 6.5, &t);
            assert!(!ok && l > 1.0, "{l}");
        }
    }

    #[test]
    fn paired_difference_is_the_mean_difference_and_its_standard_error() {
        // Differences 1, 2, 3: mean 2, sample variance 1, standard error 1 / sqrt(3).
        let (mean, se) = paired_difference(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0]);
        assert!((mean - 2.0).abs() < 1e-15 && (se - 1.0 / 3f64.sqrt()).abs() < 1e-15);
        assert_eq!(paired_difference(&[5.0], &[3.0]), (2.0, 0.0));
        assert_eq!(paired_difference(&[], &[]), (0.0, 0.0));
    }

    #[test]
    fn rejects_bad_grids() {
        let bad = [
            TuneConfig { folds: 1, ..Default::default() },
            TuneConfig { p_v: vec![], ..Default::default() },
            TuneConfig { p_phi: vec![f64::NAN], ..Default::default() },
            TuneConfig { k_corr: vec![0], ..Default::default() },
            TuneConfig { tolerance_share: 0.0, ..Default::default() },
            TuneConfig { variants: vec![], ..Default::default() },
            TuneConfig { margin_se: -1.0, ..Default::default() },
        ];
        for t in bad {
            assert!(matches!(check(&t), Err(TuneError::Setting { .. })), "{t:?}");
        }
    }
}
