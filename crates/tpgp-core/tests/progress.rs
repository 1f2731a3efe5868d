//! The progress rule on a trained model: with frames farther apart than in any demonstration,
//! the paper's eq. 18 can hold phi back for good (the rollout stops between two goals), the
//! bounded votes of `StepGains::monotone_phi` (the default) let it finish; and where the
//! bounded votes stop it, the least progress of `StepGains::min_progress` lets it go on.

mod common;

use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::evaluation::score;
use tpgp_lab::synth::{Shift, Task, generate, generate_shifted};

#[test]
fn far_frames_stall_the_papers_progress_and_not_the_bounded_one() {
    // Seed 23, far configurations 1-3: found by listing where the two rules differ
    // (two_frame, far, seeds 7-23); the paper's rule stopped at phi ~0.52 on all three (0.62
    // on configuration 1 since the classifier reads no variance change as staying certain).
    // Found without confidence-weighted blending (then the default); with it the paper's rule
    // also finishes configuration 2, so the blending is left at the paper's here. Since the
    // classifier's hand-over fix (issue 17) the paper's rule finishes configuration 2 anyway:
    // what must hold is that the bounded rule finishes every one and the paper's stalls on some.
    let set = generate(Task::TwoFrame, 10, 0, 23).unwrap();
    let mut config = TrainConfig::default();
    config.gains.confidence = 0.0;
    let (mut model, _) = train(&set.train, &set.frame_names, &config).unwrap();
    assert!(model.gains.monotone_phi, "on by default");
    let far = generate_shifted(Task::TwoFrame, Shift::Far, 4, 23).unwrap();
    let mut stalled = Vec::new();
    for (j, c) in far.iter().enumerate().skip(1) {
        let start = c.positions()[0];
        let mut ends = Vec::new();
        for monotone in [true, false] {
            model.gains.monotone_phi = monotone;
            let traj = rollout(&model, &start, c.frames(), &RolloutOptions::default()).unwrap();
            let phi = *traj.phi.last().unwrap();
            let steps = traj.positions.len() - 1;
            let success = score(&set, c, &traj.positions).success;
            if monotone {
                assert!(traj.phi.windows(2).all(|w| w[1] >= w[0] - 1e-15), "config {j}");
            }
            ends.push((phi, steps, success));
        }
        let [(phi_on, steps_on, ok_on), (phi_off, steps_off, ok_off)] = ends[..] else {
            unreachable!()
        };
        assert!(phi_on >= 1.0 && ok_on, "config {j}: bounded rule ends at phi {phi_on}");
        assert!(steps_on < model.max_steps, "config {j}: {steps_on} steps");
        // Stalled: out of steps short of the end, a goal missed (phi 0.52-0.62 so far).
        if phi_off < 1.0 && steps_off == model.max_steps && !ok_off {
            stalled.push(j);
        } else {
            assert!(phi_off >= 1.0, "config {j}: paper's rule ends at phi {phi_off} unstalled");
        }
    }
    assert!(!stalled.is_empty(), "the paper's rule stalled on none of the far configurations");
}

/// Letter, dev seed 29, far configuration 16 (found scanning dev seeds 22-41, the one far
/// miss): with the votes free to stop the progress, phi stops at 0.52 with the robot standing
/// 14 units from the letter (the attractor's target and the weights, fixed by phi, hold it
/// there, and the waiting votes never change) until the step cap. With the default least
/// progress it goes on, and the letter is written.
#[test]
fn least_progress_ends_a_stand_still_the_bounded_votes_cannot() {
    let (set, mut model) = common::default_model(Task::Letter, 0, 29);
    assert!(model.gains.min_progress > 0.0, "on by default");
    let far = generate_shifted(Task::Letter, Shift::Far, 20, 29).unwrap();
    let config = &far[16];
    let start = config.positions()[0];
    let cap = model.max_steps;
    let mut run = |least: f64| {
        model.gains.min_progress = least;
        let traj = rollout(&model, &start, config.frames(), &RolloutOptions::default()).unwrap();
        let steps = traj.positions.len() - 1;
        (*traj.phi.last().unwrap(), steps, score(&set, config, &traj.positions).success)
    };
    let (phi, steps, ok) = run(0.0);
    assert!(phi < 0.6 && steps == cap && !ok, "no stand-still: {phi} {steps} {ok}");
    let (phi, steps, ok) = run(TrainConfig::default().gains.min_progress);
    assert!(phi >= 1.0 && steps < cap && ok, "{phi} after {steps} steps, {ok}");
}

/// Files keep the least progress and refuse one outside 0..=1; a file written before it (no
/// such key) reads 0, so it rolls out as it did; training refuses what the file would.
#[test]
fn files_keep_the_least_progress_and_older_files_read_none() {
    common::check_gain_in_files(
        "min_progress",
        |g| &mut g.min_progress,
        0.25,
        &[-0.1, 1.5, f64::NAN],
    );
}
