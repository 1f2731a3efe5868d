//! Drawing a [`Scene`] with plotters onto a PNG or SVG backend: charts with equal aspect,
//! frames, paths coloured by relevance, relevance curves and alignment points.

use super::*;

/// Register the embedded font once; every text style below asks for "sans-serif".
pub(super) fn ensure_font() -> anyhow::Result<()> {
    static FONT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *FONT.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .is_ok()
    });
    anyhow::ensure!(ok, "the embedded DejaVu Sans font could not be loaded");
    Ok(())
}

/// Draw `scene` and encode it as `format`.
pub(super) fn render(
    scene: &Scene,
    title: &str,
    format: Format,
    size: (u32, u32),
) -> anyhow::Result<Vec<u8>> {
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

pub(super) fn encode_png(rgb: &[u8], w: u32, h: u32) -> anyhow::Result<Vec<u8>> {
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
pub(super) const MARGIN: u32 = 20;
pub(super) const X_LABEL_AREA: u32 = 45;
pub(super) const Y_LABEL_AREA: u32 = 60;

pub(super) fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    scene: &Scene,
    title: &str,
) -> anyhow::Result<()> {
    draw_inner(root, scene, title).map_err(|e| anyhow::anyhow!("drawing failed: {e}"))
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

pub(super) fn draw_inner<DB: DrawingBackend>(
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

pub(super) fn draw_relevance<DB: DrawingBackend>(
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

pub(super) fn legend<'a, DB: DrawingBackend + 'a>(chart: &mut Chart<'a, DB>) -> DrawResult<DB> {
    legend_at(chart, SeriesLabelPosition::UpperRight)
}

/// The legend box every chart draws, at `position`.
pub(super) fn legend_at<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> DrawResult<DB> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font(("sans-serif", 15))
        .draw()
}

/// Axis ranges around `points` (padded by 5 %) widened so that one world unit spans as many
/// pixels along x as along y on a plotting area of `pixels` (width, height).
pub(super) fn equal_aspect_ranges(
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
pub(super) fn world_points<'a>(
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
pub(super) fn axis_length<'a>(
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
pub(super) fn world_chart<'a, DB: DrawingBackend + 'a>(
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
pub(super) fn draw_frames<'a, DB: DrawingBackend + 'a>(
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
pub(super) fn frame_legend<'a, DB: DrawingBackend + 'a>(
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

pub(super) fn draw_paths<DB: DrawingBackend>(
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

pub(super) fn draw_alignment<DB: DrawingBackend>(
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
