//! `run.json`: what a run is, and how it ended. Written when the run starts ("running") and on
//! every way out ("finished", "stopped" or "failed" with the reason), so `freshet watch` and a
//! person reading the directory always learn the truth.

use crate::backend::{Backend, FrameStats, Readbacks};
use crate::error::{Error, Result};
use crate::report::write_atomic;
use crate::run::RunOptions;
use crate::scene::Scene;
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The parts of `run.json` fixed when the run starts.
pub struct RunRecord {
    path: PathBuf,
    head: serde_json::Value,
}

/// The parts that change: the status, the error and the figures reached.
pub struct Outcome<'a> {
    pub status: &'a str,
    pub wall_s: f64,
    pub last: Option<&'a FrameStats>,
    pub error: Option<&'a str>,
    pub readbacks: Option<Readbacks>,
}

impl<'a> Outcome<'a> {
    /// A run that could not start its outputs.
    pub fn failed(error: &'a str, wall_s: f64) -> Outcome<'a> {
        Outcome {
            status: "failed",
            wall_s,
            last: None,
            error: Some(error),
            readbacks: None,
        }
    }

    /// A run under way.
    pub fn running(wall_s: f64) -> Outcome<'static> {
        Outcome {
            status: "running",
            wall_s,
            last: None,
            error: None,
            readbacks: None,
        }
    }
}

impl RunRecord {
    pub fn new(
        dir: &Path,
        scene: &Scene,
        backend: &dyn Backend,
        opts: &RunOptions,
        end: f64,
    ) -> RunRecord {
        let (backend, notes) = (backend.name(), backend.notes());
        let head = json!({
            "freshet": env!("CARGO_PKG_VERSION"),
            "scene": scene.name,
            "scene_dir": opts.scene_dir,
            "command": opts.command,
            "backend": backend,
            "notes": notes,
            // Who writes this run: `freshet watch` on the same host tells a run whose process
            // died without a final status from one still going.
            "pid": std::process::id(),
            "host": hostname(),
            "started": chrono::Local::now().to_rfc3339(),
            "sim_end_s": end,
            "params": scene.params,
            "spacing": scene.spacing,
            "terrain": { "nx": scene.terrain.nx, "ny": scene.terrain.ny, "dx": scene.terrain.dx, "dy": scene.terrain.dy,
                         "origin": [scene.terrain.origin.x, scene.terrain.origin.y],
                         "crs": scene.terrain.georef.as_ref().map(|g| g.describe()) },
        });
        RunRecord {
            path: dir.join("run.json"),
            head,
        }
    }

    /// Writes `run.json` atomically. If that fails (a full disk, a directory made read-only),
    /// the existing file is overwritten in place, which needs neither a new directory entry
    /// nor, once truncated, new space: the final status is the one thing that must get out.
    pub fn write(&self, o: &Outcome) -> Result<()> {
        let mut v = self.head.clone();
        v["status"] = json!(o.status);
        v["error"] = json!(o.error);
        v["wall_s"] = json!(o.wall_s);
        v["last"] = json!(o.last);
        // Blocking device→host readbacks (GPU backend): while stepping (one per batch, plus
        // capacity growth) and for outputs; and the stepping ones per step of the run.
        v["device_readbacks"] = json!(o.readbacks);
        v["stepping_readbacks_per_step"] = json!(o
            .readbacks
            .zip(o.last)
            .map(|(r, l)| r.stepping as f64 / l.step.max(1) as f64));
        let text = serde_json::to_string_pretty(&v).expect("run.json serialises");
        match write_atomic(&self.path, text.as_bytes()) {
            Ok(()) => Ok(()),
            Err(first) => overwrite_in_place(&self.path, text.as_bytes()).map_err(|e| {
                Error::run(format!("{first}; overwriting it in place failed too: {e}"))
            }),
        }
    }
}

fn overwrite_in_place(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .truncate(true)
        .open(path)?;
    f.write_all(bytes)?;
    f.sync_data()
}

/// This machine's name, for telling whether a run's process can be checked from here.
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// Whether process `pid` on this host is still alive, where that can be known (Linux); `None`
/// where it cannot.
pub fn process_alive(pid: u64) -> Option<bool> {
    if !Path::new("/proc/self").exists() {
        return None;
    }
    Some(Path::new(&format!("/proc/{pid}")).exists())
}
