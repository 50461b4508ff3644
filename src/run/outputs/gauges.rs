//! `gauges.csv`: depth and water level at each gauge of the scene, per output frame; when the
//! run ends, the peaks against the observations (`gauge_summary`).

use super::gauge_summary as summary;
use super::{check_len, restore_len, save_len, Ending, Output, Sample};
use crate::error::Result;
use crate::report::write_atomic;
use crate::report::LineStream;
use crate::scene::spec::GaugeSpec;
use crate::scene::Scene;
use glam::DVec2;
use std::path::{Path, PathBuf};

pub struct Gauges {
    path: PathBuf,
    stream: LineStream,
    points: Vec<DVec2>,
    /// Ground height under each gauge (level = depth + ground).
    ground: Vec<f64>,
    specs: Vec<GaugeSpec>,
    scene_name: String,
    wet_depth: f64,
    reference_model: Option<String>,
}

impl Gauges {
    /// Opens the stream, with the header `t,<name>_depth,<name>_level,…` when the file is new
    /// or empty (a resumed run whose `gauges.csv` was lost starts a whole one).
    pub fn create(dir: &Path, scene: &Scene) -> Result<Gauges> {
        let path = dir.join("gauges.csv");
        let fresh = std::fs::metadata(&path).map_or(true, |m| m.len() == 0);
        let cols: Vec<String> = scene
            .gauges
            .iter()
            .flat_map(|(n, _)| [format!("{n}_depth"), format!("{n}_level")])
            .collect();
        let header = format!("t,{}", cols.join(","));
        let points: Vec<DVec2> = scene.gauges.iter().map(|g| g.1).collect();
        Ok(Gauges {
            stream: LineStream::create(&path, fresh.then_some(header.as_str()))?,
            path,
            ground: points.iter().map(|&p| scene.terrain.height_at(p)).collect(),
            points,
            specs: scene.spec.gauge.clone(),
            scene_name: scene.name.clone(),
            wet_depth: scene.spec.output.wet_depth,
            reference_model: scene.spec.output.reference_model.clone(),
        })
    }
}

impl Output for Gauges {
    fn name(&self) -> &'static str {
        "gauges"
    }

    fn frame(&mut self, at: &Sample) -> Result<()> {
        if at.stats.is_none() {
            return Ok(());
        }
        let depth = at.backend.depth_at(&self.points)?;
        let cols: Vec<String> = depth
            .iter()
            .zip(&self.ground)
            .flat_map(|(d, z)| [format!("{d:.6e}"), format!("{:.6e}", d + z)])
            .collect();
        self.stream.line(&format!("{},{}", at.t, cols.join(",")))
    }

    fn finish(&mut self, _end: &Ending) -> Result<()> {
        let series = summary::read_series(&self.path, self.points.len())?;
        let peaks = summary::peaks(&series, &self.specs, &self.ground, self.wet_depth);
        let dir = self.path.parent().unwrap_or(Path::new("."));
        write_atomic(
            &dir.join("gauges_summary.csv"),
            &summary::summary_csv(&peaks)?,
        )?;
        let t_end = series.t.last().copied().unwrap_or(0.0);
        let md = summary::report_md(
            &self.scene_name,
            &peaks,
            self.reference_model.as_deref(),
            t_end,
        );
        write_atomic(&dir.join("report.md"), md.as_bytes())?;
        summary::hydrographs_png(&dir.join("gauges_stage.png"), &series, &peaks)
    }

    fn save(&self) -> Vec<u8> {
        save_len(&self.path)
    }

    fn check(&self, bytes: &[u8]) -> Result<()> {
        check_len(&self.path, bytes)
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<()> {
        restore_len(&self.path, bytes)
    }
}
