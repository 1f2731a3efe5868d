//! `tpgp train`: demonstrations in, model file out, with a summary.
//!
//! `--method tpgp` (the default) trains a TPGP model; `--method tpgmm` fits the TP-GMM
//! baseline (TPGMM-LQR, [`tpgp_lab::baseline`]) from the same inputs and writes a
//! `tpgp-tpgmm` model file, which `rollout` and `eval` take as well.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};
use tpgp_core::Demonstration;
use tpgp_core::mcap::{Recording, read_demonstrations_with};
use tpgp_core::model::Model;
use tpgp_core::provenance::Provenance;
use tpgp_core::train::{TrainConfig, WARM_MAX_ITER, add_demonstrations};
use tpgp_core::tuning::{TuneConfig, TuneReport, TunedConfig, train_tuned};
use tpgp_lab::baseline::{Reproduction, TpGmmConfig, TpGmmModel};

use crate::{ReadArgs, progress, usage};

/// Which model `tpgp train` fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum Method {
    /// Task-Parameterised Gaussian Processes: a per-step policy with frame relevance.
    #[default]
    Tpgp,
    /// The TP-GMM baseline (GMR + LQR): plans a whole trajectory for fixed frames; no
    /// relevance weights, no real-time step.
    Tpgmm,
}

/// Arguments of `tpgp train`.
#[derive(Debug, Clone, Args)]
#[command(after_help = "--method tpgmm fits a TP-GMM (GMR tracked by an LQR) instead: it \
reached the goals of every held-out configuration of the synthetic two- and three-frame \
tasks, but it plans the whole trajectory at once for fixed frames (no real-time step, no \
relevance weights). Its --config is a TP-GMM configuration (JSON: components, reg, max_iter, \
tol, init, seed, control_cost, steps, start_frame, track_velocity, and reproduction = \
\"lqr\" or \"gmr\"; missing fields take their defaults, unknown ones are refused).")]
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
    /// Model to fit.
    #[arg(long, value_enum, default_value_t = Method::Tpgp)]
    pub method: Method,
    /// Seed of training (overrides the config file's; for tpgmm, the seed of k-means).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Training configuration (JSON; missing fields take their defaults). For --method tpgmm a
    /// TP-GMM configuration (see below).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Most inducing points a configuration may ask for (local GPs and classifier): the GP
    /// fit needs memory and time growing with their square and cube.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_MAX_INDUCING)]
    pub max_inducing: usize,
    /// Skip the validation search: train the default configuration (or --config's, ignoring
    /// its `tune`) as it is. Without it and --config, training first chooses the split, the
    /// additions to the paper and the rollout gains by leave-demonstrations-out validation on
    /// the inputs (12 models on two thirds of them).
    #[arg(long)]
    pub no_select: bool,
    /// Add the INPUT demonstrations to this trained model instead of training from scratch:
    /// its kept demonstrations and the new ones are re-aligned and every local GP starts from
    /// the model's (hyperparameters, inducing inputs) for --warm-iter iterations. The frames,
    /// dimension and configuration are the model's (--config replaces the configuration).
    #[arg(long, value_name = "MODEL", conflicts_with_all = ["no_select", "method", "frames", "dim"])]
    pub from: Option<PathBuf>,
    /// Optimiser iterations of each local GP's warm start with --from.
    #[arg(long, value_name = "N", default_value_t = WARM_MAX_ITER, requires = "from")]
    pub warm_iter: usize,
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

/// Read a JSON training configuration (training's settings and the optional `tune`).
pub fn load_config(path: &Path) -> anyhow::Result<TunedConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str(&text)
        .with_context(|| format!("{}: not a valid training configuration", path.display()))
}

/// Read a JSON TP-GMM configuration: the fields of [`TpGmmConfig`] plus `reproduction`.
/// Unknown fields are refused, so a TPGP configuration given by mistake does not silently
/// train with the defaults.
pub fn load_tpgmm_config(path: &Path) -> anyhow::Result<(TpGmmConfig, Reproduction)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let bad = || format!("{}: not a valid TP-GMM configuration", path.display());
    let mut value: serde_json::Value = serde_json::from_str(&text).with_context(bad)?;
    let Some(map) = value.as_object_mut() else {
        anyhow::bail!("{}: expected a JSON object", bad());
    };
    let reproduction = match map.remove("reproduction") {
        None => Reproduction::default(),
        Some(v) => serde_json::from_value(v)
            .with_context(|| format!("{}: reproduction must be \"lqr\" or \"gmr\"", bad()))?,
    };
    let known = serde_json::to_value(TpGmmConfig::default())?;
    let known: Vec<&String> = known.as_object().map(|m| m.keys().collect()).unwrap_or_default();
    if let Some(k) = map.keys().find(|k| !known.contains(k)) {
        let names: Vec<&str> = known.iter().map(|s| s.as_str()).collect();
        anyhow::bail!(
            "{}: unknown field '{k}'; the fields are {}, reproduction",
            bad(),
            names.join(", ")
        );
    }
    let config: TpGmmConfig = serde_json::from_value(value).with_context(bad)?;
    config.validate().with_context(bad)?;
    Ok((config, reproduction))
}

/// Refuse an output that cannot be written before spending time on the work: a directory, a
/// device or other non-regular file, one of `inputs` ([`tpgp_core::file::check_output`]), or a
/// file in a directory that does not exist.
pub fn check_output(path: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    if path.is_dir() {
        usage!("{}: is a directory; give a file name for the output", path.display());
    }
    if let Err(e) = tpgp_core::file::check_output(path, inputs) {
        usage!("{e}");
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

/// The inputs of `tpgp train`, which the model must not overwrite.
fn inputs(args: &TrainArgs) -> Vec<&Path> {
    let given = args.config.iter().chain(&args.from).map(PathBuf::as_path);
    args.inputs.iter().map(PathBuf::as_path).chain(given).collect()
}

/// Refuse a model output that is not a `.json` file name or cannot be written safely.
fn check_model_output(args: &TrainArgs) -> anyhow::Result<()> {
    let json = args.output.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
    if !json {
        usage!(
            "-o {}: a model file is JSON; give a file name ending in .json",
            args.output.display()
        );
    }
    check_output(&args.output, &inputs(args))
}

/// The validation table of `report` (`tpgp train` prints it, `tpgp inspect` shows it).
pub fn print_validation(r: &TuneReport, indent: &str) {
    println!(
        "{indent}validation: {} variant(s) x {} gains on {} demonstrations, each held out once per variant ({} folds), {:.1} s",
        r.table.len(),
        r.candidates,
        r.demos,
        r.folds,
        r.seconds
    );
    let reached = |share: f64| format!("{}/{}", (share * r.demos as f64).round(), r.demos);
    println!(
        "{indent}  {:<24} {:>9} {:>8}  {:>5} {:>6} {:>6} {:>9} {:>8} {:>16}",
        "variant",
        "own loss",
        "reached",
        "p_v",
        "p_phi",
        "k_corr",
        "best loss",
        "reached",
        "vs first (SE)"
    );
    for row in &r.table {
        if let Some(why) = &row.failed {
            println!("{indent}  {:<24} not trained on every fold: {why}", row.variant.label());
            continue;
        }
        let g = &row.best_gains;
        println!(
            "{indent}  {:<24} {:>9.4} {:>8}  {:>5} {:>6} {:>6} {:>9.4} {:>8} {:>16}",
            row.variant.label(),
            row.own_loss,
            reached(row.own_success),
            g.p_v,
            g.p_phi,
            g.k_corr,
            row.best_loss,
            reached(row.best_success),
            format!("{:+.4} ({:.4})", row.best_difference, row.best_difference_se),
        );
    }
    let g = &r.gains;
    // A candidate is chosen only with a strictly lower loss, so an equal one is the reference.
    let same = r.chosen_loss == r.configured_loss;
    println!(
        "{indent}  chosen: {}, p_v {} p_phi {} k_corr {}, loss {:.4}, reached {}{}",
        r.variant.label(),
        g.p_v,
        g.p_phi,
        g.k_corr,
        r.chosen_loss,
        reached(r.chosen_success),
        if same { " (no candidate better by the margin)" } else { "" }
    );
    println!(
        "{indent}  loss per held-out demonstration: 1 if it misses its key points in order, plus its Frechet distance and final error in data scales times tune.frechet_weight; a candidate replaces the first variant's own gains only when better by tune.margin_se standard errors"
    );
}

/// The recordings `tpgp train` read: their frames, demonstrations and the seconds it took.
struct Inputs {
    frame_names: Vec<String>,
    demos: Vec<Demonstration>,
    recordings: Vec<Recording>,
    read_s: f64,
}

/// Read the inputs as `tpgp train` does: recordings with the requested frames and dimension.
fn read_inputs(args: &TrainArgs, quiet: bool) -> anyhow::Result<Inputs> {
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
    recordings.iter().for_each(crate::print_notes);
    let first = recordings.first().context("no demonstrations read")?;
    let frame_names = first.frame_names.clone();
    let demos = recordings.iter().map(|r| r.demo.clone()).collect();
    Ok(Inputs { frame_names, demos, recordings, read_s: clock.elapsed().as_secs_f64() })
}

/// `tpgp train --method tpgmm`.
fn run_tpgmm(args: &TrainArgs, quiet: bool) -> anyhow::Result<()> {
    let (mut config, reproduction) = match &args.config {
        Some(p) => load_tpgmm_config(p)?,
        None => (TpGmmConfig::default(), Reproduction::default()),
    };
    if let Some(s) = args.seed {
        config.seed = s;
    }
    check_model_output(args)?;
    let Inputs { frame_names, demos, read_s, .. } = read_inputs(args, quiet)?;
    let clock = Instant::now();
    let model = TpGmmModel::fit(&demos, &frame_names, &config, reproduction)
        .context("TP-GMM training failed")?;
    let fit_s = clock.elapsed().as_secs_f64();
    model.save(&args.output, &inputs(args))?;

    let samples: usize = demos.iter().map(Demonstration::len).sum();
    let gmm = &model.gmm;
    let info = gmm.fit_info();
    println!(
        "trained a TP-GMM on {} demonstrations ({samples} samples), {}D",
        demos.len(),
        model.dim()
    );
    println!("frames: {}", frame_names.join(", "));
    println!(
        "  {} components{}, EM {} iterations ({}), log-likelihood per point {:.4}",
        gmm.components(),
        if gmm.has_start_frame() { " with the start frame" } else { "" },
        info.iterations,
        if info.converged { "converged" } else { "stopped at max_iter" },
        info.log_likelihood.last().copied().unwrap_or(f64::NAN) / samples.max(1) as f64,
    );
    let how = match reproduction {
        Reproduction::Lqr => "LQR tracking the GMR reference",
        Reproduction::Gmr => "the GMR mean",
    };
    println!("  reproduction: {how}, {} points per trajectory", gmm.steps());
    println!("time per stage:");
    println!("  {:<28} {:>8.3} s", "read", read_s);
    println!("  {:<28} {:>8.3} s", "fit TP-GMM (EM)", fit_s);
    println!("model: {}", args.output.display());
    Ok(())
}

/// `tpgp train --from MODEL NEW...`: add demonstrations to a trained model.
fn run_incremental(args: &TrainArgs, from: &Path, quiet: bool) -> anyhow::Result<()> {
    let old = Model::load(from)?;
    if old.demonstrations.is_none() {
        usage!(
            "--from {}: the model keeps no training demonstrations (written by an older tpgp), so demonstrations cannot be added to it; train on all of them instead",
            from.display()
        );
    }
    let recorded = old.provenance.as_ref().map(|p| p.config.clone());
    let mut config = match (&args.config, recorded) {
        (Some(p), _) => load_config(p)?.train,
        (None, Some(value)) => serde_json::from_value::<TunedConfig>(value)
            .with_context(|| {
                format!(
                    "--from {}: the configuration recorded in the model is not one this tpgp reads; give it with --config",
                    from.display()
                )
            })?
            .train,
        (None, None) => usage!(
            "--from {}: the model records no training configuration; give it with --config",
            from.display()
        ),
    };
    if let Some(s) = args.seed {
        config.seed = s;
    }
    check_inducing(&config, args.max_inducing)?;
    check_model_output(args)?;
    let reading = TrainArgs {
        frames: old.frame_names.clone(),
        dim: u8::try_from(old.dim).ok(),
        ..args.clone()
    };
    let Inputs { demos, recordings, read_s, .. } = read_inputs(&reading, quiet)?;
    let kept = old.demonstrations.as_ref().map_or(0, Vec::len);

    let bar = progress::bar(0, "training", quiet);
    let result = add_demonstrations(&old, &demos, &config, args.warm_iter, &mut |stage| {
        bar.set_length(stage.total as u64);
        bar.set_position(stage.index as u64);
        bar.set_message(stage.name.to_string());
    });
    bar.finish_and_clear();
    let (mut model, report) = result.context("training failed")?;
    // The old sources, then the new: training order.
    let mut provenance = old.provenance.as_deref().cloned().unwrap_or_default();
    let added =
        Provenance::from_recordings(&recordings, serde_json::to_value(TunedConfig::from(config))?)?;
    provenance.tpgp_version = added.tpgp_version;
    provenance.config = added.config;
    provenance.sources.extend(added.sources);
    model.provenance = Some(Box::new(provenance));
    model.save(&args.output, &inputs(args))?;

    println!(
        "added {} demonstration{} to {} ({kept} kept): trained on {}, {} per frame after alignment, {}D, every local GP from the model's ({} iterations)",
        demos.len(),
        if demos.len() == 1 { "" } else { "s" },
        from.display(),
        report.demos,
        report.samples,
        model.dim,
        args.warm_iter
    );
    print_fit(&model, &report, read_s, &args.output);
    Ok(())
}

/// The fit, stage times and output lines both kinds of TPGP training print.
fn print_fit(model: &Model, report: &tpgp_core::train::TrainReport, read_s: f64, output: &Path) {
    for (name, bound) in model.frame_names.iter().zip(&report.bound_per_frame) {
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
    println!("model: {}", output.display());
}

/// Run `tpgp train`.
pub fn run(args: &TrainArgs, quiet: bool) -> anyhow::Result<()> {
    if args.method == Method::Tpgmm {
        return run_tpgmm(args, quiet);
    }
    if let Some(from) = &args.from {
        return run_incremental(args, from, quiet);
    }
    let mut config = match &args.config {
        Some(p) => load_config(p)?,
        None => TunedConfig { tune: Some(TuneConfig::selection()), ..TunedConfig::default() },
    };
    if args.no_select {
        config.tune = None;
    }
    if let Some(s) = args.seed {
        config.train.seed = s;
    }
    check_inducing(&config.train, args.max_inducing)?;
    check_model_output(args)?;
    let Inputs { frame_names, demos, recordings, read_s } = read_inputs(args, quiet)?;
    if args.config.is_none() && config.tune.is_some() && demos.len() < 3 {
        println!(
            "note: {} demonstration(s) are too few to choose the configuration by validation (3 are needed); training the default",
            demos.len()
        );
        config.tune = None;
    }

    let bar = progress::bar(0, "training", quiet);
    let result = train_tuned(&demos, &frame_names, &config, &mut |stage| {
        bar.set_length(stage.total as u64);
        bar.set_position(stage.index as u64);
        bar.set_message(stage.name.to_string());
    });
    bar.finish_and_clear();
    let (mut model, report, validation) = result.context("training failed")?;
    // The configuration the model was trained with: given as --config, it trains this model
    // again without the search.
    let trained_with = match &validation {
        Some(v) => TunedConfig::from(v.config(&config.train)),
        None => config.clone(),
    };
    let mut provenance =
        Provenance::from_recordings(&recordings, serde_json::to_value(&trained_with)?)?;
    provenance.validation = validation.clone();
    model.provenance = Some(Box::new(provenance));
    model.save(&args.output, &inputs(args))?;

    let samples: usize = demos.iter().map(Demonstration::len).sum();
    println!(
        "trained on {} demonstrations ({} samples read, {} per frame after alignment), {}D",
        report.demos, samples, report.samples, model.dim
    );
    println!("frames: {}", frame_names.join(", "));
    if let Some(v) = &validation {
        print_validation(v, "");
    }
    print_fit(&model, &report, read_s, &args.output);
    Ok(())
}
