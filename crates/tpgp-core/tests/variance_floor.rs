//! The variance floor (`StepGains::variance_floor`): eq. 10's correction acts only on the
//! latent variance above a share of the prior. Without it the correction keeps a length of
//! p_v sqrt(var) at the data, where the variance is small but not zero, and the rollout ends
//! somewhere in its back and forth across the variance's valley instead of where the
//! demonstrations agree the skill ends (the attractor's last knot); with it the end is that
//! target. Off by default (it costs the via-points, docs/generalisation.md); these tests set
//! it, and take the variance fade (tests/variance_fade.rs), which mends the end on its own,
//! out of the comparison.

mod common;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::policy::{Policy, StepInput};
use tpgp_core::train::TrainConfig;

/// The floor measured in docs/generalisation.md.
const FLOOR: f64 = 0.003;

#[test]
fn the_rollout_ends_at_the_target_not_at_the_bottom_of_the_variance() {
    // three_frame dev seed 1: its held-out configurations ended 0.06 units off the attractor's
    // target without the floor (docs/generalisation.md).
    let (set, mut model) = common::three_frame();
    assert_eq!(model.gains.variance_floor, 0.0, "off by default");
    model.gains.variance_fade = 0.0;
    let (off_free, error_free) = common::ends_against_target(&set, &model);
    model.gains.variance_floor = FLOOR;
    let (off, error) = common::ends_against_target(&set, &model);
    // The tolerance is 0.5; the demonstrations land within 0.1 of the goal.
    assert!(off_free > 0.04, "without the floor the end is off the target: {off_free}");
    assert!(off < 0.02, "with it the end is the target: {off} (without {off_free})");
    assert!(error < error_free - 0.01, "final error {error} vs {error_free} without");
}

#[test]
fn step_matches_reference_about_the_floor() {
    // States near the training demonstrations (at their rows' share of the skill as phi), at
    // offsets from none to several lengthscales: frames' variances below and above the floor
    // side by side, and the step agrees with the reference. With the floor at the whole prior
    // (no latent variance exceeds it) the step is exactly the one without correction (p_v 0).
    let (set, mut model) = common::three_frame();
    model.gains.variance_floor = FLOOR;
    let (mut all_floor, mut without) = (model.clone(), model.clone());
    all_floor.gains.variance_floor = 1.0;
    without.gains.p_v = 0.0;
    let policy = Policy::new(&model).unwrap();
    let (all_floor, without) = (Policy::new(&all_floor).unwrap(), Policy::new(&without).unwrap());
    let (mut ws, mut out, mut out0) = (policy.workspace(), policy.output(), policy.output());
    let priors: Vec<f64> = model
        .local_policies
        .iter()
        .map(|lp| lp.gp.output_scale * lp.gp.output_scale * lp.gp.signal_var)
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let (mut below, mut above) = (0, 0);
    for _ in 0..2000 {
        let d = &set.train[rng.random_range(0..set.train.len())];
        let row = rng.random_range(0..d.len());
        let phi = row as f64 / (d.len() - 1) as f64;
        let offset = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0);
        let p = d.positions()[row] + offset * 10f64.powf(rng.random_range(-3.0..0.5));
        let input = StepInput { position: p, frames: d.frames(), phi };
        common::step_against_reference(&policy, &model, (&mut ws, &mut out), &input);
        let floor = model.gains.variance_floor;
        for (v, s) in out.variance().iter().zip(&priors) {
            if *v <= floor * s {
                below += 1;
            } else {
                above += 1;
            }
        }
        all_floor.step(&mut ws, &input, &mut out).unwrap();
        without.step(&mut ws, &input, &mut out0).unwrap();
        assert_eq!(out.displacement(), out0.displacement(), "a floor at the prior");
    }
    assert!(below > 200 && above > 200, "frames below the floor {below}, above {above}");
}

/// Files keep the floor and refuse one outside 0..=1; a file written before it reads 0 (eq.
/// 10 as the paper has it, the default); training refuses what the file would.
#[test]
fn files_keep_the_floor_and_older_files_read_none() {
    let (model, old) = common::check_gain_in_files(
        "variance_floor",
        |g| &mut g.variance_floor,
        0.05,
        &[-0.1, 1.5, f64::NAN],
    );
    assert_eq!(model.gains.variance_floor, 0.0, "off by default");
    assert_eq!(TrainConfig::paper().gains.variance_floor, 0.0, "the paper's eq. 10");
    assert_eq!(old.gains.variance_floor, 0.0);
}
