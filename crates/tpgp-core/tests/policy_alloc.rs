//! After warm-up, stepping a policy performs no heap allocation (counted by a global allocator).
//!
//! Its own test binary: the counting allocator replaces the global one for everything here.

use nalgebra::Vector3;
use tpgp_core::Pose;
use tpgp_core::policy::{Policy, StepInput, StepOutput};
use tpgp_core::rollout::{RolloutOptions, Run, drive};
use tpgp_core::testing::{
    CountingAlloc, allocations, random_frames, random_model, random_training_positions,
};

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// States around the training data with frames that drift over time.
fn states(
    dim: usize,
    frames: usize,
    n: usize,
    seed: u64,
    count: usize,
) -> Vec<(Vector3<f64>, Vec<Pose>, f64)> {
    let base = random_frames(dim, frames, seed);
    let train = random_training_positions(dim, n, seed);
    (0..count)
        .map(|i| {
            let (p, phi) = train[(i * 7919) % n];
            let w = i as f64 * 1e-3;
            let jitter =
                Vector3::new(0.03 * w.sin(), 0.03 * w.cos(), if dim == 3 { 0.02 } else { 0.0 });
            let poses = base
                .iter()
                .map(|pose| Pose { translation: pose.translation + 0.5 * jitter, ..*pose })
                .collect();
            (p + jitter, poses, phi + 0.02 * w.sin())
        })
        .collect()
}

fn check(dim: usize, frames: usize, inducing: usize, n: usize, confidence: f64) {
    let mut model = random_model(dim, frames, inducing, n, 3);
    model.gains.confidence = confidence;
    // At a controller's period (a 50th of a grid step), orientation and gripper channels on.
    let policy = Policy::with_period(&model, model.grid_period() / 50.0).unwrap();
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let states = states(dim, frames, n, 3, 10_000);
    for (p, poses, phi) in states.iter().take(100) {
        policy
            .step(&mut ws, &StepInput { position: *p, frames: poses, phi: *phi }, &mut out)
            .unwrap();
    }
    let mut poses = states[0].1.clone();
    let before = allocations();
    let mut checksum = 0.0;
    for (p, poses, phi) in &states {
        let input = StepInput { position: *p, frames: poses, phi: *phi };
        if policy.step(&mut ws, &input, &mut out).is_ok() {
            checksum += out.displacement().norm() + out.phi();
        }
    }
    // An error path must not allocate either.
    let bad =
        StepInput { position: Vector3::new(f64::NAN, 0.0, 0.0), frames: &states[0].1, phi: 0.0 };
    assert!(policy.step(&mut ws, &bad, &mut out).is_err());
    let options = RolloutOptions { max_steps: Some(500), ..RolloutOptions::default() };
    let run = Run { start: states[0].0, min_steps: 0, options };
    let on_row = |_: &Vector3<f64>, _: f64, o: &StepOutput| checksum += o.phi();
    let summary = drive(&policy, (&mut ws, &mut out), &mut poses, |_, _| {}, &run, on_row).unwrap();
    let after = allocations();
    assert!(checksum.is_finite() && summary.steps > 0);
    assert_eq!(after - before, 0, "dim {dim}: {} allocations in 10,000 steps", after - before);
}

#[test]
fn ten_thousand_steps_allocate_nothing() {
    // Sanity: the counter sees allocations on this thread.
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 64]);
    assert!(allocations() > before && v.len() == 64);
    check(2, 2, 100, 2000, 0.0);
    check(3, 3, 200, 10_000, 0.0);
    // Confidence-weighted blending on: the same guarantee.
    check(2, 2, 100, 2000, 1.0);
    check(3, 3, 200, 10_000, 1.0);
}

#[test]
fn steps_at_the_phase_gate_allocate_nothing() {
    // A trained via-point model (three_frame, dev seed 1) has gates; states just short of the
    // first gate, near to far from its goal, so the gate holds (its way out checked) or the
    // robot is near enough.
    let set = tpgp_lab::synth::generate(tpgp_lab::synth::Task::ThreeFrame, 6, 0, 1).unwrap();
    let config = tpgp_core::train::TrainConfig::default();
    let (model, _) = tpgp_core::train::train(&set.train, &set.frame_names, &config).unwrap();
    let policy = Policy::new(&model).unwrap();
    let gate = policy.gates().first().cloned().expect("a gate");
    let (mut ws, mut out) = (policy.workspace(), policy.output());
    let poses = set.train[0].frames().to_vec();
    let goal = poses[gate.frame].point_to_world(&gate.goal);
    let states: Vec<(Vector3<f64>, f64)> = (0..2000)
        .map(|i| {
            let angle = i as f64 * 0.37;
            let reach = gate.radius * (i % 50) as f64;
            let p = goal + reach * Vector3::new(angle.cos(), angle.sin(), 0.0);
            (p, gate.phi - 1e-4 * (i % 7) as f64)
        })
        .collect();
    let before = allocations();
    let mut held = 0;
    for (p, phi) in &states {
        let input = StepInput { position: *p, frames: &poses, phi: *phi };
        policy.step(&mut ws, &input, &mut out).unwrap();
        held += usize::from(out.phi() == gate.phi);
    }
    let after = allocations();
    assert!(held > 100 && held < states.len(), "held {held} of {}", states.len());
    assert_eq!(after - before, 0, "{} allocations at the gate", after - before);
}
