//! `tpgp eval`: roll out for each recording's frames and start, compare with the recording.
//!
//! Either kind of model file (a TP-GMM plans each trajectory at once, see `rollout`).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use nalgebra::Vector3;
use serde_json::json;
use tpgp_core::mcap::expand_inputs;
use tpgp_core::metrics::{frechet, goal_distances, ordered_success};

use crate::rollout::{StepLimits, load_any, read_for_model, trajectory};
use crate::{ReadArgs, progress, usage};

/// Arguments of `tpgp eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Model file written by `tpgp train` (either --method; --max-steps and --settle apply to
    /// TPGP models only).
    #[arg(value_name = "MODEL")]
    pub model: PathBuf,
    /// Recordings to evaluate on (.mcap files, rosbag2 directories or folders).
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    /// Print the results as JSON.
    #[arg(long)]
    pub json: bool,
    /// Frames whose origins must be reached in this order for success (comma separated;
    /// default: every model frame in model order).
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    pub goals: Vec<String>,
    /// Distance within which a frame origin counts as reached (default: 0.5 in 2D, 0.02 in 3D,
    /// the synthetic tasks' tolerances).
    #[arg(long)]
    pub tolerance: Option<f64>,
    #[command(flatten)]
    pub limits: StepLimits,
    #[command(flatten)]
    pub read: ReadArgs,
}

/// Run `tpgp eval`.
pub fn run(args: &EvalArgs, quiet: bool) -> anyhow::Result<()> {
    let model = load_any(&args.model)?;
    let frame_names = model.frame_names();
    let tol = args.tolerance.unwrap_or(if model.dim() == 2 { 0.5 } else { 0.02 });
    if !(tol.is_finite() && tol >= 0.0) {
        usage!("--tolerance must be a finite distance >= 0, got {tol}");
    }
    let goal_frames: Vec<usize> = if args.goals.is_empty() {
        (0..frame_names.len()).collect()
    } else {
        let mut v = Vec::new();
        for g in &args.goals {
            match frame_names.iter().position(|n| n == g) {
                Some(i) => v.push(i),
                None => usage!(
                    "--goals: the model has no frame '{g}'; its frames are {}",
                    frame_names.join(", ")
                ),
            }
        }
        v
    };
    // Refuse bad step options before reading anything.
    args.limits.options_for(&model)?;
    let sources = expand_inputs(&args.inputs)?;
    let bar = progress::bar(sources.len(), "evaluating", quiet);
    let mut rows = Vec::new();
    for s in &sources {
        bar.set_message(s.path.display().to_string());
        let r = read_for_model(&s.path, &model, &args.read)?;
        let start = r.demo.positions().first().copied().unwrap_or_else(Vector3::zeros);
        let traj = trajectory(&model, &start, r.demo.frames(), &args.limits)
            .with_context(|| format!("{}: rollout failed", s.path.display()))?;
        let origins: Vec<Vector3<f64>> = r.demo.frames().iter().map(|f| f.translation).collect();
        let goals: Vec<Vector3<f64>> = goal_frames.iter().map(|i| origins[*i]).collect();
        rows.push((
            s.path.clone(),
            goal_distances(&traj.positions, &origins),
            frechet(&traj.positions, r.demo.positions()),
            ordered_success(&traj.positions, &goals, tol),
            traj.positions.len().saturating_sub(1),
        ));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let n = rows.len().max(1) as f64;
    let frames = frame_names.len();
    let mean_dist: Vec<f64> =
        (0..frames).map(|k| rows.iter().map(|r| r.1[k]).sum::<f64>() / n).collect();
    let mean_frechet = rows.iter().map(|r| r.2).sum::<f64>() / n;
    let successes = rows.iter().filter(|r| r.3).count();
    if args.json {
        let per: Vec<_> = rows
            .iter()
            .map(|(p, d, f, ok, steps)| {
                json!({"recording": p.display().to_string(), "goal_distance": d, "frechet": f, "success": ok, "steps": steps})
            })
            .collect();
        let doc = json!({
            "model": args.model.display().to_string(),
            "method": model.method(),
            "frame_names": frame_names,
            "goals": goal_frames.iter().map(|i| &frame_names[*i]).collect::<Vec<_>>(),
            "tolerance": tol,
            "recordings": per,
            "mean": {"goal_distance": mean_dist, "frechet": mean_frechet, "success_rate": successes as f64 / n},
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
        return Ok(());
    }
    let name_w = rows.iter().map(|r| r.0.display().to_string().len()).max().unwrap_or(9).max(9);
    let mut header = format!("{:name_w$}", "recording");
    for f in frame_names {
        header += &format!("  {:>10}", format!("d_{f}"));
    }
    println!("{header}  {:>10}  {:>7}  success", "frechet", "steps");
    for (p, d, f, ok, steps) in &rows {
        let mut line = format!("{:name_w$}", p.display().to_string());
        for x in d {
            line += &format!("  {x:>10.4}");
        }
        println!("{line}  {f:>10.4}  {steps:>7}  {}", if *ok { "yes" } else { "no" });
    }
    let mut line = format!("{:name_w$}", "mean");
    for x in &mean_dist {
        line += &format!("  {x:>10.4}");
    }
    println!(
        "{line}  {mean_frechet:>10.4}  {:>7}  {successes}/{} (tolerance {tol})",
        "",
        rows.len()
    );
    Ok(())
}
