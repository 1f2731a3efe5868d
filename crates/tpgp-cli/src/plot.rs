//! `tpgp plot`: PNG or SVG pictures of demonstrations, rollouts and relevance weights.
//!
//! Paths are drawn in the x-y plane (a top view for 3D data). A point's colour blends the
//! frames' colours by its relevance weights (paper Fig. 6); frames are drawn as a dot with a
//! short heading stroke and their name.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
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

/// What to draw.
#[derive(Debug, Subcommand)]
pub enum PlotCommand {
    /// Demonstrations with their alignment points; coloured by relevance with --model.
    Demos(PlotDemosArgs),
    /// A rollout coloured by relevance, with its frames (and the recording it starts from).
    Rollout(PlotRolloutArgs),
    /// The model's relevance weights over progress phi (paper Fig. 7).
    Relevance(PlotRelevanceArgs),
}

/// Arguments of `tpgp plot demos`.
#[derive(Debug, Args)]
pub struct PlotDemosArgs {
    /// Recordings (.mcap files, rosbag2 directories or folders).
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    /// Colour samples by this model's relevance weights at their aligned phi.
    #[arg(long, value_name = "MODEL")]
    pub model: Option<PathBuf>,
    /// Training configuration whose alignment settings to use (JSON).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Output picture (.png or .svg).
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
}

/// Arguments of `tpgp plot rollout`.
#[derive(Debug, Args)]
pub struct PlotRolloutArgs {
    /// Model file.
    #[arg(value_name = "MODEL")]
    pub model: PathBuf,
    /// Take frames and start from this recording (drawn in grey).
    #[arg(long, value_name = "DEMO", conflicts_with = "frames")]
    pub frames_from: Option<PathBuf>,
    /// A task frame: NAME=x,y,yaw or NAME=x,y,z,qx,qy,qz,qw.
    #[arg(long = "frame", value_name = "NAME=POSE", value_parser = parse_frame)]
    pub frames: Vec<FrameSpec>,
    /// Start position x,y or x,y,z.
    #[arg(long, value_parser = parse_start, allow_hyphen_values = true)]
    pub start: Option<Vector3<f64>>,
    /// Step cap.
    #[arg(long, value_name = "N")]
    pub max_steps: Option<usize>,
    #[command(flatten)]
    pub read: ReadArgs,
    /// Output picture (.png or .svg).
    #[arg(short, long, value_name = "OUT")]
    pub output: PathBuf,
}

/// Arguments of `tpgp plot relevance`.
#[derive(Debug, Args)]
pub struct PlotRelevanceArgs {
    /// Model file.
    #[arg(value_name = "MODEL")]
    pub model: PathBuf,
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
    paths: Vec<(Points, Vec<RGBColor>)>,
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
            .flat_map(|(p, _)| p.iter().copied())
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
        for (pts, colours) in &self.paths {
            for (w, c) in pts.windows(2).zip(colours) {
                chart
                    .draw_series(LineSeries::new(w.iter().copied(), c.stroke_width(2)))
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

fn demos(args: &PlotDemosArgs) -> anyhow::Result<()> {
    kind(&args.output)?;
    let model = args.model.as_deref().map(load_model).transpose()?;
    let options = ReadOptions {
        pose_topic: args.read.pose_topic.clone(),
        frames: model.as_ref().map(|m| m.frame_names.clone()),
        dim: model.as_ref().map(|m| m.dim),
    };
    let recordings = read_demonstrations(&args.inputs, &options)?;
    let demos: Vec<_> = recordings.iter().map(|r| r.demo.clone()).collect();
    let config = match &args.config {
        Some(p) => crate::train::load_config(p)?,
        None => tpgp_core::train::TrainConfig::default(),
    };
    let alignment = if demos.len() >= 2 { align(&demos, &config.align).ok() } else { None };
    let title = match &model {
        Some(_) => "demonstrations coloured by relevance, x = alignment point",
        None => "demonstrations, x = alignment point",
    };
    let mut scene = Scene::new(title);
    let frames_n = recordings.first().map_or(0, |r| r.frame_names.len());
    let mut weights = vec![0.0; frames_n];
    for (d, demo) in demos.iter().enumerate() {
        let pts: Vec<(f64, f64)> = demo.positions().iter().map(xy).collect();
        let colours: Vec<RGBColor> = match (&model, &alignment) {
            (Some(m), Some(a)) => demo
                .times()
                .iter()
                .map(|t| {
                    m.classifier.weights(a.warps[d].phi_at(*t), &mut weights);
                    blend(&weights)
                })
                .collect(),
            _ => vec![GREY; pts.len()],
        };
        scene.paths.push((pts, colours));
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
        if let Some(r) = recordings.get(d) {
            add_frames(&mut scene, &r.frame_names, r.demo.frames());
        }
    }
    scene.save(&args.output)?;
    println!("{} demonstrations -> {}", demos.len(), args.output.display());
    Ok(())
}

fn rollout_plot(args: &PlotRolloutArgs) -> anyhow::Result<()> {
    kind(&args.output)?;
    let model = load_model(&args.model)?;
    let mut scene = Scene::new("rollout coloured by relevance");
    let (frames, recorded_start) = match &args.frames_from {
        Some(demo) => {
            let r = read_for_model(demo, &model, args.read.pose_topic.clone())?;
            let pts: Vec<(f64, f64)> = r.demo.positions().iter().map(xy).collect();
            let n = pts.len();
            scene.paths.push((pts, vec![GREY; n]));
            (r.demo.frames().to_vec(), r.demo.positions().first().copied())
        }
        None if args.frames.is_empty() => {
            usage!("give --frames-from DEMO or --frame NAME=POSE for each model frame")
        }
        None => (frames_from_specs(&model, &args.frames)?, None),
    };
    let Some(start) = args.start.or(recorded_start) else {
        usage!("give the start position with --start x,y[,z]")
    };
    let traj = rollout(&model, &start, &frames, &rollout_options(args.max_steps, None, 0.0))
        .context("rollout failed")?;
    let pts: Vec<(f64, f64)> = traj.positions.iter().map(xy).collect();
    let colours: Vec<RGBColor> = traj.alpha.iter().map(|a| blend(a)).collect();
    scene.paths.push((pts, colours));
    add_frames(&mut scene, &model.frame_names, &frames);
    scene.save(&args.output)?;
    println!("{} steps -> {}", traj.positions.len().saturating_sub(1), args.output.display());
    Ok(())
}

fn relevance(args: &PlotRelevanceArgs) -> anyhow::Result<()> {
    kind(&args.output)?;
    let model: Model = load_model(&args.model)?;
    let n = 201;
    let mut w = vec![0.0; model.frame_names.len()];
    let mut curves: Vec<Vec<(f64, f64)>> = vec![Vec::with_capacity(n); w.len()];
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
    scene.save(&args.output)?;
    println!("relevance of {} frames -> {}", model.frame_names.len(), args.output.display());
    Ok(())
}

/// Run `tpgp plot`.
pub fn run(which: &PlotCommand) -> anyhow::Result<()> {
    match which {
        PlotCommand::Demos(a) => demos(a),
        PlotCommand::Rollout(a) => rollout_plot(a),
        PlotCommand::Relevance(a) => relevance(a),
    }
}
