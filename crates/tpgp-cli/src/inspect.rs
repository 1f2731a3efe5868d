//! `tpgp inspect`: what a recording holds and what tpgp would read from it, or what a model
//! file (`.json`, either method) holds.

use std::path::{Path, PathBuf};

use clap::Args;
use serde_json::{Value, json};
use tpgp_core::mcap::{Inventory, Recording, expand_inputs, inspect_with, read_source};
use tpgp_core::provenance::Provenance;
use tpgp_lab::baseline::{AnyModel, Reproduction};

use crate::ReadArgs;

/// A model file is given as `.json`; recordings are `.mcap` files or directories.
fn is_model_file(path: &Path) -> bool {
    path.is_file() && path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

/// Print what a model file holds. TPGP-only parts (local policies, relevance classifier,
/// gains) have no TP-GMM counterpart and vice versa.
fn print_model(path: &Path, model: &AnyModel) {
    println!("{}", path.display());
    println!(
        "  {} model, {}D, frames: {}",
        match &model {
            AnyModel::Tpgp(_) => "TPGP",
            AnyModel::TpGmm(_) => "TP-GMM",
        },
        model.dim(),
        model.frame_names().join(", ")
    );
    match &model {
        AnyModel::Tpgp(m) => {
            println!("  {} training points, default step cap {}", m.train_points(), m.max_steps);
            match &m.demonstrations {
                Some(d) => println!(
                    "  keeps its {} training demonstrations ({} samples): train --from can add to it",
                    d.len(),
                    d.iter().map(|d| d.len()).sum::<usize>()
                ),
                None => {
                    println!("  keeps no training demonstrations: train --from cannot add to it")
                }
            }
            for (name, lp) in m.frame_names.iter().zip(&m.local_policies) {
                println!("  local policy {name}: {} inducing points", lp.gp.num_inducing());
            }
            println!(
                "  relevance classifier: {} inducing points{}",
                m.classifier.inducing.len(),
                if m.classifier.bias.is_empty() { "" } else { ", a constant per frame" }
            );
            let g = &m.gains;
            // The variance floor and fade only where they are on (StepGains::variance_floor,
            // off by default; variance_fade, off in the paper's preset).
            let mut floor = String::new();
            if g.variance_floor > 0.0 {
                floor += &format!(" (on the variance above {} of the prior)", g.variance_floor);
            }
            if g.variance_fade > 0.0 {
                floor += &format!(" (fading out over the last {} of phi)", g.variance_fade);
            }
            println!(
                "  gains: p_v {}{floor}, p_phi {}, k_corr {}, c_phi {}, confidence {} (cap {})",
                g.p_v,
                g.p_phi,
                g.k_corr,
                m.c_phi(),
                g.confidence,
                g.confidence_cap
            );
            // The two additions to the paper the default training makes (TrainConfig::paper()
            // has neither), so a user can tell which rules a model file runs.
            if g.monotone_phi {
                println!(
                    "  progress votes: bounded (phi never decreases, and advances at least {} of \
                     its nominal rate)",
                    g.min_progress
                );
            } else {
                println!("  progress votes: as in eq. 18");
            }
            match &m.attractor {
                Some(a) => {
                    println!(
                        "  phase attractor: gain {}, {} knots over phi, relevance floor {}, \
                         feedforward {}",
                        g.pull, a.knots, g.relevance_floor, g.feedforward
                    )
                }
                None => println!("  phase attractor: none"),
            }
            print_gate(m);
            if g.hold_at_end {
                println!("  at phi 1: the local GPs' step is off, the attractor holds the end");
            } else {
                println!("  at phi 1: the local GPs keep stepping (the paper's rollout)");
            }
            let mut aux = Vec::new();
            if m.auxiliary.orientations.is_some() {
                aux.push("orientations");
            }
            if m.auxiliary.gripper.is_some() {
                aux.push("gripper");
            }
            if !aux.is_empty() {
                println!("  auxiliary channels: {}", aux.join(", "));
            }
            match &m.provenance {
                Some(p) => print_provenance(p),
                None => println!("  provenance: none recorded (trained by an older tpgp)"),
            }
        }
        AnyModel::TpGmm(m) => {
            let g = &m.gmm;
            let info = g.fit_info();
            println!(
                "  {} components{}, EM {} iterations ({})",
                g.components(),
                if g.has_start_frame() { " with the start frame" } else { "" },
                info.iterations,
                if info.converged { "converged" } else { "stopped at max_iter" }
            );
            let how = match m.reproduction {
                Reproduction::Lqr => "LQR tracking the GMR reference",
                Reproduction::Gmr => "the GMR mean",
            };
            println!("  reproduction: {how}, {} points per trajectory", g.steps());
            println!("  no relevance weights, no per-step policy (plans the whole trajectory)");
        }
    }
}

/// Where a model came from: version, configuration and each recording.
fn print_provenance(p: &Provenance) {
    println!(
        "  trained by tpgp {} on {} recording(s), {} bytes",
        p.tpgp_version,
        p.sources.len(),
        p.source_bytes()
    );
    println!("  config: {}", serde_json::to_string(&p.config).unwrap_or_default());
    if let Some(v) = &p.validation {
        crate::train::print_validation(v, "  ");
    }
    for s in &p.sources {
        println!(
            "  source {}: {} samples over {:.3} s, {} in frame '{}'{}, frames {}",
            s.path,
            s.samples,
            s.duration_s,
            s.trajectory_topic,
            s.trajectory_frame,
            s.gripper_topic.as_ref().map_or(String::new(), |g| format!(", gripper on {g}")),
            s.frame_names.join(", ")
        );
        for f in &s.files {
            println!("    {} bytes, sha256 {}  {}", f.bytes, f.sha256, f.path);
        }
    }
}

/// What a model file holds, as `inspect --json` prints it.
fn model_json(path: &Path, model: &AnyModel) -> Value {
    let mut doc = json!({
        "path": path.display().to_string(),
        "method": model.method(),
        "dim": model.dim(),
        "frame_names": model.frame_names(),
    });
    match model {
        AnyModel::Tpgp(m) => {
            doc["train_points"] = json!(m.train_points());
            doc["max_steps"] = json!(m.max_steps);
            doc["phi_grid"] = json!(m.phi_grid);
            doc["c_phi"] = json!(m.c_phi());
            doc["inducing"] =
                json!(m.local_policies.iter().map(|lp| lp.gp.num_inducing()).collect::<Vec<_>>());
            doc["classifier_inducing"] = json!(m.classifier.inducing.len());
            doc["gains"] = json!(m.gains);
            doc["attractor_knots"] = json!(m.attractor.as_ref().map(|a| a.knots));
            doc["auxiliary"] = json!({
                "orientations": m.auxiliary.orientations.is_some(),
                "gripper": m.auxiliary.gripper.is_some(),
            });
            doc["provenance"] = json!(m.provenance);
            doc["kept_demonstrations"] = json!(m.demonstrations.as_ref().map(Vec::len));
        }
        AnyModel::TpGmm(m) => {
            let g = &m.gmm;
            let info = g.fit_info();
            doc["components"] = json!(g.components());
            doc["start_frame"] = json!(g.has_start_frame());
            doc["em_iterations"] = json!(info.iterations);
            doc["converged"] = json!(info.converged);
            doc["steps"] = json!(g.steps());
            doc["reproduction"] = json!(match m.reproduction {
                Reproduction::Lqr => "lqr",
                Reproduction::Gmr => "gmr",
            });
        }
    }
    doc
}

/// What a recording holds and what tpgp reads from it, as `inspect --json` prints it.
fn recording_json(inv: &Inventory, read: &Result<Recording, String>) -> Value {
    let channels: Vec<Value> = inv
        .channels
        .iter()
        .map(|c| {
            json!({
                "topic": c.topic,
                "messages": c.messages,
                "message_encoding": c.message_encoding,
                "schema": c.schema,
                "schema_encoding": c.schema_encoding,
            })
        })
        .collect();
    let demonstration = match read {
        Ok(r) => {
            let d = &r.demo;
            let frames: serde_json::Map<String, Value> = r
                .frame_names
                .iter()
                .zip(d.frames())
                .map(|(n, f)| (n.clone(), json!(f.to_vec(d.dim()))))
                .collect();
            json!({
                "trajectory_topic": r.trajectory_topic,
                "trajectory_frame": r.trajectory_frame,
                "samples": d.len(),
                "duration_s": d.times().last().copied().unwrap_or(0.0),
                "dim": d.dim(),
                "orientations": d.orientations().is_some(),
                "gripper_topic": r.gripper_topic,
                "frames": frames,
                "duplicates_dropped": r.duplicates_dropped,
                "notes": r.notes,
            })
        }
        Err(e) => json!({ "error": e }),
    };
    json!({
        "path": inv.source.path.display().to_string(),
        "files": inv.source.files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "bytes": inv.bytes,
        "messages": inv.messages(),
        "duration_s": inv.duration_s(),
        "channels": channels,
        "demonstration": demonstration,
    })
}

/// Arguments of `tpgp inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// .mcap files, rosbag2 directories or folders of them; or model files (.json, either
    /// --method of `tpgp train`).
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Task frames to look up, in order (default: every static child frame).
    #[arg(long = "frame", value_name = "NAME")]
    pub frames: Vec<String>,
    /// Print one JSON document ({"models": [...], "recordings": [...]}) instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Run `tpgp inspect`.
pub fn run(args: &InspectArgs) -> anyhow::Result<()> {
    let options = args.read.options((!args.frames.is_empty()).then(|| args.frames.clone()), None);
    let (model_paths, recording_paths): (Vec<PathBuf>, Vec<PathBuf>) =
        args.inputs.iter().cloned().partition(|p| is_model_file(p));
    let mut models = Vec::new();
    for path in &model_paths {
        let model = AnyModel::load(path)?;
        if args.json {
            models.push(model_json(path, &model));
        } else {
            print_model(path, &model);
        }
    }
    let mut recordings = Vec::new();
    let mut failures = 0;
    let sources =
        if recording_paths.is_empty() { Vec::new() } else { expand_inputs(&recording_paths)? };
    for source in sources {
        let inv = inspect_with(&source, &options.limits)?;
        let read = read_source(&source, &options).map_err(|e| tpgp_core::error_message(&e));
        failures += usize::from(read.is_err());
        if args.json {
            recordings.push(recording_json(&inv, &read));
        } else {
            print_recording(&inv, &read);
        }
    }
    if args.json {
        let doc = json!({ "models": models, "recordings": recordings });
        println!("{}", serde_json::to_string_pretty(&doc)?);
    }
    if failures > 0 {
        anyhow::bail!("{failures} recording(s) cannot be read as demonstrations (see above)");
    }
    Ok(())
}

/// Print what a recording holds and what tpgp reads from it.
fn print_recording(inv: &Inventory, read: &Result<Recording, String>) {
    let source = &inv.source;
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
    match read {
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
            for n in &r.notes {
                println!("  note: {n}");
            }
        }
        Err(e) => println!("  not readable as a demonstration: {e}"),
    }
}

/// The phase gate's setting and the goals it holds phi at (`StepGains::gate`).
fn print_gate(m: &tpgp_core::model::Model) {
    if m.gains.gate <= 0.0 {
        println!("  phase gate: off");
        return;
    }
    if m.gains.min_progress <= 0.0 || m.gains.pull <= 0.0 || m.attractor.is_none() {
        println!(
            "  phase gate: {} radii, inactive (it needs min_progress and pull above 0 and an \
             attractor)",
            m.gains.gate
        );
        return;
    }
    // The model was validated on loading, so the policy builds.
    let gates = tpgp_core::policy::Policy::new(m).map(|p| p.gates().to_vec()).unwrap_or_default();
    if gates.is_empty() {
        println!(
            "  phase gate: {} radii, but no frame leads at a goal before the end",
            m.gains.gate
        );
        return;
    }
    let goals: Vec<String> = gates
        .iter()
        .map(|g| format!("{} at phi {:.3} (radius {:.3})", m.frame_names[g.frame], g.phi, g.radius))
        .collect();
    println!("  phase gate: phi waits until within {} radii of {}", m.gains.gate, goals.join(", "));
}
