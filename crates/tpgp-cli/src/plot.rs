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

/// Register the embedded font once; every text style below asks for "sans-serif".
fn ensure_font() -> anyhow::Result<()> {
    static FONT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *FONT.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .is_ok()
    });
    anyhow::ensure!(ok, "the embedded DejaVu Sans font could not be loaded");
    Ok(())
}

/// Draw `scene` and encode it as `format`.
fn render(scene: &Scene, title: &str, format: Format, size: (u32, u32)) -> anyhow::Result<Vec<u8>> {
    ensure_font()?;
    let (w, h) = size;
    match format {
        Format::Svg => {
            let mut text = String::new();
            {
                let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
                draw(&root, scene, title)?;
                root.present().map_err(|e| anyhow::anyhow!("drawing the SVG failed: {e}"))?;
            }
            Ok(text.into_bytes())
        }
        Format::Png => {
            let mut rgb = vec![0u8; w as usize * h as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
                draw(&root, scene, title)?;
                root.present().map_err(|e| anyhow::anyhow!("drawing the PNG failed: {e}"))?;
            }
            encode_png(&rgb, w, h)
        }
    }
}

fn encode_png(rgb: &[u8], w: u32, h: u32) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().context("encoding the PNG failed")?;
    writer.write_image_data(rgb).context("encoding the PNG failed")?;
    writer.finish().context("encoding the PNG failed")?;
    Ok(out)
}

/// Margin around the chart and sizes of the tick-label areas, in pixels. Fixed, so the
/// plotting area (and with it the equal aspect ratio) is known before the chart is built.
const MARGIN: u32 = 20;
const X_LABEL_AREA: u32 = 45;
const Y_LABEL_AREA: u32 = 60;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    scene: &Scene,
    title: &str,
) -> anyhow::Result<()> {
    draw_inner(root, scene, title).map_err(|e| anyhow::anyhow!("drawing failed: {e}"))
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw_inner<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    scene: &Scene,
    title: &str,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let area = root.titled(title, ("sans-serif", 20))?;
    match scene {
        Scene::Relevance { frame_names, curves } => draw_relevance(&area, frame_names, curves),
        Scene::Paths { frame_names, demos, rollouts, others } => {
            draw_paths(&area, frame_names, demos, rollouts, others)
        }
        Scene::Alignment { frame_names, demos, points, knot_phi } => {
            draw_alignment(&area, frame_names, demos, points, knot_phi)
        }
    }
}

fn draw_relevance<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    frame_names: &[String],
    curves: &[Vec<Xy>],
) -> DrawResult<DB> {
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
    chart
        .configure_mesh()
        .x_desc("progress φ")
        .y_desc("relevance α")
        .max_light_lines(0)
        .bold_line_style(RGBColor(225, 225, 225))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    for (k, (name, curve)) in frame_names.iter().zip(curves).enumerate() {
        let colour = frame_colour(k);
        chart
            .draw_series(LineSeries::new(curve.iter().copied(), colour.stroke_width(3)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(3)));
    }
    legend(&mut chart)
}

fn legend<'a, DB: DrawingBackend + 'a>(chart: &mut Chart<'a, DB>) -> DrawResult<DB> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font(("sans-serif", 15))
        .draw()
}

/// Axis ranges around `points` (padded by 5 %) widened so that one world unit spans as many
/// pixels along x as along y on a plotting area of `pixels` (width, height).
fn equal_aspect_ranges(
    points: impl Iterator<Item = Xy>,
    pixels: (u32, u32),
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    // A degenerate extent (one point, a straight line) still gets a visible range.
    let span = (x1 - x0).max(y1 - y0).max(1e-9);
    let pad = 0.05 * span;
    let (sx, sy) = ((x1 - x0) + 2.0 * pad, (y1 - y0) + 2.0 * pad);
    let (pw, ph) = (f64::from(pixels.0.max(1)), f64::from(pixels.1.max(1)));
    let per_pixel = (sx / pw).max(sy / ph);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (hx, hy) = (0.5 * per_pixel * pw, 0.5 * per_pixel * ph);
    ((cx - hx)..(cx + hx), (cy - hy)..(cy + hy))
}

/// Bounds of what a world picture shows: paths, frame origins and axis tips.
fn world_points<'a>(
    paths: impl Iterator<Item = &'a [Xy]> + 'a,
    frames: impl Iterator<Item = &'a FrameMark> + 'a,
    axis_len: f64,
) -> impl Iterator<Item = Xy> + 'a {
    paths.flat_map(|p| p.iter().copied()).chain(frames.flat_map(move |f| {
        let tip = f.axis.map(|(ax, ay)| (f.origin.0 + axis_len * ax, f.origin.1 + axis_len * ay));
        std::iter::once(f.origin).chain(tip)
    }))
}

/// Length of the frame axis lines: 6 % of the larger extent of the paths and origins.
fn axis_length<'a>(
    paths: impl Iterator<Item = &'a [Xy]>,
    frames: impl Iterator<Item = &'a FrameMark>,
) -> f64 {
    let pts: Vec<Xy> =
        paths.flat_map(|p| p.iter().copied()).chain(frames.map(|f| f.origin)).collect();
    let ext = |f: fn(&Xy) -> f64| {
        let (lo, hi) = pts
            .iter()
            .map(f)
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
        if lo > hi { 0.0 } else { hi - lo }
    };
    let span = ext(|p| p.0).max(ext(|p| p.1));
    if span > 0.0 { 0.06 * span } else { 0.1 }
}

/// A world (x-y) chart with equal aspect ratio around `points`.
fn world_chart<'a, DB: DrawingBackend + 'a>(
    area: &'a DrawingArea<DB, Shift>,
    points: impl Iterator<Item = Xy>,
) -> Result<Chart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = area.dim_in_pixel();
    let plot =
        (w.saturating_sub(2 * MARGIN + Y_LABEL_AREA), h.saturating_sub(2 * MARGIN + X_LABEL_AREA));
    let (xr, yr) = equal_aspect_ranges(points, plot);
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(xr, yr)?;
    chart
        .configure_mesh()
        .x_desc("x")
        .y_desc("y")
        .max_light_lines(0)
        .bold_line_style(RGBColor(230, 230, 230))
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    Ok(chart)
}

/// Frame origins as circles with a line along the frame's x axis; `strong` for the frames
/// of the rollouts, faint for those of the demonstrations.
fn draw_frames<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    frames: &[FrameMark],
    axis_len: f64,
    strong: bool,
) -> DrawResult<DB> {
    for (k, f) in frames.iter().enumerate() {
        let c = frame_colour(k);
        // The axis is dark on the rollouts' frames so it does not read as part of the path.
        let (opacity, radius, axis_style) = if strong {
            (1.0, 6, BLACK.stroke_width(2))
        } else {
            (0.35, 3, c.mix(0.35).stroke_width(1))
        };
        if let Some((ax, ay)) = f.axis {
            let tip = (f.origin.0 + axis_len * ax, f.origin.1 + axis_len * ay);
            chart.draw_series(std::iter::once(PathElement::new([f.origin, tip], axis_style)))?;
        }
        chart.draw_series(std::iter::once(Circle::new(
            f.origin,
            radius,
            c.mix(opacity).filled(),
        )))?;
        if strong {
            chart.draw_series(std::iter::once(Circle::new(
                f.origin,
                radius,
                BLACK.stroke_width(1),
            )))?;
        }
    }
    Ok(())
}

/// Empty series that only put the frame colours into the legend.
fn frame_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    frame_names: &[String],
) -> DrawResult<DB> {
    for (k, name) in frame_names.iter().enumerate() {
        let c = frame_colour(k);
        chart
            .draw_series(std::iter::empty::<Circle<Xy, i32>>())?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
    }
    Ok(())
}

fn draw_paths<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    frame_names: &[String],
    demos: &[DemoPath],
    rollouts: &[RolloutPath],
    others: &[OtherPath],
) -> DrawResult<DB> {
    let paths = || {
        demos
            .iter()
            .map(|d| d.points.as_slice())
            .chain(rollouts.iter().map(|r| r.points.as_slice()))
            .chain(others.iter().map(|o| o.points.as_slice()))
    };
    let frames = || {
        demos
            .iter()
            .flat_map(|d| d.frames.iter())
            .chain(rollouts.iter().flat_map(|r| r.frames.iter()))
    };
    let axis_len = axis_length(paths(), frames());
    let mut chart = world_chart(area, world_points(paths(), frames(), axis_len))?;
    for d in demos {
        draw_frames(&mut chart, &d.frames, axis_len, false)?;
    }
    for (i, d) in demos.iter().enumerate() {
        let series = chart.draw_series(DashedLineSeries::new(
            d.points.iter().copied(),
            6,
            4,
            DEMO_GREY.stroke_width(1),
        ))?;
        if i == 0 {
            series.label("demonstration").legend(|(x, y)| {
                PathElement::new([(x, y), (x + 20, y)], DEMO_GREY.stroke_width(1))
            });
        }
    }
    for r in rollouts {
        // One segment per step, in the weights of its two ends mixed.
        let segments = r.points.windows(2).zip(r.alpha.windows(2)).map(|(p, a)| {
            let mixed: Vec<f64> = a[0].iter().zip(&a[1]).map(|(u, v)| 0.5 * (u + v)).collect();
            PathElement::new([p[0], p[1]], blend(&mixed).stroke_width(3))
        });
        chart.draw_series(segments)?;
    }
    let mut labelled = std::collections::BTreeSet::new();
    for o in others {
        let style = o.colour.stroke_width(3);
        let series =
            chart.draw_series(DashedLineSeries::new(o.points.iter().copied(), 9, 5, style))?;
        if labelled.insert(o.label.as_str()) {
            series
                .label(o.label.as_str())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
        }
    }
    for r in rollouts {
        draw_frames(&mut chart, &r.frames, axis_len, true)?;
        if let Some(&start) = r.points.first() {
            chart.draw_series(std::iter::once(TriangleMarker::new(start, 6, BLACK.filled())))?;
        }
    }
    frame_legend(&mut chart, frame_names)?;
    if !rollouts.is_empty() {
        chart
            .draw_series(std::iter::empty::<Circle<Xy, i32>>())?
            .label("rollout start")
            .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, BLACK.filled()));
    }
    legend(&mut chart)
}

fn draw_alignment<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    frame_names: &[String],
    demos: &[DemoPath],
    points: &[(usize, Xy)],
    knot_phi: &[Option<f64>],
) -> DrawResult<DB> {
    let paths = || demos.iter().map(|d| d.points.as_slice());
    let frames = || demos.iter().flat_map(|d| d.frames.iter());
    let axis_len = axis_length(paths(), frames());
    let mut chart = world_chart(area, world_points(paths(), frames(), axis_len))?;
    for d in demos {
        draw_frames(&mut chart, &d.frames, axis_len, false)?;
        chart.draw_series(LineSeries::new(d.points.iter().copied(), DEMO_GREY.stroke_width(1)))?;
    }
    for &(k, p) in points {
        let c = frame_colour(k);
        chart.draw_series([
            Circle::new(p, 5, c.filled()),
            Circle::new(p, 5, BLACK.stroke_width(1)),
        ])?;
    }
    for (k, name) in frame_names.iter().enumerate() {
        let c = frame_colour(k);
        let label = match knot_phi.get(k).copied().flatten() {
            Some(phi) => format!("{name} (φ = {phi:.2})"),
            None => format!("{name} (unvisited)"),
        };
        chart
            .draw_series(std::iter::empty::<Circle<Xy, i32>>())?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
    }
    legend(&mut chart)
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
