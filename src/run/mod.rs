//! The run loop: owns time (output frames, field times), the run directory and its files,
//! checkpoints, and the stream of frames to a logger or the dashboard. It drives any
//! [`Backend`]; the dashboard runs it on a thread of its own and talks to it through
//! [`Control`] and [`Event`]s.

pub mod checkpoint;
mod dir;
pub mod mapfile;

pub mod outputs;
pub mod status;

use crate::backend::{Backend, FrameStats};
use crate::error::{Error, Result};
use crate::scene::Scene;
use mapfile::MapLayers;
use outputs::{Ending, Output, Sample};
use status::{Outcome, RunRecord};
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Parent of run directories (default `out/`).
    pub out: PathBuf,
    /// Stop at this simulated time instead of the scene's end.
    pub until: Option<f64>,
    /// Print a log line per output frame.
    pub log: bool,
    /// The command line, for run.json.
    pub command: String,
    /// Directory of the scene file, against which its relative paths resolve (kept in run.json
    /// so that `--resume` can reload the scene).
    pub scene_dir: PathBuf,
    /// Checkpoint every this many output frames (0: never by frames) ...
    pub checkpoint_frames: u64,
    /// ... or when this many minutes of wall time have passed since the last one.
    pub checkpoint_minutes: f64,
    /// How many checkpoints to keep.
    pub keep_checkpoints: usize,
    /// Render every output frame (`freshet render`, `freshet run --frames`).
    pub frames: Option<outputs::FrameOptions>,
}

impl RunOptions {
    /// The simulated time this run stops at: the scene's end, or `until` when earlier.
    pub fn end_of(&self, scene: &Scene) -> f64 {
        self.until
            .unwrap_or(scene.spec.time.end)
            .min(scene.spec.time.end)
    }
}

/// The defaults of `freshet run`'s flags, in one place (the CLI and [`RunOptions`] use them).
pub mod defaults {
    pub const OUT: &str = "out";
    pub const CHECKPOINT_FRAMES: u64 = 10;
    pub const CHECKPOINT_MINUTES: f64 = 10.0;
    pub const KEEP_CHECKPOINTS: usize = 3;
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            out: defaults::OUT.into(),
            until: None,
            log: false,
            command: String::new(),
            scene_dir: ".".into(),
            checkpoint_frames: defaults::CHECKPOINT_FRAMES,
            checkpoint_minutes: defaults::CHECKPOINT_MINUTES,
            keep_checkpoints: defaults::KEEP_CHECKPOINTS,
            frames: None,
        }
    }
}

/// Requests to a running loop, from the dashboard, a signal handler or a test.
#[derive(Debug, Default)]
pub struct Control {
    pub stop: Arc<AtomicBool>,
    /// Pause requested ...
    pub pause: AtomicBool,
    /// ... and acknowledged: the loop is waiting and will not step until resumed.
    pub idle: AtomicBool,
}

impl Control {
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
    pub fn toggle_pause(&self) -> bool {
        !self.pause.fetch_xor(true, Ordering::SeqCst)
    }
    pub fn paused(&self) -> bool {
        self.pause.load(Ordering::SeqCst)
    }
    /// True once the loop has stopped stepping for a pause.
    pub fn idle(&self) -> bool {
        self.idle.load(Ordering::SeqCst)
    }
}

/// What the loop tells its watcher.
#[derive(Debug, Clone)]
pub enum Event {
    Started(RunHeader),
    Frame(Box<Frame>),
    /// The run ended: finished, stopped (q, a signal) or failed (with the message).
    Done {
        status: String,
        message: Option<String>,
        dir: PathBuf,
    },
}

#[derive(Debug, Clone)]
pub struct RunHeader {
    pub scene: String,
    pub backend: String,
    pub dir: PathBuf,
    pub end: f64,
}

#[derive(Debug, Clone)]
pub struct Frame {
    pub stats: FrameStats,
    pub steps_per_s: f64,
    pub wall_s: f64,
    /// Rendered frames per wall second, when the run renders (`run --frames`).
    pub render_fps: Option<f64>,
    pub map: MapLayers,
}

#[derive(Debug, Clone)]
pub struct RunSummary {
    pub dir: PathBuf,
    pub last: FrameStats,
    pub wall_s: f64,
    pub status: String,
}

/// Where a resumed run picks up.
pub struct Resume {
    pub dir: PathBuf,
    pub checkpoint: checkpoint::Checkpoint,
}

/// `6` for 6.0, `2.24285` for 2.24285: the shortest exact decimal.
pub fn time_label(t: f64) -> String {
    format!("{t}")
}

pub fn log_line(s: &FrameStats) -> String {
    format!(
        "t={:>9.4}s step={:>7} dt={:.3e} cfl={:.2} n={} air={} in={} out={} nb={}/{:.1}/{} spread={:.4} restr={:.3e} vmax={:.4} vol={:.6e} ledger={:.1e} nan={}",
        s.t,
        s.step,
        s.dt,
        s.cfl,
        s.active,
        s.airborne,
        s.emitted,
        s.removed,
        s.neighbours_min,
        s.neighbours_mean,
        s.neighbours_max,
        s.density_spread,
        s.restraint_mean,
        s.max_speed,
        s.volume,
        s.ledger_error,
        s.nan_count
    )
}

/// Output targets: every frame time and every field time, in order. `bool` = field only.
pub(crate) fn targets(scene: &Scene, end: f64) -> Vec<(f64, bool)> {
    let every = scene.spec.time.output_every;
    let mut t: Vec<(f64, bool)> = (0..=((end / every + 1e-9).floor() as u64))
        .map(|k| ((k as f64 * every).min(end), false))
        .collect();
    if t.last().is_none_or(|x| x.0 < end - 1e-12) {
        t.push((end, false));
    }
    t.extend(
        scene
            .spec
            .time
            .fields
            .iter()
            .filter(|&&f| f <= end)
            .map(|&f| (f, true)),
    );
    t.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    // A field time that is also a frame time is one target (the frame writes the field).
    t.dedup_by(|b, a| a.0 == b.0);
    t
}

/// How a run's stepping ended, when it did not fail.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stop {
    Finished,
    Stopped,
}

/// Largest relative volume-ledger error a run accepts.
pub const LEDGER_LIMIT: f64 = 1e-6;

/// The loop's position: the next output target and the last frame's figures.
struct Progress {
    next: usize,
    last: Option<FrameStats>,
    wall_before: f64,
    started: Instant,
}

impl Progress {
    /// At the start of a run, or where its checkpoint left it.
    fn after(checkpoint: Option<&checkpoint::Checkpoint>) -> Progress {
        Progress {
            next: checkpoint.map_or(0, |c| c.header.next_target),
            last: None,
            wall_before: checkpoint.map_or(0.0, |c| c.header.wall_s),
            started: Instant::now(),
        }
    }

    fn wall(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }
}

/// Runs `scene` on `backend` to the end (or until stopped), writing the run directory. With
/// `resume`, continues that run directory from its checkpoint instead of starting a new one.
/// Once `run.json` says "running", whatever happens (an error, an instability, a panic in the
/// solver) it ends with the true status; a resume whose checkpoint does not fit is refused
/// before anything in the directory is touched.
pub fn run(
    scene: &Scene,
    backend: &mut dyn Backend,
    opts: &RunOptions,
    control: &Control,
    resume: Option<Resume>,
    events: &mut dyn FnMut(Event),
) -> Result<RunSummary> {
    let end = opts.end_of(scene);
    let (dir, checkpoint) = dir::open(scene, backend, opts, resume)?;
    let record = RunRecord::new(&dir, scene, backend, opts, end);
    let mut progress = Progress::after(checkpoint.as_ref());
    let events = RefCell::new(events);
    // Only a run that renders draws from the backend's device buffers.
    let device = opts
        .frames
        .as_ref()
        .and_then(|_| backend.device_particles());
    let mut outputs = match outputs::standard(scene, &dir, opts, &events, device) {
        Ok(o) => o,
        Err(e) => {
            let _ = record.write(&Outcome::failed(&e.to_string(), progress.wall_before));
            return Err(e);
        }
    };
    if let Some(c) = &checkpoint {
        check_sections(&outputs, c)
            .map_err(|e| e.with_context(&format!("(nothing in {} was changed)", dir.display())))?;
    }
    record.write(&Outcome::running(progress.wall_before))?;
    (events.borrow_mut())(Event::Started(RunHeader {
        scene: scene.name.clone(),
        backend: backend.name(),
        dir: dir.clone(),
        end,
    }));
    let session = Session {
        dir: &dir,
        scene,
        opts,
        control,
        end,
    };
    let stepped = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        session.drive(backend, &mut outputs, checkpoint.as_ref(), &mut progress)
    }))
    .unwrap_or_else(|panic| {
        Err(Error::run(format!(
            "internal error: {}",
            panic_text(&panic)
        )))
    });
    let (status, result) = finish(&mut outputs, stepped, progress.last.as_ref());
    drop(outputs);
    let message = result.as_ref().err().map(ToString::to_string);
    let recorded = record.write(&Outcome {
        status,
        wall_s: progress.wall(),
        last: progress.last.as_ref(),
        error: message.as_deref(),
        readbacks: backend.device_readbacks(),
    });
    (events.borrow_mut())(Event::Done {
        status: status.into(),
        message,
        dir: dir.clone(),
    });
    result.map_err(|e| e.with_context(&format!("(outputs so far kept in {})", dir.display())))?;
    recorded?;
    Ok(RunSummary {
        wall_s: progress.wall(),
        last: progress.last.unwrap_or_default(),
        status: status.into(),
        dir,
    })
}

/// Each output's checkpointed section fits it (checked before any output restores anything).
fn check_sections(outputs: &[Box<dyn Output + '_>], c: &checkpoint::Checkpoint) -> Result<()> {
    for o in outputs {
        match c.section(o.name()) {
            Some(bytes) => o.check(bytes)?,
            None if o.needs_section() => {
                return Err(crate::error::Error::bad(format!(
                    "checkpoint: no '{}' section (written by an older freshet, or with that output off): resuming would restart it and overwrite what it wrote; start a new run",
                    o.name()
                )))
            }
            None => {}
        }
    }
    Ok(())
}

/// The message of a caught panic.
fn panic_text(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "a panic without a message".into())
}

/// Finishes every output, whatever happened (the first error is the run's), and names the
/// run's status.
fn finish(
    outputs: &mut [Box<dyn Output + '_>],
    stepped: Result<Stop>,
    last: Option<&FrameStats>,
) -> (&'static str, Result<()>) {
    let status = match &stepped {
        Ok(Stop::Finished) => "finished",
        Ok(Stop::Stopped) => "stopped",
        Err(_) => "failed",
    };
    let ending = Ending { status, last };
    let finished = outputs
        .iter_mut()
        .map(|o| o.finish(&ending))
        .fold(Ok(()), Result::and);
    match stepped.and(finished) {
        Ok(()) => (status, Ok(())),
        Err(e) => ("failed", Err(e)),
    }
}

/// What the stepping loop needs to know of the run.
struct Session<'a> {
    dir: &'a Path,
    scene: &'a Scene,
    opts: &'a RunOptions,
    control: &'a Control,
    end: f64,
}

impl Session<'_> {
    /// Restores the outputs (resuming), steps through the targets, and keeps a checkpoint of
    /// the state reached: to resume from after a stop, to extend or compare a finished run.
    fn drive(
        &self,
        backend: &mut dyn Backend,
        outputs: &mut Vec<Box<dyn Output + '_>>,
        checkpoint: Option<&checkpoint::Checkpoint>,
        progress: &mut Progress,
    ) -> Result<Stop> {
        if let Some(c) = checkpoint {
            for o in outputs.iter_mut() {
                if let Some(bytes) = c.section(o.name()) {
                    if let Err(e) = o.restore(bytes) {
                        // Half-restored outputs must not finish (a zero raster over the
                        // real one): none of them does.
                        outputs.clear();
                        return Err(e);
                    }
                }
            }
        }
        let stop = self.step_through(backend, outputs, progress)?;
        self.checkpoint(backend, outputs, progress)?;
        if stop == Stop::Stopped {
            progress.last = Some(backend.stats()?);
        }
        Ok(stop)
    }

    /// Steps from target to target, handing each output its sample, until the end, a stop
    /// or a failure.
    fn step_through(
        &self,
        backend: &mut dyn Backend,
        outputs: &mut [Box<dyn Output + '_>],
        progress: &mut Progress,
    ) -> Result<Stop> {
        let all_targets = targets(self.scene, self.end);
        let opts = self.opts;
        let mut schedule =
            checkpoint::Schedule::new(opts.checkpoint_frames, opts.checkpoint_minutes);
        let first = backend.stats()?;
        let (mut last_wall, mut last_steps) = (progress.wall_before, first.step);
        progress.last = Some(first);
        while progress.next < all_targets.len() {
            let (t, field_only) = all_targets[progress.next];
            if self.advance_answering(backend, t)? == Stop::Stopped {
                return Ok(Stop::Stopped);
            }
            let stats = if field_only {
                None
            } else {
                Some(backend.stats()?)
            };
            let wall = progress.wall();
            let steps_per_s = match &stats {
                Some(s) if wall > last_wall => (s.step - last_steps) as f64 / (wall - last_wall),
                _ => 0.0,
            };
            let at = Sample::new(&*backend, self.scene, t, stats.as_ref(), wall, steps_per_s);
            for o in outputs.iter_mut() {
                o.frame(&at)?;
            }
            progress.next += 1;
            let Some(s) = stats else { continue };
            (last_wall, last_steps) = (wall, s.step);
            let verdict = health(self.scene, &s);
            progress.last = Some(s);
            verdict?;
            if schedule.frame() && progress.next < all_targets.len() {
                self.checkpoint(backend, outputs, progress)?;
                schedule.taken();
            }
        }
        Ok(Stop::Finished)
    }

    /// Steps to `t` in bounded chunks, so that q, p and signals are answered promptly.
    fn advance_answering(&self, backend: &mut dyn Backend, t: f64) -> Result<Stop> {
        let control = self.control;
        loop {
            if control.stopping() {
                return Ok(Stop::Stopped);
            }
            if control.paused() {
                control.idle.store(true, Ordering::SeqCst);
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
            control.idle.store(false, Ordering::SeqCst);
            match backend.advance(t, 32) {
                Ok(true) => return Ok(Stop::Finished),
                Ok(false) => {}
                Err(e) => return Err(Error::run(format!("{}: {e}", self.scene.name))),
            }
        }
    }

    fn checkpoint(
        &self,
        backend: &dyn Backend,
        outputs: &[Box<dyn Output + '_>],
        progress: &Progress,
    ) -> Result<()> {
        let sections: Vec<(String, Vec<u8>)> = outputs
            .iter()
            .map(|o| (o.name().to_string(), o.save()))
            .collect();
        let header = checkpoint::Header {
            version: env!("CARGO_PKG_VERSION").into(),
            backend: backend.name(),
            next_target: progress.next,
            t: backend.time(),
            step: backend.steps(),
            wall_s: progress.wall(),
            sections: sections
                .iter()
                .map(|(n, b)| (n.clone(), b.len() as u64))
                .collect(),
        };
        let c = checkpoint::Checkpoint {
            header,
            sections,
            state: backend.save_state()?,
        };
        checkpoint::write(self.dir, &c, self.opts.keep_checkpoints).map(|_| ())
    }
}

/// A frame whose volume ledger is off or that holds non-finite particles stops the run (after
/// its outputs are written, so the bad frame is on record).
fn health(scene: &Scene, s: &FrameStats) -> Result<()> {
    if s.ledger_error > LEDGER_LIMIT || s.nan_count > 0 {
        return Err(Error::run(format!(
            "{}: volume ledger error {:.3e} (limit {LEDGER_LIMIT:e}) and {} non-finite particles at t = {} s, step {}",
            scene.name, s.ledger_error, s.nan_count, s.t, s.step
        )));
    }
    Ok(())
}

/// Loads what `--resume RUN_DIR` needs: the resolved scene (relative paths against the original
/// scene's directory) and the newest checkpoint.
pub fn load_resume(dir: &Path) -> Result<(Scene, Resume, PathBuf)> {
    let meta_path = dir.join("run.json");
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&meta_path).map_err(|e| Error::input_io(&meta_path, e))?,
    )
    .map_err(|e| Error::bad(format!("{}: {e}", meta_path.display())))?;
    if meta["status"] == "finished" {
        return Err(Error::bad(format!(
            "{}: this run has finished; nothing to resume",
            dir.display()
        )));
    }
    let scene_dir = PathBuf::from(meta["scene_dir"].as_str().unwrap_or("."));
    let scene_path = dir.join("scene.toml");
    let text = std::fs::read_to_string(&scene_path).map_err(|e| Error::input_io(&scene_path, e))?;
    let scene = Scene::from_text(
        &text,
        &scene_path.display().to_string(),
        "scene",
        &scene_dir,
        &[],
    )?;
    let newest = checkpoint::list(dir).pop().ok_or_else(|| {
        Error::bad(format!(
            "{}: no checkpoint to resume from (checkpoint/ is empty)",
            dir.display()
        ))
    })?;
    let c = checkpoint::read(&newest)?;
    Ok((
        scene,
        Resume {
            dir: dir.to_path_buf(),
            checkpoint: c,
        },
        scene_dir,
    ))
}
