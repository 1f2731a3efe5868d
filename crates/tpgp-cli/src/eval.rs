//! `tpgp eval`: roll out for each recording's frames and start, compare with the recording.
//!
//! Either kind of model file (a TP-GMM plans each trajectory at once, see `rollout`).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use nalgebra::Vector3;
use serde_json::json;
use tpgp_core::Demonstration;
use tpgp_core::mcap::expand_inputs;
use tpgp_core::metrics::{frechet, goal_distances, ordered_success};

use tpgp_lab::baseline::AnyModel;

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
    /// default: every model frame, in the order the skill visits them, which eval prints).
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    pub goals: Vec<String>,
    /// Distance within which a frame origin counts as reached (default: 0.5 in 2D, 0.02 in 3D,
    /// the synthetic tasks' tolerances).
    #[arg(long)]
    pub tolerance: Option<f64>,
    /// Exit with status 1 (after printing the results) when the success rate is below RATE
    /// (0 to 1), for scripts and CI.
    #[arg(long, value_name = "RATE")]
    pub fail_under: Option<f64>,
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
    if let Some(r) = args.fail_under {
        if !(0.0..=1.0).contains(&r) {
            usage!("--fail-under is a success rate from 0 to 1, got {r}");
        }
    }
    let given_goals = given_goal_order(&args.goals, frame_names)?;
    // Refuse bad step options before reading anything.
    args.limits.options_for(&model)?;
    let sources = expand_inputs(&args.inputs)?;
    let mut recordings = Vec::with_capacity(sources.len());
    for s in &sources {
        recordings.push((s.path.clone(), read_for_model(&s.path, &model, &args.read)?));
    }
    let (goal_frames, order_from) = match given_goals {
        Some(g) => (g, "--goals"),
        None => skill_order(&model, recordings.iter().map(|(_, r)| &r.demo)),
    };
    let goal_names: Vec<&str> = goal_frames.iter().map(|i| frame_names[*i].as_str()).collect();
    let bar = progress::bar(sources.len(), "evaluating", quiet);
    let mut rows = Vec::new();
    for (path, r) in &recordings {
        bar.set_message(path.display().to_string());
        let start = r.demo.positions().first().copied().unwrap_or_else(Vector3::zeros);
        let traj = trajectory(&model, &start, r.demo.frames(), &args.limits)
            .with_context(|| format!("{}: rollout failed", path.display()))?;
        let origins: Vec<Vector3<f64>> = r.demo.frames().iter().map(|f| f.translation).collect();
        let goals: Vec<Vector3<f64>> = goal_frames.iter().map(|i| origins[*i]).collect();
        rows.push((
            path.clone(),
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
            "goals": goal_names,
            "goal_order_from": order_from,
            "tolerance": tol,
            "recordings": per,
            "mean": {"goal_distance": mean_dist, "frechet": mean_frechet, "success_rate": successes as f64 / n},
        });
        println!("{}", serde_json::to_string_pretty(&doc)?);
        return check_rate(args.fail_under, successes, rows.len());
    }
    println!("goals in order: {} (from {order_from})", goal_names.join(", "));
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
    check_rate(args.fail_under, successes, rows.len())
}

/// The goal order `--goals` names, if given.
fn given_goal_order(
    goals: &[String],
    frame_names: &[String],
) -> anyhow::Result<Option<Vec<usize>>> {
    if goals.is_empty() {
        return Ok(None);
    }
    let mut v = Vec::with_capacity(goals.len());
    for g in goals {
        match frame_names.iter().position(|n| n == g) {
            Some(i) => v.push(i),
            None => usage!(
                "--goals: the model has no frame '{g}'; its frames are {}",
                frame_names.join(", ")
            ),
        }
    }
    Ok(Some(v))
}

/// The order in which the skill visits its frames, and where that order comes from: the
/// progress at which the training data of a TPGP model (kept in the file) come closest to
/// each frame's origin, or for a TP-GMM (which keeps no data) the mean share of time at
/// which the evaluated recordings do. Success counts the goals in this order, not in the
/// model's frame order (which is the order of `--frame` or of the recording, and says
/// nothing about the task).
fn skill_order<'a>(
    model: &AnyModel,
    recordings: impl Iterator<Item = &'a Demonstration>,
) -> (Vec<usize>, &'static str) {
    let frames = model.frame_names().len();
    let (when, from): (Vec<f64>, _) = match model {
        AnyModel::Tpgp(m) => {
            let d = m.dim;
            let when = m
                .local_policies
                .iter()
                .map(|lp| {
                    // Rows of (frame-local position, phi); the frame's origin is where the
                    // skill goes.
                    closest_at(lp.inputs.chunks_exact(d + 1).map(|row| {
                        let r2: f64 = row[..d].iter().map(|x| x * x).sum();
                        (r2, row[d])
                    }))
                })
                .collect();
            (when, "the training data's visiting order")
        }
        AnyModel::TpGmm(_) => {
            let mut sum = vec![0.0; frames];
            let mut count = 0.0_f64;
            for demo in recordings {
                let n = demo.len().max(2) as f64 - 1.0;
                for (f, frame) in demo.frames().iter().enumerate().take(frames) {
                    let o = frame.translation;
                    sum[f] += closest_at(
                        demo.positions()
                            .iter()
                            .enumerate()
                            .map(|(i, p)| ((p - o).norm_squared(), i as f64 / n)),
                    );
                }
                count += 1.0;
            }
            (sum.iter().map(|s| s / count.max(1.0)).collect(), "the recordings' visiting order")
        }
    };
    let mut order: Vec<usize> = (0..frames).collect();
    order.sort_by(|a, b| when[*a].total_cmp(&when[*b]));
    (order, from)
}

/// The progress of the closest of (squared distance, progress) pairs (the first on a tie).
fn closest_at(points: impl Iterator<Item = (f64, f64)>) -> f64 {
    points.fold((f64::INFINITY, 0.0), |best, p| if p.0 < best.0 { p } else { best }).1
}

/// `--fail-under`: an error (exit 1) when the success rate is below it.
fn check_rate(fail_under: Option<f64>, successes: usize, total: usize) -> anyhow::Result<()> {
    let rate = successes as f64 / total.max(1) as f64;
    match fail_under {
        Some(min) if rate < min => anyhow::bail!(
            "success rate {rate:.3} ({successes}/{total}) is below --fail-under {min}"
        ),
        _ => Ok(()),
    }
}
