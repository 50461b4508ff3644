//! `max_depth.asc`: the largest depth each field-grid cell has seen over the output frames,
//! written on every way out of the run (a failed run's maximum so far is still useful).

use super::{Ending, Output, Sample};
use crate::error::{Error, Result};
use crate::report::{raster, write_atomic};
use crate::scene::{GridSpec, Scene};
use std::path::{Path, PathBuf};

pub struct MaxDepth {
    path: PathBuf,
    grid: GridSpec,
    max: Vec<f64>,
}

impl MaxDepth {
    pub fn new(dir: &Path, scene: &Scene) -> MaxDepth {
        let grid = scene.field_grid;
        MaxDepth {
            path: dir.join("max_depth.asc"),
            max: vec![0.0; grid.nx * grid.ny],
            grid,
        }
    }
}

impl Output for MaxDepth {
    fn name(&self) -> &'static str {
        "max_depth"
    }

    fn frame(&mut self, at: &Sample) -> Result<()> {
        if at.stats.is_none() {
            return Ok(());
        }
        // (A non-finite depth comes from non-finite particles, which the loop's health check
        // reports, with the step and the count, once every output has its frame.)
        let depth = at.depth()?;
        for (m, d) in self.max.iter_mut().zip(depth) {
            *m = m.max(*d);
        }
        Ok(())
    }

    fn finish(&mut self, _end: &Ending) -> Result<()> {
        write_atomic(
            &self.path,
            raster::asc(&self.grid, &self.max, -9999.0).as_bytes(),
        )
    }

    fn save(&self) -> Vec<u8> {
        self.max.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    fn check(&self, bytes: &[u8]) -> Result<()> {
        if bytes.len() != 8 * self.max.len() {
            return Err(Error::bad(format!(
                "checkpoint: the max-depth raster has {} bytes, the scene's field grid needs {}",
                bytes.len(),
                8 * self.max.len()
            )));
        }
        Ok(())
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<()> {
        self.check(bytes)?;
        for (m, c) in self.max.iter_mut().zip(bytes.chunks_exact(8)) {
            *m = f64::from_le_bytes(c.try_into().expect("8 bytes"));
        }
        Ok(())
    }
}
