//! `stats.jsonl`: one JSON line of [`crate::backend::FrameStats`] per output frame, with the
//! stepping rate and the wall time.

use super::{check_len, restore_len, save_len, Output, Sample};
use crate::error::Result;
use crate::report::LineStream;
use serde_json::json;
use std::path::{Path, PathBuf};

pub struct StatsStream {
    path: PathBuf,
    stream: LineStream,
}

impl StatsStream {
    pub fn create(dir: &Path) -> Result<StatsStream> {
        let path = dir.join("stats.jsonl");
        Ok(StatsStream {
            stream: LineStream::create(&path, None)?,
            path,
        })
    }
}

impl Output for StatsStream {
    fn name(&self) -> &'static str {
        "stats"
    }

    fn frame(&mut self, at: &Sample) -> Result<()> {
        let Some(s) = at.stats else { return Ok(()) };
        let mut line = serde_json::to_value(s).expect("stats serialise");
        line["steps_per_s"] = json!(at.steps_per_s);
        line["wall_s"] = json!(at.wall_s);
        self.stream.line(&line.to_string())
    }

    fn save(&self) -> Vec<u8> {
        save_len(&self.path)
    }

    fn check(&self, bytes: &[u8]) -> Result<()> {
        check_len(&self.path, bytes)
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<()> {
        restore_len(&self.path, bytes)
    }
}
