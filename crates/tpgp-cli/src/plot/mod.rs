//! `tpgp plot`: pictures of demonstrations, rollouts, relevance weights and alignment points
//! (the paper's Fig. 6/11 and 7/10), as PNG or SVG.
//!
//! Each picture is first collected as plain data (a [`Scene`]) and then drawn onto either
//! backend, rendered in memory and written atomically, so a failed run leaves no file.
//! Text uses an embedded DejaVu Sans through `ab_glyph`: no system font libraries needed.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, ValueEnum};
use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;
use tpgp_core::Pose;
use tpgp_core::align::{AlignConfig, align, resample_uniform};
use tpgp_core::file::write_atomic;
use tpgp_core::mcap::{Recording, read_demonstrations};
use tpgp_core::model::Model;
use tpgp_core::rollout::rollout;

use crate::rollout::{StepLimits, load_model};
use crate::{ReadArgs, usage};

mod curve;
mod draw;
pub(crate) use curve::{Curve, Panel, write_curves};
use draw::*;

/// What to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Kind {
    /// Demonstrations (dashed grey) and rollouts coloured by relevance, with the frames.
    Paths,
    /// Relevance weight of each frame over progress phi in [0, 1].
    Relevance,
    /// Demonstrations with their alignment points per frame.
    Alignment,
}

/// Arguments of `tpgp plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Model file written by `tpgp train`.
    #[arg(value_name = "MODEL")]
    pub model: PathBuf,
    /// What to draw.
    #[arg(long, value_enum, default_value_t = Kind::Paths)]
    pub kind: Kind,
    /// Demonstrations to draw (.mcap files, rosbag2 directories or folders of them).
    #[arg(long, num_args = 1.., value_name = "INPUT")]
    pub demos: Vec<PathBuf>,
    /// Roll the model out from each of these recordings' start and frames (--kind paths).
    #[arg(long, num_args = 1.., value_name = "INPUT")]
    pub rollout_on: Vec<PathBuf>,
    /// Picture to write: .png or .svg.
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
    /// Picture size in pixels, WIDTHxHEIGHT (default 900x900, relevance 900x500).
    #[arg(long, value_parser = parse_size, value_name = "WxH")]
    pub size: Option<(u32, u32)>,
    /// Title above the picture (default: says what is drawn).
    #[arg(long)]
    pub title: Option<String>,
    #[command(flatten)]
    pub limits: StepLimits,
    /// Training configuration whose `align` settings the alignment picture uses (default:
    /// the training defaults).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
}

/// Picture format, from the output file's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Png,
    Svg,
}

impl Format {
    fn from_path(path: &Path) -> anyhow::Result<Format> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("png") => Ok(Format::Png),
            Some("svg") => Ok(Format::Svg),
            _ => usage!("{}: unknown picture format; use a .png or .svg file name", path.display()),
        }
    }
}

/// Smallest and largest accepted picture side, in pixels.
const SIZE_RANGE: std::ops::RangeInclusive<u32> = 200..=8000;

/// Parse `WIDTHxHEIGHT`.
fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{text}': expected WIDTHxHEIGHT in pixels, e.g. 900x600"))?;
    let side = |s: &str| -> Result<u32, String> {
        let v: u32 =
            s.trim().parse().map_err(|_| format!("'{text}': '{s}' is not a pixel count"))?;
        if SIZE_RANGE.contains(&v) {
            Ok(v)
        } else {
            Err(format!(
                "'{text}': {v} pixels is out of range; expected {} to {}",
                SIZE_RANGE.start(),
                SIZE_RANGE.end()
            ))
        }
    };
    Ok((side(w)?, side(h)?))
}

/// Colours of frames 1, 2, 3, ...: blue and pink as in the paper's figures, then green and
/// further distinct hues (matplotlib's "tab10" order after the first two).
const FRAME_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(227, 119, 194),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

const DEMO_GREY: RGBColor = RGBColor(120, 120, 120);

fn frame_colour(k: usize) -> RGBColor {
    FRAME_COLOURS[k % FRAME_COLOURS.len()]
}

/// The frame colours mixed by the relevance weights `alpha` (normalised here, so a rounding
/// error or a missing weight does not darken the line); grey when there is no weight at all.
fn blend(alpha: &[f64]) -> RGBColor {
    let mut rgb = [0.0; 3];
    let mut total = 0.0;
    for (k, &a) in alpha.iter().enumerate() {
        if !(a.is_finite() && a > 0.0) {
            continue;
        }
        let c = frame_colour(k);
        rgb[0] += a * f64::from(c.0);
        rgb[1] += a * f64::from(c.1);
        rgb[2] += a * f64::from(c.2);
        total += a;
    }
    if total <= 0.0 {
        return DEMO_GREY;
    }
    // Each channel is a convex combination of u8 values, so it stays in [0, 255].
    let ch = |v: f64| (v / total).round().clamp(0.0, 255.0) as u8;
    RGBColor(ch(rgb[0]), ch(rgb[1]), ch(rgb[2]))
}

/// A point of the picture plane: world x and y (3D models are seen from the top).
type Xy = (f64, f64);

fn xy(p: &Vector3<f64>) -> Xy {
    (p.x, p.y)
}

/// A task frame as drawn: its origin and the direction of its x axis in the picture plane
/// (`None` when the axis points straight up or down).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FrameMark {
    origin: Xy,
    axis: Option<Xy>,
}

fn frame_marks(frames: &[Pose]) -> Vec<FrameMark> {
    frames
        .iter()
        .map(|f| {
            let x = f.rotation * Vector3::x();
            let n = x.x.hypot(x.y);
            FrameMark { origin: xy(&f.translation), axis: (n > 0.1).then(|| (x.x / n, x.y / n)) }
        })
        .collect()
}

/// A rollout as drawn.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RolloutPath {
    points: Vec<Xy>,
    /// Relevance weights per point.
    alpha: Vec<Vec<f64>>,
    frames: Vec<FrameMark>,
}

/// Another method's reproduction (a baseline, an ablation), drawn in one colour, dashed.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct OtherPath {
    /// Legend entry (drawn once per label).
    pub label: String,
    /// Line colour.
    pub colour: RGBColor,
    /// The path.
    pub points: Vec<Xy>,
}

/// A demonstration as drawn.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DemoPath {
    points: Vec<Xy>,
    frames: Vec<FrameMark>,
}

/// Everything one picture shows, independent of the backend.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Scene {
    Paths {
        frame_names: Vec<String>,
        demos: Vec<DemoPath>,
        rollouts: Vec<RolloutPath>,
        others: Vec<OtherPath>,
    },
    Relevance {
        frame_names: Vec<String>,
        /// `[frame]`: (phi, alpha) samples.
        curves: Vec<Vec<Xy>>,
    },
    Alignment {
        frame_names: Vec<String>,
        demos: Vec<DemoPath>,
        /// (frame, position) of every accepted alignment point.
        points: Vec<(usize, Xy)>,
        /// `[frame]`: the common phi of its alignment points, `None` when unvisited.
        knot_phi: Vec<Option<f64>>,
    },
}

/// Samples of the relevance curves on [0, 1].
const RELEVANCE_SAMPLES: usize = 401;

fn relevance_curves(model: &Model) -> Vec<Vec<Xy>> {
    let m = model.frames();
    let mut curves = vec![Vec::with_capacity(RELEVANCE_SAMPLES); m];
    let mut alpha = vec![0.0; m];
    for i in 0..RELEVANCE_SAMPLES {
        let phi = i as f64 / (RELEVANCE_SAMPLES - 1) as f64;
        model.classifier.weights(phi, &mut alpha);
        for (c, a) in curves.iter_mut().zip(&alpha) {
            c.push((phi, *a));
        }
    }
    curves
}

fn demo_path(r: &Recording) -> DemoPath {
    DemoPath {
        points: r.demo.positions().iter().map(xy).collect(),
        frames: frame_marks(r.demo.frames()),
    }
}

fn read_for_model(
    inputs: &[PathBuf],
    model: &Model,
    read: &ReadArgs,
) -> anyhow::Result<Vec<Recording>> {
    let options = read.options(Some(model.frame_names.clone()), Some(model.dim));
    Ok(read_demonstrations(inputs, &options)?)
}

/// Collect what `args` asks to draw.
fn scene(args: &PlotArgs, model: &Model) -> anyhow::Result<Scene> {
    let frame_names = model.frame_names.clone();
    match args.kind {
        Kind::Relevance => {
            if !args.demos.is_empty() || !args.rollout_on.is_empty() {
                usage!("--kind relevance draws the model alone; drop --demos and --rollout-on");
            }
            Ok(Scene::Relevance { frame_names, curves: relevance_curves(model) })
        }
        Kind::Paths => {
            if args.demos.is_empty() && args.rollout_on.is_empty() {
                usage!("--kind paths needs --demos INPUT... and/or --rollout-on INPUT...");
            }
            let demos = if args.demos.is_empty() {
                Vec::new()
            } else {
                read_for_model(&args.demos, model, &args.read)?.iter().map(demo_path).collect()
            };
            let mut rollouts = Vec::new();
            if !args.rollout_on.is_empty() {
                let options = args.limits.options()?;
                for r in read_for_model(&args.rollout_on, model, &args.read)? {
                    let start = r.demo.positions().first().copied().unwrap_or_else(Vector3::zeros);
                    let traj = rollout(model, &start, r.demo.frames(), &options)
                        .with_context(|| format!("{}: rollout failed", r.source.display()))?;
                    rollouts.push(RolloutPath {
                        points: traj.positions.iter().map(xy).collect(),
                        alpha: traj.alpha,
                        frames: frame_marks(r.demo.frames()),
                    });
                }
            }
            Ok(Scene::Paths { frame_names, demos, rollouts, others: Vec::new() })
        }
        Kind::Alignment => {
            if !args.rollout_on.is_empty() {
                usage!("--kind alignment draws demonstrations only; drop --rollout-on");
            }
            if args.demos.is_empty() {
                usage!("--kind alignment needs --demos INPUT... (at least 2 demonstrations)");
            }
            let config = match &args.config {
                Some(p) => crate::train::load_config(p)?.train.align,
                None => AlignConfig::default(),
            };
            let recordings = read_for_model(&args.demos, model, &args.read)?;
            let demos: Vec<_> = recordings.iter().map(|r| r.demo.clone()).collect();
            let alignment = align(&demos, &config).context("alignment failed")?;
            let mut points = Vec::new();
            for (d, per_frame) in demos.iter().zip(&alignment.points) {
                let resampled = resample_uniform(d.times(), d.positions(), alignment.samples);
                for (k, idx) in per_frame.iter().enumerate() {
                    if let Some(p) = idx.and_then(|i| resampled.get(i)) {
                        points.push((k, xy(p)));
                    }
                }
            }
            Ok(Scene::Alignment {
                frame_names,
                demos: recordings.iter().map(demo_path).collect(),
                points,
                knot_phi: alignment.knot_phi,
            })
        }
    }
}

fn default_title(scene: &Scene) -> String {
    match scene {
        Scene::Paths { demos, rollouts, .. } => match (demos.len(), rollouts.len()) {
            (d, 0) => format!("{d} demonstrations"),
            (0, r) => format!("{r} rollouts, coloured by frame relevance"),
            (d, r) => format!("{d} demonstrations (dashed), {r} rollouts coloured by relevance"),
        },
        Scene::Relevance { .. } => "Relevance of each frame over progress".to_string(),
        Scene::Alignment { demos, .. } => {
            format!("Alignment points of {} demonstrations", demos.len())
        }
    }
}

/// Run `tpgp plot`.
pub fn run(args: &PlotArgs) -> anyhow::Result<()> {
    let inputs: Vec<&Path> = std::iter::once(args.model.as_path())
        .chain(args.demos.iter().map(PathBuf::as_path))
        .chain(args.rollout_on.iter().map(PathBuf::as_path))
        .chain(args.config.as_deref())
        .collect();
    crate::train::check_output(&args.output, &inputs)?;
    let format = Format::from_path(&args.output)?;
    let model = load_model(&args.model)?;
    let scene = scene(args, &model)?;
    let size = args.size.unwrap_or(match scene {
        Scene::Relevance { .. } => (900, 500),
        _ => (900, 900),
    });
    let title = args.title.clone().unwrap_or_else(|| {
        let t = default_title(&scene);
        if model.dim == 3 && args.kind != Kind::Relevance { t + " (x-y, top view)" } else { t }
    });
    let bytes = render(&scene, &title, format, size)?;
    write_atomic(&args.output, &bytes, &inputs)?;
    println!("{} -> {}", title, args.output.display());
    Ok(())
}

/// A rollout to draw: positions, relevance per point, the frames it ran with.
pub(crate) type RolloutData<'a> = (&'a [Vector3<f64>], &'a [Vec<f64>], &'a [Pose]);

/// A paths scene from in-memory data (the evaluation suite's figures): demonstrations as
/// (positions, frames), rollouts as (positions, relevance per point, frames), other methods'
/// reproductions as dashed lines.
pub(crate) fn paths_scene(
    frame_names: &[String],
    demos: &[(&[Vector3<f64>], &[Pose])],
    rollouts: &[RolloutData<'_>],
    others: Vec<OtherPath>,
) -> Scene {
    Scene::Paths {
        frame_names: frame_names.to_vec(),
        demos: demos
            .iter()
            .map(|(p, f)| DemoPath { points: p.iter().map(xy).collect(), frames: frame_marks(f) })
            .collect(),
        rollouts: rollouts
            .iter()
            .map(|(p, a, f)| RolloutPath {
                points: p.iter().map(xy).collect(),
                alpha: a.to_vec(),
                frames: frame_marks(f),
            })
            .collect(),
        others,
    }
}

/// The relevance curves of `model` as a scene.
pub(crate) fn relevance_scene(model: &Model) -> Scene {
    Scene::Relevance { frame_names: model.frame_names.clone(), curves: relevance_curves(model) }
}

/// A world path as the picture plane sees it.
pub(crate) fn plane_points(path: &[Vector3<f64>]) -> Vec<Xy> {
    path.iter().map(xy).collect()
}

/// Write panels side by side (each `panel_size` pixels, its own title) under one title, as
/// PNG or SVG by the file name; atomically.
pub(crate) fn write_panels(
    path: &Path,
    title: &str,
    panels: &[(String, Scene)],
    panel_size: (u32, u32),
) -> anyhow::Result<()> {
    ensure_font()?;
    let format = Format::from_path(path)?;
    let cols = u32::try_from(panels.len().max(1)).context("too many panels")?;
    let size = (panel_size.0 * cols, panel_size.1 + 30);
    let bytes = match format {
        Format::Svg => {
            let mut text = String::new();
            {
                let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
                draw_panels(&root, title, panels, cols as usize)?;
                root.present().map_err(|e| anyhow::anyhow!("drawing the SVG failed: {e}"))?;
            }
            text.into_bytes()
        }
        Format::Png => {
            let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
                draw_panels(&root, title, panels, cols as usize)?;
                root.present().map_err(|e| anyhow::anyhow!("drawing the PNG failed: {e}"))?;
            }
            encode_png(&rgb, size.0, size.1)?
        }
    };
    Ok(write_atomic(path, &bytes, &[])?)
}

fn draw_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[(String, Scene)],
    cols: usize,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("drawing failed: {e}"))?;
    let area = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| anyhow::anyhow!("drawing failed: {e}"))?;
    for (cell, (t, scene)) in area.split_evenly((1, cols)).iter().zip(panels) {
        draw(cell, scene, t)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blend_mixes_frame_colours_by_weight() {
        assert_eq!(blend(&[1.0, 0.0]), FRAME_COLOURS[0]);
        assert_eq!(blend(&[0.0, 1.0]), FRAME_COLOURS[1]);
        let half = blend(&[0.5, 0.5]);
        let mid = |a: u8, b: u8| ((f64::from(a) + f64::from(b)) / 2.0).round() as u8;
        let (a, b) = (FRAME_COLOURS[0], FRAME_COLOURS[1]);
        assert_eq!(half, RGBColor(mid(a.0, b.0), mid(a.1, b.1), mid(a.2, b.2)));
        // Unnormalised or broken weights: normalised, non-finite ignored, none -> grey.
        assert_eq!(blend(&[2.0, f64::NAN]), FRAME_COLOURS[0]);
        assert_eq!(blend(&[]), DEMO_GREY);
        assert_eq!(blend(&[0.0, 0.0, 1.0]), FRAME_COLOURS[2]);
    }

    #[test]
    fn ranges_have_equal_aspect_and_cover_the_points() {
        let pts = [(0.0, 0.0), (4.0, 1.0), (-1.0, 2.0)];
        for pixels in [(800, 400), (300, 900), (500, 500)] {
            let (xr, yr) = equal_aspect_ranges(pts.iter().copied(), pixels);
            let ux = (xr.end - xr.start) / f64::from(pixels.0);
            let uy = (yr.end - yr.start) / f64::from(pixels.1);
            assert!((ux - uy).abs() < 1e-12 * ux, "{pixels:?}: {ux} vs {uy}");
            for (x, y) in pts {
                assert!(xr.contains(&x) && yr.contains(&y), "{pixels:?}: ({x}, {y})");
            }
        }
        // One point, or nothing finite: still a non-empty range.
        let (xr, yr) = equal_aspect_ranges([(1.0, 1.0)].into_iter(), (100, 100));
        assert!(xr.end > xr.start && yr.end > yr.start && xr.contains(&1.0));
        let (xr, _) = equal_aspect_ranges([(f64::NAN, 0.0)].into_iter(), (100, 100));
        assert!(xr.end > xr.start);
    }

    /// The constants of `world_chart` must match how plotters splits the area, or the
    /// aspect ratio is off: compare one world unit in pixels along x and y.
    #[test]
    fn world_chart_pixels_are_square() {
        ensure_font().unwrap();
        let (w, h) = (700u32, 450u32);
        let mut buf = vec![0u8; (w * h * 3) as usize];
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let area = root.titled("t", ("sans-serif", 20)).unwrap();
        let chart = world_chart(&area, [(0.0, 0.0), (3.0, 1.0)].into_iter()).unwrap();
        let (x0, y0) = chart.backend_coord(&(0.0, 0.0));
        let (x1, y1) = chart.backend_coord(&(1.0, 1.0));
        let (dx, dy) = (f64::from(x1 - x0), f64::from(y0 - y1));
        assert!(dx > 50.0 && (dx - dy).abs() <= 1.5, "one unit: {dx} px along x, {dy} along y");
    }

    #[test]
    fn frame_marks_project_the_x_axis() {
        let f = [
            Pose::planar(1.0, 2.0, std::f64::consts::FRAC_PI_2).unwrap(),
            // x axis straight up: no direction in the top view.
            Pose::spatial([0.0, 0.0, 1.0], [0.0, -(0.5f64.sqrt()), 0.0, 0.5f64.sqrt()]).unwrap(),
        ];
        let m = frame_marks(&f);
        assert_eq!(m[0].origin, (1.0, 2.0));
        let (ax, ay) = m[0].axis.unwrap();
        assert!(ax.abs() < 1e-12 && (ay - 1.0).abs() < 1e-12);
        assert_eq!(m[1].axis, None);
    }

    #[test]
    fn sizes_parse_and_reject() {
        assert_eq!(parse_size("900x600"), Ok((900, 600)));
        assert_eq!(parse_size("300X300"), Ok((300, 300)));
        for bad in ["900", "x600", "900x", "10x10", "900x99999", "axb", "-5x300"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn formats_come_from_the_extension() {
        assert_eq!(Format::from_path(Path::new("a.PNG")).unwrap(), Format::Png);
        assert_eq!(Format::from_path(Path::new("d/a.svg")).unwrap(), Format::Svg);
        let e = Format::from_path(Path::new("pic.jpg")).unwrap_err().to_string();
        assert!(e.contains("pic.jpg") && e.contains(".png"), "{e}");
        assert!(Format::from_path(Path::new("pic")).is_err());
    }
}
