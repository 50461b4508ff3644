//! The run loop: owns time (output frames, field times), the run directory and its files, and
//! the log. It drives any [`Backend`].

use crate::backend::{Backend, FrameStats};
use crate::error::{Error, Result};
use crate::report::{raster, write_atomic, LineStream};
use crate::scene::Scene;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
}

#[derive(Debug, Clone)]
pub struct RunSummary {
    pub dir: PathBuf,
    pub last: FrameStats,
    pub wall_s: f64,
    pub fields: Vec<(f64, PathBuf)>,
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

/// Runs `scene` on `backend` to the end, writing the run directory.
pub fn run(scene: &Scene, backend: &mut dyn Backend, opts: &RunOptions) -> Result<RunSummary> {
    let end = opts
        .until
        .unwrap_or(scene.spec.time.end)
        .min(scene.spec.time.end);
    let dir = make_run_dir(&opts.out, &scene.name)?;
    let started = chrono::Local::now();
    let scene_toml = toml::to_string(&scene.spec)
        .map_err(|e| Error::run(format!("cannot serialise the scene: {e}")))?;
    write_atomic(&dir.join("scene.toml"), scene_toml.as_bytes())?;
    let backend_name = backend.name();
    let run_json = |status: &str, wall: f64, last: Option<&FrameStats>, error: Option<&str>| {
        json!({
            "freshet": env!("CARGO_PKG_VERSION"),
            "scene": scene.name,
            "command": opts.command,
            "backend": backend_name,
            "adapter": null,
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
    write_run_json(run_json("running", 0.0, None, None))?;

    let mut stats = LineStream::create(&dir.join("stats.jsonl"), None)?;
    let gauge_header = (!scene.gauges.is_empty()).then(|| {
        let cols: Vec<String> = scene
            .gauges
            .iter()
            .flat_map(|(n, _)| [format!("{n}_depth"), format!("{n}_level")])
            .collect();
        format!("t,{}", cols.join(","))
    });
    let mut gauges = match &gauge_header {
        Some(h) => Some(LineStream::create(&dir.join("gauges.csv"), Some(h))?),
        None => None,
    };
    let grid = scene.field_grid;
    let mut max_depth = vec![0.0f64; grid.nx * grid.ny];
    let fields_dir = dir.join("fields");
    if !scene.spec.time.fields.is_empty() {
        std::fs::create_dir_all(&fields_dir).map_err(|e| Error::output_io(&fields_dir, e))?;
    }

    // Targets: every output frame and every field time, in order.
    let every = scene.spec.time.output_every;
    let mut targets: Vec<(f64, bool)> = (0..=((end / every).floor() as u64))
        .map(|k| (k as f64 * every, false))
        .collect();
    if targets.last().is_none_or(|t| t.0 < end - 1e-12) {
        targets.push((end, false));
    }
    for &f in &scene.spec.time.fields {
        if f <= end {
            targets.push((f, true));
        }
    }
    targets.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));

    let t0 = Instant::now();
    let mut fields = Vec::new();
    let mut last = backend.stats();
    let mut last_wall = 0.0;
    let mut last_steps = 0;
    let mut frame = |backend: &mut dyn Backend,
                     is_field: bool,
                     t: f64,
                     fields: &mut Vec<(f64, PathBuf)>|
     -> Result<FrameStats> {
        let depth = backend.depth_field(&grid);
        if is_field {
            let path = fields_dir.join(format!("depth_{}.asc", time_label(t)));
            write_atomic(&path, raster::asc(&grid, &depth, -9999.0).as_bytes())?;
            fields.push((t, path));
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
        Ok(s)
    };
    let mut outcome: Result<()> = Ok(());
    for (t, is_field) in targets {
        if let Err(e) = backend.advance_to(t) {
            outcome = Err(Error::run(format!("{}: {e}", scene.name)));
            break;
        }
        let mut s = frame(backend, is_field, t, &mut fields)?;
        if is_field {
            continue;
        }
        let wall = t0.elapsed().as_secs_f64();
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
        if opts.log {
            println!("{}", log_line(&s));
        }
        if s.ledger_error > 1e-6 || s.nan_count > 0 {
            outcome = Err(Error::run(format!(
                "{}: volume ledger error {:.3e} (limit 1e-6) or {} NaN at t = {} s, step {}",
                scene.name, s.ledger_error, s.nan_count, s.t, s.step
            )));
            break;
        }
        s.dt = s.dt.max(0.0);
        last = s;
    }
    let wall = t0.elapsed().as_secs_f64();
    if scene.spec.output.max_depth {
        write_atomic(
            &dir.join("max_depth.asc"),
            raster::asc(&grid, &max_depth, -9999.0).as_bytes(),
        )?;
    }
    match &outcome {
        Ok(()) => write_run_json(run_json("finished", wall, Some(&last), None))?,
        Err(e) => write_run_json(run_json("failed", wall, Some(&last), Some(&e.to_string())))?,
    }
    outcome.map_err(|e| Error::run(format!("{e}\n(outputs so far kept in {})", dir.display())))?;
    Ok(RunSummary {
        dir,
        last,
        wall_s: wall,
        fields,
    })
}
