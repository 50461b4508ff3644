//! `fields/depth_<t>.asc` (or `.tif`, `output.format`): the depth on the scene's field grid at
//! each of `time.fields`.

use super::{Output, Sample};
use crate::error::{Error, Result};
use crate::report::raster;
use crate::run::time_label;
use crate::scene::Scene;
use std::path::{Path, PathBuf};

pub struct DepthFields {
    dir: PathBuf,
    times: Vec<f64>,
}

impl DepthFields {
    pub fn create(run: &Path, scene: &Scene) -> Result<DepthFields> {
        let dir = run.join("fields");
        std::fs::create_dir_all(&dir).map_err(|e| Error::output_io(&dir, e))?;
        Ok(DepthFields {
            dir,
            times: scene.spec.time.fields.clone(),
        })
    }
}

impl Output for DepthFields {
    fn name(&self) -> &'static str {
        "fields"
    }

    fn frame(&mut self, at: &Sample) -> Result<()> {
        if !self.times.contains(&at.t) {
            return Ok(());
        }
        let stem = self.dir.join(format!("depth_{}", time_label(at.t)));
        let scene = at.scene;
        raster::write(
            &stem,
            &scene.field_grid,
            at.depth()?,
            scene.terrain.georef.as_ref(),
            scene.spec.output.format,
        )
    }
}
