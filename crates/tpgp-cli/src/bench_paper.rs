//! `tpgp bench paper`: the paper's section V experiments on our synthetic tasks, written as
//! `results.md` (tables with Mann-Whitney significance) and PNG figures.
//!
//! Every number in the output is computed by this run: the synthetic sets are generated from
//! the given seeds, every method is trained on the training demonstrations only and scored on
//! the training configurations and on held-out ones. Several seeds pool their configurations
//! (a new training set and new test configurations per seed), so the significance tests see
//! more samples. Nothing is tuned here: the defaults were chosen on other seeds.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use nalgebra::Vector3;
use plotters::style::RGBColor;
use tpgp_core::Pose;
use tpgp_core::baseline::{Reproduction, TpGmm, TpGmmConfig};
use tpgp_core::demo::Demonstration;
use tpgp_core::evaluation::{
    Metric, Outcome, Summary, TPGMM_REPLANS, compare, score, score_moving, significantly_lower,
    summarise, tpgmm_moving, tpgp_moving,
};
use tpgp_core::mean::MeanConfig;
use tpgp_core::model::{Model, write_atomic};
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::synth::{
    self, MovingConfiguration, Shift, Task, TaskSet, generate, generate_moving, generate_shifted,
};
use tpgp_core::train::{Split, TrainConfig, train};
use tpgp_core::tuning::TuneConfig;

use crate::plot::{OtherPath, paths_scene, plane_points, relevance_scene, write_panels};
use crate::usage;

/// Arguments of `tpgp bench paper`.
#[derive(Debug, Args)]
pub struct BenchPaperArgs {
    /// Directory for results.md and the figures (created if missing).
    #[arg(long, default_value = "docs", value_name = "DIR")]
    pub out: PathBuf,
    /// Reduced run for CI: 5 held-out configurations, demonstration counts 4 and 10 only.
    #[arg(long)]
    pub quick: bool,
    /// Seeds of the synthetic sets; configurations of all seeds are pooled.
    #[arg(long, value_delimiter = ',', default_values_t = [0u64], value_name = "SEEDS")]
    pub seeds: Vec<u64>,
    /// Training demonstrations per set (the paper uses 10).
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub train: usize,
    /// Held-out configurations per set (default 20, 5 with --quick).
    #[arg(long, value_name = "N")]
    pub test: Option<usize>,
}

/// One trained-and-scored method on one task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Variant {
    /// TPGP with the default training configuration.
    Tpgp,
    /// TPGP without variance minimisation (p_v = 0; paper Table I).
    NoVarMin,
    /// TPGP whose classifier ignores the variance term (lambda_g = 0; paper Fig. 10).
    NoJg,
    /// TPGP with the paper's disjoint data split instead of cross-fitting.
    Disjoint,
    /// TPGP trained on the first n demonstrations only (paper Table IV).
    Demos(usize),
    /// The same without variance minimisation (paper Table V).
    DemosNoVarMin(usize),
    /// The paper's method as written (`TrainConfig::paper`).
    Paper,
    /// The paper's baseline: TP-GMM with GMR, tracked by an LQR.
    TpGmmLqr,
    /// The default with one of the generalisation switches changed.
    Switch(Switch),
}

/// The switches the generalisation work tried (docs/generalisation.md), each changed alone on
/// top of the default: the ones that are off by default switched on, the parts of the default
/// switched off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Switch {
    /// An explicit mean function for each local GP (`TrainConfig::mean`).
    Mean,
    /// Without confidence-weighted blending (`StepGains::confidence` 0, the paper's blending).
    NoConfidence,
    /// Gains chosen by leave-demonstrations-out validation (`TrainConfig::tune`).
    Tuned,
    /// The classifier's samples weighted by their speed, 1 (`TrainConfig::speed_weighting`).
    SpeedWeighting,
    /// No phase attractor.
    NoAttractor,
    /// The attractor without its feedforward (the pull alone).
    NoFeedforward,
    /// Progress votes as in the paper (`StepGains::monotone_phi` off).
    NoMonotone,
}

impl Switch {
    const ALL: [Switch; 7] = [
        Switch::Mean,
        Switch::Tuned,
        Switch::SpeedWeighting,
        Switch::NoConfidence,
        Switch::NoAttractor,
        Switch::NoFeedforward,
        Switch::NoMonotone,
    ];

    fn label(self) -> &'static str {
        match self {
            Switch::Mean => "+ mean function",
            Switch::NoConfidence => "- confidence blending",
            Switch::Tuned => "+ validation-tuned gains",
            Switch::SpeedWeighting => "+ speed-weighted classifier",
            Switch::NoAttractor => "- attractor",
            Switch::NoFeedforward => "- attractor feedforward",
            Switch::NoMonotone => "- bounded progress votes",
        }
    }

    fn apply(self, c: &mut TrainConfig) {
        match self {
            Switch::Mean => c.mean = Some(MeanConfig::default()),
            Switch::NoConfidence => c.gains.confidence = 0.0,
            Switch::Tuned => c.tune = Some(TuneConfig::default()),
            Switch::SpeedWeighting => c.speed_weighting = 1.0,
            Switch::NoAttractor => c.attractor = None,
            Switch::NoFeedforward => c.gains.feedforward = 0.0,
            Switch::NoMonotone => c.gains.monotone_phi = false,
        }
    }
}

impl Variant {
    fn label(self) -> String {
        match self {
            Variant::Tpgp => "TPGP".into(),
            Variant::NoVarMin => "TPGP w/o var. min.".into(),
            Variant::NoJg => "TPGP, λ_g = 0".into(),
            Variant::Disjoint => "TPGP, disjoint split".into(),
            Variant::Demos(n) => format!("{n} demos"),
            Variant::DemosNoVarMin(n) => format!("{n} demos w/o var. min."),
            Variant::Paper => "TPGP (paper)".into(),
            Variant::TpGmmLqr => "TPGMM-LQR".into(),
            Variant::Switch(s) => format!("TPGP {}", s.label()),
        }
    }

    /// Train on `demos`.
    fn fit(self, demos: &[Demonstration], frame_names: &[String]) -> anyhow::Result<Trained> {
        Ok(match self {
            Variant::TpGmmLqr => {
                Trained::TpGmm(TpGmm::fit(demos, &TpGmmConfig::default())?, Reproduction::Lqr)
            }
            _ => Trained::Tpgp(Box::new(train(demos, frame_names, &self.train_config())?.0)),
        })
    }

    fn train_config(self) -> TrainConfig {
        if self == Variant::Paper {
            return TrainConfig::paper();
        }
        let mut c = TrainConfig::default();
        match self {
            Variant::Tpgp | Variant::Demos(_) => {}
            Variant::NoVarMin | Variant::DemosNoVarMin(_) => c.gains.p_v = 0.0,
            Variant::NoJg => c.classifier.lambda_g = 0.0,
            Variant::Disjoint => c.split = Split::Disjoint { classifier_share: 0.5 },
            Variant::Switch(s) => s.apply(&mut c),
            Variant::TpGmmLqr | Variant::Paper => {}
        }
        c
    }

    fn demos(self) -> Option<usize> {
        match self {
            Variant::Demos(n) | Variant::DemosNoVarMin(n) => Some(n),
            _ => None,
        }
    }
}

/// A reproduction as the figures need it.
#[derive(Debug, Clone)]
struct Repro {
    positions: Vec<Vector3<f64>>,
    /// Relevance per point (TPGP only).
    alpha: Option<Vec<Vec<f64>>>,
}

/// A trained method.
#[derive(Debug)]
enum Trained {
    Tpgp(Box<Model>),
    TpGmm(TpGmm, Reproduction),
}

impl Trained {
    /// Reproduce from `start` for fixed `frames`.
    fn reproduce(&self, start: &Vector3<f64>, frames: &[Pose]) -> anyhow::Result<Repro> {
        Ok(match self {
            Trained::Tpgp(model) => {
                let traj = rollout(model, start, frames, &RolloutOptions::default())?;
                Repro { positions: traj.positions, alpha: Some(traj.alpha) }
            }
            Trained::TpGmm(gmm, how) => {
                Repro { positions: gmm.reproduce(start, frames, *how)?, alpha: None }
            }
        })
    }

    /// Reproduce a configuration of the moving set, feeding each tick the frame poses of that
    /// tick only (`evaluation::tpgp_moving`, `evaluation::tpgmm_moving`). Returns the
    /// reproduction and the normalised time of each of its points.
    fn reproduce_moving(&self, config: &MovingConfiguration) -> anyhow::Result<(Repro, Vec<f64>)> {
        Ok(match self {
            Trained::Tpgp(model) => {
                let (traj, times) = tpgp_moving(model, config)?;
                (Repro { positions: traj.positions, alpha: Some(traj.alpha) }, times)
            }
            Trained::TpGmm(gmm, _) => {
                let (positions, times) = tpgmm_moving(gmm, config, TPGMM_REPLANS)?;
                (Repro { positions, alpha: None }, times)
            }
        })
    }

    fn model(&self) -> Option<&Model> {
        match self {
            Trained::Tpgp(m) => Some(m),
            Trained::TpGmm(..) => None,
        }
    }
}

/// A method's results on one task, pooled over the seeds.
#[derive(Debug)]
struct Evaluated {
    train: Vec<Outcome>,
    test: Vec<Outcome>,
    /// Out-of-distribution outcomes per shift, filled on demand.
    ood: HashMap<Shift, Vec<Outcome>>,
    /// Reproductions of the first seed, for the figures.
    first_train: Vec<Repro>,
    first_test: Vec<Repro>,
    first_ood: HashMap<Shift, Vec<Repro>>,
    /// The trained method per seed.
    models: Vec<Trained>,
    /// Training time summed over the seeds.
    train_s: f64,
}

impl Evaluated {
    fn first_model(&self) -> Option<&Model> {
        self.models.first().and_then(Trained::model)
    }
}

/// Score every configuration of `configs` (its start and frames) with `method`.
fn score_all(
    method: &Trained,
    set: &TaskSet,
    configs: &[Demonstration],
    keep: bool,
) -> anyhow::Result<(Vec<Outcome>, Vec<Repro>)> {
    score_each(configs, keep, |d| {
        let start = d.positions().first().copied().unwrap_or_else(Vector3::zeros);
        let r = method.reproduce(&start, d.frames())?;
        Ok((score(set, d, &r.positions), r))
    })
}

/// [`score_all`] for the moving set.
fn score_moving_all(
    method: &Trained,
    set: &TaskSet,
    configs: &[MovingConfiguration],
    keep: bool,
) -> anyhow::Result<(Vec<Outcome>, Vec<Repro>)> {
    score_each(configs, keep, |c| {
        let (r, times) = method.reproduce_moving(c)?;
        Ok((score_moving(set, c, &r.positions, &times), r))
    })
}

/// The outcome of `one` on every configuration, and the reproductions too when `keep`.
fn score_each<C>(
    configs: &[C],
    keep: bool,
    mut one: impl FnMut(&C) -> anyhow::Result<(Outcome, Repro)>,
) -> anyhow::Result<(Vec<Outcome>, Vec<Repro>)> {
    let mut outcomes = Vec::with_capacity(configs.len());
    let mut kept = Vec::new();
    for c in configs {
        let (outcome, r) = one(c)?;
        outcomes.push(outcome);
        if keep {
            kept.push(r);
        }
    }
    Ok((outcomes, kept))
}

struct Suite {
    seeds: Vec<u64>,
    n_train: usize,
    n_test: usize,
    sets: HashMap<(Task, u64), TaskSet>,
    done: HashMap<(Task, Variant), Evaluated>,
}

impl Suite {
    fn set(&mut self, task: Task, seed: u64) -> anyhow::Result<&TaskSet> {
        if !self.sets.contains_key(&(task, seed)) {
            let set = generate(task, self.n_train, self.n_test, seed)
                .with_context(|| format!("generating {} with seed {seed}", task.name()))?;
            self.sets.insert((task, seed), set);
        }
        self.sets.get(&(task, seed)).context("set just generated")
    }

    /// Train and score `variant` on `task` over all seeds (once; later calls reuse it).
    fn get(&mut self, task: Task, variant: Variant) -> anyhow::Result<&Evaluated> {
        let variant = self.resolve(variant);
        if !self.done.contains_key(&(task, variant)) {
            let mut ev = Evaluated {
                train: Vec::new(),
                test: Vec::new(),
                ood: HashMap::new(),
                first_train: Vec::new(),
                first_test: Vec::new(),
                first_ood: HashMap::new(),
                models: Vec::new(),
                train_s: 0.0,
            };
            for (i, seed) in self.seeds.clone().into_iter().enumerate() {
                let set = self.set(task, seed)?.clone();
                let n = variant.demos().unwrap_or(set.train.len()).min(set.train.len());
                let demos = &set.train[..n];
                let what = || format!("{} on {} (seed {seed})", variant.label(), task.name());
                let clock = Instant::now();
                let method = variant
                    .fit(demos, &set.frame_names)
                    .with_context(|| format!("training {}", what()))?;
                ev.train_s += clock.elapsed().as_secs_f64();
                let (o, r) = score_all(&method, &set, demos, i == 0).with_context(what)?;
                ev.train.extend(o);
                ev.first_train.extend(r);
                let (o, r) = score_all(&method, &set, &set.test, i == 0).with_context(what)?;
                ev.test.extend(o);
                ev.first_test.extend(r);
                ev.models.push(method);
            }
            self.done.insert((task, variant), ev);
        }
        self.done.get(&(task, variant)).context("variant just evaluated")
    }

    /// Training on all demonstrations is the default variant: do not train it twice.
    fn resolve(&self, variant: Variant) -> Variant {
        // The same configuration under two names is trained once.
        if variant == Variant::Paper {
            for same in [Variant::Tpgp, Variant::Disjoint] {
                if same.train_config() == TrainConfig::paper() {
                    return same;
                }
            }
        }
        match variant {
            Variant::Demos(n) if n == self.n_train => Variant::Tpgp,
            Variant::DemosNoVarMin(n) if n == self.n_train => Variant::NoVarMin,
            v => v,
        }
    }

    /// Score `variant` on `task`'s out-of-distribution configurations under `shift` (the
    /// same models as [`Suite::get`], `n_test` configurations per seed).
    fn get_ood(
        &mut self,
        task: Task,
        variant: Variant,
        shift: Shift,
    ) -> anyhow::Result<&[Outcome]> {
        let variant = self.resolve(variant);
        self.get(task, variant)?;
        let has = self.done.get(&(task, variant)).is_some_and(|e| e.ood.contains_key(&shift));
        if !has {
            let mut outcomes = Vec::new();
            let mut first = Vec::new();
            for (i, seed) in self.seeds.clone().into_iter().enumerate() {
                let set = self.set(task, seed)?.clone();
                let ev = self.done.get(&(task, variant)).context("evaluated above")?;
                let method = ev.models.get(i).context("one model per seed")?;
                let what = || {
                    format!("{} on {} shifted {shift} (seed {seed})", variant.label(), task.name())
                };
                let (o, r) = if shift.is_moving() {
                    let configs = generate_moving(task, self.n_test, seed)?;
                    score_moving_all(method, &set, &configs, i == 0).with_context(what)?
                } else {
                    let configs = generate_shifted(task, shift, self.n_test, seed)?;
                    score_all(method, &set, &configs, i == 0).with_context(what)?
                };
                outcomes.extend(o);
                first.extend(r);
            }
            let ev = self.done.get_mut(&(task, variant)).context("evaluated above")?;
            ev.ood.insert(shift, outcomes);
            ev.first_ood.insert(shift, first);
        }
        let ev = self.done.get(&(task, variant)).context("evaluated above")?;
        Ok(ev.ood.get(&shift).map_or(&[][..], Vec::as_slice))
    }

    /// Every out-of-distribution set that applies to `task`, pooled in `Shift::ALL` order.
    fn pooled_ood(&mut self, task: Task, variant: Variant) -> anyhow::Result<Vec<Outcome>> {
        let mut pooled = Vec::new();
        for shift in Shift::ALL.into_iter().filter(|s| s.applies_to(task)) {
            pooled.extend_from_slice(self.get_ood(task, variant, shift)?);
        }
        Ok(pooled)
    }
}

/// Markdown table of `rows` (label, results): per goal, Frechet and success, train and test.
/// A value is bold when it is significantly better (one-sided Mann-Whitney U, p < 0.05) than
/// the value of every other row, as in the paper's tables.
fn metrics_table(rows: &[(String, &Evaluated)], goals: usize) -> String {
    let mut metrics: Vec<(String, Metric)> =
        (0..goals).map(|g| (format!("goal {}", g + 1), Metric::Goal(g))).collect();
    metrics.push(("Fréchet".into(), Metric::Frechet));
    metrics.push(("final error".into(), Metric::FinalError));
    metrics.push(("success".into(), Metric::Failure));
    let mut s = String::from("| |");
    for (name, _) in &metrics {
        let _ = write!(s, " {name} train | {name} test |");
    }
    s.push_str("\n|---|");
    s.push_str(&"---:|".repeat(2 * metrics.len()));
    s.push('\n');
    for (r, (label, ev)) in rows.iter().enumerate() {
        let _ = write!(s, "| {label} |");
        for (_, metric) in &metrics {
            for split in [Split2::Train, Split2::Test] {
                let own = split.of(ev);
                let best = rows.len() > 1
                    && rows.iter().enumerate().all(|(q, (_, other))| {
                        q == r || significantly_lower(own, split.of(other), *metric)
                    });
                let value = match metric {
                    Metric::Failure => format!("{:.0} %", 100.0 * (1.0 - metric.mean(own))),
                    _ => fmt_distance(metric.mean(own)),
                };
                if best {
                    let _ = write!(s, " **{value}** |");
                } else {
                    let _ = write!(s, " {value} |");
                }
            }
        }
        s.push('\n');
    }
    s
}

#[derive(Clone, Copy)]
enum Split2 {
    Train,
    Test,
}

impl Split2 {
    fn of(self, ev: &Evaluated) -> &[Outcome] {
        match self {
            Split2::Train => &ev.train,
            Split2::Test => &ev.test,
        }
    }
}

/// Which reproduction of the first seed a figure panel shows.
#[derive(Debug, Clone, Copy)]
enum Pick {
    Train(usize),
    Test(usize),
    Ood(Shift, usize),
}

impl Pick {
    fn of(self, ev: &Evaluated) -> Option<&Repro> {
        match self {
            Pick::Train(i) => ev.first_train.get(i),
            Pick::Test(i) => ev.first_test.get(i),
            Pick::Ood(s, i) => ev.first_ood.get(&s).and_then(|v| v.get(i)),
        }
    }
}

/// One figure of side-by-side panels: each shows a configuration's demonstration, the TPGP
/// rollout coloured by relevance and other methods' reproductions dashed.
fn paths_figure(
    path: &Path,
    title: &str,
    frame_names: &[String],
    panels: &[(String, &Demonstration, Pick)],
    tpgp: &Evaluated,
    others: &[(String, RGBColor, &Evaluated)],
) -> anyhow::Result<()> {
    let mut scenes = Vec::new();
    for (i, (name, demo, pick)) in panels.iter().enumerate() {
        let Some(own) = pick.of(tpgp) else { continue };
        let alpha = own.alpha.clone().unwrap_or_default();
        let other_paths = others
            .iter()
            .filter_map(|(label, colour, ev)| {
                pick.of(ev).map(|r| OtherPath {
                    label: label.clone(),
                    colour: *colour,
                    points: plane_points(&r.positions),
                })
            })
            .collect();
        let frames: &[Pose] = demo.frames();
        let scene = paths_scene(
            frame_names,
            &[(demo.positions(), frames)],
            &[(&own.positions, &alpha, frames)],
            other_paths,
        );
        let letter = char::from(b'a' + u8::try_from(i % 26).unwrap_or(0));
        scenes.push((format!("({letter}) {name}"), scene));
    }
    write_panels(path, title, &scenes, (700, 700))
}

/// The usual pair of panels: the first training configuration and held-out configuration `k`.
fn train_test_panels(set: &TaskSet, k: usize) -> Vec<(String, &Demonstration, Pick)> {
    let mut v = Vec::new();
    if let Some(d) = set.train.first() {
        v.push(("training configuration".to_string(), d, Pick::Train(0)));
    }
    if let Some(d) = set.test.get(k) {
        v.push((format!("held-out configuration {k}"), d, Pick::Test(k)));
    }
    v
}

/// Index of the first held-out configuration where `a` succeeds and `b` fails (the kind of
/// case the paper's figures show), else 0.
fn contrast_index(a: &Evaluated, b: &Evaluated, configs: usize) -> usize {
    (0..configs.min(a.first_test.len()).min(b.first_test.len()))
        .find(|&i| a.test[i].success && !b.test[i].success)
        .unwrap_or(0)
}

/// Three significant digits for distances below 10 (tasks range from metres to centimetres).
fn fmt_distance(v: f64) -> String {
    if !v.is_finite() || v.abs() >= 10.0 {
        format!("{v:.1}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else if v.abs() >= 0.1 {
        format!("{v:.3}")
    } else {
        format!("{v:.4}")
    }
}

fn fmt_summary(s: &Summary) -> String {
    format!("{:.0} % success over {} configurations", 100.0 * s.success_rate, s.configurations)
}

/// Git commit of the working tree, with "-dirty" when it has changes ("unknown" outside git).
fn commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(c) => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty { format!("{c}-dirty") } else { c }
        }
        None => "unknown".into(),
    }
}

fn summary_json(s: &Summary) -> serde_json::Value {
    serde_json::json!({
        "configurations": s.configurations,
        "success_rate": s.success_rate,
        "goal_distances": s.goal_distances,
        "frechet": s.frechet,
        "final_error": s.final_error,
    })
}

/// The out-of-distribution sets a method was scored on, by shift name.
fn ood_json(ev: &Evaluated) -> serde_json::Value {
    let sets: serde_json::Map<String, serde_json::Value> = Shift::ALL
        .iter()
        .filter_map(|s| ev.ood.get(s).map(|o| (s.name().to_string(), summary_json(&summarise(o)))))
        .collect();
    serde_json::Value::Object(sets)
}

/// Every evaluated (task, method) as JSON, for scripts and tests.
fn results_json(
    suite: &Suite,
    args: &BenchPaperArgs,
    commit: &str,
    n_test: usize,
    total_s: f64,
) -> String {
    let mut rows: Vec<_> = suite.done.iter().collect();
    rows.sort_by_key(|((task, v), _)| (task.name(), v.label()));
    let results: Vec<_> = rows
        .into_iter()
        .map(|((task, v), ev)| {
            serde_json::json!({
                "task": task.name(),
                "method": v.label(),
                "train": summary_json(&summarise(&ev.train)),
                "test": summary_json(&summarise(&ev.test)),
                "ood": ood_json(ev),
                "train_seconds": ev.train_s,
            })
        })
        .collect();
    let doc = serde_json::json!({
        "commit": commit,
        "quick": args.quick,
        "seeds": args.seeds,
        "train_demonstrations": args.train,
        "test_configurations": n_test,
        "seconds": total_s,
        "results": results,
    });
    serde_json::to_string_pretty(&doc).unwrap_or_default() + "\n"
}

/// Colours of the other methods in the figures.
const BASELINE_ORANGE: RGBColor = RGBColor(255, 127, 14);
const ABLATION_GREY: RGBColor = RGBColor(60, 60, 60);

/// The tasks of the comparison tables, in the paper's order.
const COMPARED: [Task; 5] =
    [Task::TwoFrame, Task::ThreeFrame, Task::Letter, Task::PickPlace, Task::TwoFrameIrrelevant];

fn pct(v: f64) -> String {
    format!("{:.0} %", 100.0 * v)
}

/// Run `tpgp bench paper`.
pub fn run(args: &BenchPaperArgs) -> anyhow::Result<()> {
    if args.seeds.is_empty() {
        usage!("--seeds: give at least one seed");
    }
    if args.train < 4 {
        usage!("--train {}: the demonstration-count table needs at least 4", args.train);
    }
    let n_test = args.test.unwrap_or(if args.quick { 5 } else { 20 });
    if n_test == 0 {
        usage!("--test 0: give at least one held-out configuration");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the output directory", args.out.display()))?;
    // Before anything is written: figures and tables in a tracked docs/ would make the tree
    // dirty by the time the header is composed.
    let commit = commit();
    let clock = Instant::now();
    let mut suite = Suite {
        seeds: args.seeds.clone(),
        n_train: args.train,
        n_test,
        sets: HashMap::new(),
        done: HashMap::new(),
    };
    let seed0 = args.seeds[0];
    let mut md = String::new();
    let mut times = Vec::new();
    let fig = |name: &str| args.out.join(name);
    let tpgmm = Variant::TpGmmLqr;

    // Fig. 6 and Table I: variance minimisation on the two-frame task.
    let t = Instant::now();
    let task = Task::TwoFrame;
    let set0 = suite.set(task, seed0)?.clone();
    suite.get(task, Variant::Tpgp)?;
    suite.get(task, Variant::NoVarMin)?;
    let (tp, nv) = (&suite.done[&(task, Variant::Tpgp)], &suite.done[&(task, Variant::NoVarMin)]);
    md += "## Two-frame task (Fig. 6)\n\n";
    let _ = writeln!(
        md,
        "TPGP: training {}; held-out {}.\n",
        fmt_summary(&summarise(&tp.train)),
        fmt_summary(&summarise(&tp.test))
    );
    let panels = train_test_panels(&set0, 0);
    paths_figure(
        &fig("fig6_two_frame.png"),
        "Two-frame task: TPGP",
        &set0.frame_names,
        &panels,
        tp,
        &[],
    )?;
    md += "![Fig. 6](fig6_two_frame.png)\n\n";
    md += "## Table I: with and without variance minimisation (two-frame task)\n\n";
    md += &metrics_table(&[(Variant::NoVarMin.label(), nv), (Variant::Tpgp.label(), tp)], 2);
    let k = contrast_index(tp, nv, set0.test.len());
    let panels = train_test_panels(&set0, k);
    let others = [(Variant::NoVarMin.label(), ABLATION_GREY, nv)];
    paths_figure(
        &fig("fig9_var_min.png"),
        "TPGP with (coloured) and without (dashed) variance minimisation",
        &set0.frame_names,
        &panels,
        tp,
        &others,
    )?;
    let _ = writeln!(
        md,
        "\n![Fig. 9](fig9_var_min.png)\n\nHeld-out panel: the first configuration of seed {seed0} where TPGP succeeds and the ablation fails (configuration 0 if there is none).\n"
    );
    times.push(("Table I", t.elapsed().as_secs_f64()));

    // Tables II and III, Figs. 11 and 12, and the same comparison on the other tasks.
    let t = Instant::now();
    for (task, title, figure) in [
        (
            Task::TwoFrame,
            "Table II: TPGP vs TPGMM-LQR, two-frame task",
            "fig11_two_frame_tpgmm.png",
        ),
        (
            Task::ThreeFrame,
            "Table III: TPGP vs TPGMM-LQR, three-frame task",
            "fig12_three_frame_tpgmm.png",
        ),
        (Task::Letter, "Writing task (Fig. 8): TPGP vs TPGMM-LQR", "fig8_letter.png"),
        (Task::PickPlace, "Pick-and-place (3D): TPGP vs TPGMM-LQR", "fig_pick_place.png"),
    ] {
        let set0 = suite.set(task, seed0)?.clone();
        suite.get(task, Variant::Tpgp)?;
        suite.get(task, tpgmm)?;
        let (tp, gm) = (&suite.done[&(task, Variant::Tpgp)], &suite.done[&(task, tpgmm)]);
        let _ = writeln!(md, "## {title}\n");
        md += &metrics_table(&[(tpgmm.label(), gm), (Variant::Tpgp.label(), tp)], set0.goals.len());
        let k = contrast_index(tp, gm, set0.test.len());
        let panels = train_test_panels(&set0, k);
        let others = [(tpgmm.label(), BASELINE_ORANGE, gm)];
        let view = if task == Task::PickPlace { " (top view)" } else { "" };
        paths_figure(
            &fig(figure),
            &format!("{}: TPGP (coloured by relevance) and TPGMM-LQR (orange){view}", task.name()),
            &set0.frame_names,
            &panels,
            tp,
            &others,
        )?;
        let _ = writeln!(md, "\n![{}]({figure})\n", task.name());
    }
    md += "Held-out panels: the first configuration where TPGP succeeds and TPGMM-LQR fails (configuration 0 if there is none).\n\n";
    times.push(("Tables II, III, writing, pick-and-place", t.elapsed().as_secs_f64()));

    // Irrelevant frame (Fig. 7).
    let t = Instant::now();
    let task = Task::TwoFrameIrrelevant;
    suite.get(task, Variant::Tpgp)?;
    suite.get(task, tpgmm)?;
    let (ev, gm) = (&suite.done[&(task, Variant::Tpgp)], &suite.done[&(task, tpgmm)]);
    md += "## Irrelevant frame (Fig. 7)\n\n";
    if let Some(model) = ev.first_model() {
        let mut alpha = vec![0.0; model.frames()];
        let (mut max_w, mut sum_w) = (0.0_f64, 0.0);
        let grid = 201;
        for i in 0..grid {
            model.classifier.weights(i as f64 / (grid - 1) as f64, &mut alpha);
            let w = alpha.last().copied().unwrap_or(0.0);
            max_w = max_w.max(w);
            sum_w += w / grid as f64;
        }
        let _ = writeln!(
            md,
            "Relevance of the irrelevant third frame over phi in [0, 1] (seed {seed0}): max {max_w:.3}, mean {sum_w:.4}.\n"
        );
        write_panels(
            &fig("fig7_irrelevant.png"),
            "Relevance with an irrelevant third frame",
            &[(String::new(), relevance_scene(model))],
            (900, 500),
        )?;
        md += "![Fig. 7](fig7_irrelevant.png)\n\n";
    }
    md += &metrics_table(&[(tpgmm.label(), gm), (Variant::Tpgp.label(), ev)], 2);
    md += "\n";
    times.push(("irrelevant frame", t.elapsed().as_secs_f64()));

    // Fig. 10: the J_g term on the three-frame task.
    let t = Instant::now();
    let task = Task::ThreeFrame;
    suite.get(task, Variant::NoJg)?;
    let (tp, nj) = (&suite.done[&(task, Variant::Tpgp)], &suite.done[&(task, Variant::NoJg)]);
    md += "## The classifier's variance term J_g (Fig. 10, three-frame task)\n\n";
    md += &metrics_table(&[(Variant::NoJg.label(), nj), (Variant::Tpgp.label(), tp)], 3);
    if let (Some(a), Some(b)) = (nj.first_model(), tp.first_model()) {
        let panels = [
            ("(a) without J_g (λ_g = 0)".to_string(), relevance_scene(a)),
            ("(b) with J_g".to_string(), relevance_scene(b)),
        ];
        write_panels(
            &fig("fig10_lambda_g.png"),
            "Relevance on the three-frame task",
            &panels,
            (700, 450),
        )?;
        md += "\n![Fig. 10](fig10_lambda_g.png)\n\n";
    }
    times.push(("Fig. 10", t.elapsed().as_secs_f64()));

    // Tables IV and V: number of demonstrations.
    let t = Instant::now();
    let counts: Vec<usize> =
        if args.quick { vec![4, args.train] } else { vec![4, 6, 8, args.train] };
    md += "## Tables IV and V: number of demonstrations\n\n";
    md += "Each row trains on the first n training demonstrations; every row is tested on the same held-out configurations. Bold: significantly better than every other row.\n\n";
    for task in [Task::PickPlace, Task::TwoFrame] {
        let goals = suite.set(task, seed0)?.goals.len();
        let mut keys: Vec<Variant> = counts.iter().map(|&n| Variant::Demos(n)).collect();
        keys.extend([4, args.train].map(Variant::DemosNoVarMin));
        for &v in &keys {
            suite.get(task, v)?;
        }
        let _ = writeln!(md, "### {}\n", task.name());
        let rows: Vec<(String, &Evaluated)> =
            keys.iter().map(|&v| (v.label(), &suite.done[&(task, suite.resolve(v))])).collect();
        md += &metrics_table(&rows, goals);
        md += "\n";
    }
    times.push(("Tables IV, V", t.elapsed().as_secs_f64()));

    // The split the paper leaves open.
    let t = Instant::now();
    md += "## Data split: cross-fitting vs the paper's disjoint split\n\n";
    md += "| task | cross-fit success train | test | disjoint success train | test | cross-fit Fréchet test | disjoint Fréchet test |\n|---|---:|---:|---:|---:|---:|---:|\n";
    for task in COMPARED {
        suite.get(task, Variant::Disjoint)?;
        let (a, b) = (&suite.done[&(task, Variant::Tpgp)], &suite.done[&(task, Variant::Disjoint)]);
        let (ta, sa, tb, sb) =
            (summarise(&a.train), summarise(&a.test), summarise(&b.train), summarise(&b.test));
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} |",
            task.name(),
            pct(ta.success_rate),
            pct(sa.success_rate),
            pct(tb.success_rate),
            pct(sb.success_rate),
            fmt_distance(sa.frechet),
            fmt_distance(sb.frechet)
        );
    }
    md += "\n";
    times.push(("split", t.elapsed().as_secs_f64()));

    // Out-of-distribution configurations.
    let t = Instant::now();
    md += "## Out-of-distribution configurations\n\n";
    let [(plo, phv), (mlo, mhi), (ylo, yhi)] =
        [synth::PLANAR_MOTION, synth::PICK_PLACE_MOTION, synth::YAW_DRIFT_DEGREES]
            .map(|[a, b]| (a, b));
    let _ = writeln!(
        md,
        "Same models, new configurations outside the training range (`synth::Shift`): **far** (frames beyond the training area), **close** (frames closer together than any training pair), **start** (start moved off the fixed training start), **rotated** (pick-and-place frames tilted; planar training frames already take every yaw), **moving** (the frame of the last goal moves during the rollout: from a training-like pose it slides {}-{} units, pick-and-place {}-{} m, in a straight line while turning {}-{}° about the vertical, over the first {:.0} % of the skill's nominal duration, then rests; `synth::generate_moving`). Each cell: success / mean final error (distance between where the reproduction and the configuration's demonstration end; on the moving set the demonstration is for the frame's final pose). Bold: significantly lower final error than the other method (one-sided Mann-Whitney U, p < 0.05).\n",
        plo,
        phv,
        mlo,
        mhi,
        ylo,
        yhi,
        100.0 * synth::MOTION_END
    );
    let _ = writeln!(
        md,
        "On the moving set every method sees, at each of its ticks, only the frame poses of that tick: TPGP passes them to its step (tick k at time k c_phi, running at least the nominal 1 / c_phi ticks, phi held at 1 once it gets there); TPGMM-LQR recomputes the product of its frame Gaussians and the GMR reference with them and re-solves its LQR over the remaining horizon, {TPGMM_REPLANS} times per skill (receding horizon, `TpGmm::reproduce_moving`). A goal on the moving frame counts as reached when the reproduction comes within the tolerance of where the frame is at that instant (`evaluation::score_moving`).\n"
    );
    md += "| task | method |";
    for shift in Shift::ALL {
        let _ = write!(md, " {shift} |");
    }
    md += "\n|---|---|";
    md += &"---:|".repeat(Shift::ALL.len());
    md += "\n";
    for task in COMPARED {
        let methods = [Variant::Tpgp, tpgmm];
        let mut cells: Vec<Vec<String>> = vec![Vec::new(); methods.len()];
        for shift in Shift::ALL {
            if !shift.applies_to(task) {
                for c in &mut cells {
                    c.push("n/a".into());
                }
                continue;
            }
            let a = suite.get_ood(task, methods[0], shift)?.to_vec();
            let b = suite.get_ood(task, methods[1], shift)?.to_vec();
            for (m, (own, other)) in [(&a, &b), (&b, &a)].into_iter().enumerate() {
                let s = summarise(own);
                let fe = fmt_distance(s.final_error);
                let fe = if significantly_lower(own, other, Metric::FinalError) {
                    format!("**{fe}**")
                } else {
                    fe
                };
                cells[m].push(format!("{} / {fe}", pct(s.success_rate)));
            }
        }
        for (m, c) in methods.iter().zip(cells) {
            let _ = writeln!(md, "| {} | {} | {} |", task.name(), m.label(), c.join(" | "));
        }
    }
    let task = Task::TwoFrame;
    let far = generate_shifted(task, Shift::Far, n_test, seed0)?;
    let start = generate_shifted(task, Shift::Start, n_test, seed0)?;
    let moving = generate_moving(task, n_test, seed0)?;
    let names = suite.set(task, seed0)?.frame_names.clone();
    if let (Some(f), Some(s0), Some(m)) = (far.first(), start.first(), moving.first()) {
        let panels = vec![
            ("frames far".to_string(), f, Pick::Ood(Shift::Far, 0)),
            ("start moved".to_string(), s0, Pick::Ood(Shift::Start, 0)),
            (
                "frame 2 moving (drawn where it comes to rest)".to_string(),
                &m.demonstration,
                Pick::Ood(Shift::Moving, 0),
            ),
        ];
        let (tp, gm) = (&suite.done[&(task, Variant::Tpgp)], &suite.done[&(task, tpgmm)]);
        let others = [(tpgmm.label(), BASELINE_ORANGE, gm)];
        paths_figure(
            &fig("fig_ood_two_frame.png"),
            "Out of distribution, two-frame task: TPGP and TPGMM-LQR (orange)",
            &names,
            &panels,
            tp,
            &others,
        )?;
        md += "\n![OOD](fig_ood_two_frame.png)\n\n";
    }
    times.push(("out of distribution", t.elapsed().as_secs_f64()));

    // Paper-faithful TPGP, the default and TPGMM-LQR side by side on every task.
    let t = Instant::now();
    md += "## Generalisation: paper-faithful TPGP, default TPGP and TPGMM-LQR\n\n";
    md += "`TPGP (paper)` is `TrainConfig::paper()` (zero-mean local GPs, disjoint split, no attractor, eq. 18 as written); `TPGP` the default configuration (cross-fitted classifier, the phase attractor `crate::attractor` with its feedforward, progress votes bounded so phi never decreases, `StepGains::monotone_phi`, and confidence-weighted blending, `StepGains::confidence` 1). Success on training, held-out and each out-of-distribution set (**moving**: a frame that moves during the rollout, see above), then the distances. The switches tried to improve the default (explicit mean function, confidence-weighted blending, speed-weighted classifier, validation-tuned gains, the phase attractor, bounded progress votes) are measured over six other seeds in `docs/generalisation.md`; of those the attractor (with its feedforward), the bounded votes and confidence blending are on by default; the next section changes each alone.\n\n";
    md += "| task | method | success train | test |";
    for shift in Shift::ALL {
        let _ = write!(md, " {shift} |");
    }
    md += "\n|---|---|---:|---:|";
    md += &"---:|".repeat(Shift::ALL.len());
    md += "\n";
    // The distances on the same three sets: training, held-out, and out of distribution
    // (every shift that applies, pooled).
    let mut distances = String::from(
        "\nMean distances on the training, held-out and out-of-distribution (OOD: every set above pooled) configurations; goal distances per goal, in the task's goal order.\n\n| task | method | goal distances train | test | OOD | Fréchet train | test | OOD | final error train | test | OOD |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for task in COMPARED {
        for v in [Variant::Paper, Variant::Tpgp, tpgmm] {
            let mut cells = Vec::new();
            for shift in Shift::ALL {
                if shift.applies_to(task) {
                    cells.push(pct(summarise(suite.get_ood(task, v, shift)?).success_rate));
                } else {
                    cells.push("n/a".into());
                }
            }
            let ood = summarise(&suite.pooled_ood(task, v)?);
            let ev = suite.get(task, v)?;
            let sets = [summarise(&ev.train), summarise(&ev.test), ood];
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} |",
                task.name(),
                v.label(),
                pct(sets[0].success_rate),
                pct(sets[1].success_rate),
                cells.join(" | "),
            );
            let goals = sets.iter().map(|s| {
                s.goal_distances.iter().map(|&d| fmt_distance(d)).collect::<Vec<_>>().join(", ")
            });
            let frechet = sets.iter().map(|s| fmt_distance(s.frechet));
            let final_error = sets.iter().map(|s| fmt_distance(s.final_error));
            let row: Vec<String> = goals.chain(frechet).chain(final_error).collect();
            let _ =
                writeln!(distances, "| {} | {} | {} |", task.name(), v.label(), row.join(" | "));
        }
    }
    md += &distances;
    md += "\n";
    times.push(("generalisation", t.elapsed().as_secs_f64()));

    // Each switch alone on top of the default (the issue asks for each in the results table).
    let t = Instant::now();
    md += "## Generalisation switches, one at a time\n\n";
    let (tasks, switches): (&[Task], Vec<Switch>) = if args.quick {
        // Debug-build tests run --quick: one task, and no validation tuning (minutes there).
        (&[Task::TwoFrame], Switch::ALL.into_iter().filter(|s| *s != Switch::Tuned).collect())
    } else {
        (&COMPARED, Switch::ALL.to_vec())
    };
    md += "The default with one switch changed: **+** switched on (off by default), **-** a part of the default switched off. Why each is on or off, over six other seeds: `docs/generalisation.md`. OOD: every out-of-distribution set pooled.";
    if args.quick {
        md += " With `--quick`: two_frame only, and no validation-tuned row.";
    }
    md += "\n\n| task | configuration | success test | OOD | Fréchet test | final error test | OOD |\n|---|---|---:|---:|---:|---:|---:|\n";
    for &task in tasks {
        for v in std::iter::once(Variant::Tpgp).chain(switches.iter().map(|&s| Variant::Switch(s)))
        {
            let oo = summarise(&suite.pooled_ood(task, v)?);
            let te = summarise(&suite.get(task, v)?.test);
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} |",
                task.name(),
                v.label(),
                pct(te.success_rate),
                pct(oo.success_rate),
                fmt_distance(te.frechet),
                fmt_distance(te.final_error),
                fmt_distance(oo.final_error)
            );
        }
    }
    md += "\n";
    times.push(("switches", t.elapsed().as_secs_f64()));

    let total = clock.elapsed().as_secs_f64();
    let json_path = args.out.join("results.json");
    let json = results_json(&suite, args, &commit, n_test, total);
    write_atomic(&json_path, json.as_bytes())
        .with_context(|| format!("{}: cannot write", json_path.display()))?;

    let mut head = String::from("# Results: the paper's section V on our synthetic tasks\n\n");
    let seeds: Vec<String> = args.seeds.iter().map(u64::to_string).collect();
    let _ = writeln!(
        head,
        "Generated by `tpgp bench paper{} --seeds {}` at commit `{}`, in {total:.0} s. {} training demonstrations and {n_test} held-out configurations per seed, configurations of all seeds pooled. Distances are in the task's units (pick-and-place: metres); success means every goal reached in order within the task's tolerance (planar 0.5, pick-and-place 0.02). In the tables, bold marks a value significantly lower (better) than the other rows' (one-sided Mann-Whitney U, p < 0.05, exact for small samples without ties).\n",
        if args.quick { " --quick" } else { "" },
        seeds.join(","),
        commit,
        args.train,
    );
    head += &goals_section(&suite);
    let _ = writeln!(
        head,
        "Time per section: {}.\n",
        times.iter().map(|(n, s)| format!("{n} {s:.1} s")).collect::<Vec<_>>().join(", ")
    );
    let text = head + &md;
    let out = args.out.join("results.md");
    write_atomic(&out, text.as_bytes())
        .with_context(|| format!("{}: cannot write", out.display()))?;
    println!("wrote {} and {} ({total:.1} s)", out.display(), json_path.display());
    Ok(())
}

/// Where we stand against the evaluation issue's goals, computed from this run.
fn goals_section(suite: &Suite) -> String {
    let mut s = String::from("## Goals\n\n| goal | measured | met |\n|---|---|---|\n");
    let get = |task, v| suite.done.get(&(task, v));
    let mark = |ok: bool| if ok { "yes" } else { "**no**" };
    for task in [Task::TwoFrame, Task::ThreeFrame] {
        let (Some(tp), Some(gm)) = (get(task, Variant::Tpgp), get(task, Variant::TpGmmLqr)) else {
            continue;
        };
        let (a, b) = (summarise(&tp.test), summarise(&gm.test));
        let ratios: Vec<f64> =
            a.goal_distances.iter().zip(&b.goal_distances).map(|(x, y)| x / y).collect();
        let _ = writeln!(
            s,
            "| {}: TPGP held-out goal distances at most half of TPGMM-LQR's | ratio per goal {} | {} |",
            task.name(),
            ratios.iter().map(|r| format!("{r:.2}")).collect::<Vec<_>>().join(", "),
            mark(ratios.iter().all(|r| *r <= 0.5))
        );
        let _ = writeln!(
            s,
            "| {}: TPGP held-out success above TPGMM-LQR's | {} vs {} | {} |",
            task.name(),
            pct(a.success_rate),
            pct(b.success_rate),
            mark(a.success_rate > b.success_rate)
        );
    }
    for task in [Task::PickPlace, Task::TwoFrame] {
        if let Some(ev) = get(task, Variant::Demos(4)) {
            let r = summarise(&ev.test).success_rate;
            let _ = writeln!(
                s,
                "| {}: held-out success with 4 demonstrations at least 70 % | {} | {} |",
                task.name(),
                pct(r),
                mark(r >= 0.7)
            );
        }
    }
    for task in COMPARED {
        let (Some(tp), Some(gm)) = (get(task, Variant::Tpgp), get(task, Variant::TpGmmLqr)) else {
            continue;
        };
        let paper = get(task, suite.resolve(Variant::Paper));
        let ood_rate = |ev: &Evaluated| {
            let all: Vec<Outcome> = ev.ood.values().flatten().cloned().collect();
            summarise(&all).success_rate
        };
        let mut row = |goal: String, a: f64, b: f64| {
            let _ = writeln!(
                s,
                "| {}: {goal} | {} vs {} | {} |",
                task.name(),
                pct(a),
                pct(b),
                mark(a >= b)
            );
        };
        match task {
            Task::TwoFrame | Task::ThreeFrame | Task::TwoFrameIrrelevant => {
                let (a, b) = (summarise(&tp.test).success_rate, summarise(&gm.test).success_rate);
                row("default held-out success at least TPGMM-LQR's".into(), a, b);
                row(
                    "default out-of-distribution success at least TPGMM-LQR's".into(),
                    ood_rate(tp),
                    ood_rate(gm),
                );
            }
            _ => {
                if let Some(p) = paper {
                    let (a, b) =
                        (summarise(&tp.test).success_rate, summarise(&p.test).success_rate);
                    row("default held-out success at least paper-faithful TPGP's".into(), a, b);
                    row(
                        "default out-of-distribution success at least paper-faithful TPGP's".into(),
                        ood_rate(tp),
                        ood_rate(p),
                    );
                }
            }
        }
        if let Some(p) = paper {
            let (a, b) = (summarise(&tp.test).frechet, summarise(&p.test).frechet);
            // The means decide the row; the p-value says whether a gap either way is more
            // than the configurations' spread (one-sided Mann-Whitney U, "default higher").
            let higher = compare(&tp.test, &p.test, Metric::Frechet).p_greater;
            let _ = writeln!(
                s,
                "| {}: default held-out Fréchet no worse than paper-faithful TPGP's | {} vs {} \
                 (default higher: p = {:.2}) | {} |",
                task.name(),
                fmt_distance(a),
                fmt_distance(b),
                higher,
                mark(a <= b)
            );
        }
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn evaluated(goal: f64, spread: f64, success: bool) -> Evaluated {
        let outcomes = (0..8)
            .map(|i| Outcome {
                goal_distances: vec![goal + spread * f64::from(i)],
                frechet: 1.0 + 0.01 * f64::from(i),
                success,
                final_error: goal,
            })
            .collect::<Vec<_>>();
        Evaluated {
            train: outcomes.clone(),
            test: outcomes,
            ood: HashMap::new(),
            first_train: Vec::new(),
            first_test: Vec::new(),
            first_ood: HashMap::new(),
            models: Vec::new(),
            train_s: 0.0,
        }
    }

    #[test]
    fn only_a_significantly_better_row_is_bold() {
        let good = evaluated(0.1, 0.01, true);
        let bad = evaluated(5.0, 0.01, false);
        let t = metrics_table(&[("bad".into(), &bad), ("good".into(), &good)], 1);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 4, "{t}");
        let (bad_row, good_row) = (lines[2], lines[3]);
        assert!(!bad_row.contains("**"), "{bad_row}");
        // goal 1 (train, test), final error (train, test), success (train, test) are bold;
        // the Frechet values are identical, so neither row is bold there.
        assert_eq!(good_row.matches("**").count(), 2 * 6, "{good_row}");
        assert!(good_row.contains("**100 %**") && bad_row.contains(" 0 % |"), "{t}");
        assert!(good_row.contains("**0.135**"), "mean goal distance 0.1 + 0.035: {good_row}");
        // One row alone is never bold: there is nothing to be better than.
        assert!(!metrics_table(&[("good".into(), &good)], 1).contains("**"));
    }

    #[test]
    fn distances_keep_three_significant_digits() {
        assert_eq!(fmt_distance(12.345), "12.3");
        assert_eq!(fmt_distance(1.2345), "1.23");
        assert_eq!(fmt_distance(0.12345), "0.123");
        assert_eq!(fmt_distance(0.012345), "0.0123");
        assert_eq!(fmt_distance(f64::INFINITY), "inf");
    }
}
