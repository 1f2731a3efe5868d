//! Fit the TP-GMM baseline on a synthetic task and report training and held-out metrics for
//! GMR and LQR reproduction.
//!
//! `cargo run --release -p tpgp-core --example eval_tpgmm -- TASK [SEED] [key=value ...]`
//!
//! Keys: k (components), reg, r (control_cost), init (0 time bins, 1 k-means), start (0/1,
//! start frame), vel (0/1, LQR tracks velocity), steps, iter, tol, ntest. Defaults are chosen on validation seeds (1-3), never on
//! the seeds of the shipped test sets (0 and 7).

use tpgp_lab::baseline::{Init, Reproduction, TpGmm, TpGmmConfig};
use tpgp_lab::evaluation::{describe, score};
use tpgp_lab::synth::{Task, TaskSet, generate};

fn evaluate(model: &TpGmm, set: &TaskSet, test: bool, method: Reproduction) {
    let demos = if test { &set.test } else { &set.train };
    let outcomes: Vec<_> = demos
        .iter()
        .enumerate()
        .map(|(i, d)| {
            // A failed reproduction scores as an empty path: infinitely far from every goal.
            let path = model.reproduce(&d.positions()[0], d.frames(), method).unwrap_or_else(|e| {
                println!("  reproduce {i}: {e}");
                Vec::new()
            });
            score(set, d, &path)
        })
        .collect();
    println!("{method:?} {} {}", if test { "test " } else { "train" }, describe(&outcomes));
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let task: Task = args.first().map_or("two_frame", String::as_str).parse().expect("task");
    let seed: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1);
    let mut c = TpGmmConfig::default();
    let mut ntest = 20;
    for kv in args.iter().skip(2) {
        let (k, v) = kv.split_once('=').expect("key=value");
        let f: f64 = v.parse().expect("number");
        match k {
            "k" => c.components = f as usize,
            "reg" => c.reg = f,
            "r" => c.control_cost = f,
            "init" => c.init = if f > 0.0 { Init::KMeans } else { Init::TimeBins },
            "start" => c.start_frame = f > 0.0,
            "vel" => c.track_velocity = f > 0.0,
            "steps" => c.steps = Some(f as usize),
            "iter" => c.max_iter = f as usize,
            "tol" => c.tol = f,
            "ntest" => ntest = f as usize,
            _ => panic!("unknown key {k}"),
        }
    }
    let set = generate(task, 10, ntest, seed).expect("synth");
    let t = std::time::Instant::now();
    let model = TpGmm::fit(&set.train, &c).expect("fit");
    let info = model.fit_info();
    println!(
        "{task} seed {seed}: K={} fit {:.3}s, {} EM iterations, converged={}, ll={:.1}",
        model.components(),
        t.elapsed().as_secs_f64(),
        info.iterations,
        info.converged,
        info.log_likelihood.last().copied().unwrap_or(f64::NAN)
    );
    for method in [Reproduction::Gmr, Reproduction::Lqr] {
        evaluate(&model, &set, false, method);
        evaluate(&model, &set, true, method);
    }
}
