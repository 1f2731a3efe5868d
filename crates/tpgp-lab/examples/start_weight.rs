//! Diagnostic: the classifier's largest weight on two_frame_irrelevant's irrelevant frame
//! (frame3) over phi, per seed, and its weights from phi 0 to 0.2 (default training).
//! `start_weight SEEDS` (e.g. `22-61` or `9,11`); env BIAS sets `classifier.bias_var`,
//! UNV `classifier.unvisited_offset`, LAMBDA_V `classifier.lambda_v`, SPEED
//! `speed_weighting`; TASK another task (then the weight is its last frame's), ALL prints the
//! weights up to phi 1.
use tpgp_core::train::{TrainConfig, train};
use tpgp_lab::synth::{Task, generate};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spec = args.first().map_or("22-30", |s| s.as_str());
    let seeds: Vec<u64> = if let Some((a, b)) = spec.split_once('-') {
        (a.parse().unwrap()..=b.parse().unwrap()).collect()
    } else {
        spec.split(',').map(|s| s.parse().unwrap()).collect()
    };
    let mut config = TrainConfig::default();
    if let Ok(c) = std::env::var("LAMBDA_V") {
        config.classifier.lambda_v = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("BIAS") {
        config.classifier.bias_var = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("UNV") {
        config.classifier.unvisited_offset = c.parse().unwrap();
    }
    if let Ok(c) = std::env::var("SPEED") {
        config.speed_weighting = c.parse().unwrap();
    }
    for seed in seeds {
        let task: Task =
            std::env::var("TASK").map_or(Task::TwoFrameIrrelevant, |t| t.parse().unwrap());
        let set = generate(task, 10, 20, seed).unwrap();
        let frames = set.frame_names.len();
        let (model, _) = train(&set.train, &set.frame_names, &config).unwrap();
        let mut a = vec![0.0; frames];
        let (mut worst, mut at) = (0.0f64, 0.0);
        let mut curve = String::new();
        for k in 0..=100 {
            let phi = k as f64 / 100.0;
            model.classifier.weights(phi, &mut a);
            if a[frames - 1] > worst {
                worst = a[frames - 1];
                at = phi;
            }
            if k % 5 == 0 && (k <= 20 || std::env::var("ALL").is_ok()) {
                let w: Vec<String> = a.iter().map(|v| format!("{v:.2}")).collect();
                curve += &format!(" {phi:.2}:[{}]", w.join(","));
            }
        }
        println!(
            "seed {seed}: {} max {worst:.3} at phi {at:.2} |{curve}",
            set.frame_names[frames - 1]
        );
    }
}
