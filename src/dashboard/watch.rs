//! `freshet watch RUN_DIR`: follows a run written by another process through its files —
//! `run.json` (header, status), `stats.jsonl` (new whole lines) and `depth.bin` (the latest map) —
//! and turns them into the same [`Event`]s a live run sends.

use crate::backend::FrameStats;
use crate::error::{Error, Result};
use crate::run::mapfile::MapLayers;
use crate::run::{status, Event, Frame, RunHeader};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::time::SystemTime;

pub struct Watcher {
    dir: PathBuf,
    started: bool,
    done: bool,
    offset: u64,
    partial: String,
    map: Option<MapLayers>,
    map_time: Option<SystemTime>,
}

impl Watcher {
    pub fn new(dir: &Path) -> Result<Watcher> {
        if !dir.join("run.json").is_file() {
            return Err(Error::bad(format!(
                "{}: not a run directory (no run.json)",
                dir.display()
            )));
        }
        Ok(Watcher {
            dir: dir.to_path_buf(),
            started: false,
            done: false,
            offset: 0,
            partial: String::new(),
            map: None,
            map_time: None,
        })
    }

    pub fn done(&self) -> bool {
        self.done
    }

    fn run_json(&self) -> Option<serde_json::Value> {
        serde_json::from_str(&std::fs::read_to_string(self.dir.join("run.json")).ok()?).ok()
    }

    fn refresh_map(&mut self) {
        let path = self.dir.join("depth.bin");
        let Ok(mtime) = std::fs::metadata(&path).and_then(|m| m.modified()) else {
            return;
        };
        if self.map_time != Some(mtime) {
            if let Some(m) = std::fs::read(&path)
                .ok()
                .and_then(|b| MapLayers::from_bytes(&b))
            {
                self.map = Some(m);
                self.map_time = Some(mtime);
            }
        }
    }

    /// New events since the last call.
    pub fn poll(&mut self) -> Vec<Event> {
        let mut out = Vec::new();
        if self.done {
            return out;
        }
        let Some(meta) = self.run_json() else {
            return out;
        };
        if !self.started {
            self.started = true;
            out.push(Event::Started(RunHeader {
                scene: meta["scene"].as_str().unwrap_or("?").into(),
                backend: meta["backend"].as_str().unwrap_or("?").into(),
                dir: self.dir.clone(),
                end: meta["sim_end_s"].as_f64().unwrap_or(0.0),
            }));
        }
        // New whole lines of the stats stream (a resumed run may have truncated it).
        let path = self.dir.join("stats.jsonl");
        if let Ok(mut f) = std::fs::File::open(&path) {
            let len = f.metadata().map(|m| m.len()).unwrap_or(0);
            if len < self.offset {
                self.offset = 0;
                self.partial.clear();
            }
            let mut buf = String::new();
            if f.seek(SeekFrom::Start(self.offset)).is_ok() && f.read_to_string(&mut buf).is_ok() {
                self.offset += buf.len() as u64;
                self.partial.push_str(&buf);
                let mut lines: Vec<String> = self.partial.split('\n').map(str::to_string).collect();
                self.partial = lines.pop().unwrap_or_default();
                let n = lines.len();
                self.refresh_map();
                for (k, l) in lines.into_iter().enumerate() {
                    let Ok(v) = serde_json::from_str::<serde_json::Value>(&l) else {
                        continue;
                    };
                    let Ok(stats) = serde_json::from_value::<FrameStats>(v.clone()) else {
                        continue;
                    };
                    // Only the newest frame carries the map (depth.bin holds the latest one).
                    let map = match (&self.map, k + 1 == n) {
                        (Some(m), true) => m.clone(),
                        _ => MapLayers {
                            nx: 0,
                            ny: 0,
                            t: stats.t,
                            step: stats.step,
                            depth: vec![],
                            speed: vec![],
                            terrain: vec![],
                        },
                    };
                    out.push(Event::Frame(Box::new(Frame {
                        steps_per_s: v["steps_per_s"].as_f64().unwrap_or(0.0),
                        wall_s: v["wall_s"].as_f64().unwrap_or(0.0),
                        render_fps: None,
                        stats,
                        map,
                    })));
                }
            }
        }
        let status = meta["status"].as_str().unwrap_or("running");
        if status != "running" {
            self.done = true;
            out.push(Event::Done {
                status: status.into(),
                message: meta["error"].as_str().map(str::to_string),
                dir: self.dir.clone(),
            });
        } else if let Some(pid) = self.dead_writer(&meta).filter(|_| {
            // Read again: the writer may have recorded its status and exited since the read
            // above.
            self.run_json()
                .is_some_and(|m| m["status"].as_str().unwrap_or("running") == "running")
        }) {
            // Killed, or unable to write even its final status: say so rather than wait.
            self.done = true;
            out.push(Event::Done {
                status: "failed".into(),
                message: Some(format!(
                    "the run's process (pid {pid}) ended without recording a final status in run.json (killed, or its run directory became unwritable); resume with: freshet run --resume {}",
                    self.dir.display()
                )),
                dir: self.dir.clone(),
            });
        }
        out
    }

    /// The pid of the process writing a "running" run when it is on this host and gone.
    fn dead_writer(&self, meta: &serde_json::Value) -> Option<u64> {
        let pid = meta["pid"].as_u64()?;
        let same_host = meta["host"].as_str() == Some(status::hostname().as_str());
        (same_host && status::process_alive(pid) == Some(false)).then_some(pid)
    }
}
