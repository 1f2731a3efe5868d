//! Rollout output files: CSV and JSON for scripts, MCAP for Foxglove. All written atomically;
//! `-o -` writes CSV or JSON to standard output.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use serde_json::json;
use tpgp_core::Pose;
use tpgp_core::mcap::{FoxgloveRollout, RolloutState, write_rollout_foxglove};
use tpgp_core::rollout::Trajectory;
use tpgp_lab::baseline::AnyModel;

use crate::usage;

/// Output format, from the file extension or `--format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// `.csv`
    Csv,
    /// `.json`
    Json,
    /// `.mcap`
    Mcap,
}

/// `-o -`: the output goes to standard output.
pub fn is_stdout(path: &Path) -> bool {
    path.as_os_str() == "-"
}

impl Format {
    /// The format of an output: `--format` when given, else the path's extension; standard
    /// output (`-o -`) takes CSV (the default) or JSON, not the binary MCAP.
    pub fn of_output(path: &Path, given: Option<Format>) -> anyhow::Result<Format> {
        if is_stdout(path) {
            return match given.unwrap_or(Format::Csv) {
                Format::Mcap => usage!(
                    "-o -: MCAP is a binary file format, not written to standard output; \
                     give a .mcap file name, or --format csv or json for standard output"
                ),
                f => Ok(f),
            };
        }
        match given {
            Some(f) => Ok(f),
            None => Format::from_path(path),
        }
    }

    /// The format an output path asks for.
    pub fn from_path(path: &Path) -> anyhow::Result<Format> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("csv") => Ok(Format::Csv),
            Some("json") => Ok(Format::Json),
            Some("mcap") => Ok(Format::Mcap),
            _ => usage!(
                "{}: unknown output format; use a .csv, .json or .mcap file name, --format, \
                 or -o - for standard output",
                path.display()
            ),
        }
    }
}

/// Whether a trajectory has relevance weights (a TP-GMM's has none).
fn has_alpha(traj: &Trajectory) -> bool {
    !traj.alpha.is_empty()
}

/// The CSV text: `step,t,phi,x,y[,z],alpha_<frame>...[,gripper][,qx,qy,qz,qw]`, one row per
/// step, the first row the start; `t` in seconds (the step times the control period). A
/// TP-GMM trajectory has no alpha columns (phi is its progress).
pub fn csv(model: &AnyModel, traj: &Trajectory) -> String {
    let dim = model.dim();
    let frame_names = if has_alpha(traj) { model.frame_names() } else { &[] };
    let mut out = String::from("step,t,phi,x,y");
    if dim == 3 {
        out.push_str(",z");
    }
    for n in frame_names {
        let _ = write!(out, ",alpha_{n}");
    }
    let gripper = traj.gripper.as_ref().filter(|g| g.len() == traj.positions.len());
    let orientations = traj.orientations.as_ref().filter(|o| o.len() == traj.positions.len());
    if gripper.is_some() {
        out.push_str(",gripper");
    }
    if orientations.is_some() {
        out.push_str(",qx,qy,qz,qw");
    }
    out.push('\n');
    for (i, p) in traj.positions.iter().enumerate() {
        let t = i as f64 * traj.period;
        let _ = write!(out, "{i},{t},{}", traj.phi.get(i).copied().unwrap_or(f64::NAN));
        for k in 0..dim {
            let _ = write!(out, ",{}", p[k]);
        }
        for k in 0..frame_names.len() {
            let a = traj.alpha.get(i).and_then(|a| a.get(k)).copied().unwrap_or(f64::NAN);
            let _ = write!(out, ",{a}");
        }
        if let Some(g) = gripper {
            let _ = write!(out, ",{}", g[i]);
        }
        if let Some(o) = orientations {
            let q = o[i].quaternion();
            let _ = write!(out, ",{},{},{},{}", q.i, q.j, q.k, q.w);
        }
        out.push('\n');
    }
    out
}

/// The JSON document of a rollout; `alpha` and `variance` are null for a TP-GMM.
pub fn json_value(model: &AnyModel, frames: &[Pose], traj: &Trajectory) -> serde_json::Value {
    let dim = model.dim();
    let positions: Vec<Vec<f64>> =
        traj.positions.iter().map(|p| p.as_slice()[..dim].to_vec()).collect();
    let frames: serde_json::Map<String, serde_json::Value> = model
        .frame_names()
        .iter()
        .zip(frames)
        .map(|(n, f)| (n.clone(), json!(f.to_vec(dim))))
        .collect();
    let orientations = traj.orientations.as_ref().map(|o| {
        o.iter()
            .map(|q| {
                let q = q.quaternion();
                [q.i, q.j, q.k, q.w]
            })
            .collect::<Vec<_>>()
    });
    let (alpha, variance) = if has_alpha(traj) {
        (json!(traj.alpha), json!(traj.variance))
    } else {
        (serde_json::Value::Null, serde_json::Value::Null)
    };
    json!({
        "method": model.method(),
        "dim": dim,
        "frame_names": model.frame_names(),
        "frames": frames,
        "steps": traj.positions.len().saturating_sub(1),
        "period": traj.period,
        "phi": traj.phi,
        "positions": positions,
        "alpha": alpha,
        "variance": variance,
        "gripper": traj.gripper,
        "orientations": orientations,
    })
}

/// Where an MCAP rollout sits: the frame id of its poses, the time of its first step, and
/// whether it publishes the task frames (not when it goes beside the recording it came from,
/// which holds them under their own parents).
#[derive(Debug, Clone)]
pub struct Scene {
    /// Frame id of the positions.
    pub world_frame: String,
    /// Absolute time of the first step, nanoseconds.
    pub start_ns: i64,
    /// Publish the task frames on `/tf` under `world_frame`.
    pub publish_frames: bool,
}

impl Scene {
    /// A rollout for frames given by hand: in `world`, stamped from now.
    pub fn standalone() -> Self {
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX));
        Self { world_frame: "world".to_string(), start_ns: now, publish_frames: true }
    }
}

/// Write a rollout in `format`.
pub fn write_trajectory(
    path: &Path,
    format: Format,
    model: &AnyModel,
    frames: &[Pose],
    traj: &Trajectory,
    scene: &Scene,
) -> anyhow::Result<()> {
    let text = match format {
        Format::Csv => csv(model, traj),
        Format::Json => serde_json::to_string_pretty(&json_value(model, frames, traj))? + "\n",
        Format::Mcap => {
            let rollout = FoxgloveRollout {
                positions: &traj.positions,
                orientations: traj.orientations.as_deref(),
                frames,
                frame_names: model.frame_names(),
                dt: traj.period,
                world_frame: &scene.world_frame,
                start_ns: scene.start_ns,
                publish_frames: scene.publish_frames,
                state: Some(RolloutState {
                    phi: &traj.phi,
                    alpha: &traj.alpha,
                    variance: &traj.variance,
                    gripper: traj.gripper.as_deref(),
                }),
            };
            write_rollout_foxglove(path, &rollout)?;
            return Ok(());
        }
    };
    if is_stdout(path) {
        let mut out = std::io::stdout().lock();
        out.write_all(text.as_bytes())?;
        out.flush()?;
        return Ok(());
    }
    Ok(tpgp_core::file::write_atomic(path, text.as_bytes(), &[])?)
}
