//! `tpgp bench incremental`: adding one demonstration to a trained model
//! ([`tpgp_core::train::add_demonstrations`]) against training on all of them from scratch:
//! the time of each, and held-out success and Frechet of the grown model against the spread
//! of from-scratch models over training seeds (issue 21).

use std::time::Instant;

use anyhow::Context;
use clap::Args;
use tpgp_core::model::Model;
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::train::{TrainConfig, WARM_MAX_ITER, add_demonstrations, train};
use tpgp_lab::evaluation::{Outcome, score, summarise};
use tpgp_lab::synth::{Task, TaskSet, generate};

/// Arguments of `tpgp bench incremental`.
#[derive(Debug, Args)]
pub struct BenchIncrementalArgs {
    /// Synthetic tasks (two_frame, three_frame, ...).
    #[arg(long, value_delimiter = ',', default_values_t = [Task::TwoFrame, Task::ThreeFrame])]
    pub tasks: Vec<Task>,
    /// Seeds of the synthetic sets (docs/results.md says which seeds are for what).
    #[arg(long, value_delimiter = ',', default_values_t = [123u64, 124, 125], value_name = "SEEDS")]
    pub seeds: Vec<u64>,
    /// Demonstrations of the grown model: it is trained on one fewer and given the last.
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub train: usize,
    /// Held-out configurations per set.
    #[arg(long, default_value_t = 20, value_name = "N")]
    pub test: usize,
    /// Training seeds: each trains one model from scratch and one grown by the last
    /// demonstration, and the grown models are judged by the from-scratch ones' spread.
    #[arg(long, default_value_t = 5, value_name = "K")]
    pub train_seeds: u64,
    /// Optimiser iterations of each local GP's warm start.
    #[arg(long, default_value_t = WARM_MAX_ITER, value_name = "N")]
    pub warm_iter: usize,
}

/// Held-out success share and mean Frechet of `model` on `set`'s test configurations.
fn held_out(model: &Model, set: &TaskSet) -> anyhow::Result<(f64, f64)> {
    let outcomes = set
        .test
        .iter()
        .map(|demo| {
            let path =
                rollout(model, &demo.positions()[0], demo.frames(), &RolloutOptions::default())?;
            Ok(score(set, demo, &path.positions))
        })
        .collect::<anyhow::Result<Vec<Outcome>>>()?;
    let s = summarise(&outcomes);
    Ok((s.success_rate, s.frechet))
}

/// `(seconds, result)` of `f`.
fn timed<T>(f: impl FnOnce() -> T) -> (f64, T) {
    let clock = Instant::now();
    let out = f();
    (clock.elapsed().as_secs_f64(), out)
}

/// Mean and sample standard deviation.
fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var.sqrt())
}

/// One training seed's pair: from scratch on all, and the last demonstration added to a
/// model of the others trained with the same seed. `(seconds, success, Frechet)` each.
struct Pair {
    cold: (f64, f64, f64),
    added: (f64, f64, f64),
    /// Bytes the kept demonstrations add to the grown model's file.
    kept_bytes: usize,
}

fn pair(set: &TaskSet, seed: u64, warm_iter: usize) -> anyhow::Result<Pair> {
    let (names, n) = (&set.frame_names, set.train.len());
    let config = TrainConfig { seed, ..TrainConfig::default() };
    let (cold_s, trained) = timed(|| train(&set.train, names, &config));
    let (cold, _) = trained.context("from-scratch training")?;
    let (base, _) = train(&set.train[..n - 1], names, &config)
        .context("training on all but the last demonstration")?;
    let last = &set.train[n - 1..];
    let (add_s, added) = timed(|| add_demonstrations(&base, last, &config, warm_iter, &mut |_| {}));
    let (grown, _) = added.context("adding the last demonstration")?;
    let ((cs, cf), (gs, gf)) = (held_out(&cold, set)?, held_out(&grown, set)?);
    let bare = Model { demonstrations: None, ..grown.clone() };
    let kept_bytes = grown.to_json().len() - bare.to_json().len();
    Ok(Pair { cold: (cold_s, cs, cf), added: (add_s, gs, gf), kept_bytes })
}

/// Run the benchmark and print one row per task and seed, then the totals.
pub fn run(args: &BenchIncrementalArgs) -> anyhow::Result<()> {
    if args.train < 3 || args.test == 0 || args.train_seeds < 2 || args.warm_iter == 0 {
        crate::usage!(
            "--train must be at least 3, --train-seeds at least 2, and --test and --warm-iter at least 1"
        );
    }
    println!(
        "incremental training: per set and training seed 0..{}, a model trained from scratch on {} demonstrations against one trained on the first {} with the last added ({} warm-start iterations); {} held out",
        args.train_seeds,
        args.train,
        args.train - 1,
        args.warm_iter,
        args.test
    );
    println!(
        "{:<12} {:>5} {:>8} {:>7} {:>7}  {:>9} {:>9}  {:>15} {:>15} {:>7} {:>8}",
        "task",
        "seed",
        "cold s",
        "add s",
        "ratio",
        "success",
        "added",
        "cold Frechet",
        "added",
        "within",
        "kept KB"
    );
    let (mut ratios, mut within, mut rows) = (Vec::new(), 0, 0);
    for &task in &args.tasks {
        for &seed in &args.seeds {
            let set = generate(task, args.train, args.test, seed)
                .with_context(|| format!("{task} seed {seed}"))?;
            let pairs = (0..args.train_seeds)
                .map(|s| pair(&set, s, args.warm_iter))
                .collect::<anyhow::Result<Vec<Pair>>>()?;
            let col = |f: fn(&Pair) -> f64| pairs.iter().map(f).collect::<Vec<f64>>();
            let (cold_s, add_s) = (mean_sd(&col(|p| p.cold.0)).0, mean_sd(&col(|p| p.added.0)).0);
            let (cs, gs) = (mean_sd(&col(|p| p.cold.1)).0, mean_sd(&col(|p| p.added.1)).0);
            let cold_f = col(|p| p.cold.2);
            let (cf, cf_sd) = mean_sd(&cold_f);
            let (gf, gf_sd) = mean_sd(&col(|p| p.added.2));
            let worst = cold_f.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            // Within the seed-to-seed spread: success as high, mean Frechet at most the worst
            // from-scratch seed's.
            let inside = gs >= cs && gf <= worst;
            within += usize::from(inside);
            rows += 1;
            ratios.push(cold_s / add_s);
            let kept_kb = pairs[0].kept_bytes as f64 / 1e3;
            println!(
                "{:<12} {:>5} {:>8.3} {:>7.3} {:>6.1}x  {:>9.3} {:>9.3}  {:>7.3} +- {:<5.3} {:>7.3} +- {:<5.3} {:>7} {:>8.0}",
                task.to_string(),
                seed,
                cold_s,
                add_s,
                cold_s / add_s,
                cs,
                gs,
                cf,
                cf_sd,
                gf,
                gf_sd,
                if inside { "yes" } else { "no" },
                kept_kb
            );
        }
    }
    ratios.sort_by(f64::total_cmp);
    println!(
        "speed-up (mean from-scratch time over mean adding time): min {:.1}x, median {:.1}x; within the from-scratch spread (mean success as high, mean Frechet at most the worst training seed's) on {within}/{rows} sets",
        ratios.first().copied().unwrap_or(f64::NAN),
        ratios.get(ratios.len() / 2).copied().unwrap_or(f64::NAN),
    );
    println!(
        "success: mean held-out share over the training seeds; Frechet: mean +- sample SD over them; kept KB: what the kept demonstrations add to a model file of {} demonstrations (JSON)",
        args.train
    );
    Ok(())
}
