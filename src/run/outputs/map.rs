//! The dashboard's feed: the coarse depth and speed map in `depth.bin` (what `freshet watch`
//! draws) and a [`Event::Frame`] to a live dashboard, per output frame.

use super::{Events, Output, RenderRate, Sample};
use crate::error::Result;
use crate::report::write_atomic;
use crate::run::mapfile::{self, MapLayers};
use crate::run::{Event, Frame};
use crate::scene::{GridSpec, Scene};
use std::path::{Path, PathBuf};

/// Cells along the longer side of the dashboard map.
const MAP_CELLS: usize = 256;

pub struct DashboardFeed<'e, 'f> {
    render_fps: RenderRate,
    path: PathBuf,
    grid: GridSpec,
    terrain: Vec<f32>,
    events: &'e Events<'f>,
}

impl<'e, 'f> DashboardFeed<'e, 'f> {
    pub fn new(
        dir: &Path,
        scene: &Scene,
        events: &'e Events<'f>,
        render_fps: RenderRate,
    ) -> DashboardFeed<'e, 'f> {
        let grid = mapfile::coarse_grid(scene, MAP_CELLS);
        DashboardFeed {
            render_fps,
            path: dir.join("depth.bin"),
            terrain: mapfile::terrain_layer(scene, &grid),
            grid,
            events,
        }
    }
}

impl Output for DashboardFeed<'_, '_> {
    fn name(&self) -> &'static str {
        "map"
    }

    fn frame(&mut self, at: &Sample) -> Result<()> {
        let Some(stats) = at.stats else { return Ok(()) };
        let map = MapLayers::sample(at.backend, &self.grid, &self.terrain)?;
        write_atomic(&self.path, &map.to_bytes())?;
        (self.events.borrow_mut())(Event::Frame(Box::new(Frame {
            stats: stats.clone(),
            steps_per_s: at.steps_per_s,
            wall_s: at.wall_s,
            render_fps: self.render_fps.get(),
            map,
        })));
        Ok(())
    }
}
