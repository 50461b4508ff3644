//! The run loop: owns time (output frames, field times), the run directory and its files,
//! checkpoints, and the stream of frames to a logger or the dashboard. It drives any
//! [`Backend`]; the dashboard runs it on a thread of its own and talks to it through
//! [`Control`] and [`Event`]s.

pub mod checkpoint;
pub mod mapfile;

pub mod outputs;
pub mod status;

use crate::backend::{Backend, FrameStats};
use crate::error::{Error, Result};
use crate::report::write_atomic;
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
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            out: "out".into(),
            until: None,
            log: false,
            command: String::new(),
            scene_dir: ".".into(),
            checkpoint_frames: 10,
            checkpoint_minutes: 10.0,
            keep_checkpoints: 3,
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

/// Creates `out/<name>-<yyyymmdd-hhmmss>` (with a suffix if it exists).
fn make_run_dir(out: &Path, name: &str) -> Result<PathBuf> {
    std::fs::create_dir_all(out).map_err(|e| Error::output_io(out, e))?;
    let stamp = chrono::Local::now().format("%Y%m%d-%H%M%S");
    for k in 0..1000 {
        let dir = if k == 0 {
            out.join(format!("{name}-{stamp}"))
        } else {
            out.join(format!("{name}-{stamp}-{k}"))
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(Error::output_io(&dir, e)),
        }
    }
    Err(Error::run(format!(
        "{}: cannot find a free run directory name",
        out.display()
    )))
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
fn targets(scene: &Scene, end: f64) -> Vec<(f64, bool)> {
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

/// Removes temporary files a killed run left behind (final names are always whole).
fn remove_stale_temporaries(dir: &Path) {
    for d in [
        dir.to_path_buf(),
        dir.join("fields"),
        dir.join("checkpoint"),
    ] {
        for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            if n.starts_with('.') && n.contains(".tmp") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// How a run's stepping ended, when it did not fail.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stop {
    Finished,
    Stopped,
}

/// The loop's position: the next output target and the last frame's figures.
struct Progress {
    next: usize,
    last: Option<FrameStats>,
    wall_before: f64,
    started: Instant,
}

impl Progress {
    fn wall(&self) -> f64 {
        self.wall_before + self.started.elapsed().as_secs_f64()
    }
}

/// Runs `scene` on `backend` to the end (or until stopped), writing the run directory. With
/// `resume`, continues that run directory from its checkpoint instead of starting a new one.
/// Whatever happens once the directory exists, `run.json` ends with the true status.
pub fn run(
    scene: &Scene,
    backend: &mut dyn Backend,
    opts: &RunOptions,
    control: &Control,
    resume: Option<Resume>,
    events: &mut dyn FnMut(Event),
) -> Result<RunSummary> {
    let end = opts
        .until
        .unwrap_or(scene.spec.time.end)
        .min(scene.spec.time.end);
    let (dir, checkpoint) = open_run_dir(scene, backend, opts, resume)?;
    let record = RunRecord::new(
        &dir,
        scene,
        &backend.name(),
        &opts.command,
        &opts.scene_dir,
        end,
    );
    let mut progress = Progress {
        next: checkpoint.as_ref().map_or(0, |c| c.header.next_target),
        last: None,
        wall_before: checkpoint.as_ref().map_or(0.0, |c| c.header.wall_s),
        started: Instant::now(),
    };
    let running = Outcome {
        status: "running",
        wall_s: progress.wall_before,
        last: None,
        error: None,
        readbacks: None,
    };
    record.write(&running)?;
    let events = RefCell::new(events);
    (events.borrow_mut())(Event::Started(RunHeader {
        scene: scene.name.clone(),
        backend: backend.name(),
        dir: dir.clone(),
        end,
    }));
    let mut outputs = Vec::new();
    let stepped = outputs::standard(scene, &dir, opts, checkpoint.is_none(), &events)
        .and_then(|o| {
            outputs = o;
            restore_outputs(&mut outputs, checkpoint.as_ref())
        })
        .and_then(|()| {
            step_through(
                &dir,
                scene,
                backend,
                opts,
                control,
                end,
                &mut outputs,
                &mut progress,
            )
        })
        .and_then(|stop| {
            // A clean stop keeps a checkpoint to resume from; a finished run keeps its final
            // state, for extending it later and for comparing runs bit for bit.
            take_checkpoint(&dir, backend, &outputs, &progress, opts.keep_checkpoints)?;
            if stop == Stop::Stopped {
                progress.last = Some(backend.stats()?);
            }
            Ok(stop)
        });
    // Every output finishes, whatever happened; the first error is the run's.
    let last = progress.last.take();
    let status = match &stepped {
        Ok(Stop::Finished) => "finished",
        Ok(Stop::Stopped) => "stopped",
        Err(_) => "failed",
    };
    let ending = Ending {
        status,
        last: last.as_ref(),
    };
    let finished = outputs
        .iter_mut()
        .map(|o| o.finish(&ending))
        .fold(Ok(()), Result::and);
    drop(outputs);
    let result = stepped.and_then(|stop| finished.map(|()| stop));
    let message = result.as_ref().err().map(|e| e.to_string());
    let wall = progress.wall();
    let outcome = Outcome {
        status: if result.is_ok() { status } else { "failed" },
        wall_s: wall,
        last: last.as_ref(),
        error: message.as_deref(),
        readbacks: backend.device_readbacks(),
    };
    let recorded = record.write(&outcome);
    (events.borrow_mut())(Event::Done {
        status: outcome.status.into(),
        message: message.clone(),
        dir: dir.clone(),
    });
    let kept = |e: Error| e.with_context(&format!("(outputs so far kept in {})", dir.display()));
    result.map_err(kept)?;
    recorded?;
    Ok(RunSummary {
        dir,
        last: last.clone().unwrap_or_default(),
        wall_s: wall,
        status: outcome.status.into(),
    })
}

/// A fresh run directory with its `scene.toml`, or the resumed one with the backend restored
/// from its newest checkpoint.
fn open_run_dir(
    scene: &Scene,
    backend: &mut dyn Backend,
    opts: &RunOptions,
    resume: Option<Resume>,
) -> Result<(PathBuf, Option<checkpoint::Checkpoint>)> {
    match resume {
        None => {
            let dir = make_run_dir(&opts.out, &scene.name)?;
            let scene_toml = toml::to_string(&scene.spec)
                .map_err(|e| Error::run(format!("cannot serialise the scene: {e}")))?;
            write_atomic(&dir.join("scene.toml"), scene_toml.as_bytes())?;
            Ok((dir, None))
        }
        Some(r) => {
            backend
                .load_state(&r.checkpoint.state)
                .map_err(|e| Error::bad(format!("{}: {e}", r.dir.display())))?;
            remove_stale_temporaries(&r.dir);
            Ok((r.dir, Some(r.checkpoint)))
        }
    }
}

fn restore_outputs(
    outputs: &mut [Box<dyn Output + '_>],
    checkpoint: Option<&checkpoint::Checkpoint>,
) -> Result<()> {
    let Some(c) = checkpoint else { return Ok(()) };
    for o in outputs.iter_mut() {
        if let Some(bytes) = c.section(o.name()) {
            o.restore(bytes)?;
        }
    }
    Ok(())
}

/// Steps from target to target, handing each output its sample, until the end, a stop or a
/// failure.
fn step_through(
    dir: &Path,
    scene: &Scene,
    backend: &mut dyn Backend,
    opts: &RunOptions,
    control: &Control,
    end: f64,
    outputs: &mut [Box<dyn Output + '_>],
    progress: &mut Progress,
) -> Result<Stop> {
    let all_targets = targets(scene, end);
    let mut schedule = checkpoint::Schedule::new(opts.checkpoint_frames, opts.checkpoint_minutes);
    let first = backend.stats()?;
    let (mut last_wall, mut last_steps) = (progress.wall_before, first.step);
    progress.last = Some(first);
    while progress.next < all_targets.len() {
        let (t, field_only) = all_targets[progress.next];
        if advance_answering(backend, control, t, &scene.name)? == Stop::Stopped {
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
        let at = Sample::new(&*backend, scene, t, stats.as_ref(), wall, steps_per_s);
        for o in outputs.iter_mut() {
            o.frame(&at)?;
        }
        progress.next += 1;
        let Some(s) = stats else { continue };
        (last_wall, last_steps) = (wall, s.step);
        let bad = s.ledger_error > 1e-6 || s.nan_count > 0;
        let message = format!(
            "{}: volume ledger error {:.3e} (limit 1e-6) and {} non-finite particles at t = {} s, step {}",
            scene.name, s.ledger_error, s.nan_count, s.t, s.step
        );
        progress.last = Some(s);
        if bad {
            return Err(Error::run(message));
        }
        if schedule.frame() && progress.next < all_targets.len() {
            take_checkpoint(dir, backend, outputs, progress, opts.keep_checkpoints)?;
            schedule.taken();
        }
    }
    Ok(Stop::Finished)
}

/// Steps to `t` in bounded chunks, so that q, p and signals are answered promptly.
fn advance_answering(
    backend: &mut dyn Backend,
    control: &Control,
    t: f64,
    name: &str,
) -> Result<Stop> {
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
            Err(e) => return Err(Error::run(format!("{name}: {e}"))),
        }
    }
}

fn take_checkpoint(
    dir: &Path,
    backend: &dyn Backend,
    outputs: &[Box<dyn Output + '_>],
    progress: &Progress,
    keep: usize,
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
    checkpoint::write(dir, &c, keep).map(|_| ())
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
