//! `tpgp bench paper`: runs the paper's experiments ([`tpgp_lab::paper`]) and writes
//! `results.md`, `results.json` and the figures into the output directory.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use nalgebra::Vector3;
use plotters::style::RGBColor;
use tpgp_core::file::write_atomic;
use tpgp_core::mcap::{ReadOptions, read_demonstrations};
use tpgp_lab::human::LASA_TOLERANCE;
use tpgp_lab::paper::{self, ExternalSet, Figure, OtherPath, Panel, PaperOptions};
use tpgp_lab::synth::{Goal, TaskSet};

use crate::plot::{self, paths_scene, plane_points, relevance_scene, write_panels};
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
    /// Also score the LASA handwriting shapes written by `python3 scripts/lasa.py DIR`
    /// (DIR/SHAPE/train and DIR/SHAPE/test recordings; the goal is the `goal` frame's origin,
    /// within 2 LASA units).
    #[arg(long, value_name = "DIR")]
    pub lasa: Option<PathBuf>,
}

/// The shapes under `dir` (each a folder with train/ and test/ recordings, in name order).
fn lasa_sets(dir: &Path) -> anyhow::Result<Vec<ExternalSet>> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("--lasa {}: cannot read the directory", dir.display()))?;
    let mut shapes: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join("train").is_dir() && p.join("test").is_dir())
        .collect();
    shapes.sort();
    if shapes.is_empty() {
        anyhow::bail!(
            "--lasa {}: no SHAPE/train and SHAPE/test folders (write them with python3 scripts/lasa.py {})",
            dir.display(),
            dir.display()
        );
    }
    let mut sets = Vec::with_capacity(shapes.len());
    for shape in shapes {
        let read = |part: &str, frames: Option<Vec<String>>| {
            let options = ReadOptions { frames, ..ReadOptions::default() };
            read_demonstrations(&[shape.join(part)], &options)
                .with_context(|| format!("--lasa: reading {}", shape.join(part).display()))
        };
        let train = read("train", None)?;
        let frame_names = train.first().map(|r| r.frame_names.clone()).unwrap_or_default();
        let Some(goal) = frame_names.iter().position(|f| f == "goal") else {
            anyhow::bail!(
                "--lasa {}: the recordings have frames {}; expected a 'goal' frame",
                shape.display(),
                frame_names.join(", ")
            );
        };
        let test = read("test", Some(frame_names.clone()))?;
        let name = shape.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let demos = |r: Vec<tpgp_core::mcap::Recording>| r.into_iter().map(|r| r.demo).collect();
        sets.push(ExternalSet {
            name: format!("lasa {name}"),
            set: TaskSet {
                task: name,
                dim: 2,
                frame_names,
                goals: vec![Goal { frame: goal, local: Vector3::zeros() }],
                tolerance: LASA_TOLERANCE,
                train: demos(train),
                test: demos(test),
            },
        });
    }
    Ok(sets)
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

/// A figure panel as the plotting code draws it.
fn scene(panel: &Panel) -> plot::Scene {
    match panel {
        Panel::Paths { frame_names, frames, demonstration, rollout, alpha, others } => {
            let others = others
                .iter()
                .map(|o: &OtherPath| plot::OtherPath {
                    label: o.label.clone(),
                    colour: RGBColor(o.colour[0], o.colour[1], o.colour[2]),
                    points: plane_points(&o.points),
                })
                .collect();
            paths_scene(
                frame_names,
                &[(demonstration, frames)],
                &[(rollout, alpha, frames)],
                others,
            )
        }
        Panel::Relevance(model) => relevance_scene(model),
    }
}

fn draw(out: &std::path::Path, figure: &Figure) -> anyhow::Result<()> {
    let panels: Vec<(String, plot::Scene)> =
        figure.panels.iter().map(|(title, p)| (title.clone(), scene(p))).collect();
    write_panels(&out.join(&figure.file), &figure.title, &panels, figure.panel_size)
}

/// Run `tpgp bench paper`.
pub fn run(args: &BenchPaperArgs) -> anyhow::Result<()> {
    let options = PaperOptions {
        quick: args.quick,
        seeds: args.seeds.clone(),
        train: args.train,
        test: args.test.unwrap_or(if args.quick { 5 } else { 20 }),
        // Before anything is written: figures and tables in a tracked docs/ would make the
        // tree dirty by the time the header is composed.
        commit: commit(),
        external: match &args.lasa {
            Some(dir) => lasa_sets(dir)?,
            None => Vec::new(),
        },
    };
    if let Err(e) = options.check() {
        usage!("--{e}");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create the output directory", args.out.display()))?;
    let report = paper::run(&options)?;
    for figure in &report.figures {
        draw(&args.out, figure)?;
    }
    let json_path = args.out.join("results.json");
    write_atomic(&json_path, report.json.as_bytes(), &[])?;
    let out = args.out.join("results.md");
    write_atomic(&out, report.markdown.as_bytes(), &[])?;
    println!("wrote {} and {} ({:.1} s)", out.display(), json_path.display(), report.seconds);
    Ok(())
}
