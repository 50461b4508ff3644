//! The run loop: owns time (output frames, field times), the run directory and its files,
//! checkpoints, and the stream of frames to a logger or the dashboard. It drives any
//! [`Backend`]; the dashboard runs it on a thread of its own and talks to it through
//! [`Control`] and [`Event`]s.

pub mod checkpoint;
pub mod mapfile;

use crate::backend::{Backend, FrameStats};
use crate::error::{Error, Result};
use crate::report::{raster, write_atomic, LineStream};
use crate::scene::{GridSpec, Scene};
use mapfile::MapLayers;
use serde_json::json;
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
    pub fields: Vec<(f64, PathBuf)>,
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

fn truncate(path: &Path, len: u64) -> Result<()> {
    if path.exists() {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| Error::output_io(path, e))?;
        f.set_len(len).map_err(|e| Error::output_io(path, e))?;
    }
    Ok(())
}

/// Runs `scene` on `backend` to the end (or until stopped), writing the run directory. With
/// `resume`, continues that run directory from its checkpoint instead of starting a new one.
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
    let grid = scene.field_grid;
    let mut max_depth = vec![0.0f64; grid.nx * grid.ny];
    let (dir, first_target, wall_before) = match resume {
        None => {
            let dir = make_run_dir(&opts.out, &scene.name)?;
            let scene_toml = toml::to_string(&scene.spec)
                .map_err(|e| Error::run(format!("cannot serialise the scene: {e}")))?;
            write_atomic(&dir.join("scene.toml"), scene_toml.as_bytes())?;
            (dir, 0, 0.0)
        }
        Some(r) => {
            let h = &r.checkpoint.header;
            if r.checkpoint.max_depth.len() != max_depth.len() {
                return Err(Error::bad(format!(
                    "{}: checkpoint's max-depth raster does not match the scene's field grid",
                    r.dir.display()
                )));
            }
            backend
                .load_state(&r.checkpoint.state)
                .map_err(|e| Error::bad(format!("{}: {e}", r.dir.display())))?;
            max_depth.clone_from(&r.checkpoint.max_depth);
            truncate(&r.dir.join("stats.jsonl"), h.stats_bytes)?;
            truncate(&r.dir.join("gauges.csv"), h.gauges_bytes)?;
            remove_stale_temporaries(&r.dir);
            (r.dir, h.next_target, h.wall_s)
        }
    };
    let started = chrono::Local::now();
    let backend_name = backend.name();
    let run_json = |status: &str,
                    wall: f64,
                    last: Option<&FrameStats>,
                    error: Option<&str>,
                    readbacks: Option<crate::backend::Readbacks>| {
        json!({
            "freshet": env!("CARGO_PKG_VERSION"),
            "scene": scene.name,
            "scene_dir": opts.scene_dir,
            "command": opts.command,
            "backend": backend_name,
            // Blocking device→host readbacks of this session (GPU backend): while stepping (one
            // per batch) and for outputs; and the stepping ones per step of the run.
            "device_readbacks": readbacks,
            "stepping_readbacks_per_step": readbacks.zip(last).map(|(r, l)| r.stepping as f64 / l.step.max(1) as f64),
            "started": started.to_rfc3339(),
            "status": status,
            "error": error,
            "wall_s": wall,
            "sim_end_s": end,
            "params": scene.params,
            "spacing": scene.spacing,
            "terrain": { "nx": scene.terrain.nx, "ny": scene.terrain.ny, "dx": scene.terrain.dx, "dy": scene.terrain.dy,
                         "origin": [scene.terrain.origin.x, scene.terrain.origin.y] },
            "last": last,
        })
    };
    let write_run_json = |v: serde_json::Value| {
        write_atomic(
            &dir.join("run.json"),
            serde_json::to_string_pretty(&v).unwrap().as_bytes(),
        )
    };
    write_run_json(run_json("running", wall_before, None, None, None))?;
    events(Event::Started(RunHeader {
        scene: scene.name.clone(),
        backend: backend_name.clone(),
        dir: dir.clone(),
        end,
    }));

    let stats_path = dir.join("stats.jsonl");
    let gauges_path = dir.join("gauges.csv");
    let mut stats = LineStream::create(&stats_path, None)?;
    let mut gauges = if scene.gauges.is_empty() {
        None
    } else {
        let fresh = !gauges_path.exists()
            || std::fs::metadata(&gauges_path)
                .map(|m| m.len() == 0)
                .unwrap_or(true);
        let cols: Vec<String> = scene
            .gauges
            .iter()
            .flat_map(|(n, _)| [format!("{n}_depth"), format!("{n}_level")])
            .collect();
        let header = format!("t,{}", cols.join(","));
        Some(LineStream::create(
            &gauges_path,
            fresh.then_some(header.as_str()),
        )?)
    };
    let fields_dir = dir.join("fields");
    if !scene.spec.time.fields.is_empty() {
        std::fs::create_dir_all(&fields_dir).map_err(|e| Error::output_io(&fields_dir, e))?;
    }
    let coarse: GridSpec = mapfile::coarse_grid(scene, 256);
    let coarse_terrain = mapfile::terrain_layer(scene, &coarse);
    let all_targets = targets(scene, end);

    let t0 = Instant::now();
    let mut fields = Vec::new();
    let mut last = backend.stats();
    let (mut last_wall, mut last_steps) = (wall_before, last.step);
    let mut last_checkpoint = Instant::now();
    let mut frames_since_checkpoint = 0u64;
    let mut outcome: Result<()> = Ok(());
    let mut status = "finished";
    let mut next = first_target;
    let file_len = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    let take_checkpoint =
        |backend: &dyn Backend, next: usize, wall: f64, max_depth: &[f64]| -> Result<()> {
            let header = checkpoint::Header {
                version: env!("CARGO_PKG_VERSION").into(),
                backend: backend.name(),
                next_target: next,
                t: backend.time(),
                step: backend.steps(),
                stats_bytes: file_len(&stats_path),
                gauges_bytes: file_len(&gauges_path),
                wall_s: wall,
                max_depth_len: max_depth.len(),
            };
            let c = checkpoint::Checkpoint {
                header,
                max_depth: max_depth.to_vec(),
                state: backend.save_state(),
            };
            checkpoint::write(&dir, &c, opts.keep_checkpoints).map(|_| ())
        };
    'frames: while next < all_targets.len() {
        let (t, field_only) = all_targets[next];
        // Advance in bounded chunks so that q, p and signals are answered promptly.
        loop {
            if control.stopping() {
                status = "stopped";
                break 'frames;
            }
            if control.paused() {
                control.idle.store(true, Ordering::SeqCst);
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
            control.idle.store(false, Ordering::SeqCst);
            match backend.advance(t, 32) {
                Ok(true) => break,
                Ok(false) => {}
                Err(e) => {
                    outcome = Err(Error::run(format!("{}: {e}", scene.name)));
                    status = "failed";
                    break 'frames;
                }
            }
        }
        let depth = backend.depth_field(&grid);
        if scene.spec.time.fields.contains(&t) {
            let path = fields_dir.join(format!("depth_{}.asc", time_label(t)));
            write_atomic(&path, raster::asc(&grid, &depth, -9999.0).as_bytes())?;
            fields.push((t, path));
        }
        next += 1;
        if field_only {
            continue;
        }
        for (m, d) in max_depth.iter_mut().zip(&depth) {
            *m = m.max(*d);
        }
        let s = backend.stats();
        if let Some(g) = gauges.as_mut() {
            let pts: Vec<_> = scene.gauges.iter().map(|g| g.1).collect();
            let d = backend.depth_at(&pts);
            let cols: Vec<String> = pts
                .iter()
                .zip(&d)
                .flat_map(|(p, d)| {
                    [
                        format!("{d:.6e}"),
                        format!("{:.6e}", d + scene.terrain.height_at(*p)),
                    ]
                })
                .collect();
            g.line(&format!("{t},{}", cols.join(",")))?;
        }
        let wall = wall_before + t0.elapsed().as_secs_f64();
        let steps_per_s = if wall > last_wall {
            (s.step - last_steps) as f64 / (wall - last_wall)
        } else {
            0.0
        };
        last_wall = wall;
        last_steps = s.step;
        let mut line = serde_json::to_value(&s).unwrap();
        line["steps_per_s"] = json!(steps_per_s);
        line["wall_s"] = json!(wall);
        stats.line(&line.to_string())?;
        let map = MapLayers::sample(backend, &coarse, &coarse_terrain);
        write_atomic(&dir.join("depth.bin"), &map.to_bytes())?;
        if opts.log {
            println!("{}", log_line(&s));
        }
        events(Event::Frame(Box::new(Frame {
            stats: s.clone(),
            steps_per_s,
            wall_s: wall,
            map,
        })));
        last = s;
        if last.ledger_error > 1e-6 || last.nan_count > 0 {
            outcome = Err(Error::run(format!(
                "{}: volume ledger error {:.3e} (limit 1e-6) or {} NaN at t = {} s, step {}",
                scene.name, last.ledger_error, last.nan_count, last.t, last.step
            )));
            status = "failed";
            break;
        }
        frames_since_checkpoint += 1;
        let due_frames =
            opts.checkpoint_frames > 0 && frames_since_checkpoint >= opts.checkpoint_frames;
        let due_time = opts.checkpoint_minutes > 0.0
            && last_checkpoint.elapsed().as_secs_f64() >= 60.0 * opts.checkpoint_minutes;
        if (due_frames || due_time) && next < all_targets.len() {
            take_checkpoint(backend, next, wall, &max_depth)?;
            last_checkpoint = Instant::now();
            frames_since_checkpoint = 0;
        }
    }
    let wall = wall_before + t0.elapsed().as_secs_f64();
    if status == "stopped" {
        // A clean stop: a checkpoint to resume from, at the state reached.
        take_checkpoint(backend, next, wall, &max_depth)?;
        last = backend.stats();
    } else if status == "finished" {
        // The final state, for extending the run later and for comparing runs bit for bit.
        take_checkpoint(backend, next, wall, &max_depth)?;
    }
    if scene.spec.output.max_depth {
        write_atomic(
            &dir.join("max_depth.asc"),
            raster::asc(&grid, &max_depth, -9999.0).as_bytes(),
        )?;
    }
    let message = outcome.as_ref().err().map(|e| e.to_string());
    write_run_json(run_json(
        status,
        wall,
        Some(&last),
        message.as_deref(),
        backend.device_readbacks(),
    ))?;
    events(Event::Done {
        status: status.into(),
        message: message.clone(),
        dir: dir.clone(),
    });
    outcome.map_err(|e| Error::run(format!("{e}\n(outputs so far kept in {})", dir.display())))?;
    Ok(RunSummary {
        dir,
        last,
        wall_s: wall,
        status: status.into(),
        fields,
    })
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
