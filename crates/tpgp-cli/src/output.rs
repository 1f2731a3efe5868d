//! Rollout output files: CSV and JSON for scripts, MCAP for Foxglove. All written atomically.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use serde_json::json;
use tpgp_core::Pose;
use tpgp_core::mcap::{FoxgloveRollout, write_rollout_foxglove};
use tpgp_core::model::Model;
use tpgp_core::rollout::Trajectory;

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

/// The CSV text: `step,phi,x,y[,z],alpha_<frame>...[,gripper][,qx,qy,qz,qw]`, one row per
/// step, the first row the start.
pub fn csv(model: &Model, traj: &Trajectory) -> String {
    let mut out = String::from("step,phi,x,y");
    if model.dim == 3 {
        out.push_str(",z");
    }
    for n in &model.frame_names {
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
        let _ = write!(out, "{i},{}", traj.phi.get(i).copied().unwrap_or(f64::NAN));
        for k in 0..model.dim {
            let _ = write!(out, ",{}", p[k]);
        }
        for k in 0..model.frame_names.len() {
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

/// The JSON document of a rollout.
pub fn json_value(model: &Model, frames: &[Pose], traj: &Trajectory) -> serde_json::Value {
    let dim = model.dim;
    let positions: Vec<Vec<f64>> =
        traj.positions.iter().map(|p| p.as_slice()[..dim].to_vec()).collect();
    let frames: serde_json::Map<String, serde_json::Value> = model
        .frame_names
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
    json!({
        "dim": dim,
        "frame_names": model.frame_names,
        "frames": frames,
        "steps": traj.positions.len().saturating_sub(1),
        "phi": traj.phi,
        "positions": positions,
        "alpha": traj.alpha,
        "variance": traj.variance,
        "gripper": traj.gripper,
        "orientations": orientations,
    })
}

/// Write a rollout in `format`.
pub fn write_trajectory(
    path: &Path,
    format: Format,
    model: &Model,
    frames: &[Pose],
    traj: &Trajectory,
    dt: f64,
) -> anyhow::Result<()> {
    let text = match format {
        Format::Csv => csv(model, traj),
        Format::Json => serde_json::to_string_pretty(&json_value(model, frames, traj))? + "\n",
        Format::Mcap => {
            let rollout = FoxgloveRollout {
                positions: &traj.positions,
                orientations: traj.orientations.as_deref(),
                frames,
                frame_names: &model.frame_names,
                dt,
                world_frame: "world",
                start_ns: 1_700_000_000_000_000_000,
            };
            write_rollout_foxglove(path, &rollout)?;
            return Ok(());
        }
    };
    tpgp_core::model::write_atomic(path, text.as_bytes())
        .with_context(|| format!("{}: cannot write", path.display()))
}
