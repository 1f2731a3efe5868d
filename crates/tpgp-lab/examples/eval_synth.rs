//! Train on a synthetic task and report training and held-out metrics.
//!
//! `cargo run --release -p tpgp-core --example eval_synth -- TASK [SEED] [key=value ...]`
//!
//! Keys: p_v, p_phi, k_corr, inducing, gp_iter, lambda_g, cls_ls, prior, grid, folds,
//! disjoint (classifier share), threshold, normalise (0/1), speed (speed_weighting), tune (0/1), settle (tolerance). Used to choose defaults on a
//! validation seed, never on the seed of the shipped test sets.

use tpgp_core::rollout::{RolloutOptions, Settle, rollout};
use tpgp_core::train::{Split, TrainConfig};
use tpgp_core::tuning::{TuneConfig, TunedConfig, train_tuned};
use tpgp_lab::evaluation::{describe, score, summarise};
use tpgp_lab::synth::{Task, TaskSet, generate};

/// Share of configurations reached in order, after printing the metrics.
fn evaluate(
    model: &tpgp_core::model::Model,
    set: &TaskSet,
    test: bool,
    opts: &RolloutOptions,
) -> f64 {
    let demos = if test { &set.test } else { &set.train };
    let outcomes: Vec<_> = demos
        .iter()
        .map(|d| {
            let traj = rollout(model, &d.positions()[0], d.frames(), opts).expect("rollout");
            score(set, d, &traj.positions)
        })
        .collect();
    println!("{} {}", if test { "test " } else { "train" }, describe(&outcomes));
    summarise(&outcomes).success_rate
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let task: Task = args.first().map_or("two_frame", String::as_str).parse().expect("task");
    let seed: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut c = TrainConfig::default();
    let mut tune = None;
    let mut opts = RolloutOptions::default();
    for kv in args.iter().skip(2) {
        let (k, v) = kv.split_once('=').expect("key=value");
        let f: f64 = v.parse().expect("number");
        match k {
            "p_v" => c.gains.p_v = f,
            "p_phi" => c.gains.p_phi = f,
            "k_corr" => c.gains.k_corr = f as usize,
            "inducing" => c.gp.inducing = f as usize,
            "gp_iter" => c.gp.max_iter = f as usize,
            "lambda_g" => c.classifier.lambda_g = f,
            "cls_ls" => c.classifier.lengthscale = f,
            "prior" => c.classifier.prior_weight = f,
            "grid" => c.phi_grid = f as usize,
            "folds" => c.split = Split::CrossFit { folds: f as usize },
            "disjoint" => c.split = Split::Disjoint { classifier_share: f },
            "threshold" => c.align.threshold = f,
            "normalise" => c.normalise = f != 0.0,
            "speed" => c.speed_weighting = f,
            "tune" => tune = (f != 0.0).then(TuneConfig::default),
            "settle" => opts.settle = Some(Settle { tolerance: f, max_steps: 200 }),
            _ => panic!("unknown key {k}"),
        }
    }
    let set = generate(task, 10, 20, seed).unwrap();
    let t = std::time::Instant::now();
    let config = TunedConfig { train: c, tune };
    let (model, report, tuning) =
        train_tuned(&set.train, &set.frame_names, &config, &mut |_| {}).expect("train");
    println!(
        "trained in {:.2}s unvisited={:?}",
        t.elapsed().as_secs_f64(),
        report.unvisited_frames
    );
    if let Some(r) = &tuning {
        println!(
            "tuned in {:.2}s: {:?} loss {:.3} -> {:.3} success {:.2} -> {:.2}",
            r.seconds,
            r.gains,
            r.configured_loss,
            r.chosen_loss,
            r.configured_success,
            r.chosen_success
        );
    }
    let mut a = vec![0.0; model.frames()];
    let mut line = String::new();
    for k in 0..=10 {
        model.classifier.weights(k as f64 / 10.0, &mut a);
        line += &format!(
            " {:.1}:{:?}",
            k as f64 / 10.0,
            a.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>()
        );
    }
    println!("alpha{line}");
    // Weight of the first visited frame at phi = 0 (every demonstration heads there first) and
    // the largest weight of the irrelevant frame (frame 3 of two_frame_irrelevant) on phi.
    model.classifier.weights(0.0, &mut a);
    let first0 = a[0];
    let mut irrelevant = 0.0_f64;
    if task == Task::TwoFrameIrrelevant {
        for k in 0..=200 {
            model.classifier.weights(k as f64 / 200.0, &mut a);
            irrelevant = irrelevant.max(a[2]);
        }
    }
    let train_ok = evaluate(&model, &set, false, &opts);
    let test_ok = evaluate(&model, &set, true, &opts);
    println!(
        "summary {} {seed} train={train_ok:.2} test={test_ok:.2} first0={first0:.3} irrelevant={irrelevant:.3}",
        task.name()
    );
}
