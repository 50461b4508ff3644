//! What the gauges saw over the whole run, against what was observed: `gauges_summary.csv`,
//! the gauges section of `report.md` and `gauges_stage.png` (the stage hydrographs), written
//! from `gauges.csv` when the run ends (so a resumed run summarises all of it).
//!
//! Convention: a gauge whose depth never exceeds `output.wet_depth` is dry; its stage is the
//! ground height there (as a surveyed flood mark on dry ground would read), its peak depth 0 and
//! its time of peak empty. Errors are simulated − observed.

use crate::error::{Error, Result};
use crate::report::write_atomic;
use crate::scene::spec::GaugeSpec;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// One gauge's peak over the run.
#[derive(Debug, Clone, PartialEq)]
pub struct Peak {
    pub name: String,
    pub label: String,
    pub ground: f64,
    pub wet: bool,
    /// Highest stage (ground where dry), its depth and its time.
    pub stage: f64,
    pub depth: f64,
    pub time: Option<f64>,
    pub observed: Option<f64>,
    pub reference: Option<f64>,
}

impl Peak {
    pub fn error(&self) -> Option<f64> {
        self.observed.map(|o| self.stage - o)
    }
    pub fn reference_error(&self) -> Option<f64> {
        self.observed.zip(self.reference).map(|(o, r)| r - o)
    }
}

/// Mean absolute and root-mean-square error of `errors` (`None` when empty).
pub fn mae_rmse(errors: &[f64]) -> Option<(f64, f64)> {
    if errors.is_empty() {
        return None;
    }
    let n = errors.len() as f64;
    let mae = errors.iter().map(|e| e.abs()).sum::<f64>() / n;
    let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    Some((mae, rmse))
}

/// The time series of `gauges.csv`: times, and per gauge its (depth, level) columns.
pub struct Series {
    pub t: Vec<f64>,
    pub depth: Vec<Vec<f64>>,
    pub level: Vec<Vec<f64>>,
}

/// Reads `gauges.csv` as [`super::Gauges`] writes it (`t,<name>_depth,<name>_level,…`).
pub fn read_series(path: &Path, n: usize) -> Result<Series> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::input_io(path, e))?;
    let mut s = Series {
        t: Vec::new(),
        depth: vec![Vec::new(); n],
        level: vec![Vec::new(); n],
    };
    for (ln, line) in text.lines().enumerate().skip(1) {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| {
                Error::run(format!(
                    "{}:{}: not a row of numbers: '{line}'",
                    path.display(),
                    ln + 1
                ))
            })?;
        if v.len() != 1 + 2 * n {
            return Err(Error::run(format!(
                "{}:{}: {} columns, {} expected",
                path.display(),
                ln + 1,
                v.len(),
                1 + 2 * n
            )));
        }
        s.t.push(v[0]);
        for g in 0..n {
            s.depth[g].push(v[1 + 2 * g]);
            s.level[g].push(v[2 + 2 * g]);
        }
    }
    Ok(s)
}

/// Each gauge's peak from its series.
pub fn peaks(series: &Series, specs: &[GaugeSpec], ground: &[f64], wet_depth: f64) -> Vec<Peak> {
    specs
        .iter()
        .enumerate()
        .map(|(g, spec)| {
            let mut best: Option<(f64, f64, f64)> = None;
            for (k, &t) in series.t.iter().enumerate() {
                let (d, l) = (series.depth[g][k], series.level[g][k]);
                if d > wet_depth && best.is_none_or(|b| l > b.0) {
                    best = Some((l, d, t));
                }
            }
            let (stage, depth, time) = match best {
                Some((l, d, t)) => (l, d, Some(t)),
                None => (ground[g], 0.0, None),
            };
            Peak {
                name: spec.name.clone(),
                label: spec.label.clone().unwrap_or_default(),
                ground: ground[g],
                wet: best.is_some(),
                stage,
                depth,
                time,
                observed: spec.observed_peak,
                reference: spec.reference_peak,
            }
        })
        .collect()
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_default()
}

/// `gauges_summary.csv`: one row per gauge.
pub fn summary_csv(peaks: &[Peak]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let fail = |e: csv::Error| Error::run(format!("gauges_summary.csv: {e}"));
    w.write_record([
        "gauge",
        "label",
        "ground_m",
        "wet",
        "peak_stage_m",
        "peak_depth_m",
        "time_of_peak_s",
        "observed_stage_m",
        "error_m",
        "reference_stage_m",
        "reference_error_m",
    ])
    .map_err(fail)?;
    for p in peaks {
        w.write_record([
            p.name.clone(),
            p.label.clone(),
            format!("{:.4}", p.ground),
            p.wet.to_string(),
            format!("{:.4}", p.stage),
            format!("{:.4}", p.depth),
            opt(p.time, 2),
            opt(p.observed, 3),
            opt(p.error(), 4),
            opt(p.reference, 3),
            opt(p.reference_error(), 4),
        ])
        .map_err(fail)?;
    }
    w.into_inner()
        .map_err(|e| Error::run(format!("gauges_summary.csv: {e}")))
}

/// The gauges section of `report.md`.
pub fn report_md(scene: &str, peaks: &[Peak], reference_model: Option<&str>, t_end: f64) -> String {
    let refname = reference_model.unwrap_or("reference");
    let mut s = String::new();
    let _ = writeln!(s, "# {scene}: gauges\n");
    let _ = writeln!(
        s,
        "Peak water level (stage) at each gauge over the output frames to t = {t_end} s. A gauge \
         that stays dry (depth never above the wet depth) reads its ground height. Error = \
         simulated − observed.\n"
    );
    let _ = writeln!(
        s,
        "| gauge | label | ground (m) | peak stage (m) | peak depth (m) | time of peak (s) | observed (m) | error (m) | {refname} (m) | {refname} error (m) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for p in peaks {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} | {:.3}{} | {:.3} | {} | {} | {} | {} | {} |",
            p.name,
            p.label,
            p.ground,
            p.stage,
            if p.wet { "" } else { " (dry)" },
            p.depth,
            opt(p.time, 1),
            opt(p.observed, 2),
            opt(p.error(), 3),
            opt(p.reference, 2),
            opt(p.reference_error(), 3),
        );
    }
    let errs: Vec<f64> = peaks.iter().filter_map(Peak::error).collect();
    let ref_errs: Vec<f64> = peaks.iter().filter_map(Peak::reference_error).collect();
    s.push('\n');
    if let Some((mae, rmse)) = mae_rmse(&errs) {
        let _ = writeln!(
            s,
            "Over the {} observed gauges: MAE {mae:.3} m, RMSE {rmse:.3} m.",
            errs.len()
        );
    }
    if let Some((mae, rmse)) = mae_rmse(&ref_errs) {
        let _ = writeln!(
            s,
            "{refname} at the same {} gauges: MAE {mae:.3} m, RMSE {rmse:.3} m.",
            ref_errs.len()
        );
    }
    let _ = writeln!(s, "\n![stage hydrographs](gauges_stage.png)");
    s
}

/// `gauges_stage.png`: stage against time per gauge (dry frames at the ground), observed peaks
/// dashed in the gauge's colour.
pub fn hydrographs_png(path: &Path, series: &Series, peaks: &[Peak]) -> Result<()> {
    crate::report::plot_font();
    let (w, h) = (960u32, 540u32);
    let mut rgb = vec![255u8; (w * h * 3) as usize];
    let fail = |e: Box<dyn std::error::Error>| Error::run(format!("gauges_stage.png: {e}"));
    draw_hydrographs(&mut rgb, (w, h), series, peaks).map_err(fail)?;
    let rgba: Vec<u8> = rgb
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect();
    write_atomic(path, &crate::render::frames::encode_png(w, h, &rgba)?)
}

fn draw_hydrographs(
    rgb: &mut [u8],
    size: (u32, u32),
    series: &Series,
    peaks: &[Peak],
) -> std::result::Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(rgb, size).into_drawing_area();
    root.fill(&WHITE)?;
    let stage = |g: usize, k: usize| series.level[g][k].max(peaks[g].ground);
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (g, p) in peaks.iter().enumerate() {
        for k in 0..series.t.len() {
            lo = lo.min(stage(g, k));
            hi = hi.max(stage(g, k));
        }
        for v in [p.observed, p.reference].into_iter().flatten() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        lo = lo.min(p.ground);
    }
    if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) {
        (lo, hi) = (lo.min(0.0) - 1.0, hi.max(0.0) + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    let t_end = series.t.last().copied().unwrap_or(1.0).max(1e-9);
    let mut chart = ChartBuilder::on(&root)
        .caption("stage at the gauges", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("stage (m)")
        .label_style(("sans-serif", 14))
        .draw()?;
    for (g, p) in peaks.iter().enumerate() {
        let colour = Palette99::pick(g).to_rgba();
        let line: Vec<(f64, f64)> = (0..series.t.len())
            .map(|k| (series.t[k], stage(g, k)))
            .collect();
        let name = if p.label.is_empty() {
            p.name.clone()
        } else {
            format!("{} ({})", p.name, p.label)
        };
        chart
            .draw_series(LineSeries::new(line, colour.stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2)));
        if let Some(o) = p.observed {
            chart.draw_series(DashedLineSeries::new(
                [(0.0, o), (t_end, o)],
                6,
                4,
                colour.stroke_width(1),
            ))?;
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str, obs: Option<f64>) -> GaugeSpec {
        GaugeSpec {
            name: name.into(),
            at: [0.0, 0.0],
            label: None,
            observed_peak: obs,
            reference_peak: obs.map(|o| o + 0.1),
        }
    }

    #[test]
    fn peaks_take_the_highest_wet_level_and_dry_gauges_read_their_ground() {
        let series = Series {
            t: vec![0.0, 1.0, 2.0, 3.0],
            depth: vec![vec![0.0, 0.5, 0.8, 0.2], vec![0.0, 1e-6, 0.0, 0.0]],
            level: vec![
                vec![10.0, 10.5, 10.8, 10.2],
                vec![20.0, 20.000001, 20.0, 20.0],
            ],
        };
        let p = peaks(
            &series,
            &[spec("a", Some(11.0)), spec("b", Some(19.5))],
            &[10.0, 20.0],
            1e-4,
        );
        assert_eq!((p[0].stage, p[0].depth, p[0].time), (10.8, 0.8, Some(2.0)));
        assert!(p[0].wet && !p[1].wet);
        assert_eq!((p[1].stage, p[1].depth, p[1].time), (20.0, 0.0, None));
        let errs: Vec<f64> = p.iter().filter_map(Peak::error).collect();
        let (mae, rmse) = mae_rmse(&errs).unwrap();
        assert!(
            (mae - 0.35).abs() < 1e-12
                && (rmse - (0.2f64.powi(2) / 2.0 + 0.125).sqrt()).abs() < 1e-12
        );
        assert!((p[0].reference_error().unwrap() - 0.1).abs() < 1e-12);
        assert_eq!(mae_rmse(&[]), None);
    }
}
