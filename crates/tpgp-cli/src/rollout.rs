//! `tpgp rollout`: run a model for given frames and start, write the result.
//!
//! Either kind of model file: a TPGP model steps its policy until phi reaches 1; a TP-GMM
//! model (`tpgp train --method tpgmm`) plans the whole trajectory at once for the fixed frames,
//! over the number of steps it was trained with, and has no relevance weights or variances.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use nalgebra::Vector3;
use tpgp_core::Pose;
use tpgp_core::mcap::{Recording, read_demonstration, read_scene};
use tpgp_core::model::Model;
use tpgp_core::rollout::{RolloutOptions, Settle, Trajectory, rollout};
use tpgp_lab::baseline::{AnyModel, TpGmmModel};

use crate::frame_spec::{FrameSpec, StartSpec, parse_frame, parse_start};
use crate::output::{Format, Scene, is_stdout, write_trajectory};
use crate::{ReadArgs, usage};

/// Arguments of `tpgp rollout`.
#[derive(Debug, Args)]
#[command(after_help = "A TP-GMM model (tpgp train --method tpgmm) plans the whole trajectory \
at once for fixed frames, over the number of steps it was trained with: it has no real-time \
step, no relevance weights and no variances (the alpha columns are left out), and \
--max-steps / --settle apply to TPGP models only.")]
pub struct RolloutArgs {
    /// Model file written by `tpgp train` (either --method).
    #[arg(value_name = "MODEL")]
    pub model: PathBuf,
    /// Take the frames and the start from this recording (.mcap or rosbag2 directory).
    #[arg(long, value_name = "DEMO", conflicts_with = "frames")]
    pub frames_from: Option<PathBuf>,
    /// A task frame: NAME=x,y,yaw (yaw optional) or NAME=x,y,z,qx,qy,qz,qw; one per model frame.
    #[arg(long = "frame", value_name = "NAME=POSE", value_parser = parse_frame)]
    pub frames: Vec<FrameSpec>,
    /// Start position x,y or x,y,z (default with --frames-from: the recording's first sample).
    #[arg(long, value_parser = parse_start, allow_hyphen_values = true)]
    pub start: Option<StartSpec>,
    #[command(flatten)]
    pub limits: StepLimits,
    /// Control rate in Hz: one step every 1/HZ seconds, the skill lasting as long as it was
    /// demonstrated (default: the demonstrations' rate; a TP-GMM plan: 100, for the stamps).
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Output: .csv, .json or .mcap (Foxglove); `-` for standard output (CSV, or JSON with
    /// --format json).
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
    /// Output format (default: from the output's extension; CSV for `-o -`).
    #[arg(long, value_enum)]
    pub format: Option<Format>,
}

/// Load a TPGP model file, for the commands that need one (relevance, alignment, a per-step
/// policy): a TP-GMM file is a usage error that says so.
pub fn load_model(path: &Path) -> anyhow::Result<Model> {
    match load_any(path)? {
        AnyModel::Tpgp(m) => Ok(m),
        AnyModel::TpGmm(_) => usage!(
            "{}: is a TP-GMM model (tpgp train --method tpgmm); this command needs a TPGP model \
             (relevance weights and a per-step policy); use rollout or eval for TP-GMM models",
            path.display()
        ),
    }
}

/// Load a model file of either format.
pub fn load_any(path: &Path) -> anyhow::Result<AnyModel> {
    Ok(AnyModel::load(path)?)
}

/// Read a recording with the model's frames and dimension.
pub fn read_for_model(path: &Path, model: &AnyModel, read: &ReadArgs) -> anyhow::Result<Recording> {
    let options = read.options(Some(model.frame_names().to_vec()), Some(model.dim()));
    let r = read_demonstration(path, &options)?;
    crate::print_notes(&r);
    Ok(r)
}

/// Order `--frame` values as the model's frames, checking names, count and planarity.
pub fn frames_from_specs(model: &AnyModel, specs: &[FrameSpec]) -> anyhow::Result<Vec<Pose>> {
    let frame_names = model.frame_names();
    let names = frame_names.join(", ");
    for (i, s) in specs.iter().enumerate() {
        if !frame_names.contains(&s.name) {
            usage!(
                "--frame {}: the model has no frame '{}'; its frames are {names}",
                s.name,
                s.name
            );
        }
        if specs[..i].iter().any(|o| o.name == s.name) {
            usage!("--frame {}: given twice", s.name);
        }
        if model.dim() == 2 && !s.pose.is_planar(1e-9) {
            usage!(
                "--frame {}: the model is 2D but this pose is not planar (z = 0, yaw only)",
                s.name
            );
        }
    }
    let mut out = Vec::with_capacity(frame_names.len());
    for n in frame_names {
        match specs.iter().find(|s| &s.name == n) {
            Some(s) => out.push(s.pose),
            None => usage!("--frame {n}=... is missing; the model needs every frame: {names}"),
        }
    }
    Ok(out)
}

/// Step cap and settle phase, shared by `rollout`, `eval` and `plot`.
#[derive(Debug, Clone, Args)]
pub struct StepLimits {
    /// Step cap (default: the model's).
    #[arg(long, value_name = "N")]
    pub max_steps: Option<usize>,
    /// After phi reaches 1, keep stepping (phi held at 1) for at most N steps until the step
    /// is shorter than --settle-tolerance.
    #[arg(long, value_name = "N")]
    pub settle: Option<usize>,
    /// Step length that ends the settle phase (world units).
    #[arg(long, default_value_t = 1e-3, value_name = "LENGTH")]
    pub settle_tolerance: f64,
}

impl StepLimits {
    /// The rollout options these flags ask for; a bad tolerance is a usage error.
    pub fn options(&self) -> anyhow::Result<RolloutOptions> {
        if !(self.settle_tolerance.is_finite() && self.settle_tolerance >= 0.0) {
            usage!("--settle-tolerance must be >= 0, got {}", self.settle_tolerance);
        }
        Ok(RolloutOptions {
            max_steps: self.max_steps,
            settle: self
                .settle
                .map(|max_steps| Settle { tolerance: self.settle_tolerance, max_steps }),
            period: None,
        })
    }
}

/// The trajectory of either kind of model for fixed frames: a TPGP rollout with the step
/// options of `limits`, or a TP-GMM's planned trajectory (for which step options are a usage
/// error: it has a fixed number of steps and no phi to settle).
pub fn trajectory(
    model: &AnyModel,
    start: &Vector3<f64>,
    frames: &[Pose],
    limits: &StepLimits,
) -> anyhow::Result<Trajectory> {
    trajectory_at(model, start, frames, limits, None)
}

/// [`trajectory`] at control period `period` seconds (default one phi-grid step per row; a
/// TP-GMM plan takes it for its rows' spacing).
pub fn trajectory_at(
    model: &AnyModel,
    start: &Vector3<f64>,
    frames: &[Pose],
    limits: &StepLimits,
    period: Option<f64>,
) -> anyhow::Result<Trajectory> {
    let options = RolloutOptions { period, ..limits.options_for(model)? };
    match model {
        AnyModel::Tpgp(m) => Ok(rollout(m, start, frames, &options)?),
        AnyModel::TpGmm(m) => {
            let traj = tpgmm_trajectory(m, start, frames)?;
            Ok(Trajectory { period: period.unwrap_or(TPGMM_PERIOD), ..traj })
        }
    }
}

/// Seconds between the rows of a TP-GMM plan when no rate is given (it stores no timing).
const TPGMM_PERIOD: f64 = 0.01;

/// A TP-GMM reproduction as a [`Trajectory`]: phi is the progress of each row; no relevance,
/// variances, gripper or orientations.
pub fn tpgmm_trajectory(
    model: &TpGmmModel,
    start: &Vector3<f64>,
    frames: &[Pose],
) -> anyhow::Result<Trajectory> {
    let positions = model.reproduce(start, frames)?;
    Ok(Trajectory { phi: model.progress(), positions, ..Trajectory::default() })
}

impl StepLimits {
    /// [`StepLimits::options`], refusing step options for a TP-GMM model (a fixed number of
    /// steps, and no phi to settle).
    pub fn options_for(&self, model: &AnyModel) -> anyhow::Result<RolloutOptions> {
        let options = self.options()?;
        if let AnyModel::TpGmm(m) = model {
            if self.max_steps.is_some() || self.settle.is_some() {
                usage!(
                    "--max-steps and --settle apply to TPGP models only; a TP-GMM model plans \
                     its whole trajectory of {} points at once",
                    m.gmm.steps()
                );
            }
        }
        Ok(options)
    }
}

/// Run `tpgp rollout`.
pub fn run(args: &RolloutArgs) -> anyhow::Result<()> {
    let format = Format::of_output(&args.output, args.format)?;
    let to_stdout = is_stdout(&args.output);
    let inputs: Vec<&Path> =
        std::iter::once(args.model.as_path()).chain(args.frames_from.as_deref()).collect();
    if !to_stdout {
        crate::train::check_output(&args.output, &inputs)?;
    }
    if let Some(rate) = args.rate {
        if !(rate.is_finite() && rate > 0.0) {
            usage!("--rate must be a positive number of Hz, got {rate}");
        }
    }
    let model = load_any(&args.model)?;
    let period = match (&model, args.rate) {
        (_, Some(rate)) => Some(1.0 / rate),
        (AnyModel::Tpgp(m), None) => Some(m.timing.sample_period),
        (AnyModel::TpGmm(_), None) => None,
    };
    args.limits.options_for(&model)?;
    let mut scene = Scene::standalone();
    let (frames, recorded_start) = match &args.frames_from {
        Some(demo) => {
            // A scene snapshot is enough: the frames, and a first pose unless --start is given.
            let options = args.read.options(Some(model.frame_names().to_vec()), Some(model.dim()));
            let r = read_scene(demo, &options)?;
            for n in &r.notes {
                eprintln!("note: {}: {n}", r.source.display());
            }
            if r.start.is_none() && args.start.is_none() {
                usage!(
                    "{}: holds the frames but no pose to start from; give --start x,y[,z]",
                    demo.display()
                );
            }
            // Beside its recording: the same frame id and clock; the frames are published
            // only when that repeats the recording (each a child of the trajectory frame
            // there), never under a parent they do not have.
            scene = Scene {
                world_frame: if r.frame_id.is_empty() { "world".to_string() } else { r.frame_id },
                start_ns: r.start_ns,
                publish_frames: r.frames_are_children,
            };
            (r.frames, r.start)
        }
        None if args.frames.is_empty() => {
            usage!(
                "give the frames: --frames-from DEMO or --frame NAME=POSE for each of {}",
                model.frame_names().join(", ")
            )
        }
        None => (frames_from_specs(&model, &args.frames)?, None),
    };
    let start = match (args.start, recorded_start) {
        (Some(s), _) => match s.for_dim(model.dim()) {
            Ok(p) => p,
            Err(e) => usage!("{e}"),
        },
        (None, Some(s)) => s,
        (None, None) => usage!("give the start position with --start x,y[,z]"),
    };
    let traj =
        trajectory_at(&model, &start, &frames, &args.limits, period).context("rollout failed")?;
    write_trajectory(&args.output, format, &model, &frames, &traj, &scene)?;
    let last = traj.positions.last().copied().unwrap_or(start);
    let steps = traj.positions.len().saturating_sub(1);
    let demonstrated = match &model {
        AnyModel::Tpgp(m) => format!(" (demonstrations: {:.2} s median)", m.timing.duration()),
        AnyModel::TpGmm(_) => String::new(),
    };
    let summary = format!(
        "{steps} steps at {:.0} Hz, {:.2} s{demonstrated}, final phi {:.3}, end at ({}) -> {}",
        1.0 / traj.period,
        steps as f64 * traj.period,
        traj.phi.last().copied().unwrap_or(0.0),
        (0..model.dim()).map(|k| format!("{:.4}", last[k])).collect::<Vec<_>>().join(", "),
        args.output.display()
    );
    // Standard output holds the rollout itself then; the summary goes beside it.
    if to_stdout {
        eprintln!("{summary}");
    } else {
        println!("{summary}");
    }
    Ok(())
}
