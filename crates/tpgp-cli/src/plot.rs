//! `tpgp plot`: PNG or SVG pictures of demonstrations, rollouts and relevance weights.
//!
//! Paths are drawn in the x-y plane (a top view for 3D data). A point's colour blends the
//! frames' colours by its relevance weights (paper Fig. 6); frames are drawn as a dot with a
//! short heading stroke and their name.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;
use tpgp_core::Pose;
use tpgp_core::align::{align, interpolate};
use tpgp_core::mcap::{ReadOptions, read_demonstrations};
use tpgp_core::model::Model;
use tpgp_core::rollout::rollout;

use crate::frame_spec::{FrameSpec, parse_frame, parse_start};
use crate::rollout::{frames_from_specs, load_model, read_for_model, rollout_options};
use crate::{ReadArgs, usage};

/// Arguments of `tpgp plot`.
///
/// A map (x-y plane) of demonstrations and rollouts coloured by relevance, or with
/// `--relevance` the relevance weights over phi.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Model file written by `tpgp train`.
    #[arg(value_name = "MODEL")]
    pub model: PathBuf,
    /// Demonstrations to draw, coloured by relevance at their aligned phi, with alignment
    /// points (x) when there are at least two.
    #[arg(long, num_args = 1.., value_name = "INPUT")]
    pub demos: Vec<PathBuf>,
    /// Roll out for each of these recordings' frames and start (the recording drawn in grey).
    #[arg(long = "rollout-on", num_args = 1.., value_name = "DEMO")]
    pub rollout_on: Vec<PathBuf>,
    /// Roll out for these frames (NAME=x,y,yaw or NAME=x,y,z,qx,qy,qz,qw), with --start.
    #[arg(long = "frame", value_name = "NAME=POSE", value_parser = parse_frame)]
    pub frames: Vec<FrameSpec>,
    /// Start of the --frame rollout, x,y or x,y,z.
    #[arg(long, value_parser = parse_start, allow_hyphen_values = true)]
    pub start: Option<Vector3<f64>>,
    /// Step cap of the rollouts.
    #[arg(long, value_name = "N")]
    pub max_steps: Option<usize>,
    /// Draw the relevance weights over phi (paper Fig. 7) instead of a map.
    #[arg(long, conflicts_with_all = ["demos", "rollout_on", "frames"])]
    pub relevance: bool,
    /// Training configuration whose alignment settings to use for --demos (JSON).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Output picture (.png or .svg).
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
}

const SIZE: (u32, u32) = (900, 700);
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];
const GREY: RGBColor = RGBColor(170, 170, 170);

fn frame_colour(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// The frames' colours mixed by `weights`.
fn blend(weights: &[f64]) -> RGBColor {
    let total: f64 = weights.iter().filter(|w| w.is_finite()).sum();
    if total.is_nan() || total <= 0.0 {
        return GREY;
    }
    let mut c = [0.0; 3];
    for (k, w) in weights.iter().enumerate() {
        let RGBColor(r, g, b) = frame_colour(k);
        for (ci, v) in c.iter_mut().zip([r, g, b]) {
            *ci += w.max(0.0) / total * f64::from(v);
        }
    }
    RGBColor(c[0].round() as u8, c[1].round() as u8, c[2].round() as u8)
}

#[derive(Clone, Copy)]
enum Kind {
    Png,
    Svg,
}

fn kind(path: &Path) -> anyhow::Result<Kind> {
    match path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).as_deref() {
        Some("png") => Ok(Kind::Png),
        Some("svg") => Ok(Kind::Svg),
        _ => usage!("{}: unknown picture format; use a .png or .svg file name", path.display()),
    }
}

/// Points in the x-y plane (or phi-weight plane).
type Points = Vec<(f64, f64)>;

/// One picture: a list of drawing steps shared by both backends.
struct Scene {
    title: String,
    /// Paths: points and a colour per point.
    /// Paths: points, a colour per point, and a line width (demonstrations thin, rollouts
    /// thick).
    paths: Vec<(Points, Vec<RGBColor>, u32)>,
    /// Marked points (alignment points): position and colour.
    marks: Vec<((f64, f64), RGBColor)>,
    /// Frames: name, pose, colour.
    frames: Vec<(String, Pose, RGBColor)>,
    /// Curves over phi instead of a map: (name, points, colour); when non-empty, axes are
    /// phi in [0, 1] and weight in [0, 1].
    curves: Vec<(String, Points, RGBColor)>,
}

impl Scene {
    fn new(title: impl Into<String>) -> Self {
        Self { title: title.into(), paths: vec![], marks: vec![], frames: vec![], curves: vec![] }
    }

    fn bounds(&self) -> ((f64, f64), (f64, f64)) {
        if !self.curves.is_empty() {
            return ((0.0, 1.0), (0.0, 1.0));
        }
        let pts = self
            .paths
            .iter()
            .flat_map(|(p, _, _)| p.iter().copied())
            .chain(self.marks.iter().map(|m| m.0))
            .chain(self.frames.iter().map(|f| (f.1.translation.x, f.1.translation.y)))
            .filter(|(x, y)| x.is_finite() && y.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x0 > x1 {
            return ((-1.0, 1.0), (-1.0, 1.0));
        }
        // Equal scale on both axes, with a margin.
        let span = (x1 - x0).max(y1 - y0).max(1e-6) * 1.1;
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        ((cx - span / 2.0, cx + span / 2.0), (cy - span / 2.0, cy + span / 2.0))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing failed: {e}");
        root.fill(&WHITE).map_err(err)?;
        let ((x0, x1), (y0, y1)) = self.bounds();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        let (xl, yl) =
            if self.curves.is_empty() { ("x", "y") } else { ("phi", "relevance weight") };
        chart.configure_mesh().x_desc(xl).y_desc(yl).draw().map_err(err)?;
        for (pts, colours, width) in &self.paths {
            for (w, c) in pts.windows(2).zip(colours) {
                chart
                    .draw_series(LineSeries::new(w.iter().copied(), c.stroke_width(*width)))
                    .map_err(err)?;
            }
        }
        for (p, c) in &self.marks {
            chart
                .draw_series(std::iter::once(Cross::new(*p, 6, c.stroke_width(2))))
                .map_err(err)?;
        }
        let len = (x1 - x0) * 0.04;
        for (name, pose, c) in &self.frames {
            let (x, y) = (pose.translation.x, pose.translation.y);
            let yaw = pose.yaw();
            let tip = (x + len * yaw.cos(), y + len * yaw.sin());
            chart.draw_series(std::iter::once(Circle::new((x, y), 6, c.filled()))).map_err(err)?;
            chart.draw_series(LineSeries::new([(x, y), tip], c.stroke_width(3))).map_err(err)?;
            chart
                .draw_series(std::iter::once(Text::new(name.clone(), (x, y), ("sans-serif", 16))))
                .map_err(err)?;
        }
        for (name, pts, c) in &self.curves {
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(3)))
                .map_err(err)?
                .label(name.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(3)));
        }
        if !self.curves.is_empty() {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(err)?;
        }
        root.present().map_err(err)?;
        Ok(())
    }

    /// Write the picture atomically (temporary file beside `path`, then a rename).
    fn save(&self, path: &Path) -> anyhow::Result<()> {
        let k = kind(path)?;
        crate::train::check_output(path)?;
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        match k {
            Kind::Svg => {
                let mut text = String::new();
                {
                    let root = SVGBackend::with_string(&mut text, SIZE).into_drawing_area();
                    self.draw(&root)?;
                }
                tpgp_core::model::write_atomic(path, text.as_bytes())
                    .with_context(|| format!("{}: cannot write", path.display()))
            }
            Kind::Png => {
                // The encoder picks the format by extension, so the temporary name keeps it.
                let tmp = dir.join(format!(".{name}.{}.tmp.png", std::process::id()));
                let result = (|| {
                    {
                        let root = BitMapBackend::new(&tmp, SIZE).into_drawing_area();
                        self.draw(&root)?;
                    }
                    std::fs::rename(&tmp, path)
                        .with_context(|| format!("{}: cannot write", path.display()))
                })();
                if result.is_err() {
                    let _ = std::fs::remove_file(&tmp);
                }
                result
            }
        }
    }
}

fn xy(p: &Vector3<f64>) -> (f64, f64) {
    (p.x, p.y)
}

fn add_frames(scene: &mut Scene, names: &[String], frames: &[Pose]) {
    for (k, (n, f)) in names.iter().zip(frames).enumerate() {
        scene.frames.push((n.clone(), *f, frame_colour(k)));
    }
}

fn add_demos(scene: &mut Scene, model: &Model, args: &PlotArgs) -> anyhow::Result<()> {
    let options = ReadOptions {
        pose_topic: args.read.pose_topic.clone(),
        frames: Some(model.frame_names.clone()),
        dim: Some(model.dim),
    };
    let recordings = read_demonstrations(&args.demos, &options)?;
    let demos: Vec<_> = recordings.iter().map(|r| r.demo.clone()).collect();
    let config = match &args.config {
        Some(p) => crate::train::load_config(p)?,
        None => tpgp_core::train::TrainConfig::default(),
    };
    // Alignment needs two demonstrations; a single one is drawn in grey.
    let alignment = if demos.len() >= 2 { align(&demos, &config.align).ok() } else { None };
    let mut weights = vec![0.0; model.frame_names.len()];
    for (d, demo) in demos.iter().enumerate() {
        let pts: Points = demo.positions().iter().map(xy).collect();
        let colours: Vec<RGBColor> = match &alignment {
            Some(a) => demo
                .times()
                .iter()
                .map(|t| {
                    model.classifier.weights(a.warps[d].phi_at(*t), &mut weights);
                    blend(&weights)
                })
                .collect(),
            None => vec![GREY; pts.len()],
        };
        scene.paths.push((pts, colours, 1));
        if let Some(a) = &alignment {
            let (t0, t1) = (demo.times()[0], demo.times()[demo.len() - 1]);
            for (k, idx) in a.points[d].iter().enumerate() {
                if let Some(i) = idx {
                    let t = t0 + (t1 - t0) * *i as f64 / (a.samples.max(2) - 1) as f64;
                    let p = interpolate(demo.times(), demo.positions(), t);
                    scene.marks.push((xy(&p), frame_colour(k)));
                }
            }
        }
        add_frames(scene, &model.frame_names, demo.frames());
    }
    Ok(())
}

fn add_rollout(
    scene: &mut Scene,
    model: &Model,
    frames: &[Pose],
    start: &Vector3<f64>,
    max_steps: Option<usize>,
) -> anyhow::Result<()> {
    let traj = rollout(model, start, frames, &rollout_options(max_steps, None, 0.0))
        .context("rollout failed")?;
    let pts: Points = traj.positions.iter().map(xy).collect();
    let colours: Vec<RGBColor> = traj.alpha.iter().map(|a| blend(a)).collect();
    scene.paths.push((pts, colours, 3));
    add_frames(scene, &model.frame_names, frames);
    Ok(())
}

fn relevance_scene(model: &Model) -> Scene {
    let n = 201;
    let mut w = vec![0.0; model.frame_names.len()];
    let mut curves: Vec<Points> = vec![Vec::with_capacity(n); w.len()];
    for i in 0..n {
        let phi = i as f64 / (n - 1) as f64;
        model.classifier.weights(phi, &mut w);
        for (c, v) in curves.iter_mut().zip(&w) {
            c.push((phi, *v));
        }
    }
    let mut scene = Scene::new("relevance weights over phi");
    for (k, (name, c)) in model.frame_names.iter().zip(curves).enumerate() {
        scene.curves.push((name.clone(), c, frame_colour(k)));
    }
    scene
}

/// Run `tpgp plot`.
pub fn run(args: &PlotArgs) -> anyhow::Result<()> {
    kind(&args.output)?;
    let model = load_model(&args.model)?;
    if args.relevance {
        relevance_scene(&model).save(&args.output)?;
        println!("relevance of {} frames -> {}", model.frame_names.len(), args.output.display());
        return Ok(());
    }
    if args.demos.is_empty() && args.rollout_on.is_empty() && args.frames.is_empty() {
        usage!(
            "nothing to draw: give --demos, --rollout-on, --frame (with --start) or --relevance"
        );
    }
    let mut scene = Scene::new(
        "coloured by relevance: demonstrations thin, rollouts thick, x = alignment point",
    );
    if !args.demos.is_empty() {
        add_demos(&mut scene, &model, args)?;
    }
    let mut rollouts = 0;
    for demo in &args.rollout_on {
        let r = read_for_model(demo, &model, args.read.pose_topic.clone())?;
        if !args.demos.contains(demo) {
            let pts: Points = r.demo.positions().iter().map(xy).collect();
            let n = pts.len();
            scene.paths.insert(0, (pts, vec![GREY; n], 1));
        }
        let start = r.demo.positions().first().copied().unwrap_or_else(Vector3::zeros);
        add_rollout(&mut scene, &model, r.demo.frames(), &start, args.max_steps)?;
        rollouts += 1;
    }
    if !args.frames.is_empty() {
        let frames = frames_from_specs(&model, &args.frames)?;
        let Some(start) = args.start else { usage!("--frame rollouts need --start x,y[,z]") };
        add_rollout(&mut scene, &model, &frames, &start, args.max_steps)?;
        rollouts += 1;
    }
    scene.save(&args.output)?;
    println!(
        "{} demonstrations, {rollouts} rollouts -> {}",
        args.demos.len(),
        args.output.display()
    );
    Ok(())
}
