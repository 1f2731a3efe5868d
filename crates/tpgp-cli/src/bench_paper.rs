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
use tpgp_core::evaluation::{Metric, Outcome, Summary, score, significantly_lower, summarise};
use tpgp_core::model::{Model, write_atomic};
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::synth::{Task, TaskSet, generate};
use tpgp_core::train::{Split, TrainConfig, train};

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
        }
    }

    fn train_config(self) -> TrainConfig {
        let mut c = TrainConfig::default();
        match self {
            Variant::Tpgp | Variant::Demos(_) => {}
            Variant::NoVarMin | Variant::DemosNoVarMin(_) => c.gains.p_v = 0.0,
            Variant::NoJg => c.classifier.lambda_g = 0.0,
            Variant::Disjoint => c.split = Split::Disjoint { classifier_share: 0.5 },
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

/// A method's results on one task, pooled over the seeds.
#[derive(Debug)]
struct Evaluated {
    train: Vec<Outcome>,
    test: Vec<Outcome>,
    /// Reproductions and model of the first seed, for the figures.
    first_train: Vec<Repro>,
    first_test: Vec<Repro>,
    first_model: Option<Model>,
    /// Training time summed over the seeds.
    train_s: f64,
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
        // Training on all demonstrations is the default variant: do not train it twice.
        let variant = match variant {
            Variant::Demos(n) if n == self.n_train => Variant::Tpgp,
            Variant::DemosNoVarMin(n) if n == self.n_train => Variant::NoVarMin,
            v => v,
        };
        if !self.done.contains_key(&(task, variant)) {
            let mut ev = Evaluated {
                train: Vec::new(),
                test: Vec::new(),
                first_train: Vec::new(),
                first_test: Vec::new(),
                first_model: None,
                train_s: 0.0,
            };
            for (i, seed) in self.seeds.clone().into_iter().enumerate() {
                let set = self.set(task, seed)?.clone();
                let n = variant.demos().unwrap_or(set.train.len()).min(set.train.len());
                let demos = &set.train[..n];
                let clock = Instant::now();
                let model =
                    train(demos, &set.frame_names, &variant.train_config()).with_context(|| {
                        format!("training {} on {} (seed {seed})", variant.label(), task.name())
                    })?;
                ev.train_s += clock.elapsed().as_secs_f64();
                for (demos, outcomes, first) in [
                    (demos, &mut ev.train, &mut ev.first_train),
                    (&set.test[..], &mut ev.test, &mut ev.first_test),
                ] {
                    for d in demos {
                        let start = d.positions().first().copied().unwrap_or_else(Vector3::zeros);
                        let traj =
                            rollout(&model.0, &start, d.frames(), &RolloutOptions::default())
                                .with_context(|| {
                                    format!("rollout of {} on {}", variant.label(), task.name())
                                })?;
                        outcomes.push(score(&set, d, &traj.positions));
                        if i == 0 {
                            first
                                .push(Repro { positions: traj.positions, alpha: Some(traj.alpha) });
                        }
                    }
                }
                if i == 0 {
                    ev.first_model = Some(model.0);
                }
            }
            self.done.insert((task, variant), ev);
        }
        self.done.get(&(task, variant)).context("variant just evaluated")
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

const ABLATION_GREY: RGBColor = RGBColor(60, 60, 60);

/// Panels "training configuration" and "held-out configuration": the first seed's first
/// configuration of each, its demonstration, the TPGP rollout and any other methods' paths.
fn paths_figure(
    path: &Path,
    title: &str,
    set: &TaskSet,
    tpgp: &Evaluated,
    others: &[(String, RGBColor, &Evaluated)],
    test_index: usize,
) -> anyhow::Result<()> {
    let mut panels = Vec::new();
    for (name, demo, own, idx) in [
        ("training configuration", set.train.first(), tpgp.first_train.first(), 0),
        ("held-out configuration", set.test.get(test_index), tpgp.first_test.get(test_index), 1),
    ] {
        let (Some(demo), Some(own)) = (demo, own) else { continue };
        let alpha = own.alpha.clone().unwrap_or_default();
        let other_paths = others
            .iter()
            .filter_map(|(label, colour, ev)| {
                let r =
                    if idx == 0 { ev.first_train.first() } else { ev.first_test.get(test_index) };
                r.map(|r| OtherPath {
                    label: label.clone(),
                    colour: *colour,
                    points: plane_points(&r.positions),
                })
            })
            .collect();
        let frames: &[Pose] = demo.frames();
        let scene = paths_scene(
            &set.frame_names,
            &[(demo.positions(), frames)],
            &[(&own.positions, &alpha, frames)],
            other_paths,
        );
        panels.push((format!("({}) {name}", ['a', 'b'][idx]), scene));
    }
    write_panels(path, title, &panels, (700, 700))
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

/// Every evaluated (task, method) as JSON, for scripts and tests.
fn results_json(suite: &Suite, args: &BenchPaperArgs, n_test: usize, total_s: f64) -> String {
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
                "train_seconds": ev.train_s,
            })
        })
        .collect();
    let doc = serde_json::json!({
        "commit": commit(),
        "quick": args.quick,
        "seeds": args.seeds,
        "train_demonstrations": args.train,
        "test_configurations": n_test,
        "seconds": total_s,
        "results": results,
    });
    serde_json::to_string_pretty(&doc).unwrap_or_default() + "\n"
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
    let clock = Instant::now();
    let mut suite = Suite {
        seeds: args.seeds.clone(),
        n_train: args.train,
        n_test,
        sets: HashMap::new(),
        done: HashMap::new(),
    };
    let mut md = String::new();
    let mut section_times = Vec::new();
    let fig = |name: &str| args.out.join(name);

    // Table I and Fig. 9: variance minimisation on the two-frame task.
    let t = Instant::now();
    let task = Task::TwoFrame;
    let set0 = suite.set(task, args.seeds[0])?.clone();
    suite.get(task, Variant::Tpgp)?;
    suite.get(task, Variant::NoVarMin)?;
    let (tp, nv) = (&suite.done[&(task, Variant::Tpgp)], &suite.done[&(task, Variant::NoVarMin)]);
    md += "## Two-frame task (Fig. 6)\n\n";
    md += &format!(
        "TPGP: training {}; held-out {}.\n\n",
        fmt_summary(&summarise(&tp.train)),
        fmt_summary(&summarise(&tp.test))
    );
    paths_figure(&fig("fig6_two_frame.png"), "Two-frame task: TPGP rollouts", &set0, tp, &[], 0)?;
    md += "![Fig. 6](fig6_two_frame.png)\n\n";
    md += "## Table I: with and without variance minimisation (two-frame task)\n\n";
    md += &metrics_table(&[(Variant::NoVarMin.label(), nv), (Variant::Tpgp.label(), tp)], 2);
    let k = contrast_index(tp, nv, set0.test.len());
    paths_figure(
        &fig("fig9_var_min.png"),
        "Variance minimisation: TPGP (coloured) and without (dashed)",
        &set0,
        tp,
        &[(Variant::NoVarMin.label(), ABLATION_GREY, nv)],
        k,
    )?;
    md += &format!(
        "\n![Fig. 9](fig9_var_min.png)\n\nHeld-out panel: configuration {k} of seed {}, the first where TPGP succeeds and the ablation fails (0 if none).\n\n",
        args.seeds[0]
    );
    section_times.push(("Table I", t.elapsed().as_secs_f64()));

    // Irrelevant frame (Fig. 7).
    let t = Instant::now();
    let task = Task::TwoFrameIrrelevant;
    suite.get(task, Variant::Tpgp)?;
    let ev = &suite.done[&(task, Variant::Tpgp)];
    md += "## Irrelevant frame (Fig. 7)\n\n";
    if let Some(model) = &ev.first_model {
        let mut alpha = vec![0.0; model.frames()];
        let (mut max_w, mut sum_w) = (0.0_f64, 0.0);
        let grid = 201;
        for i in 0..grid {
            model.classifier.weights(i as f64 / (grid - 1) as f64, &mut alpha);
            let w = alpha.last().copied().unwrap_or(0.0);
            max_w = max_w.max(w);
            sum_w += w / grid as f64;
        }
        md += &format!(
            "Relevance of the irrelevant frame over phi in [0, 1] (seed {}): max {max_w:.3}, mean {sum_w:.3}. \
             TPGP: training {}; held-out {}.\n\n",
            args.seeds[0],
            fmt_summary(&summarise(&ev.train)),
            fmt_summary(&summarise(&ev.test))
        );
        write_panels(
            &fig("fig7_irrelevant.png"),
            "Relevance with an irrelevant third frame",
            &[(String::new(), relevance_scene(model))],
            (900, 500),
        )?;
        md += "![Fig. 7](fig7_irrelevant.png)\n\n";
    }
    section_times.push(("irrelevant frame", t.elapsed().as_secs_f64()));

    // Fig. 10: the J_g term on the three-frame task.
    let t = Instant::now();
    let task = Task::ThreeFrame;
    suite.get(task, Variant::Tpgp)?;
    suite.get(task, Variant::NoJg)?;
    let (tp, nj) = (&suite.done[&(task, Variant::Tpgp)], &suite.done[&(task, Variant::NoJg)]);
    md += "## The classifier's variance term (Fig. 10, three-frame task)\n\n";
    md += &metrics_table(&[(Variant::NoJg.label(), nj), (Variant::Tpgp.label(), tp)], 3);
    if let (Some(a), Some(b)) = (&nj.first_model, &tp.first_model) {
        write_panels(
            &fig("fig10_lambda_g.png"),
            "Relevance on the three-frame task",
            &[
                ("(a) without J_g (λ_g = 0)".into(), relevance_scene(a)),
                ("(b) with J_g".into(), relevance_scene(b)),
            ],
            (700, 450),
        )?;
        md += "\n![Fig. 10](fig10_lambda_g.png)\n\n";
    }
    section_times.push(("Fig. 10", t.elapsed().as_secs_f64()));

    // Writing task (Fig. 8).
    let t = Instant::now();
    let task = Task::Letter;
    let set0 = suite.set(task, args.seeds[0])?.clone();
    suite.get(task, Variant::Tpgp)?;
    let ev = &suite.done[&(task, Variant::Tpgp)];
    md += "## Writing task (Fig. 8)\n\n";
    md += &metrics_table(&[(Variant::Tpgp.label(), ev)], set0.goals.len());
    paths_figure(&fig("fig8_letter.png"), "Writing task: TPGP rollouts", &set0, ev, &[], 0)?;
    md += "\n![Fig. 8](fig8_letter.png)\n\n";
    section_times.push(("writing task", t.elapsed().as_secs_f64()));

    // Table IV / V: number of demonstrations, on pick-and-place (the paper's robot task).
    let t = Instant::now();
    let counts: Vec<usize> =
        if args.quick { vec![4, args.train] } else { vec![4, 6, 8, args.train] };
    md += "## Tables IV and V: number of demonstrations\n\n";
    for task in [Task::PickPlace, Task::TwoFrame] {
        let goals = suite.set(task, args.seeds[0])?.goals.len();
        let mut keys = Vec::new();
        for &n in &counts {
            keys.push(Variant::Demos(n));
        }
        for &n in [4, args.train].iter() {
            keys.push(Variant::DemosNoVarMin(n));
        }
        for &v in &keys {
            suite.get(task, v)?;
        }
        let resolve = |v: Variant| match v {
            Variant::Demos(n) if n == args.train => Variant::Tpgp,
            Variant::DemosNoVarMin(n) if n == args.train => Variant::NoVarMin,
            v => v,
        };
        md += &format!(
            "### {}\n\nEach row trains on the first n training demonstrations; test configurations are the same for every row. Bold: significantly better than every other row.\n\n",
            task.name()
        );
        let rows: Vec<(String, &Evaluated)> =
            keys.iter().map(|&v| (v.label(), &suite.done[&(task, resolve(v))])).collect();
        md += &metrics_table(&rows, goals);
        md += "\n";
    }
    section_times.push(("Tables IV, V", t.elapsed().as_secs_f64()));

    // The split the paper leaves open.
    let t = Instant::now();
    md += "## Data split: cross-fitting vs the paper's disjoint split\n\n";
    md += "| task | cross-fit success train | test | disjoint success train | test | cross-fit Fréchet test | disjoint Fréchet test |\n|---|---:|---:|---:|---:|---:|---:|\n";
    for task in
        [Task::TwoFrame, Task::ThreeFrame, Task::TwoFrameIrrelevant, Task::Letter, Task::PickPlace]
    {
        suite.get(task, Variant::Tpgp)?;
        suite.get(task, Variant::Disjoint)?;
        let (a, b) = (&suite.done[&(task, Variant::Tpgp)], &suite.done[&(task, Variant::Disjoint)]);
        let (sa, sb) = (summarise(&a.test), summarise(&b.test));
        let (ta, tb) = (summarise(&a.train), summarise(&b.train));
        let _ = writeln!(
            md,
            "| {} | {:.0} % | {:.0} % | {:.0} % | {:.0} % | {:.2} | {:.2} |",
            task.name(),
            100.0 * ta.success_rate,
            100.0 * sa.success_rate,
            100.0 * tb.success_rate,
            100.0 * sb.success_rate,
            sa.frechet,
            sb.frechet
        );
    }
    md += "\n";
    section_times.push(("split", t.elapsed().as_secs_f64()));

    let total = clock.elapsed().as_secs_f64();
    let json_path = args.out.join("results.json");
    let json = results_json(&suite, args, n_test, total);
    write_atomic(&json_path, json.as_bytes())
        .with_context(|| format!("{}: cannot write", json_path.display()))?;
    let mut head = String::from("# Results: the paper's section V on our synthetic tasks\n\n");
    let _ = writeln!(
        head,
        "Generated by `tpgp bench paper{}{}` at commit `{}`; {:.0} s on this machine. Seeds {:?}, {} training demonstrations and {} held-out configurations per seed. Distances are in the task's units; success means every goal reached in order within the task's tolerance. Bold: significantly lower (better) than the other rows, one-sided Mann-Whitney U, p < 0.05.\n",
        if args.quick { " --quick" } else { "" },
        if args.seeds != [0] {
            format!(
                " --seeds {}",
                args.seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(",")
            )
        } else {
            String::new()
        },
        commit(),
        total,
        args.seeds,
        args.train,
        n_test
    );
    let _ = writeln!(
        head,
        "Time per section: {}.\n",
        section_times.iter().map(|(n, s)| format!("{n} {s:.1} s")).collect::<Vec<_>>().join(", ")
    );
    let text = head + &md;
    let out = args.out.join("results.md");
    write_atomic(&out, text.as_bytes())
        .with_context(|| format!("{}: cannot write", out.display()))?;
    println!("wrote {} ({total:.1} s)", out.display());
    Ok(())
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
            first_train: Vec::new(),
            first_test: Vec::new(),
            first_model: None,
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
