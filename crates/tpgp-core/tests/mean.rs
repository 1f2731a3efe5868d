//! Local policies with an explicit mean function: the real-time step agrees with the
//! reference step (which evaluates every hat function), the model file keeps the mean, and far
//! from the data the local policy moves as its mean says instead of standing still.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::mean::MeanConfig;
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepInput};
use tpgp_core::testing::step_naive;
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, generate};

fn trained(task: Task) -> Model {
    let set = generate(task, 4, 0, 13).unwrap();
    // Without the attractor: these tests are about the mean function alone.
    let mut config = TrainConfig {
        mean: Some(MeanConfig::default()),
        attractor: None,
        ..TrainConfig::default()
    };
    config.gp.max_iter = 40;
    config.gp.inducing = 40;
    train(&set.train, &set.frame_names, &config).unwrap().0
}

#[test]
fn step_with_mean_agrees_with_the_reference_near_and_far_from_the_data() {
    for task in [Task::TwoFrame, Task::PickPlace] {
        let model = trained(task);
        assert!(model.local_policies.iter().all(|lp| lp.mean.is_some()));
        let set = generate(task, 1, 3, 14).unwrap();
        let policy = Policy::new(&model).unwrap();
        let mut ws = policy.workspace();
        let mut out = policy.output();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for demo in &set.test {
            for (i, p) in demo.positions().iter().enumerate().step_by(9) {
                for spread in [0.0, 1.0, 50.0] {
                    let mut p = *p;
                    p.x += spread * rng.random_range(-1.0..1.0);
                    p.y += spread * rng.random_range(-1.0..1.0);
                    let phi = i as f64 / demo.len() as f64 + rng.random_range(-0.1..0.1);
                    let input = StepInput { position: p, frames: demo.frames(), phi };
                    let want = step_naive(&model, &input).unwrap();
                    policy.step(&mut ws, &input, &mut out).unwrap();
                    for k in 0..3 {
                        let (a, b) = (out.displacement()[k], want.displacement[k]);
                        assert!((a - b).abs() <= 1e-11 * (1.0 + b.abs()), "{task}: {a} vs {b}");
                    }
                    assert!((out.phi() - want.phi).abs() <= 1e-11);
                }
            }
        }
    }
}

#[test]
fn the_model_file_keeps_the_mean_and_rejects_a_broken_one() {
    let model = trained(Task::TwoFrame);
    let back = Model::from_json(&model.to_json(), std::path::Path::new("m.json")).unwrap();
    assert_eq!(back, model);
    let mut broken = model.clone();
    if let Some(m) = broken.local_policies[0].mean.as_mut() {
        m.weights[3] = f64::NAN;
    }
    assert!(broken.validate().unwrap_err().to_string().contains("mean"));
    assert!(Policy::new(&broken).is_err());
    // Without a mean nothing is written: files stay what they were before means existed.
    let plain = Model {
        local_policies: model
            .local_policies
            .iter()
            .cloned()
            .map(|mut lp| {
                lp.mean = None;
                lp
            })
            .collect(),
        ..model
    };
    assert!(!plain.to_json().contains("\"mean\""));
}

/// Far from every demonstration the GP part vanishes, so the local displacement there is the
/// mean function itself (plus the variance term, switched off here).
#[test]
fn far_from_the_data_the_local_policy_follows_its_mean() {
    let mut model = trained(Task::TwoFrame);
    model.gains.p_v = 0.0;
    // The local policies unclipped: the largest speed margin accepted.
    model.gains.speed_margin = 1000.0;
    let frames = [tpgp_core::Pose::identity(), tpgp_core::Pose::planar(100.0, 100.0, 0.3).unwrap()];
    // All relevance on frame 1 at phi = 0.2, where it leads.
    let policy = Policy::new(&model).unwrap();
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let far = Vector3::new(40.0, -30.0, 0.0);
    let phi = 0.2;
    policy.step(&mut ws, &StepInput { position: far, frames: &frames, phi }, &mut out).unwrap();
    let mean1 = model.local_policies[0].mean.as_ref().unwrap().eval(&[far.x, far.y], phi);
    let mean2_input = frames[1].point_to_local(&far);
    let mean2 =
        model.local_policies[1].mean.as_ref().unwrap().eval(&[mean2_input.x, mean2_input.y], phi);
    let a = out.alpha();
    let d2 = frames[1].vector_to_world(&Vector3::new(mean2[0], mean2[1], 0.0));
    for k in 0..2 {
        let want = a[0] * mean1[k] + a[1] * d2[k];
        assert!(
            (out.displacement()[k] - want).abs() < 1e-9 * (1.0 + want.abs()),
            "{} vs {want}, limit {}",
            out.displacement()[k],
            policy.speed_limit() * policy.period()
        );
    }
    // And the frame-1 mean points back towards frame 1's origin during its approach.
    assert!(mean1[0] * far.x + mean1[1] * far.y < 0.0, "{mean1:?}");
}
