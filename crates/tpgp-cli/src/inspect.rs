//! `tpgp inspect`: what a recording holds and what tpgp would read from it.

use std::path::PathBuf;

use clap::Args;
use tpgp_core::mcap::{expand_inputs, inspect_with, read_source};

use crate::ReadArgs;

/// Arguments of `tpgp inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// .mcap files, rosbag2 directories or folders of them.
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Task frames to look up, in order (default: every static child frame).
    #[arg(long = "frame", value_name = "NAME")]
    pub frames: Vec<String>,
}

/// Run `tpgp inspect`.
pub fn run(args: &InspectArgs) -> anyhow::Result<()> {
    let options = args.read.options((!args.frames.is_empty()).then(|| args.frames.clone()), None);
    let mut failures = 0;
    for source in expand_inputs(&args.inputs)? {
        let inv = inspect_with(&source, &options.limits)?;
        println!("{}", source.path.display());
        if source.files.len() > 1 || source.files[0] != source.path {
            for f in &source.files {
                println!("  file {}", f.display());
            }
        }
        println!("  {} bytes, {} messages, {:.3} s", inv.bytes, inv.messages(), inv.duration_s());
        let width = inv.channels.iter().map(|c| c.topic.len()).max().unwrap_or(5).max(5);
        println!("  {:width$}  {:>8}  {:<10}  schema", "topic", "messages", "encoding");
        for c in &inv.channels {
            let schema = if c.schema.is_empty() { "(none)" } else { c.schema.as_str() };
            println!(
                "  {:width$}  {:>8}  {:<10}  {} ({})",
                c.topic, c.messages, c.message_encoding, schema, c.schema_encoding
            );
        }
        match read_source(&source, &options) {
            Ok(r) => {
                let d = &r.demo;
                println!(
                    "  trajectory: {} in frame '{}', {} samples over {:.3} s, {}D{}{}",
                    r.trajectory_topic,
                    r.trajectory_frame,
                    d.len(),
                    d.times().last().copied().unwrap_or(0.0),
                    d.dim(),
                    if d.orientations().is_some() { ", orientations" } else { "" },
                    r.gripper_topic.as_ref().map_or(String::new(), |g| format!(", gripper on {g}")),
                );
                for (name, f) in r.frame_names.iter().zip(d.frames()) {
                    let v = f.to_vec(d.dim());
                    let v: Vec<String> = v.iter().map(|x| format!("{x:.4}")).collect();
                    println!("  frame {name}: {}", v.join(", "));
                }
                if r.duplicates_dropped > 0 {
                    println!(
                        "  note: {} samples with repeated time stamps dropped",
                        r.duplicates_dropped
                    );
                }
            }
            Err(e) => {
                failures += 1;
                println!("  not readable as a demonstration: {e}");
            }
        }
    }
    if failures > 0 {
        anyhow::bail!("{failures} recording(s) cannot be read as demonstrations (see above)");
    }
    Ok(())
}
