//! `gauges.csv`: depth and water level at each gauge of the scene, per output frame.

use super::{check_len, restore_len, save_len, Output, Sample};
use crate::error::Result;
use crate::report::LineStream;
use crate::scene::Scene;
use glam::DVec2;
use std::path::{Path, PathBuf};

pub struct Gauges {
    path: PathBuf,
    stream: LineStream,
    points: Vec<DVec2>,
    /// Ground height under each gauge (level = depth + ground).
    ground: Vec<f64>,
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
