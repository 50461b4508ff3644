//! The report's figures, drawn with plotters to PNG and SVG: error against wall time (log-log,
//! one line per backend and model, one panel per case and look) and depth profiles against the
//! exact solution at the finest spacing.

use super::results::{Row, Trace};
use super::sweep::Model;
use crate::error::{Error, Result};
use crate::report::write_atomic;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::error::Error as StdError;
use std::path::Path;

type Drawn = std::result::Result<(), Box<dyn StdError>>;

/// The panels: each (case, look) in the order the rows give them.
fn panels(rows: &[Row]) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = Vec::new();
    for r in rows {
        let k = (r.case.clone(), r.at.clone());
        if !out.contains(&k) {
            out.push(k);
        }
    }
    out
}

/// Colour per model and backend (blues for freshet, reds for the paper), dashes for the GPU.
fn style(model: Model, backend: &str) -> (RGBColor, bool) {
    let gpu = backend == "gpu";
    let colour = match (model, gpu) {
        (Model::Freshet, false) => RGBColor(31, 119, 180),
        (Model::Freshet, true) => RGBColor(23, 190, 207),
        (Model::Paper, false) => RGBColor(214, 39, 40),
        (Model::Paper, true) => RGBColor(255, 127, 14),
    };
    (colour, gpu)
}

const PANEL: (u32, u32) = (640, 420);

fn grid_size(n: usize) -> (usize, usize, u32, u32) {
    let cols = 2.min(n.max(1));
    let rows = n.div_ceil(cols).max(1);
    (rows, cols, PANEL.0 * cols as u32, PANEL.1 * rows as u32)
}

/// The series' legend, in the panel's upper right.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Drawn
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()?;
    Ok(())
}

/// A legend entry's line in `colour`.
fn swatch(colour: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
}

fn draw_error_vs_time<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, rows: &[Row]) -> Drawn
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let ps = panels(rows);
    let (r, c, _, _) = grid_size(ps.len());
    for ((case, at), area) in ps.iter().zip(root.split_evenly((r, c))) {
        let here: Vec<&Row> = rows
            .iter()
            .filter(|x| &x.case == case && &x.at == at && x.l1 > 0.0 && x.wall_s > 0.0)
            .filter(|x| x.l1.is_finite() && x.wall_s.is_finite())
            .collect();
        let caption = format!("{case} at {at}");
        if here.is_empty() {
            area.titled(&caption, ("sans-serif", 18))?.draw(&Text::new(
                "no finished run",
                (40, 40),
                ("sans-serif", 16),
            ))?;
            continue;
        }
        let span = |v: Vec<f64>| {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(0.0, f64::max);
            (lo / 1.6, hi * 1.6)
        };
        let (x0, x1) = span(here.iter().map(|x| x.wall_s).collect());
        let (y0, y1) = span(here.iter().map(|x| x.l1).collect());
        let mut chart = ChartBuilder::on(&area)
            .caption(&caption, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("wall time of the stepping (s)")
            .y_desc("relative L1 of depth")
            .x_labels(6)
            .y_labels(6)
            .light_line_style(WHITE)
            .x_label_formatter(&|v| format!("{v:.2}"))
            .y_label_formatter(&|v| format!("{v:.1e}"))
            .label_style(("sans-serif", 12))
            .draw()?;
        let mut lines: Vec<(Model, String)> = Vec::new();
        for x in &here {
            if !lines.contains(&(x.model, x.backend.clone())) {
                lines.push((x.model, x.backend.clone()));
            }
        }
        for (model, backend) in lines {
            let mut pts: Vec<(f64, f64, f64)> = here
                .iter()
                .filter(|x| x.model == model && x.backend == backend)
                .map(|x| (x.wall_s, x.l1, x.spacing))
                .collect();
            pts.sort_by(|a, b| b.2.total_cmp(&a.2));
            let (colour, dashed) = style(model, &backend);
            let xy: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1)).collect();
            let label = format!("{} on {backend}", model.label());
            let line = colour.stroke_width(2);
            if dashed {
                chart
                    .draw_series(DashedLineSeries::new(xy.clone(), 6, 4, line))?
                    .label(label)
                    .legend(swatch(colour));
            } else {
                chart
                    .draw_series(LineSeries::new(xy.clone(), line))?
                    .label(label)
                    .legend(swatch(colour));
            }
            chart.draw_series(xy.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
            // Each point named by its spacing.
            chart.draw_series(pts.iter().map(|p| {
                Text::new(
                    format!("Δx {}", p.2),
                    (p.0, p.1),
                    ("sans-serif", 11).into_font().color(&colour),
                )
            }))?;
        }
        legend(&mut chart)?;
    }
    root.present()?;
    Ok(())
}

fn draw_profiles<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, traces: &[Trace]) -> Drawn
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let mut ps: Vec<(String, String)> = Vec::new();
    for t in traces {
        let k = (t.case.clone(), t.at.clone());
        if !ps.contains(&k) {
            ps.push(k);
        }
    }
    let (r, c, _, _) = grid_size(ps.len());
    for ((case, at), area) in ps.iter().zip(root.split_evenly((r, c))) {
        let here: Vec<&Trace> = traces
            .iter()
            .filter(|t| &t.case == case && &t.at == at)
            .collect();
        // The finest spacing of each model on the first backend that ran it.
        let backend = here[0].backend.clone();
        let mut shown: Vec<&Trace> = Vec::new();
        for model in [Model::Freshet, Model::Paper] {
            if let Some(t) = here
                .iter()
                .filter(|t| t.model == model && t.backend == backend)
                .min_by(|a, b| a.spacing.total_cmp(&b.spacing))
            {
                shown.push(t);
            }
        }
        let exact = shown[0];
        let finite = |v: &[f64]| {
            v.iter()
                .copied()
                .filter(|x| x.is_finite())
                .fold(0.0, f64::max)
        };
        let top = shown
            .iter()
            .map(|t| finite(&t.depth))
            .fold(finite(&exact.exact), f64::max)
            * 1.1;
        let x1 = exact.exact_x.last().copied().unwrap_or(1.0);
        let mut chart = ChartBuilder::on(&area)
            .caption(format!("{case} at {at} ({backend})"), ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x1, 0.0..top.max(1e-9))?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("depth (m)")
            .light_line_style(WHITE)
            .y_label_formatter(&|v| format!("{v:.1e}"))
            .label_style(("sans-serif", 12))
            .draw()?;
        chart
            .draw_series(LineSeries::new(
                exact
                    .exact_x
                    .iter()
                    .copied()
                    .zip(exact.exact.iter().copied()),
                BLACK.stroke_width(2),
            ))?
            .label("exact")
            .legend(swatch(BLACK));
        for t in shown {
            let (colour, _) = style(t.model, &t.backend);
            chart
                .draw_series(LineSeries::new(
                    t.x.iter()
                        .copied()
                        .zip(t.depth.iter().copied())
                        .filter(|p| p.1.is_finite()),
                    colour.stroke_width(1),
                ))?
                .label(format!("{}, Δx {}", t.model.label(), t.spacing))
                .legend(swatch(colour));
        }
        legend(&mut chart)?;
    }
    root.present()?;
    Ok(())
}

/// Draws one figure to `<stem>.png` and `<stem>.svg` in `dir` (the same drawing code, once
/// per backend).
fn png_and_svg(
    dir: &Path,
    stem: &str,
    (w, h): (u32, u32),
    png: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> Drawn,
    svg: impl FnOnce(DrawingArea<SVGBackend<'_>, Shift>) -> Drawn,
) -> Result<()> {
    crate::report::plot_font();
    let fail = |e: Box<dyn StdError>| Error::run(format!("{stem}: drawing the plot: {e}"));
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    png(BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area()).map_err(fail)?;
    let rgba: Vec<u8> = rgb
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect();
    let bytes = crate::render::frames::encode_png(w, h, &rgba)?;
    write_atomic(&dir.join(format!("{stem}.png")), &bytes)?;
    let mut text = String::new();
    svg(SVGBackend::with_string(&mut text, (w, h)).into_drawing_area()).map_err(fail)?;
    write_atomic(&dir.join(format!("{stem}.svg")), text.as_bytes())
}

/// Writes the figures into `dir`; returns each file with what it shows.
pub fn write(dir: &Path, rows: &[Row], traces: &[Trace]) -> Result<Vec<(String, String)>> {
    let mut out = Vec::new();
    let (_, _, w, h) = grid_size(panels(rows).len());
    png_and_svg(
        dir,
        "error_vs_walltime",
        (w, h),
        |a| draw_error_vs_time(a, rows),
        |a| draw_error_vs_time(a, rows),
    )?;
    let what = "relative L1 of depth against the wall time of the stepping, log-log, one panel per case and look, one line per model and backend (freshet: blue on cpu, cyan dashed on gpu; paper: red on cpu, orange dashed on gpu), each point labelled by its spacing";
    for ext in ["png", "svg"] {
        out.push((format!("error_vs_walltime.{ext}"), what.to_string()));
    }
    if !traces.is_empty() {
        let mut n = Vec::new();
        for t in traces {
            if !n.contains(&(&t.case, &t.at)) {
                n.push((&t.case, &t.at));
            }
        }
        let (_, _, w, h) = grid_size(n.len());
        png_and_svg(
            dir,
            "profiles",
            (w, h),
            |a| draw_profiles(a, traces),
            |a| draw_profiles(a, traces),
        )?;
        let what = "depth along the profile (strip mean, or the row through the bowl's centre) at the finest spacing of each model against the exact solution (black)";
        for ext in ["png", "svg"] {
            out.push((format!("profiles.{ext}"), what.to_string()));
        }
    }
    Ok(out)
}
