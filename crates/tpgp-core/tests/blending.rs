//! Confidence-weighted blending (`gains.confidence`): the real-time step agrees with the
//! reference step, the blended weights follow their closed form from the classifier's weights
//! and the reported variances, 0 leaves the paper's blending untouched, and the model file
//! keeps the exponent (and leaves it out when it is 0, so older files are unchanged).

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tpgp_core::model::Model;
use tpgp_core::policy::{Policy, StepInput};
use tpgp_core::testing::step_naive;
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, generate};

fn trained(task: Task, confidence: f64) -> Model {
    let set = generate(task, 4, 0, 13).unwrap();
    let mut config = TrainConfig::default();
    config.gp.max_iter = 40;
    config.gp.inducing = 40;
    config.gains.confidence = confidence;
    train(&set.train, &set.frame_names, &config).unwrap().0
}

/// Random states along, near and far from a held-out demonstration.
fn states(task: Task) -> Vec<(Vector3<f64>, Vec<tpgp_core::Pose>, f64)> {
    let set = generate(task, 1, 2, 14).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut out = Vec::new();
    for demo in &set.test {
        for (i, p) in demo.positions().iter().enumerate().step_by(7) {
            for spread in [0.0, 1.0, 50.0] {
                let mut p = *p;
                p.x += spread * rng.random_range(-1.0..1.0);
                p.y += spread * rng.random_range(-1.0..1.0);
                let phi = i as f64 / demo.len() as f64 + rng.random_range(-0.1..0.1);
                out.push((p, demo.frames().to_vec(), phi));
            }
        }
    }
    out
}

/// The prior variance S_m of frame m's local GP.
fn prior(model: &Model, m: usize) -> f64 {
    let gp = &model.local_policies[m].gp;
    gp.output_scale * gp.output_scale * gp.signal_var
}

/// Without a cap and with the default training's (`gains.confidence_cap`: the variance is
/// floored at prior / cap, so no frame's weight rises above cap^beta times its classifier
/// weight).
#[test]
fn blended_step_agrees_with_the_reference_and_the_closed_form() {
    for task in [Task::TwoFrame, Task::ThreeFrame, Task::PickPlace] {
        let beta = 1.5;
        let fitted = trained(task, beta);
        assert_eq!(fitted.gains.confidence, beta);
        let default_cap = fitted.gains.confidence_cap;
        assert!(default_cap > 0.0, "the default training bounds the blending");
        for cap in [0.0, default_cap] {
            let mut model = fitted.clone();
            model.gains.confidence_cap = cap;
            let policy = Policy::new(&model).unwrap();
            let mut ws = policy.workspace();
            let mut out = policy.output();
            let mut classifier = vec![0.0; model.frames()];
            let (mut moved, mut bound) = (0, 0);
            for (p, frames, phi) in states(task) {
                let input = StepInput { position: p, frames: &frames, phi };
                let want = step_naive(&model, &input).unwrap();
                policy.step(&mut ws, &input, &mut out).unwrap();
                // The two compute the variance S - kQk in different orders; near the data it
                // cancels to ~1e-11 relative, and the weights carry that to the power beta, so
                // the tolerance is wider than the unblended step's 1e-11.
                for k in 0..3 {
                    let (a, b) = (out.displacement()[k], want.displacement[k]);
                    assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{task}: {a} vs {b}");
                }
                assert!((out.phi() - want.phi).abs() <= 1e-9, "{task}");
                // alpha'_m / alpha'_n = alpha_m / alpha_n * (S_m / Sigma_m)^beta / (S_n / Sigma_n)^beta
                model.classifier.weights(phi.clamp(0.0, 1.0), &mut classifier);
                let precision = |m: usize| {
                    let s = prior(&model, m);
                    let floor = if cap > 0.0 { s / cap } else { s * 1e-12 };
                    (s / out.variance()[m].max(floor)).powf(beta)
                };
                let raw: Vec<f64> =
                    (0..model.frames()).map(|m| classifier[m] * precision(m)).collect();
                let total: f64 = raw.iter().sum();
                for (m, r) in raw.iter().enumerate() {
                    let expected = r / total;
                    let a = out.alpha()[m];
                    assert!((a - expected).abs() <= 1e-12, "{task} frame {m}: {a} vs {expected}");
                    // Against the reference's own variance: see above.
                    let b = want.alpha[m];
                    assert!((b - expected).abs() <= 1e-9, "{task} frame {m}: {b} vs {expected}");
                    if cap > 0.0 {
                        let c = classifier[m];
                        assert!(
                            a <= cap.powf(beta) * c * (1.0 + 1e-9) + 1e-300,
                            "{task} frame {m}, cap {cap}: {a} vs {c}"
                        );
                        bound += usize::from(out.variance()[m] < prior(&model, m) / cap);
                    }
                }
                assert!((out.alpha().iter().sum::<f64>() - 1.0).abs() <= 1e-12);
                if (0..model.frames()).any(|m| (out.alpha()[m] - classifier[m]).abs() > 1e-3) {
                    moved += 1;
                }
            }
            // The exponent must change the weights somewhere and the cap must bind somewhere,
            // or the test proves nothing.
            assert!(moved > 0, "{task}, cap {cap}: blending never moved a weight");
            assert!(cap == 0.0 || bound > 0, "{task}: no variance below prior / cap {cap}");
        }
    }
}

#[test]
fn zero_confidence_is_the_paper_blending_and_files_keep_the_exponent() {
    let model = trained(Task::TwoFrame, 0.0);
    let policy = Policy::new(&model).unwrap();
    let mut ws = policy.workspace();
    let mut out = policy.output();
    let mut classifier = vec![0.0; model.frames()];
    for (p, frames, phi) in states(Task::TwoFrame) {
        policy.step(&mut ws, &StepInput { position: p, frames: &frames, phi }, &mut out).unwrap();
        model.classifier.weights(phi.clamp(0.0, 1.0), &mut classifier);
        assert_eq!(out.alpha(), &classifier[..], "beta = 0 must not touch the weights");
    }
    // Version 2 files write every gain (version 1 files without it load as 0, the paper's
    // blending: tests/golden.rs).
    let json = model.to_json();
    assert!(json.contains("\"confidence\":0.0"), "the exponent is in the file");
    let mut on = model.clone();
    on.gains.confidence = 0.75;
    let back = Model::from_json(&on.to_json(), std::path::Path::new("m.json")).unwrap();
    assert_eq!(back.gains.confidence, 0.75);
    let mut bad = model.clone();
    bad.gains.confidence = -1.0;
    let err = Model::from_json(&bad.to_json(), std::path::Path::new("m.json")).unwrap_err();
    assert!(err.to_string().contains("confidence"), "{err}");
    let mut config = TrainConfig::default();
    config.gains.confidence = f64::NAN;
    let set = generate(Task::TwoFrame, 2, 0, 1).unwrap();
    let err = train(&set.train, &set.frame_names, &config).unwrap_err();
    assert!(err.to_string().contains("gains.confidence"), "{err}");
}

/// Files keep the cap, and refuse a negative one and a constant per frame that does not match
/// the frames (the classifier's `bias_var` option writes one).
#[test]
fn files_keep_the_cap_and_refuse_bad_ones() {
    let model = trained(Task::TwoFrame, 1.0);
    let path = std::path::Path::new("m.json");
    let mut capped = model.clone();
    capped.gains.confidence_cap = 7.0;
    assert_eq!(Model::from_json(&capped.to_json(), path).unwrap().gains.confidence_cap, 7.0);
    let mut bad = model.clone();
    bad.gains.confidence_cap = -1.0;
    let err = Model::from_json(&bad.to_json(), path).unwrap_err();
    assert!(err.to_string().contains("gains.confidence_cap"), "{err}");
    let mut bad = model.clone();
    bad.classifier.bias = vec![0.0; model.frames() + 1];
    let err = Model::from_json(&bad.to_json(), path).unwrap_err();
    assert!(err.to_string().contains("classifier.bias"), "{err}");
    // Training refuses a cap the file would refuse.
    let mut config = TrainConfig::default();
    config.gains.confidence_cap = 1e13;
    let set = generate(Task::TwoFrame, 2, 0, 1).unwrap();
    let err = train(&set.train, &set.frame_names, &config).unwrap_err();
    assert!(err.to_string().contains("gains.confidence_cap"), "{err}");
}
