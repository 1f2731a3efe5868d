//! `tpgp suggest`: the frame configurations where a model is least reliable, as a table, as
//! JSON, and as `--frame` arguments `tpgp rollout` (or a demonstrator) takes as they are.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Args;
use nalgebra::Vector3;
use serde_json::{Value, json};
use tpgp_core::Pose;
use tpgp_core::mcap::read_scene;
use tpgp_core::model::Model;
use tpgp_core::suggest::{
    Around, FrameBounds, FrameBox, SuggestConfig, SuggestError, Suggestions, suggest,
};

use crate::frame_spec::{StartSpec, parse_start};
use crate::rollout::load_model;
use crate::{ReadArgs, usage};

/// Arguments of `tpgp suggest`.
#[derive(Debug, Args)]
#[command(after_help = "Each candidate configuration is rolled out from the start and scored: \
the mean over its steps of the predictive variance relative to the prior (0 at the data, 1 with \
none), plus 1 and the excess distance in data scales (at most 1) for each goal the rollout \
misses (a goal: where the demonstrations agree in a frame, placed by the candidate's pose). The \
highest scores come first, no two within --min-separation of the searched region.")]
pub struct SuggestArgs {
    /// Model file written by `tpgp train` (a TPGP model).
    #[arg(value_name = "MODEL")]
    pub model: PathBuf,
    /// Search near this recording's frame configuration and start from its first pose.
    #[arg(long, value_name = "DEMO")]
    pub around: Option<PathBuf>,
    /// Number of configurations to suggest.
    #[arg(short, long, value_name = "K", default_value_t = 5)]
    pub n: usize,
    /// Where a frame may be instead of its demonstrated range:
    /// `NAME=xmin,xmax,ymin,ymax[,yawmin,yawmax]` for a 2D model,
    /// `NAME=xmin,xmax,ymin,ymax,zmin,zmax[,yawmin,yawmax]` for a 3D one
    /// (yaw in radians about z, in 3D relative to the frame's first demonstrated rotation;
    /// without it, the demonstrated yaw range). Frames without --box keep their demonstrated
    /// range.
    #[arg(long = "box", value_name = "NAME=RANGES", allow_hyphen_values = true)]
    pub boxes: Vec<String>,
    /// Candidate configurations drawn and rolled out.
    #[arg(long, value_name = "N", default_value_t = SuggestConfig::default().candidates)]
    pub candidates: usize,
    /// Seed of the candidates.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Start position x,y or x,y,z (default: the --around recording's first pose, else the
    /// demonstrations' mean start).
    #[arg(long, value_parser = parse_start, allow_hyphen_values = true)]
    pub start: Option<StartSpec>,
    /// With --around, half the width of the searched neighbourhood as a share of the region
    /// on every axis (0..=1).
    #[arg(long, value_name = "SHARE", default_value_t = SuggestConfig::default().radius)]
    pub radius: f64,
    /// Least distance between two suggestions as a share of the region on some axis (0..=1).
    #[arg(long, value_name = "SHARE", default_value_t = SuggestConfig::default().min_separation)]
    pub min_separation: f64,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub read: ReadArgs,
}

/// Run `tpgp suggest`.
pub fn run(args: &SuggestArgs) -> anyhow::Result<()> {
    if args.n == 0 {
        usage!("--n is 0; expected at least 1 suggestion");
    }
    if args.candidates < args.n {
        usage!("--candidates is {}; expected at least --n ({})", args.candidates, args.n);
    }
    for (flag, v) in [("--radius", args.radius), ("--min-separation", args.min_separation)] {
        if !(0.0..=1.0).contains(&v) {
            usage!("{flag} is {v}; expected a share in 0..=1");
        }
    }
    let model = load_model(&args.model)?;
    let start = match args.start.map(|s| s.for_dim(model.dim)) {
        Some(Ok(p)) => Some(p),
        Some(Err(e)) => usage!("{e}"),
        None => None,
    };
    let bounds = if args.boxes.is_empty() { None } else { Some(boxes(&model, &args.boxes)?) };
    let around = match &args.around {
        Some(path) => {
            let options = args.read.options(Some(model.frame_names.clone()), Some(model.dim));
            let scene = read_scene(path, &options)?;
            for n in &scene.notes {
                eprintln!("note: {}: {n}", scene.source.display());
            }
            let Some(first) = scene.start.or(start) else {
                usage!(
                    "--around {}: holds the frames but no pose to start from; give --start",
                    path.display()
                );
            };
            Some(Around { start: first, frames: scene.frames })
        }
        None => None,
    };
    let config = SuggestConfig {
        n: args.n,
        candidates: args.candidates,
        seed: args.seed,
        bounds,
        around,
        start,
        radius: args.radius,
        min_separation: args.min_separation,
    };
    let found = match suggest(&model, &config) {
        Ok(f) => f,
        Err(e @ SuggestError::NoDemonstrations { .. }) => {
            usage!("{}: {e} (--box NAME=... for every frame and --start)", args.model.display())
        }
        Err(e @ SuggestError::BadBox { frame, .. }) => {
            usage!("--box {}: {e}", model.frame_names.get(frame).map_or("?", |s| s.as_str()))
        }
        Err(e @ SuggestError::BadStart { .. }) => usage!("--start: {e}"),
        Err(e) => return Err(e.into()),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&to_json(&model, args, &found))?);
    } else {
        print!("{}", table(&model, args, &found));
    }
    Ok(())
}

/// The `--box` values as bounds: the given frames' boxes, the others' demonstrated ranges.
fn boxes(model: &Model, specs: &[String]) -> anyhow::Result<FrameBounds> {
    let names = &model.frame_names;
    let demonstrated = FrameBounds::of_model(model)?;
    let mut given: Vec<Option<FrameBox>> = vec![None; names.len()];
    for text in specs {
        let (m, b) = parse_box(model.dim, text, names, demonstrated.as_ref())?;
        if given[m].is_some() {
            usage!("--box {}: given twice", names[m]);
        }
        given[m] = Some(b);
    }
    match FrameBounds::filled(given, demonstrated.as_ref()) {
        Ok(bounds) => Ok(bounds),
        Err(m) => usage!(
            "--box {}=... is missing: the model keeps no demonstrations to take that frame's \
             range from, so every frame needs a --box",
            names[m]
        ),
    }
}

/// Parse one `--box NAME=RANGES` into the frame's index and box; `demonstrated` gives the yaw
/// range and the 3D reference rotation when the box does not.
fn parse_box(
    dim: usize,
    text: &str,
    names: &[String],
    demonstrated: Option<&FrameBounds>,
) -> anyhow::Result<(usize, FrameBox)> {
    let layout = if dim == 2 {
        "xmin,xmax,ymin,ymax[,yawmin,yawmax]"
    } else {
        "xmin,xmax,ymin,ymax,zmin,zmax[,yawmin,yawmax]"
    };
    let Some((name, values)) = text.split_once('=') else {
        usage!("--box '{text}': expected NAME={layout} (no '=' found)");
    };
    let name = name.trim().to_string();
    let mut v = Vec::new();
    for (i, part) in values.split(',').enumerate() {
        match part.trim().parse::<f64>() {
            Ok(x) if x.is_finite() => v.push(x),
            _ => usage!(
                "--box {name}: value {} is '{}', expected a finite number",
                i + 1,
                part.trim()
            ),
        }
    }
    let Some(m) = names.iter().position(|n| n == &name) else {
        usage!("--box {name}: the model has no frame '{name}'; its frames are {}", names.join(", "))
    };
    let shown = demonstrated.and_then(|d| d.frames.get(m));
    let b = match FrameBox::from_ranges(dim, m, &v, shown) {
        Ok(b) => b,
        Err(e) => usage!("--box {name}: {e}"),
    };
    Ok((m, b))
}

/// A number as `tpgp rollout` reads it back: at most 6 decimals, no trailing zeros.
fn num(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".to_string() } else { s.to_string() }
}

fn pose_values(dim: usize, pose: &Pose) -> String {
    pose.to_vec(dim).iter().map(|v| num(*v)).collect::<Vec<_>>().join(",")
}

/// The `--frame ... --start ...` arguments of one configuration.
fn rollout_args(model: &Model, frames: &[Pose], start: &Vector3<f64>) -> String {
    let mut s = String::new();
    for (name, pose) in model.frame_names.iter().zip(frames) {
        let _ = write!(s, "--frame {name}={} ", pose_values(model.dim, pose));
    }
    let start: Vec<String> = (0..model.dim).map(|k| num(start[k])).collect();
    let _ = write!(s, "--start {}", start.join(","));
    s
}

fn table(model: &Model, args: &SuggestArgs, found: &Suggestions) -> String {
    let dim = model.dim;
    let pose_layout = if dim == 2 { "x,y,yaw" } else { "x,y,z,qx,qy,qz,qw" };
    let region = match (&args.around, args.boxes.is_empty()) {
        (Some(p), _) => format!("around {}", p.display()),
        (None, true) => "the demonstrated range".to_string(),
        (None, false) => "the given box".to_string(),
    };
    let start: Vec<String> = (0..dim).map(|k| num(found.start[k])).collect();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} candidates from {region} (seed {}), rolled out from ({}); {} goals checked",
        found.candidates,
        args.seed,
        start.join(", "),
        found.goals.len()
    );
    let _ =
        write!(s, "{:>4} {:>8} {:>9} {:>6} {:>7}", "rank", "score", "variance", "ood", "missed");
    for name in &model.frame_names {
        let _ = write!(s, "  {name} ({pose_layout})");
    }
    let _ = writeln!(s);
    for g in &found.suggestions {
        let sc = &g.score;
        let _ = write!(
            s,
            "{:>4} {:>8.3} {:>9.3} {:>6.2} {:>7}",
            g.rank,
            sc.total,
            sc.variance,
            sc.out_of_distribution,
            format!("{}/{}", sc.goals_missed, sc.goals)
        );
        for pose in &g.frames {
            let v: Vec<String> = pose.to_vec(dim).iter().map(|x| format!("{x:.3}")).collect();
            let _ = write!(s, "  {}", v.join(", "));
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "     {}", rollout_args(model, &g.frames, &found.start));
    }
    s
}

fn to_json(model: &Model, args: &SuggestArgs, found: &Suggestions) -> Value {
    let dim = model.dim;
    let frames = |poses: &[Pose]| -> Value {
        model
            .frame_names
            .iter()
            .zip(poses)
            .map(|(n, p)| (n.clone(), json!(p.to_vec(dim))))
            .collect()
    };
    let region: Value = model
        .frame_names
        .iter()
        .zip(&found.region.frames)
        .map(|(n, b)| {
            let mut v = json!({
                "min": &b.min.as_slice()[..dim],
                "max": &b.max.as_slice()[..dim],
            });
            if dim == 2 {
                // The heading itself, as --frame and --box take it.
                let at = b.reference.euler_angles().2;
                v["yaw"] = json!([at + b.yaw.0, at + b.yaw.1]);
            } else {
                let r = b.reference.quaternion();
                v["yaw_about_reference"] = json!([b.yaw.0, b.yaw.1]);
                v["reference"] = json!([r.i, r.j, r.k, r.w]);
            }
            (n.clone(), v)
        })
        .collect();
    let suggestions: Vec<Value> = found
        .suggestions
        .iter()
        .map(|g| {
            json!({
                "rank": g.rank,
                "score": g.score,
                "frames": frames(&g.frames),
                "args": rollout_args(model, &g.frames, &found.start),
            })
        })
        .collect();
    json!({
        "model": args.model.display().to_string(),
        "dim": dim,
        "pose_layout": if dim == 2 { "x,y,yaw" } else { "x,y,z,qx,qy,qz,qw" },
        "candidates": found.candidates,
        "seed": args.seed,
        "start": &found.start.as_slice()[..dim],
        "region": region,
        "goals": found.goals.iter().map(|g| json!({
            "frame": model.frame_names.get(g.frame),
            "local": &g.local.as_slice()[..dim],
            "phi": g.phi,
            "tolerance": g.tolerance,
        })).collect::<Vec<_>>(),
        "suggestions": suggestions,
    })
}
