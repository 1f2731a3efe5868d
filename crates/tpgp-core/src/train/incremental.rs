//! Incremental training (issue 21): add demonstrations to a trained model without training
//! from scratch.
//!
//! The model keeps the demonstrations it was trained on ([`Model::demonstrations`]), so adding
//! new ones re-runs the whole pipeline on all of them — alignment, local policies, classifier —
//! but every local GP starts from the model's own: its hyperparameters, and its inducing
//! inputs except a share for the new data, which k-means++ re-places where the kept ones leave
//! the data uncovered ([`SparseGp::fit_warm`]). From there a short optimisation
//! ([`WarmStart::max_iter`] iterations instead of the cold fit's `gp.max_iter`), and the
//! refits without each cross-fitting fold re-place their inducing inputs but keep the warm
//! fit's hyperparameters ([`WarmStart::fold_config`]). The result is exactly what [`super::train_with_progress`] would give on all the
//! demonstrations with that warm start, which is what the tests compare.

use super::normalise::denormalise;
use super::{Stage, TrainConfig, TrainError, TrainReport, train_from};
use crate::demo::Demonstration;
use crate::gp::{GpError, SparseGp, SparseGpConfig};
use crate::model::Model;

/// Default optimiser iterations of a warm start ([`WarmStart::max_iter`]); the cold fit runs
/// `gp.max_iter` (150). Chosen on dev seeds 31-32 of `tpgp bench incremental`: with 15 or 25
/// iterations one of 60 held-out rollouts of three_frame missed a goal that every
/// from-scratch model reached; with 30 and 40, none, and 30 is the faster (docs/incremental.md).
pub const WARM_MAX_ITER: usize = 30;

/// Where incremental training starts.
#[derive(Debug, Clone, Copy)]
pub struct WarmStart<'a> {
    /// The trained model whose local GPs the new ones start from.
    pub model: &'a Model,
    /// Optimiser iterations of each local GP's refit, on all its data.
    pub max_iter: usize,
}

impl WarmStart<'_> {
    /// Refuse a model that does not fit demonstrations of dimension `dim` with `frames` frames.
    pub(super) fn check(&self, dim: usize, frames: usize) -> Result<(), TrainError> {
        let model = self.model;
        for (what, model, demos) in
            [("dimension", model.dim, dim), ("frame count", model.frames(), frames)]
        {
            if model != demos {
                return Err(TrainError::WarmMismatch { what, model, demos });
            }
        }
        if self.max_iter == 0 {
            return Err(TrainError::Setting {
                field: "max_iter",
                expected: "at least 1 warm-start iteration".into(),
                value: "0".into(),
            });
        }
        Ok(())
    }

    /// `config` with the warm start's budget: `max_iter` iterations, all on the full data.
    pub(super) fn config(&self, config: &TrainConfig) -> TrainConfig {
        let gp =
            SparseGpConfig { max_iter: self.max_iter, optimise_subset: 0, ..config.gp.clone() };
        TrainConfig { gp, ..config.clone() }
    }

    /// The refit without a cross-fitting fold ([`super::FoldRefit::Full`]): inducing inputs
    /// re-placed by k-means++ on the other folds, as in cold training, but no iterations: the
    /// hyperparameters stay the warm fit's, which a warm start moves little anyway. With 15
    /// warm iterations the cold share (`max_iter / folds`, 3) took 0.4 s of the 1.2 s an
    /// addition took on data/three_frame (measured with another build running).
    pub(super) fn fold_config(&self, config: SparseGpConfig) -> SparseGpConfig {
        SparseGpConfig { max_iter: 0, ..config }
    }

    /// Fit frame `m`'s local GP on `x`, `y` (in training's units, which are the model's
    /// divided by `data_scale`) from the model's own.
    pub(super) fn fit(
        &self,
        m: usize,
        x: &[f64],
        y: &[f64],
        config: &SparseGpConfig,
        data_scale: f64,
    ) -> Result<SparseGp, GpError> {
        let mut start = self.model.local_policies[m].clone();
        if data_scale != 1.0 {
            denormalise(&mut start, self.model.dim, 1.0 / data_scale);
        }
        // Re-place the share of the inducing inputs that the data have grown by.
        let (old, new) = (self.model.train_points(), x.len() / (self.model.dim + 1));
        let rows = start.gp.inducing.len() / (self.model.dim + 1);
        let grown = new.saturating_sub(old) as f64 / new.max(1) as f64;
        let replace = (rows as f64 * grown).round() as usize;
        start.gp.fit_warm(x, y, config, replace)
    }
}

/// Train on `demos` (frames named `frame_names`) with every local GP started from `warm`'s.
pub fn train_warm(
    demos: &[Demonstration],
    frame_names: &[String],
    config: &TrainConfig,
    warm: &WarmStart<'_>,
    progress: &mut dyn FnMut(Stage<'_>),
) -> Result<(Model, TrainReport), TrainError> {
    train_from(demos, frame_names, config, Some(warm), progress)
}

/// Add `new` demonstrations to `model`: train on the model's kept demonstrations followed by
/// `new`, starting from `model` ([`WarmStart`] with `max_iter` iterations). `config` is the
/// configuration the model was trained with (its provenance holds it), so that only the
/// demonstrations change.
pub fn add_demonstrations(
    model: &Model,
    new: &[Demonstration],
    config: &TrainConfig,
    max_iter: usize,
    progress: &mut dyn FnMut(Stage<'_>),
) -> Result<(Model, TrainReport), TrainError> {
    let kept = model.demonstrations.as_deref().ok_or(TrainError::NoKeptDemonstrations)?;
    let all: Vec<Demonstration> = kept.iter().chain(new).cloned().collect();
    train_warm(&all, &model.frame_names, config, &WarmStart { model, max_iter }, progress)
}
