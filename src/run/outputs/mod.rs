//! The run's outputs, each one type behind [`Output`]: the run loop samples the backend at each
//! output target and hands every output the same [`Sample`]; a new output is a new file here
//! and one line in [`standard`].

mod fields;
mod frames;
pub mod gauge_summary;
mod gauges;
mod log;
mod map;
mod rasters;
mod stats;

pub use fields::DepthFields;
pub use frames::{FrameOptions, Frames};
pub use gauges::Gauges;
pub use log::{say, LogLines};
pub use map::DashboardFeed;
pub use rasters::Rasters;
pub use stats::StatsStream;

use super::{Event, RunOptions};
use crate::backend::{Backend, FrameStats};
use crate::error::Result;
use crate::scene::Scene;
use std::cell::{OnceCell, RefCell};
use std::path::Path;

/// One output target, as every output sees it. What more than one output needs (the depth
/// field) is read from the backend once, on first use.
pub struct Sample<'a> {
    pub backend: &'a dyn Backend,
    pub scene: &'a Scene,
    pub t: f64,
    /// The frame's statistics; `None` at a field time that is not a frame time.
    pub stats: Option<&'a FrameStats>,
    /// Wall time of the run so far (s) and the stepping rate since the last frame.
    pub wall_s: f64,
    pub steps_per_s: f64,
    depth: OnceCell<Vec<f64>>,
}

impl<'a> Sample<'a> {
    pub fn new(
        backend: &'a dyn Backend,
        scene: &'a Scene,
        t: f64,
        stats: Option<&'a FrameStats>,
        wall_s: f64,
        steps_per_s: f64,
    ) -> Sample<'a> {
        Sample {
            backend,
            scene,
            t,
            stats,
            wall_s,
            steps_per_s,
            depth: OnceCell::new(),
        }
    }

    /// The depth on the scene's field grid (read from the backend once per sample).
    pub fn depth(&self) -> Result<&[f64]> {
        if let Some(d) = self.depth.get() {
            return Ok(d);
        }
        let d = self.backend.depth_field(&self.scene.field_grid)?;
        Ok(self.depth.get_or_init(|| d))
    }
}

/// How the run ended, for [`Output::finish`].
pub struct Ending<'a> {
    pub status: &'a str,
    pub last: Option<&'a FrameStats>,
}

pub trait Output {
    /// Names this output's section in a checkpoint.
    fn name(&self) -> &'static str;
    /// At each output target, in time order.
    fn frame(&mut self, at: &Sample) -> Result<()>;
    /// Once, on every way out of the run (finished, stopped or failed).
    fn finish(&mut self, _end: &Ending) -> Result<()> {
        Ok(())
    }
    /// What a checkpoint keeps so that a resumed run continues this output exactly.
    fn save(&self) -> Vec<u8> {
        vec![]
    }
    /// Whether [`Output::save`]'s bytes from a checkpoint fit this output; no side effects
    /// (every section is checked before any is restored).
    fn check(&self, _bytes: &[u8]) -> Result<()> {
        Ok(())
    }
    /// Whether a checkpoint without this output's section must be refused (its state cannot
    /// be rebuilt from the files, and starting it afresh would silently overwrite them).
    fn needs_section(&self) -> bool {
        false
    }
    /// Restores [`Output::save`]'s bytes when a run resumes.
    fn restore(&mut self, _bytes: &[u8]) -> Result<()> {
        Ok(())
    }
}

/// Rendered frames per second, from the frames output to the dashboard feed.
pub type RenderRate = std::rc::Rc<std::cell::Cell<Option<f64>>>;

/// The event sink the dashboard feed shares with the loop.
pub type Events<'e> = RefCell<&'e mut dyn FnMut(Event)>;

/// Every output a run of `scene` writes into `dir`.
/// (`device`: the backend's particles on its device, which the frames are drawn from where it
/// can.)
pub fn standard<'e, 'f: 'e>(
    scene: &Scene,
    dir: &Path,
    opts: &RunOptions,
    events: &'e Events<'f>,
    device: Option<crate::backend::DeviceParticles>,
) -> Result<Vec<Box<dyn Output + 'e>>> {
    let mut v: Vec<Box<dyn Output + 'e>> = vec![Box::new(StatsStream::create(dir)?)];
    if !scene.gauges.is_empty() {
        v.push(Box::new(Gauges::create(dir, scene)?));
    }
    if !scene.spec.time.fields.is_empty() {
        v.push(Box::new(DepthFields::create(dir, scene)?));
    }
    if scene.spec.output.rasters {
        v.push(Box::new(Rasters::new(dir, scene)));
    }
    let rate = RenderRate::default();
    if let Some(f) = &opts.frames {
        let end = opts.end_of(scene);
        let frames = Frames::create(dir, scene, end, f, rate.clone(), device)?;
        v.push(Box::new(frames));
    }
    v.push(Box::new(DashboardFeed::new(dir, scene, events, rate)));
    if opts.log {
        v.push(Box::new(LogLines::default()));
    }
    Ok(v)
}

/// A line stream's resumable state: its length in bytes (a resumed run truncates it there, so
/// no line is written twice).
pub(crate) fn save_len(path: &Path) -> Vec<u8> {
    let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    len.to_le_bytes().to_vec()
}

fn section_len(path: &Path, bytes: &[u8]) -> Result<u64> {
    <[u8; 8]>::try_from(bytes)
        .map(u64::from_le_bytes)
        .map_err(|_| {
            crate::error::Error::bad(format!(
                "checkpoint: the section for {} is not a length",
                path.display()
            ))
        })
}

pub(crate) fn check_len(path: &Path, bytes: &[u8]) -> Result<()> {
    section_len(path, bytes).map(|_| ())
}

pub(crate) fn restore_len(path: &Path, bytes: &[u8]) -> Result<()> {
    let len = section_len(path, bytes)?;
    if path.exists() {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| crate::error::Error::output_io(path, e))?;
        f.set_len(len)
            .map_err(|e| crate::error::Error::output_io(path, e))?;
    }
    Ok(())
}
