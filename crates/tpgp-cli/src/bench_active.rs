//! `tpgp bench active`: learning curves of held-out success and Frechet against the number of
//! demonstrations (issue 21), where each next demonstration is (a) the configuration
//! [`tpgp_core::suggest`]'s score ranks least reliable or (b) a random one.
//!
//! Both strategies choose from the same pool of configurations, drawn by the generator's own
//! distribution (the held-out configurations' too), so only the choice differs: random takes
//! the pool's first, suggested the one with the highest score. The generator then demonstrates
//! the chosen configuration, as a person would. Two generators: the synthetic tasks
//! ([`tpgp_lab::synth`]) and the second generator written apart from it
//! ([`tpgp_lab::approach`]: goals approached along an axis and dwelt on, a distractor frame);
//! and with `--lasa` human demonstrations, the LASA shapes, placed at the chosen configuration
//! ([`tpgp_lab::human`]; the human is drawn from the five training ones, the same for both
//! strategies, and the held-out configurations are demonstrated by the other two).
//! Every model is trained from scratch with the default configuration (no validation search),
//! seed 0.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use nalgebra::Vector3;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tpgp_core::file::write_atomic;
use tpgp_core::model::Model;
use tpgp_core::rollout::{RolloutOptions, rollout};
use tpgp_core::suggest::Scorer;
use tpgp_core::train::{TrainConfig, train};
use tpgp_core::{Demonstration, Pose};
use tpgp_lab::approach::{self, Scene};
use tpgp_lab::evaluation::{score, summarise};
use tpgp_lab::human::{HumanShape, TRAIN_HUMANS};
use tpgp_lab::synth::{self, Task, TaskSet};

use crate::plot::{Curve, Panel, write_curves};

/// Arguments of `tpgp bench active`.
#[derive(Debug, Args)]
pub struct BenchActiveArgs {
    /// Synthetic tasks.
    #[arg(long, value_delimiter = ',', default_values_t = [Task::TwoFrame, Task::ThreeFrame])]
    pub tasks: Vec<Task>,
    /// Scenes of the second generator (approach_reach, approach_grasp_place).
    #[arg(long, value_delimiter = ',', default_values_t = [Scene::Reach])]
    pub scenes: Vec<Scene>,
    /// Seeds of the synthetic sets (docs/results.md says which seeds are for what).
    #[arg(long, value_delimiter = ',', default_values_t = [126u64, 127, 128], value_name = "SEEDS")]
    pub seeds: Vec<u64>,
    /// Most demonstrations; every set starts from 2.
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub max: usize,
    /// Held-out configurations per set.
    #[arg(long, default_value_t = 20, value_name = "N")]
    pub test: usize,
    /// Configurations each choice is made from.
    #[arg(long, default_value_t = 64, value_name = "N")]
    pub pool: usize,
    /// Directory for active.md and active.png (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Also the LASA shapes exported by `python3 scripts/lasa.py DIR` (DIR/SHAPE/human.json).
    #[arg(long, value_name = "DIR")]
    pub lasa: Option<PathBuf>,
}

/// How the next demonstration's configuration is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Strategy {
    Suggested,
    Random,
}

impl Strategy {
    fn label(self) -> &'static str {
        match self {
            Strategy::Suggested => "suggested",
            Strategy::Random => "random",
        }
    }
}

/// A generator of configurations and their demonstrations.
#[derive(Debug, Clone)]
enum Source {
    Synth(Task),
    Approach(Scene),
    Human(Arc<HumanShape>),
}

impl Source {
    fn name(&self) -> String {
        match self {
            Source::Synth(t) => t.to_string(),
            Source::Approach(s) => s.to_string(),
            Source::Human(h) => format!("lasa {}", h.shape),
        }
    }

    /// 2 training demonstrations and `test` held-out configurations.
    fn generate(&self, test: usize, seed: u64) -> anyhow::Result<TaskSet<Source>> {
        let s = match self {
            Source::Synth(t) => synth::generate(*t, 2, test, seed).map(|s| relabel(s, self))?,
            Source::Approach(c) => {
                approach::generate(*c, 2, test, seed).map(|s| relabel(s, self))?
            }
            Source::Human(h) => h
                .task_set(2, test, &mut ChaCha8Rng::seed_from_u64(seed))
                .map(|s| relabel(s, self))?,
        };
        Ok(s)
    }

    /// A configuration drawn as the held-out ones are: start and frame poses.
    fn draw(&self, rng: &mut impl Rng) -> (Vector3<f64>, Vec<Pose>) {
        match self {
            Source::Synth(t) => (t.start(), synth::random_frames(*t, rng)),
            Source::Approach(c) => approach::random_configuration(*c, rng),
            Source::Human(_) => HumanShape::random_configuration(rng),
        }
    }

    fn demonstrate(
        &self,
        (start, frames): &(Vector3<f64>, Vec<Pose>),
        rng: &mut impl Rng,
    ) -> anyhow::Result<Demonstration> {
        Ok(match self {
            Source::Synth(t) => synth::demonstrate_from(*t, *start, frames, rng)?,
            Source::Approach(c) => approach::demonstrate(*c, *start, frames, rng)?,
            // One of the training humans; the held-out configurations have the others.
            Source::Human(h) => h.place(rng.random_range(0..TRAIN_HUMANS), frames)?,
        })
    }
}

/// The shapes under `dir` (DIR/SHAPE/human.json, in name order).
fn lasa_shapes(dir: &std::path::Path) -> anyhow::Result<Vec<Source>> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("--lasa {}: cannot read the directory", dir.display()))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path().join("human.json"))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    if files.is_empty() {
        anyhow::bail!(
            "--lasa {}: no SHAPE/human.json (write them with python3 scripts/lasa.py {})",
            dir.display(),
            dir.display()
        );
    }
    files
        .iter()
        .map(|f| Ok(Source::Human(Arc::new(HumanShape::read(f).context("--lasa")?))))
        .collect()
}

fn relabel<T>(s: TaskSet<T>, source: &Source) -> TaskSet<Source> {
    let TaskSet { dim, frame_names, goals, tolerance, train, test, .. } = s;
    TaskSet { task: source.clone(), dim, frame_names, goals, tolerance, train, test }
}

/// Held-out success share and mean Frechet of one model.
struct Point {
    demos: usize,
    success: f64,
    frechet: f64,
}

fn held_out(model: &Model, set: &TaskSet<Source>) -> anyhow::Result<(f64, f64)> {
    let mut outcomes = Vec::with_capacity(set.test.len());
    for demo in &set.test {
        let path = rollout(model, &demo.positions()[0], demo.frames(), &RolloutOptions::default())?;
        outcomes.push(score(set, demo, &path.positions));
    }
    let s = summarise(&outcomes);
    Ok((s.success_rate, s.frechet))
}

/// A random stream for round `n` of set `seed`, the same for both strategies.
fn stream(seed: u64, n: usize, what: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1_000_003) ^ ((n as u64) << 8) ^ what)
}

/// The learning curve of one strategy on one set.
fn curve(
    set: &TaskSet<Source>,
    seed: u64,
    strategy: Strategy,
    args: &BenchActiveArgs,
) -> anyhow::Result<Vec<Point>> {
    let (source, task) = (&set.task, set.task.name());
    let mut demos = set.train.clone();
    let mut points = Vec::new();
    loop {
        let (model, _) = train(&demos, &set.frame_names, &TrainConfig::default())
            .with_context(|| format!("{task} seed {seed}: training on {}", demos.len()))?;
        let (success, frechet) = held_out(&model, set)?;
        points.push(Point { demos: demos.len(), success, frechet });
        if demos.len() >= args.max {
            return Ok(points);
        }
        let n = demos.len();
        let mut pool_rng = stream(seed, n, 1);
        let pool: Vec<(Vector3<f64>, Vec<Pose>)> =
            (0..args.pool).map(|_| source.draw(&mut pool_rng)).collect();
        let chosen = match strategy {
            Strategy::Random => 0,
            Strategy::Suggested => {
                let scorer = Scorer::new(&model)?;
                let mut best = (0, f64::NEG_INFINITY);
                for (i, (start, frames)) in pool.iter().enumerate() {
                    let total = scorer.score(start, frames)?.total;
                    if total > best.1 {
                        best = (i, total);
                    }
                }
                best.0
            }
        };
        demos.push(source.demonstrate(&pool[chosen], &mut stream(seed, n, 2))?);
    }
}

/// Run the benchmark: a table per task, and with `--out` active.md and active.png.
pub fn run(args: &BenchActiveArgs) -> anyhow::Result<()> {
    if args.max < 3 || args.test == 0 || args.pool == 0 || args.seeds.is_empty() {
        crate::usage!(
            "--max must be at least 3, --test and --pool at least 1, and --seeds not empty"
        );
    }
    let strategies = [Strategy::Suggested, Strategy::Random];
    let mut md = String::new();
    writeln!(
        md,
        "Held-out success and Frechet against the number of demonstrations; each next demonstration is the most unreliable of {} candidate configurations by `tpgp suggest`'s score (suggested) or the first of them (random). Seeds {:?}, {} held out per set; every model trained from scratch with the default configuration.\n",
        args.pool, args.seeds, args.test
    )?;
    let mut panels = Vec::new();
    let mut sources: Vec<Source> = args.tasks.iter().map(|t| Source::Synth(*t)).collect();
    sources.extend(args.scenes.iter().map(|s| Source::Approach(*s)));
    if let Some(dir) = &args.lasa {
        sources.extend(lasa_shapes(dir)?);
    }
    for source in sources {
        let task = source.name();
        let mut table: Vec<(Strategy, u64, Vec<Point>)> = Vec::new();
        for &seed in &args.seeds {
            let set =
                source.generate(args.test, seed).with_context(|| format!("{task} seed {seed}"))?;
            for s in strategies {
                table.push((s, seed, curve(&set, seed, s, args)?));
            }
        }
        writeln!(md, "## {task}\n")?;
        let ns: Vec<usize> = (2..=args.max).collect();
        let header: Vec<String> = ns.iter().map(usize::to_string).collect();
        writeln!(md, "| strategy | seed | held-out success | mean Frechet | 100 % from |")?;
        writeln!(md, "|---|---|---|---|---|")?;
        let (mut curves, mut frechets) = (Vec::new(), Vec::new());
        for (k, s) in strategies.iter().enumerate() {
            let rows: Vec<&(Strategy, u64, Vec<Point>)> =
                table.iter().filter(|r| r.0 == *s).collect();
            for (_, seed, points) in &rows {
                let list = |f: fn(&Point) -> f64| {
                    points.iter().map(|p| format!("{:.2}", f(p))).collect::<Vec<_>>().join(" ")
                };
                // The fewest demonstrations from which every larger set reached 100 %.
                let from = points
                    .iter()
                    .rposition(|p| p.success < 1.0)
                    .map_or(Some(points[0].demos), |i| points.get(i + 1).map(|p| p.demos));
                writeln!(
                    md,
                    "| {} | {seed} | {} | {} | {} |",
                    s.label(),
                    list(|p| p.success),
                    list(|p| p.frechet),
                    from.map_or("not reached".into(), |n| n.to_string())
                )?;
            }
            let line = |f: fn(&Point) -> f64| -> Vec<(f64, f64)> {
                let mean =
                    |i: usize| rows.iter().map(|r| f(&r.2[i])).sum::<f64>() / rows.len() as f64;
                ns.iter().enumerate().map(|(i, n)| (*n as f64, mean(i))).collect()
            };
            let label = s.label().to_string();
            curves.push(Curve { label: label.clone(), colour: k, points: line(|p| p.success) });
            frechets.push(Curve { label, colour: k, points: line(|p| p.frechet) });
        }
        writeln!(md, "\n(one value per demonstration count: {})\n", header.join(", "))?;
        let top = frechets.iter().flat_map(|c| c.points.iter().map(|p| p.1)).fold(0.0, f64::max);
        let name = task.to_string();
        panels.push(Panel {
            title: name.clone(),
            y_desc: "held-out success (mean over seeds)".into(),
            y_range: (0.0, 1.05),
            curves,
        });
        panels.push(Panel {
            title: name,
            y_desc: "mean Frechet (mean over seeds)".into(),
            y_range: (0.0, top * 1.1),
            curves: frechets,
        });
    }
    print!("{md}");
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
        write_atomic(
            &dir.join("active.md"),
            format!("# Which demonstration next\n\nGenerated by `tpgp bench active` (crates/tpgp-cli/src/bench_active.rs); docs/incremental.md discusses it. {md}").as_bytes(),
            &[],
        )?;
        write_curves(
            &dir.join("active.png"),
            "suggested against random next demonstrations",
            &panels,
        )?;
        println!(
            "wrote {} and {}",
            dir.join("active.md").display(),
            dir.join("active.png").display()
        );
    }
    Ok(())
}
