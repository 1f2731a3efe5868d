//! The methods `tpgp bench paper` compares, and the suite that trains each once per task and
//! seed and scores it on every configuration set.

use std::collections::HashMap;
use std::time::Instant;

use nalgebra::Vector3;
use tpgp_core::Pose;
use tpgp_core::demo::Demonstration;
use tpgp_core::mean::MeanConfig;
use tpgp_core::model::Model;
use tpgp_core::rollout::{RolloutError, RolloutOptions, rollout};
use tpgp_core::train::{Split, TrainConfig};
use tpgp_core::tuning::{TuneConfig, TuneError, TunedConfig, train_tuned};

use super::PaperError;
use crate::baseline::{BaselineError, Reproduction, TpGmm, TpGmmConfig};
use crate::evaluation::{Outcome, TPGMM_REPLANS, score, score_moving, tpgmm_moving, tpgp_moving};
use crate::synth::{
    MovingConfiguration, Shift, SynthError, Task, TaskSet, generate, generate_moving,
    generate_shifted,
};

/// What went wrong training or reproducing one method.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MethodError {
    /// TPGP training (with or without the validation search of the gains).
    #[error(transparent)]
    Train(#[from] TuneError),
    /// Fitting or reproducing the TP-GMM baseline.
    #[error(transparent)]
    Baseline(#[from] BaselineError),
    /// A TPGP rollout.
    #[error(transparent)]
    Rollout(#[from] RolloutError),
    /// Generating the configurations.
    #[error(transparent)]
    Synth(#[from] SynthError),
    /// Generating the second generator's configurations.
    #[error(transparent)]
    Approach(#[from] crate::approach::ApproachError),
}

/// Attach `what` (method, task, seed) to a method's error.
pub(crate) fn within<T, E: Into<MethodError>>(
    result: Result<T, E>,
    what: impl FnOnce() -> String,
) -> Result<T, PaperError> {
    result.map_err(|e| PaperError::Method { what: what(), source: e.into() })
}

/// One trained-and-scored method on one task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Variant {
    /// TPGP with the default training configuration.
    Tpgp,
    /// TPGP without variance minimisation (p_v = 0; paper Table I).
    NoVarMin,
    /// TPGP whose classifier ignores the variance term (lambda_g = 0; paper Fig. 10).
    NoJg,
    /// TPGP with the paper's disjoint data split instead of cross-fitting.
    Disjoint,
    /// TPGP trained on the first n demonstrations only (paper Table IV).
    Demos(usize),
    /// The same without variance minimisation (paper Table V).
    DemosNoVarMin(usize),
    /// The paper's method as written (`TrainConfig::paper`).
    Paper,
    /// The paper's baseline: TP-GMM with GMR, tracked by an LQR.
    TpGmmLqr,
    /// The default with one of the generalisation switches changed.
    Switch(Switch),
}

/// The switches the generalisation work tried (docs/generalisation.md), each changed alone on
/// top of the default: the ones that are off by default switched on, the parts of the default
/// switched off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Switch {
    /// An explicit mean function for each local GP (`TrainConfig::mean`).
    Mean,
    /// Without confidence-weighted blending (`StepGains::confidence` 0, the paper's blending).
    NoConfidence,
    /// Gains chosen by leave-demonstrations-out validation (`tuning::train_tuned`).
    Tuned,
    /// The split, the additions and the gains chosen by that validation, as `tpgp train`
    /// does without `--no-select` (`TuneConfig::selection`).
    Selected,
    /// The classifier's samples weighted by their speed, 1 (`TrainConfig::speed_weighting`).
    SpeedWeighting,
    /// No phase attractor.
    NoAttractor,
    /// The attractor without its feedforward (the pull alone).
    NoFeedforward,
    /// Progress votes as in the paper (`StepGains::monotone_phi` off).
    NoMonotone,
    /// No phase gate (`StepGains::gate` 0).
    NoGate,
    /// Eq. 10's variance correction whole to the end of the phase (`StepGains::variance_fade`
    /// 0, the paper's).
    NoVarianceFade,
    /// The local GPs' step at phi = 1 as before it (`StepGains::hold_at_end` off, the paper's).
    NoHold,
    /// Eq. 10's variance correction only on the variance above 0.003 of the prior
    /// (`StepGains::variance_floor`, off by default).
    VarianceFloor,
}

impl Switch {
    pub(crate) const ALL: [Switch; 12] = [
        Switch::Mean,
        Switch::Tuned,
        Switch::Selected,
        Switch::SpeedWeighting,
        Switch::NoConfidence,
        Switch::NoAttractor,
        Switch::NoFeedforward,
        Switch::NoMonotone,
        Switch::NoGate,
        Switch::NoVarianceFade,
        Switch::NoHold,
        Switch::VarianceFloor,
    ];

    pub(crate) fn label(self) -> &'static str {
        match self {
            Switch::Mean => "+ mean function",
            Switch::NoConfidence => "- confidence blending",
            Switch::Tuned => "+ validation-tuned gains",
            Switch::Selected => "+ validation-selected configuration (tpgp train)",
            Switch::SpeedWeighting => "+ speed-weighted classifier",
            Switch::NoAttractor => "- attractor",
            Switch::NoFeedforward => "- attractor feedforward",
            Switch::NoMonotone => "- bounded progress votes",
            Switch::NoGate => "- phase gate",
            Switch::NoVarianceFade => "- variance fade",
            Switch::NoHold => "- hold at phi 1",
            Switch::VarianceFloor => "+ variance floor 0.003",
        }
    }

    fn apply(self, c: &mut TunedConfig) {
        match self {
            Switch::Mean => c.train.mean = Some(MeanConfig::default()),
            Switch::NoConfidence => c.train.gains.confidence = 0.0,
            Switch::Tuned => c.tune = Some(TuneConfig::default()),
            Switch::Selected => c.tune = Some(TuneConfig::selection()),
            Switch::SpeedWeighting => c.train.speed_weighting = 1.0,
            Switch::NoAttractor => c.train.attractor = None,
            Switch::NoFeedforward => c.train.gains.feedforward = 0.0,
            Switch::NoMonotone => c.train.gains.monotone_phi = false,
            Switch::NoGate => c.train.gains.gate = 0.0,
            Switch::NoVarianceFade => c.train.gains.variance_fade = 0.0,
            Switch::NoHold => c.train.gains.hold_at_end = false,
            Switch::VarianceFloor => c.train.gains.variance_floor = 0.003,
        }
    }
}

impl Variant {
    pub(crate) fn label(self) -> String {
        match self {
            Variant::Tpgp => "TPGP".into(),
            Variant::NoVarMin => "TPGP w/o var. min.".into(),
            Variant::NoJg => "TPGP, λ_g = 0".into(),
            Variant::Disjoint => "TPGP, disjoint split".into(),
            Variant::Demos(n) => format!("{n} demos"),
            Variant::DemosNoVarMin(n) => format!("{n} demos w/o var. min."),
            Variant::Paper => "TPGP (paper)".into(),
            Variant::TpGmmLqr => "TPGMM-LQR".into(),
            Variant::Switch(s) => format!("TPGP {}", s.label()),
        }
    }

    /// Train on `demos`.
    pub(crate) fn fit(
        self,
        demos: &[Demonstration],
        frame_names: &[String],
    ) -> Result<Trained, MethodError> {
        Ok(match self {
            Variant::TpGmmLqr => {
                Trained::TpGmm(TpGmm::fit(demos, &TpGmmConfig::default())?, Reproduction::Lqr)
            }
            _ => {
                let config = self.train_config();
                let (model, ..) = train_tuned(demos, frame_names, &config, &mut |_| {})?;
                Trained::Tpgp(Box::new(model))
            }
        })
    }

    fn train_config(self) -> TunedConfig {
        if self == Variant::Paper {
            return TrainConfig::paper().into();
        }
        let mut c = TunedConfig::default();
        match self {
            Variant::Tpgp | Variant::Demos(_) => {}
            Variant::NoVarMin | Variant::DemosNoVarMin(_) => c.train.gains.p_v = 0.0,
            Variant::NoJg => c.train.classifier.lambda_g = 0.0,
            Variant::Disjoint => c.train.split = Split::Disjoint { classifier_share: 0.5 },
            Variant::Switch(s) => s.apply(&mut c),
            Variant::TpGmmLqr | Variant::Paper => {}
        }
        c
    }

    fn demos(self) -> Option<usize> {
        match self {
            Variant::Demos(n) | Variant::DemosNoVarMin(n) => Some(n),
            _ => None,
        }
    }
}

/// A reproduction as the figures need it.
#[derive(Debug, Clone)]
pub(crate) struct Repro {
    pub(crate) positions: Vec<Vector3<f64>>,
    /// Relevance per point (TPGP only).
    pub(crate) alpha: Option<Vec<Vec<f64>>>,
}

/// A trained method.
#[derive(Debug)]
pub(crate) enum Trained {
    Tpgp(Box<Model>),
    TpGmm(TpGmm, Reproduction),
}

impl Trained {
    /// Reproduce from `start` for fixed `frames`.
    pub(crate) fn reproduce(
        &self,
        start: &Vector3<f64>,
        frames: &[Pose],
    ) -> Result<Repro, MethodError> {
        Ok(match self {
            Trained::Tpgp(model) => {
                let traj = rollout(model, start, frames, &RolloutOptions::default())?;
                Repro { positions: traj.positions, alpha: Some(traj.alpha) }
            }
            Trained::TpGmm(gmm, how) => {
                Repro { positions: gmm.reproduce(start, frames, *how)?, alpha: None }
            }
        })
    }

    /// Reproduce a configuration of the moving set, feeding each tick the frame poses of that
    /// tick only (`evaluation::tpgp_moving`, `evaluation::tpgmm_moving`). Returns the
    /// reproduction and the normalised time of each of its points.
    fn reproduce_moving(
        &self,
        config: &MovingConfiguration,
    ) -> Result<(Repro, Vec<f64>), MethodError> {
        Ok(match self {
            Trained::Tpgp(model) => {
                let (traj, times) = tpgp_moving(model, config)?;
                (Repro { positions: traj.positions, alpha: Some(traj.alpha) }, times)
            }
            Trained::TpGmm(gmm, _) => {
                let (positions, times) = tpgmm_moving(gmm, config, TPGMM_REPLANS)?;
                (Repro { positions, alpha: None }, times)
            }
        })
    }

    pub(crate) fn model(&self) -> Option<&Model> {
        match self {
            Trained::Tpgp(m) => Some(m),
            Trained::TpGmm(..) => None,
        }
    }
}

/// A method's results on one task, pooled over the seeds.
#[derive(Debug, Default)]
pub(crate) struct Evaluated {
    pub(crate) train: Vec<Outcome>,
    pub(crate) test: Vec<Outcome>,
    /// Out-of-distribution outcomes per shift, filled on demand.
    pub(crate) ood: HashMap<Shift, Vec<Outcome>>,
    /// Reproductions of the first seed, for the figures.
    pub(crate) first_train: Vec<Repro>,
    pub(crate) first_test: Vec<Repro>,
    pub(crate) first_ood: HashMap<Shift, Vec<Repro>>,
    /// The trained method per seed.
    pub(crate) models: Vec<Trained>,
    /// Training time summed over the seeds.
    pub(crate) train_s: f64,
}

impl Evaluated {
    pub(crate) fn first_model(&self) -> Option<&Model> {
        self.models.first().and_then(Trained::model)
    }
}

/// Score every configuration of `configs` (its start and frames) with `method`.
fn score_all(
    method: &Trained,
    set: &TaskSet,
    configs: &[Demonstration],
    keep: bool,
) -> Result<(Vec<Outcome>, Vec<Repro>), MethodError> {
    score_each(configs, keep, |d| {
        let start = d.positions().first().copied().unwrap_or_else(Vector3::zeros);
        let r = method.reproduce(&start, d.frames())?;
        Ok((score(set, d, &r.positions), r))
    })
}

/// [`score_all`] for the moving set.
fn score_moving_all(
    method: &Trained,
    set: &TaskSet,
    configs: &[MovingConfiguration],
    keep: bool,
) -> Result<(Vec<Outcome>, Vec<Repro>), MethodError> {
    score_each(configs, keep, |c| {
        let (r, times) = method.reproduce_moving(c)?;
        Ok((score_moving(set, c, &r.positions, &times), r))
    })
}

/// The outcome of `one` on every configuration (side by side on every core), and the
/// reproductions too when `keep`.
fn score_each<C: Sync>(
    configs: &[C],
    keep: bool,
    one: impl Fn(&C) -> Result<(Outcome, Repro), MethodError> + Sync,
) -> Result<(Vec<Outcome>, Vec<Repro>), MethodError> {
    let mut outcomes = Vec::with_capacity(configs.len());
    let mut kept = Vec::new();
    for result in tpgp_core::parallel::map(configs, one) {
        let (outcome, r) = result?;
        outcomes.push(outcome);
        if keep {
            kept.push(r);
        }
    }
    Ok((outcomes, kept))
}

/// Every method trained and scored so far, per task, pooled over the seeds.
pub(crate) struct Suite {
    pub(crate) seeds: Vec<u64>,
    pub(crate) n_train: usize,
    pub(crate) n_test: usize,
    sets: HashMap<(Task, u64), TaskSet>,
    pub(crate) done: HashMap<(Task, Variant), Evaluated>,
}

impl Suite {
    pub(crate) fn new(seeds: Vec<u64>, n_train: usize, n_test: usize) -> Self {
        Self { seeds, n_train, n_test, sets: HashMap::new(), done: HashMap::new() }
    }

    /// The synthetic set of `task` and `seed` (generated once).
    pub(crate) fn set(&mut self, task: Task, seed: u64) -> Result<&TaskSet, PaperError> {
        if !self.sets.contains_key(&(task, seed)) {
            let set = within(generate(task, self.n_train, self.n_test, seed), || {
                format!("generating {} with seed {seed}", task.name())
            })?;
            self.sets.insert((task, seed), set);
        }
        Ok(&self.sets[&(task, seed)])
    }

    /// Train and score `variant` on `task` over all seeds (once; later calls reuse it).
    pub(crate) fn get(&mut self, task: Task, variant: Variant) -> Result<&Evaluated, PaperError> {
        let variant = self.resolve(variant);
        if !self.done.contains_key(&(task, variant)) {
            let mut ev = Evaluated::default();
            for (i, seed) in self.seeds.clone().into_iter().enumerate() {
                let set = self.set(task, seed)?.clone();
                let n = variant.demos().unwrap_or(set.train.len()).min(set.train.len());
                let demos = &set.train[..n];
                let what = || format!("{} on {} (seed {seed})", variant.label(), task.name());
                let clock = Instant::now();
                let method = within(variant.fit(demos, &set.frame_names), || {
                    format!("training {}", what())
                })?;
                ev.train_s += clock.elapsed().as_secs_f64();
                let (o, r) = within(score_all(&method, &set, demos, i == 0), what)?;
                ev.train.extend(o);
                ev.first_train.extend(r);
                let (o, r) = within(score_all(&method, &set, &set.test, i == 0), what)?;
                ev.test.extend(o);
                ev.first_test.extend(r);
                ev.models.push(method);
            }
            self.done.insert((task, variant), ev);
        }
        Ok(&self.done[&(task, variant)])
    }

    /// Training on all demonstrations is the default variant: do not train it twice.
    pub(crate) fn resolve(&self, variant: Variant) -> Variant {
        // The same configuration under two names is trained once.
        if variant == Variant::Paper {
            for same in [Variant::Tpgp, Variant::Disjoint] {
                if same.train_config() == TrainConfig::paper().into() {
                    return same;
                }
            }
        }
        match variant {
            Variant::Demos(n) if n == self.n_train => Variant::Tpgp,
            Variant::DemosNoVarMin(n) if n == self.n_train => Variant::NoVarMin,
            v => v,
        }
    }

    /// Score `variant` on `task`'s out-of-distribution configurations under `shift` (the
    /// same models as [`Suite::get`], `n_test` configurations per seed).
    pub(crate) fn get_ood(
        &mut self,
        task: Task,
        variant: Variant,
        shift: Shift,
    ) -> Result<&[Outcome], PaperError> {
        let variant = self.resolve(variant);
        self.get(task, variant)?;
        let has = self.done.get(&(task, variant)).is_some_and(|e| e.ood.contains_key(&shift));
        if !has {
            let mut outcomes = Vec::new();
            let mut first = Vec::new();
            for (i, seed) in self.seeds.clone().into_iter().enumerate() {
                let set = self.set(task, seed)?.clone();
                // `get` above trained one model per seed.
                let method = &self.done[&(task, variant)].models[i];
                let what = || {
                    format!("{} on {} shifted {shift} (seed {seed})", variant.label(), task.name())
                };
                let (o, r) = within(
                    if shift.is_moving() {
                        generate_moving(task, self.n_test, seed)
                            .map_err(MethodError::from)
                            .and_then(|configs| score_moving_all(method, &set, &configs, i == 0))
                    } else {
                        generate_shifted(task, shift, self.n_test, seed)
                            .map_err(MethodError::from)
                            .and_then(|configs| score_all(method, &set, &configs, i == 0))
                    },
                    what,
                )?;
                outcomes.extend(o);
                first.extend(r);
            }
            if let Some(ev) = self.done.get_mut(&(task, variant)) {
                ev.ood.insert(shift, outcomes);
                ev.first_ood.insert(shift, first);
            }
        }
        let ev = &self.done[&(task, variant)];
        Ok(ev.ood.get(&shift).map_or(&[][..], Vec::as_slice))
    }

    /// Every out-of-distribution set that applies to `task`, pooled in `Shift::ALL` order.
    pub(crate) fn pooled_ood(
        &mut self,
        task: Task,
        variant: Variant,
    ) -> Result<Vec<Outcome>, PaperError> {
        let mut pooled = Vec::new();
        for shift in Shift::ALL.into_iter().filter(|s| s.applies_to(task)) {
            pooled.extend_from_slice(self.get_ood(task, variant, shift)?);
        }
        Ok(pooled)
    }
}
