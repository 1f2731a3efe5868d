//! `tpgp train`: demonstrations in, model file out, with a summary.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use tpgp_core::Demonstration;
use tpgp_core::mcap::read_demonstrations_with;
use tpgp_core::train::{TrainConfig, train_with_progress};

use crate::{ReadArgs, progress, usage};

/// Arguments of `tpgp train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// .mcap files, rosbag2 directories or folders of them; one file or bag per demonstration.
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    /// Model file to write.
    #[arg(short, long, value_name = "MODEL")]
    pub output: PathBuf,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Task frame to use (repeat to pick several, in order); default: every static child frame.
    #[arg(long = "frame", value_name = "NAME")]
    pub frames: Vec<String>,
    /// Force 2 or 3 dimensions (default: 2 for planar data with yaw-only frames).
    #[arg(long, value_parser = clap::value_parser!(u8).range(2..=3))]
    pub dim: Option<u8>,
    /// Seed of training (overrides the config file's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Training configuration (JSON; missing fields take their defaults).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Most inducing points a configuration may ask for (local GPs and classifier): the GP
    /// fit needs memory and time growing with their square and cube.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_MAX_INDUCING)]
    pub max_inducing: usize,
}

/// Default of `--max-inducing`.
pub const DEFAULT_MAX_INDUCING: usize = 2000;

/// Refuse a configuration whose inducing points exceed `max` before reading anything.
pub fn check_inducing(config: &TrainConfig, max: usize) -> anyhow::Result<()> {
    for (field, n) in
        [("gp.inducing", config.gp.inducing), ("classifier.inducing", config.classifier.inducing)]
    {
        if n > max {
            usage!(
                "training configuration asks for {n} inducing points ({field}), over the limit of {max}; lower {field} or raise the limit with --max-inducing"
            );
        }
    }
    Ok(())
}

/// Read a JSON training configuration.
pub fn load_config(path: &Path) -> anyhow::Result<TrainConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("{}: not a valid training configuration", path.display()))
}

/// Refuse an output that cannot be written before spending time on training.
pub fn check_output(path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        usage!("{}: is a directory; give a file name for the output", path.display());
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        anyhow::bail!(
            "{}: cannot write: directory {} does not exist",
            path.display(),
            dir.display()
        );
    }
    Ok(())
}

/// Run `tpgp train`.
pub fn run(args: &TrainArgs, quiet: bool) -> anyhow::Result<()> {
    let mut config = match &args.config {
        Some(p) => load_config(p)?,
        None => TrainConfig::default(),
    };
    if let Some(s) = args.seed {
        config.seed = s;
    }
    check_inducing(&config, args.max_inducing)?;
    check_output(&args.output)?;
    let options = args
        .read
        .options((!args.frames.is_empty()).then(|| args.frames.clone()), args.dim.map(usize::from));
    let clock = Instant::now();
    let bar = progress::bar(0, "reading", quiet);
    let recordings = read_demonstrations_with(&args.inputs, &options, &mut |i, n, path| {
        bar.set_length(n as u64);
        bar.set_position(i as u64);
        bar.set_message(path.display().to_string());
    })?;
    bar.finish_and_clear();
    let read_s = clock.elapsed().as_secs_f64();
    let first = recordings.first().context("no demonstrations read")?;
    let frame_names = first.frame_names.clone();
    let demos: Vec<Demonstration> = recordings.iter().map(|r| r.demo.clone()).collect();

    let bar = progress::bar(0, "training", quiet);
    let result = train_with_progress(&demos, &frame_names, &config, &mut |stage| {
        bar.set_length(stage.total as u64);
        bar.set_position(stage.index as u64);
        bar.set_message(stage.name.to_string());
    });
    bar.finish_and_clear();
    let (model, report) = result.context("training failed")?;
    model.save(&args.output)?;

    let samples: usize = demos.iter().map(Demonstration::len).sum();
    println!(
        "trained on {} demonstrations ({} samples read, {} per frame after alignment), {}D",
        report.demos, samples, report.samples, model.dim
    );
    println!("frames: {}", frame_names.join(", "));
    for (name, bound) in frame_names.iter().zip(&report.bound_per_frame) {
        println!("  fit {name}: collapsed bound per point {bound:.4}");
    }
    if !report.unvisited_frames.is_empty() {
        println!("  note: no demonstration visits {}", report.unvisited_frames.join(", "));
    }
    println!("time per stage:");
    println!("  {:<28} {:>8.3} s", "read", read_s);
    for (stage, s) in &report.stages {
        println!("  {stage:<28} {s:>8.3} s");
    }
    println!("model: {}", args.output.display());
    Ok(())
}
