//! The variance fade (`StepGains::variance_fade`): eq. 10's correction fades out over the last
//! share of the phase. Whole, it keeps a length of p_v sqrt(var) where the demonstrations
//! rest at the end, steps across the variance's valley and back every tick, and the rollout
//! ends somewhere in that back and forth; faded, the attractor's pull brings it to the target,
//! and the path before the last share is the one without the fade, bit for bit.

mod common;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::policy::{Policy, StepInput};
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::train::TrainConfig;

/// The default training's fade (docs/generalisation.md, "The end of the skill").
const FADE: f64 = 0.1;

#[test]
fn the_rollout_ends_at_the_target_and_the_path_before_the_fade_is_unchanged() {
    // three_frame dev seed 1: its held-out configurations ended 0.06 units off the attractor's
    // target without the fade (docs/generalisation.md).
    let (set, model) = common::three_frame();
    assert_eq!(model.gains.variance_fade, FADE, "the default training's");
    let mut whole = model.clone();
    whole.gains.variance_fade = 0.0;
    for c in &set.test {
        let options = RolloutOptions::default();
        let t = rollout(&model, &c.positions()[0], c.frames(), &options).unwrap();
        let w = rollout(&whole, &c.positions()[0], c.frames(), &options).unwrap();
        // Until phi enters the last share every step is the whole correction's.
        let mut rows = 0;
        while t.phi[rows] < 1.0 - FADE - 1e-9 {
            assert_eq!(t.positions[rows + 1], w.positions[rows + 1], "row {}", rows + 1);
            rows += 1;
        }
        assert!(rows > t.positions.len() / 2, "{rows} of {} rows", t.positions.len());
    }
    let (off, error) = common::ends_against_target(&set, &model);
    let (off_whole, error_whole) = common::ends_against_target(&set, &whole);
    // The tolerance is 0.5; the demonstrations land within 0.1 of the goal.
    assert!(off_whole > 0.04, "with the whole correction the end is off the target: {off_whole}");
    assert!(off < 0.02, "faded, the end is the target: {off} (whole {off_whole})");
    assert!(error < error_whole - 0.01, "final error {error} vs {error_whole} whole");
}

#[test]
fn step_matches_reference_through_the_fade() {
    // States near the training demonstrations' last stretch, phi from 0.8 to 1: the step agrees
    // with the reference; before the fade it is the step without it, at phi = 1 the one
    // without correction (p_v 0), exactly. The hold at phi 1 (tests/end_hold.rs) is off, so
    // that phi 1 shows the fade's own end.
    let (set, mut model) = common::three_frame();
    model.gains.hold_at_end = false;
    let (mut whole, mut without) = (model.clone(), model.clone());
    whole.gains.variance_fade = 0.0;
    without.gains.p_v = 0.0;
    let policy = Policy::new(&model).unwrap();
    let (whole, without) = (Policy::new(&whole).unwrap(), Policy::new(&without).unwrap());
    let (mut ws, mut out, mut other) = (policy.workspace(), policy.output(), policy.output());
    let mut rng = ChaCha8Rng::seed_from_u64(43);
    let (mut before, mut within) = (0, 0);
    for i in 0..2000 {
        let d = &set.train[rng.random_range(0..set.train.len())];
        let phi = if i % 10 == 0 { 1.0 } else { rng.random_range(0.8..1.0) };
        let row = ((phi * (d.len() - 1) as f64).round() as usize).min(d.len() - 1);
        let offset = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0);
        let p = d.positions()[row] + offset * 10f64.powf(rng.random_range(-3.0..0.0));
        let input = StepInput { position: p, frames: d.frames(), phi };
        common::step_against_reference(&policy, &model, (&mut ws, &mut out), &input);
        if phi < 1.0 - FADE - 1e-9 {
            before += 1;
            whole.step(&mut ws, &input, &mut other).unwrap();
            assert_eq!(out.displacement(), other.displacement(), "phi {phi}, before the fade");
        } else {
            within += 1;
        }
        if phi == 1.0 {
            without.step(&mut ws, &input, &mut other).unwrap();
            assert_eq!(out.displacement(), other.displacement(), "faded out at phi 1");
        }
    }
    assert!(before > 500 && within > 500, "before the fade {before}, within {within}");
}

/// Files keep the fade and refuse one outside 0..=1; a file written before it reads 0 (eq. 10
/// whole, as it rolled out then); training refuses what the file would.
#[test]
fn files_keep_the_fade_and_older_files_read_none() {
    let (model, old) = common::check_gain_in_files(
        "variance_fade",
        |g| &mut g.variance_fade,
        0.25,
        &[-0.1, 1.5, f64::NAN],
    );
    assert_eq!(model.gains.variance_fade, FADE, "the default training's");
    assert_eq!(TrainConfig::paper().gains.variance_fade, 0.0, "the paper's eq. 10");
    assert_eq!(old.gains.variance_fade, 0.0);
}
