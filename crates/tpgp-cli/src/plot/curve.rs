//! Learning curves (`tpgp bench active`): a value against the number of demonstrations, one
//! line per strategy, one panel per task, written as PNG.

use super::*;

/// One line of a panel.
pub(crate) struct Curve {
    /// Legend text.
    pub label: String,
    /// Colour index ([`frame_colour`]'s palette).
    pub colour: usize,
    /// (demonstrations, value) points.
    pub points: Vec<(f64, f64)>,
}

/// One chart: its title, y-axis label, y range and lines.
pub(crate) struct Panel {
    /// Title above the chart.
    pub title: String,
    /// The y axis' label.
    pub y_desc: String,
    /// The y axis' range.
    pub y_range: (f64, f64),
    /// The lines.
    pub curves: Vec<Curve>,
}

/// Write `panels` as a PNG at `path`, two to a row.
pub(crate) fn write_curves(path: &Path, title: &str, panels: &[Panel]) -> anyhow::Result<()> {
    ensure_font()?;
    let cols = panels.len().clamp(1, 2);
    let rows = u32::try_from(panels.len().div_ceil(cols).max(1)).context("too many panels")?;
    let size = (480 * cols as u32, 400 * rows + 30);
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw_curves(&root, title, panels, (rows as usize, cols))
            .map_err(|e| anyhow::anyhow!("drawing failed: {e}"))?;
        root.present().map_err(|e| anyhow::anyhow!("drawing the PNG failed: {e}"))?;
    }
    let bytes = encode_png(&rgb, size.0, size.1)?;
    Ok(write_atomic(path, &bytes, &[])?)
}

fn draw_curves<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
    grid: (usize, usize),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let area = root.titled(title, ("sans-serif", 20))?;
    for (cell, panel) in area.split_evenly(grid).iter().zip(panels) {
        let Panel { title: name, y_desc, y_range: (y0, y1), curves } = panel;
        let xs = curves.iter().flat_map(|c| c.points.iter().map(|p| p.0));
        let (x0, x1) =
            xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
        let (x0, x1) = if x0 < x1 { (x0, x1) } else { (0.0, 1.0) };
        let mut chart = ChartBuilder::on(cell)
            .caption(name, ("sans-serif", 16))
            .margin(MARGIN)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(x0..x1, *y0..*y1)?;
        chart
            .configure_mesh()
            .x_desc("demonstrations")
            .x_labels((x1 - x0).round() as usize + 1)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_desc(y_desc.as_str())
            .max_light_lines(0)
            .bold_line_style(RGBColor(225, 225, 225))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()?;
        for c in curves {
            let colour = frame_colour(c.colour);
            chart
                .draw_series(LineSeries::new(c.points.iter().copied(), colour.stroke_width(3)))?
                .label(c.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(3))
                });
            chart.draw_series(c.points.iter().map(|p| Circle::new(*p, 4, colour.filled())))?;
        }
        legend_at(&mut chart, SeriesLabelPosition::LowerRight)?;
    }
    Ok(())
}
