//! Training configurations as `tpgp train --config` reads them: unknown keys refused with the
//! key named, settings out of range refused before training, and no setting that lets training
//! write a model the loader refuses (issue 20, item 8).

use std::path::Path;

use tpgp_core::classifier::ClassifierConfig;
use tpgp_core::model::{MAX_GAIN, MAX_STEPS, Model, StepGains};
use tpgp_core::train::{MAX_PHI_GRID, TrainConfig, TrainError, train, train_with_progress};
use tpgp_core::tuning::TunedConfig;
use tpgp_lab::synth::{Task, generate};

fn parse(text: &str) -> Result<TunedConfig, String> {
    serde_json::from_str(text).map_err(|e| e.to_string())
}

#[test]
fn misspelled_keys_are_refused_with_the_key_named() {
    for (text, key) in [
        (r#"{"sead": 3}"#, "sead"),
        (r#"{"gp": {"inducng": 10}}"#, "inducng"),
        (r#"{"classifier": {"lambda": 1}}"#, "lambda"),
        (r#"{"gains": {"pv": 1}}"#, "pv"),
        (r#"{"align": {"treshold": 0.1}}"#, "treshold"),
        (r#"{"split": {"cross_fit": {"fold": 3}}}"#, "fold"),
        (r#"{"mean": {"knot": 4}}"#, "knot"),
        (r#"{"attractor": {"gian": 0.1}}"#, "gian"),
        (r#"{"tune": {"fold": 3}}"#, "fold"),
    ] {
        let err = parse(text).expect_err(text);
        assert!(err.contains(&format!("unknown field `{key}`")), "{text}: {err}");
    }
    // What the defaults write reads back, and the known keys still read.
    let c = parse(r#"{"seed": 3, "gp": {"inducing": 10}, "tune": null}"#).unwrap();
    assert_eq!((c.train.seed, c.train.gp.inducing, c.tune), (3, 10, None));
    let text = serde_json::to_string(&TunedConfig::default()).unwrap();
    assert_eq!(parse(&text).unwrap(), TunedConfig::default());
}

fn quick() -> TrainConfig {
    let mut c = TrainConfig::default();
    c.gp.max_iter = 20;
    c.gp.inducing = 30;
    c.phi_grid = 40;
    c
}

#[test]
fn settings_beyond_what_a_model_file_holds_are_refused_before_training() {
    let set = generate(Task::TwoFrame, 3, 0, 2).unwrap();
    for (config, field) in [
        (TrainConfig { phi_grid: MAX_PHI_GRID + 1, ..quick() }, "phi_grid"),
        (TrainConfig { phi_grid: 100_000_000, ..quick() }, "phi_grid"),
        (TrainConfig { max_steps_factor: 1e6, ..quick() }, "max_steps_factor"),
        (TrainConfig { max_steps_factor: f64::INFINITY, ..quick() }, "max_steps_factor"),
        (with_gains(StepGains { p_v: MAX_GAIN * 1.01, ..quick().gains }), "gains.p_v"),
        (with_gains(StepGains { p_phi: 1e6, ..quick().gains }), "gains.p_phi"),
        (with_gains(StepGains { confidence: 2000.0, ..quick().gains }), "gains.confidence"),
        (with_gains(StepGains { pull: 1.5, ..quick().gains }), "gains.pull"),
        (with_gains(StepGains { speed_margin: 0.0, ..quick().gains }), "gains.speed_margin"),
        (with_gains(StepGains { speed_margin: 1e4, ..quick().gains }), "gains.speed_margin"),
    ] {
        let err = train(&set.train, &set.frame_names, &config).unwrap_err();
        assert!(matches!(err, TrainError::Setting { field: f, .. } if f == field), "{err}");
        assert!(err.to_string().starts_with(field), "{err}");
    }
}

/// A classifier setting out of range is refused before the first stage (alignment), not after
/// the local policies are trained, and the message names it.
#[test]
fn classifier_settings_are_refused_before_any_stage() {
    let set = generate(Task::TwoFrame, 3, 0, 2).unwrap();
    type Spoil = fn(&mut ClassifierConfig);
    let bad: [(&str, Spoil); 4] = [
        ("lambda_g", |c| c.lambda_g = -1.0),
        ("unvisited_offset", |c| c.unvisited_offset = f64::NAN),
        ("inducing", |c| c.inducing = 1),
        ("lengthscale", |c| c.lengthscale = 0.0),
    ];
    for (name, spoil) in bad {
        let mut config = quick();
        spoil(&mut config.classifier);
        let mut stages = 0;
        let result = train_with_progress(&set.train, &set.frame_names, &config, &mut |_| {
            stages += 1;
        });
        let err = result.unwrap_err();
        assert!(matches!(err, TrainError::Classifier(_)), "{name}: {err}");
        assert!(err.to_string().contains(name), "{name}: {err}");
        assert_eq!(stages, 0, "{name}: refused after {stages} stages");
    }
}

fn with_gains(gains: StepGains) -> TrainConfig {
    TrainConfig { gains, ..quick() }
}

/// The largest gains training accepts give a model that saves and loads.
#[test]
fn the_largest_accepted_gains_round_trip() {
    let set = generate(Task::TwoFrame, 3, 0, 2).unwrap();
    let gains = StepGains {
        p_v: MAX_GAIN,
        p_phi: MAX_GAIN,
        confidence: MAX_GAIN,
        pull: 1.0,
        speed_margin: MAX_GAIN,
        ..quick().gains
    };
    let (model, _) = train(&set.train, &set.frame_names, &with_gains(gains)).unwrap();
    let back = Model::from_json(&model.to_json(), Path::new("m.json")).unwrap();
    assert_eq!(back, model);
}

/// The largest step cap training accepts gives a model that saves and loads.
#[test]
fn the_largest_accepted_step_cap_round_trips() {
    let set = generate(Task::TwoFrame, 3, 0, 2).unwrap();
    let c = quick();
    let factor = (MAX_STEPS / c.phi_grid) as f64;
    let config = TrainConfig { max_steps_factor: factor, ..c };
    let (model, _) = train(&set.train, &set.frame_names, &config).unwrap();
    assert_eq!(model.max_steps, MAX_STEPS);
    let back = Model::from_json(&model.to_json(), Path::new("m.json")).unwrap();
    assert_eq!(back, model);
    let over = TrainConfig { max_steps_factor: factor + 1.0, ..config };
    assert!(train(&set.train, &set.frame_names, &over).is_err());
}
