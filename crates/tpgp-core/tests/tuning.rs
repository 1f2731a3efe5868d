//! Gains chosen by leave-demonstrations-out validation (`tuning::train_tuned`).

use tpgp_core::demo::Demonstration;
use tpgp_core::model::{Model, StepGains};
use tpgp_core::train::{TrainConfig, TrainReport, train};
use tpgp_core::tuning::{TuneConfig, TuneError, TuneReport, TunedConfig, Variant, train_tuned};
use tpgp_lab::synth::{Task, TaskSet, generate};

fn tuned(
    demos: &[Demonstration],
    names: &[String],
    train: TrainConfig,
    tune: TuneConfig,
) -> Result<(Model, TrainReport, TuneReport), TuneError> {
    let config = TunedConfig { train, tune: Some(tune) };
    let (model, report, tuning) = train_tuned(demos, names, &config, &mut |_| {})?;
    Ok((model, report, tuning.expect("a tuning report when tune is set")))
}

fn quick() -> TrainConfig {
    let mut c = TrainConfig::default();
    c.gp.max_iter = 40;
    c.gp.inducing = 60;
    c
}

fn set() -> TaskSet {
    generate(Task::TwoFrame, 6, 0, 21).unwrap()
}

#[test]
fn off_by_default_and_absent_from_old_config_files() {
    assert!(TunedConfig::default().tune.is_none());
    let old: TunedConfig = serde_json::from_str(r#"{"seed": 3}"#).unwrap();
    assert!(old.tune.is_none());
    assert_eq!(old.train.seed, 3);
    let on = TunedConfig { tune: Some(TuneConfig::default()), ..TunedConfig::default() };
    let text = serde_json::to_string(&on).unwrap();
    // One flat object: the search beside training's own keys.
    assert!(text.contains(r#""tune":{"folds":5"#) && text.contains(r#""phi_grid":100"#), "{text}");
    let back: TunedConfig = serde_json::from_str(&text).unwrap();
    assert_eq!(back, on);
}

/// A grid of the configured gains alone changes nothing but the report.
#[test]
fn a_grid_of_the_configured_gains_gives_the_untuned_model() {
    let s = set();
    let plain = train(&s.train, &s.frame_names, &quick()).unwrap().0;
    let g = StepGains::default();
    let t = TuneConfig {
        p_v: vec![g.p_v],
        p_phi: vec![g.p_phi],
        k_corr: vec![g.k_corr],
        ..Default::default()
    };
    let (model, report, r) = tuned(&s.train, &s.frame_names, quick(), t).unwrap();
    assert_eq!(model, plain);
    assert_eq!((r.candidates, r.gains), (1, g));
    assert_eq!(r.chosen_loss, r.configured_loss);
    assert_eq!(report.stages[0].0, "validation");
}

/// Configured gains that wreck the rollout (variance minimisation at 50x, no progress
/// correction) lose to the shipped defaults on the held-out demonstrations, and the reverse
/// choice keeps the defaults; the search is deterministic. On this set the wrecking gains still
/// pass every key point in order (measured: held-out success 1.0 for both, loss 0.72 against
/// 0.22), so they lose on the shape terms and success is only required not to drop.
#[test]
fn validation_rejects_wrecking_gains() {
    let s = set();
    let wreck =
        StepGains { p_v: 50.0, p_phi: 0.0, k_corr: 1, confidence: 0.0, ..StepGains::default() };
    let good = StepGains::default();
    let t = TuneConfig {
        p_v: vec![good.p_v, wreck.p_v],
        p_phi: vec![good.p_phi, wreck.p_phi],
        k_corr: vec![good.k_corr, wreck.k_corr],
        ..Default::default()
    };
    let from_wreck = TrainConfig { gains: wreck, ..quick() };
    let (model, _, r) = tuned(&s.train, &s.frame_names, from_wreck.clone(), t.clone()).unwrap();
    assert_eq!(r.candidates, 8);
    assert_ne!(r.gains, wreck);
    assert!(r.chosen_loss < r.configured_loss, "{r:?}");
    assert!(r.chosen_success >= r.configured_success, "{r:?}");
    assert_eq!(
        (model.gains.p_v, model.gains.p_phi, model.gains.k_corr),
        (r.gains.p_v, r.gains.p_phi, r.gains.k_corr)
    );
    let again = tuned(&s.train, &s.frame_names, from_wreck, t.clone()).unwrap().2;
    assert_eq!((again.gains, again.chosen_loss), (r.gains, r.chosen_loss));

    let r = tuned(&s.train, &s.frame_names, quick(), t).unwrap().2;
    assert_ne!(r.gains.p_v, wreck.p_v, "{r:?}");
    assert!(r.chosen_loss <= r.configured_loss);
}

#[test]
fn too_few_demonstrations_is_an_error_naming_the_count() {
    let s = generate(Task::TwoFrame, 2, 0, 4).unwrap();
    let err = tuned(&s.train, &s.frame_names, quick(), TuneConfig::default()).unwrap_err();
    assert!(matches!(err, TuneError::TooFewDemonstrations { got: 2 }), "{err}");
    assert!(err.to_string().contains("at least 3 demonstrations, got 2"), "{err}");
}

/// With every variant: without a margin the candidate with the lowest validation loss wins;
/// with the default margin of 2 standard errors only one clearly better than the configured
/// variant's own gains replaces it. Either way the model is the chosen variant trained on every
/// demonstration with the chosen gains, exactly.
#[test]
fn selection_trains_the_variant_chosen_by_validation() {
    let s = set();
    let grid = TuneConfig {
        p_v: vec![1.0, 2.0],
        p_phi: vec![10.0],
        k_corr: vec![10],
        margin_se: 0.0,
        ..TuneConfig::selection()
    };
    let (model, _, r) = tuned(&s.train, &s.frame_names, quick(), grid.clone()).unwrap();
    let names: Vec<Variant> = r.table.iter().map(|row| row.variant).collect();
    assert_eq!(names, Variant::ALL);
    assert_eq!((r.folds, r.demos), (3, s.train.len()));
    let lowest = r.table.iter().map(|row| row.best_loss).fold(f64::INFINITY, f64::min);
    assert_eq!(r.chosen_loss, lowest, "{r:?}");
    let chosen = r.table.iter().find(|row| row.variant == r.variant).unwrap();
    assert_eq!((chosen.best_loss, chosen.best_gains), (lowest, r.gains));
    assert_eq!(r.configured_loss, r.table[0].own_loss);
    for row in &r.table {
        assert!(row.best_loss <= row.own_loss && row.best_loss.is_finite(), "{row:?}");
    }
    let again = train(&s.train, &s.frame_names, &r.config(&quick())).unwrap().0;
    assert_eq!(model, again);

    let margin = TuneConfig { margin_se: 2.0, ..grid };
    let (model, _, r) = tuned(&s.train, &s.frame_names, quick(), margin).unwrap();
    assert!(r.chosen_loss <= r.configured_loss, "{r:?}");
    for row in &r.table {
        if row.best_difference < -2.0 * row.best_difference_se {
            assert!(r.chosen_loss <= row.best_loss, "{row:?} was clearly better: {r:?}");
        }
    }
    if r.chosen_loss == r.configured_loss {
        assert_eq!((r.variant, r.gains), (Variant::AsConfigured, quick().gains));
    }
    let again = train(&s.train, &s.frame_names, &r.config(&quick())).unwrap().0;
    assert_eq!(model, again);
}

#[test]
fn the_variants_without_additions_are_the_papers_method() {
    let default = TrainConfig::default();
    assert_eq!(Variant::DisjointNoAdditions.apply(&default), TrainConfig::paper());
    assert_eq!(Variant::AsConfigured.apply(&default), default);
    let plain = Variant::NoAdditions.apply(&default);
    assert_eq!(plain.split, default.split);
    assert_eq!(TrainConfig { split: TrainConfig::paper().split, ..plain }, TrainConfig::paper());
    let disjoint = Variant::Disjoint.apply(&default);
    assert_eq!(disjoint.split, TrainConfig::paper().split);
    assert_eq!(disjoint.attractor, default.attractor);
}
