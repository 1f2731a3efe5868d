//! Rollout output files: CSV and JSON for scripts, MCAP for Foxglove. All written atomically.

use std::fmt::Write as _;
use std::path::Path;

use serde_json::json;
use tpgp_core::Pose;
use tpgp_core::mcap::{FoxgloveRollout, write_rollout_foxglove};
use tpgp_core::rollout::Trajectory;
use tpgp_lab::baseline::AnyModel;

use crate::usage;

/// Output format, from the file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `.csv`
    Csv,
    /// `.json`
    Json,
    /// `.mcap`
    Mcap,
}

impl Format {
    /// The format an output path asks for.
    pub fn from_path(path: &Path) -> anyhow::Result<Format> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("csv") => Ok(Format::Csv),
            Some("json") => Ok(Format::Json),
            Some("mcap") => Ok(Format::Mcap),
            _ => usage!(
                "{}: unknown output format; use a .csv, .json or .mcap file name",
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

/// Write a rollout in `format`.
pub fn write_trajectory(
    path: &Path,
    format: Format,
    model: &AnyModel,
    frames: &[Pose],
    traj: &Trajectory,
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
                world_frame: "world",
                start_ns: 1_700_000_000_000_000_000,
            };
            write_rollout_foxglove(path, &rollout)?;
            return Ok(());
        }
    };
    Ok(tpgp_core::file::write_atomic(path, text.as_bytes(), &[])?)
}
