//! `tpgp synth`: synthetic demonstration sets as ROS 2 MCAP files.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use serde_json::json;
use tpgp_core::Demonstration;
use tpgp_core::mcap::{Ros2WriteOptions, write_demonstration_ros2};
use tpgp_lab::synth::{Task, generate};

use crate::progress;

/// Arguments of `tpgp synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Task: two_frame, three_frame, two_frame_irrelevant, letter or pick_place.
    #[arg(value_parser = parse_task)]
    pub task: Task,
    /// Output directory; train/ and test/ are created inside it.
    #[arg(short, long, value_name = "DIR")]
    pub output: PathBuf,
    /// Training demonstrations.
    #[arg(long = "train", default_value_t = 10, value_name = "N")]
    pub n_train: usize,
    /// Held-out test demonstrations.
    #[arg(long = "test", default_value_t = 20, value_name = "M")]
    pub n_test: usize,
    /// Seed of the generator.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

fn parse_task(s: &str) -> Result<Task, String> {
    s.parse::<Task>().map_err(|e| e.to_string())
}

/// One recording per demonstration, ten minutes apart in absolute time.
fn write_set(
    dir: &Path,
    demos: &[Demonstration],
    frame_names: &[String],
    bar: &indicatif::ProgressBar,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{}: cannot create directory", dir.display()))?;
    for (i, d) in demos.iter().enumerate() {
        let path = dir.join(format!("demo_{i:03}.mcap"));
        let options = Ros2WriteOptions {
            start_ns: 1_700_000_000_000_000_000 + i as i64 * 600_000_000_000,
            ..Default::default()
        };
        write_demonstration_ros2(&path, d, frame_names, &options)?;
        bar.inc(1);
    }
    Ok(())
}

/// Most demonstrations per split: a set is generated in memory before it is written (about
/// 100 KB per demonstration), so a mistyped count must not take the machine's memory.
const MAX_DEMOS: usize = 10_000;

/// Run `tpgp synth`.
pub fn run(args: &SynthArgs, quiet: bool) -> anyhow::Result<()> {
    for (flag, n) in [("--train", args.n_train), ("--test", args.n_test)] {
        if n > MAX_DEMOS {
            crate::usage!("{flag} {n} is more than {MAX_DEMOS} demonstrations");
        }
    }
    let set = generate(args.task, args.n_train, args.n_test, args.seed)?;
    let bar = progress::bar(set.train.len() + set.test.len(), "writing", quiet);
    write_set(&args.output.join("train"), &set.train, &set.frame_names, &bar)?;
    write_set(&args.output.join("test"), &set.test, &set.frame_names, &bar)?;
    bar.finish_and_clear();
    let goals: Vec<_> = set
        .goals
        .iter()
        .map(|g| json!({"frame": set.frame_names.get(g.frame), "local": [g.local.x, g.local.y, g.local.z]}))
        .collect();
    let task = json!({
        "task": set.task.name(),
        "dim": set.dim,
        "frame_names": set.frame_names,
        "goals": goals,
        "tolerance": set.tolerance,
        "seed": args.seed,
        "train": set.train.len(),
        "test": set.test.len(),
    });
    let task_path = args.output.join("task.json");
    let text = serde_json::to_string_pretty(&task)? + "\n";
    tpgp_core::file::write_atomic(&task_path, text.as_bytes(), &[])?;
    println!(
        "{} training and {} test demonstrations of {} ({}D, frames {}) in {}",
        set.train.len(),
        set.test.len(),
        set.task.name(),
        set.dim,
        set.frame_names.join(", "),
        args.output.display()
    );
    Ok(())
}
