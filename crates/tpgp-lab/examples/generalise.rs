//! Held-out and out-of-distribution success of TPGP configurations (and TP-GMM) over several
//! seeds: the measurement behind the training defaults of the generalisation work.
//!
//! `cargo run --release -p tpgp-core --example generalise -- SEEDS TASKS [VARIANT ...]`
//!
//! SEEDS like `1-6` or `1,2,3` (never 0 or 7: the shipped data and the tests' seed), TASKS
//! like `two_frame,three_frame` or `all`. Each VARIANT is `name:key=value,key=value` with keys
//! mean (0/1), knots, ridge, smooth, p_v, p_phi, k_corr, normalise, lambda_g, confidence
//! (`gains.confidence`), monotone (0/1, `gains.monotone_phi`), gate (`gains.gate`), vfloor
//! (`gains.variance_floor`), fade (`gains.variance_fade`), hold (0/1, `gains.hold_at_end`), speed (`speed_weighting`),
//! tune (0/1: gains by validation, `TuneConfig::default()`), attractor (its gain; 0 switches
//! it off; put it before knots_a, floor and ff, which it resets), knots_a (its knots), floor
//! (its `relevance_floor`), ff (its `feedforward`), lambda_v (the classifier's uncertainty
//! cost), bias (the classifier's `bias_var`), unvisited (its `unvisited_offset`), cap
//! (`gains.confidence_cap`), vchange (0: g along the demonstration, the paper's; 1: along the
//! prediction),
//! departure (0/1: departure knots), refit (0: cross-fitting refits q(u) only; 1: everything,
//! `FoldRefit::Full`), prior (the classifier's `prior_weight`), dwell
//! (`dwell_speed_share`), disjoint (0: cross-fitting; else the disjoint split's classifier
//! share). Column `ua` is the largest relevance weight a frame without a goal gets along any
//! rollout of the static sets (`-` when every frame has a goal or for TP-GMM). `tpgmm` is the baseline; a variant named
//! `paper` starts from `TrainConfig::paper()` instead of the default (its keys
//! then change that). Without variants: `default` and `tpgmm`.
//! The gains a tuned variant chose are written to stderr.

use tpgp_core::attractor::AttractorConfig;
use tpgp_core::demo::Demonstration;
use tpgp_core::mean::MeanConfig;
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::train::TrainConfig;
use tpgp_core::tuning::{TuneConfig, TunedConfig, train_tuned};
use tpgp_lab::baseline::{Reproduction, TpGmm, TpGmmConfig};
use tpgp_lab::evaluation::{
    Outcome, TPGMM_REPLANS, score, score_moving, summarise, tpgmm_moving, tpgp_moving,
};
use tpgp_lab::synth::{
    MovingConfiguration, Shift, Task, TaskSet, generate, generate_moving, generate_shifted,
};

enum Method {
    Tpgp(Box<TunedConfig>),
    TpGmm,
}

fn parse_variant(spec: &str) -> (String, Method) {
    let (name, keys) = spec.split_once(':').unwrap_or((spec, ""));
    if name == "tpgmm" {
        return (name.into(), Method::TpGmm);
    }
    // `paper` starts from the paper-faithful preset, anything else from the default.
    let mut c = if name == "paper" { TrainConfig::paper() } else { TrainConfig::default() };
    let mut tune = None;
    for kv in keys.split(',').filter(|s| !s.is_empty()) {
        let (k, v) = kv.split_once('=').expect("key=value");
        let f: f64 = v.parse().expect("number");
        match k {
            "mean" => c.mean = (f != 0.0).then(MeanConfig::default),
            "knots" => c.mean.get_or_insert_with(MeanConfig::default).knots = f as usize,
            "ridge" => c.mean.get_or_insert_with(MeanConfig::default).ridge = f,
            "smooth" => c.mean.get_or_insert_with(MeanConfig::default).smooth = f,
            "p_v" => c.gains.p_v = f,
            "p_phi" => c.gains.p_phi = f,
            "k_corr" => c.gains.k_corr = f as usize,
            "normalise" => c.normalise = f != 0.0,
            "lambda_g" => c.classifier.lambda_g = f,
            "lambda_v" => c.classifier.lambda_v = f,
            "bias" => c.classifier.bias_var = f,
            "unvisited" => c.classifier.unvisited_offset = f,
            "vchange" => {
                c.classifier.variance_change = if f == 0.0 {
                    tpgp_core::classifier::VarianceChange::Demonstration
                } else {
                    tpgp_core::classifier::VarianceChange::Prediction
                }
            }
            "departure" => c.align.departure = f != 0.0,
            "refit" => {
                c.fold_refit = if f == 0.0 {
                    tpgp_core::train::FoldRefit::Posterior
                } else {
                    tpgp_core::train::FoldRefit::Full
                }
            }
            "prior" => c.classifier.prior_weight = f,
            "dwell" => c.dwell_speed_share = f,
            "disjoint" => {
                c.split = if f == 0.0 {
                    tpgp_core::train::Split::CrossFit { folds: 5 }
                } else {
                    tpgp_core::train::Split::Disjoint { classifier_share: f }
                }
            }
            "confidence" => c.gains.confidence = f,
            "cap" => c.gains.confidence_cap = f,
            "monotone" => c.gains.monotone_phi = f != 0.0,
            "gate" => c.gains.gate = f,
            "vfloor" => c.gains.variance_floor = f,
            "fade" => c.gains.variance_fade = f,
            "hold" => c.gains.hold_at_end = f != 0.0,
            "speed" => c.speed_weighting = f,
            "tune" => tune = (f != 0.0).then(TuneConfig::default),
            "attractor" => {
                c.attractor = (f != 0.0).then(AttractorConfig::default);
                c.gains.pull = f;
            }
            "knots_a" => {
                c.attractor.get_or_insert_with(AttractorConfig::default).knots = f as usize
            }
            "floor" => c.gains.relevance_floor = f,
            "ff" => c.gains.feedforward = f,
            _ => panic!("unknown key {k}"),
        }
    }
    (name.into(), Method::Tpgp(Box::new(TunedConfig { train: c, tune })))
}

/// Outcomes per static set of `configs`, then one entry for the moving set `moving`.
fn run(
    method: &Method,
    set: &TaskSet,
    configs: &[&[Demonstration]],
    moving: &[MovingConfiguration],
    unvisited_alpha: &mut f64,
) -> Vec<Vec<Outcome>> {
    let unvisited: Vec<usize> =
        (0..set.frame_names.len()).filter(|m| set.goals.iter().all(|g| g.frame != *m)).collect();
    enum Fitted {
        Tpgp(Box<tpgp_core::model::Model>),
        TpGmm(TpGmm),
    }
    let fitted = match method {
        Method::Tpgp(c) => {
            let (model, _, tuning) =
                train_tuned(&set.train, &set.frame_names, c, &mut |_| {}).expect("train");
            if let Some(t) = &tuning {
                eprintln!(
                    "{}: tuned {:?} loss {:.3} -> {:.3} in {:.1}s",
                    set.task.name(),
                    t.gains,
                    t.configured_loss,
                    t.chosen_loss,
                    t.seconds
                );
            }
            Fitted::Tpgp(Box::new(model))
        }
        Method::TpGmm => {
            Fitted::TpGmm(TpGmm::fit(&set.train, &TpGmmConfig::default()).expect("fit"))
        }
    };
    let on_moving: Vec<Outcome> = moving
        .iter()
        .map(|c| {
            let (path, times) = match &fitted {
                Fitted::Tpgp(m) => {
                    let (traj, times) = tpgp_moving(m, c).expect("rollout");
                    (traj.positions, times)
                }
                Fitted::TpGmm(g) => tpgmm_moving(g, c, TPGMM_REPLANS).expect("reproduce"),
            };
            score_moving(set, c, &path, &times)
        })
        .collect();
    let mut out: Vec<Vec<Outcome>> = configs
        .iter()
        .map(|cs| {
            cs.iter()
                .map(|d| {
                    let start = d.positions()[0];
                    let path = match &fitted {
                        Fitted::Tpgp(m) => {
                            let r = rollout(m, &start, d.frames(), &RolloutOptions::default())
                                .expect("rollout");
                            for a in &r.alpha {
                                for &u in &unvisited {
                                    *unvisited_alpha = unvisited_alpha.max(a[u]);
                                }
                            }
                            r.positions
                        }
                        Fitted::TpGmm(g) => {
                            g.reproduce(&start, d.frames(), Reproduction::Lqr).expect("reproduce")
                        }
                    };
                    score(set, d, &path)
                })
                .collect()
        })
        .collect();
    out.push(on_moving);
    out
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seeds: Vec<u64> = match args.first().map(String::as_str).unwrap_or("1-3").split_once('-') {
        Some((a, b)) => (a.parse().unwrap()..=b.parse().unwrap()).collect(),
        None => args[0].split(',').map(|s| s.parse().unwrap()).collect(),
    };
    assert!(!seeds.contains(&0) && !seeds.contains(&7), "seeds 0 and 7 are not for tuning");
    let tasks: Vec<Task> = match args.get(1).map(String::as_str).unwrap_or("all") {
        "all" => Task::ALL.to_vec(),
        list => list.split(',').map(|t| t.parse().unwrap()).collect(),
    };
    let specs: Vec<String> =
        if args.len() > 2 { args[2..].to_vec() } else { vec!["default".into(), "tpgmm".into()] };
    let variants: Vec<(String, Method)> = specs.iter().map(|s| parse_variant(s)).collect();
    println!(
        "{:<22} {:<14} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6}  {:>7} {:>7} {:>5}",
        "task",
        "method",
        "train",
        "test",
        "far",
        "close",
        "start",
        "rot",
        "move",
        "fr_test",
        "fe_ood",
        "ua"
    );
    for task in &tasks {
        for (name, method) in &variants {
            let mut pooled: Vec<Vec<Outcome>> = vec![Vec::new(); 2 + Shift::ALL.len()];
            let mut ua = -1.0f64;
            for &seed in &seeds {
                let set = generate(*task, 10, 20, seed).unwrap();
                let shifted: Vec<Vec<Demonstration>> = Shift::ALL
                    .iter()
                    .filter(|s| !s.is_moving())
                    .map(|s| {
                        if s.applies_to(*task) {
                            generate_shifted(*task, *s, 20, seed).unwrap()
                        } else {
                            Vec::new()
                        }
                    })
                    .collect();
                let mut configs: Vec<&[Demonstration]> = vec![&set.train, &set.test];
                configs.extend(shifted.iter().map(Vec::as_slice));
                let moving = generate_moving(*task, 20, seed).unwrap();
                for (p, o) in pooled.iter_mut().zip(run(method, &set, &configs, &moving, &mut ua)) {
                    p.extend(o);
                }
            }
            let rate = |o: &[Outcome]| {
                if o.is_empty() {
                    "-".to_string()
                } else {
                    format!("{:.2}", summarise(o).success_rate)
                }
            };
            let ood: Vec<Outcome> = pooled[2..].iter().flatten().cloned().collect();
            println!(
                "{:<22} {:<14} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6}  {:>7.3} {:>7.3} {:>5}",
                task.name(),
                name,
                rate(&pooled[0]),
                rate(&pooled[1]),
                rate(&pooled[2]),
                rate(&pooled[3]),
                rate(&pooled[4]),
                rate(&pooled[5]),
                rate(&pooled[6]),
                summarise(&pooled[1]).frechet,
                summarise(&ood).final_error,
                if ua >= 0.0 { format!("{ua:.2}") } else { "-".into() },
            );
        }
    }
}
