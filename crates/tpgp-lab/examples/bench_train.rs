//! Training time per stage (benchmark, not a test).
//!
//! `cargo run --release -p tpgp-core --example bench_train [-- --scaling]`
//!
//! Prints one line per stage for the `two_frame` and `three_frame` sets (10 demonstrations), and
//! with `--scaling` the total for 25, 50 and 100 demonstrations of 2,000 samples each.

use std::time::Instant;

use nalgebra::Vector3;
use tpgp_core::align::interpolate;
use tpgp_core::demo::Demonstration;
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, generate};

/// Resample a demonstration to `n` samples over the same duration.
fn upsample(d: &Demonstration, n: usize) -> Demonstration {
    let (t0, t1) = (d.times()[0], d.times()[d.len() - 1]);
    let times: Vec<f64> = (0..n).map(|i| t0 + (t1 - t0) * i as f64 / (n - 1) as f64).collect();
    let positions: Vec<Vector3<f64>> =
        times.iter().map(|&t| interpolate(d.times(), d.positions(), t)).collect();
    Demonstration::new(d.dim(), times, positions, d.frames().to_vec()).expect("valid upsample")
}

fn main() {
    let scaling = std::env::args().any(|a| a == "--scaling");
    let config = TrainConfig::default();
    for task in [Task::TwoFrame, Task::ThreeFrame] {
        let set = generate(task, 10, 0, 7).unwrap();
        let start = Instant::now();
        let (_, report) = train(&set.train, &set.frame_names, &config).expect("training");
        let total = start.elapsed().as_secs_f64();
        for (stage, s) in &report.stages {
            println!("train task={task} stage=\"{stage}\" seconds={s:.4}");
        }
        println!("train task={task} total_seconds={total:.4} samples={}", report.samples);
    }
    if scaling {
        for n_demos in [25, 50, 100] {
            let set = generate(Task::TwoFrame, n_demos, 0, 7).unwrap();
            let demos: Vec<Demonstration> = set.train.iter().map(|d| upsample(d, 2000)).collect();
            let start = Instant::now();
            let (_, report) = train(&demos, &set.frame_names, &config).expect("training");
            let total = start.elapsed().as_secs_f64();
            let stages: Vec<String> =
                report.stages.iter().map(|(k, v)| format!("\"{k}\"={v:.3}")).collect();
            println!(
                "scaling demos={n_demos} samples_per_demo=2000 total_seconds={total:.3} {}",
                stages.join(" ")
            );
        }
    }
}
