//! Checkpoints: `checkpoint/ckpt-<step>.bin`, written atomically; the newest few are kept.
//!
//! Layout: b"FRCKPT02", header length u64, a JSON [`Header`] (which names each output's
//! section and its length), the sections' bytes in that order, then the backend's own state
//! ([`crate::backend::Backend::save_state`]). Every length is checked against the file before
//! it is used, so a damaged checkpoint is refused, never read past its end.

use crate::error::{Error, Result};
use crate::report::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

const MAGIC: &[u8; 8] = b"FRCKPT02";

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Header {
    pub version: String,
    pub backend: String,
    /// Index of the next output target (frame or field time) not yet written.
    pub next_target: usize,
    pub t: f64,
    pub step: u64,
    /// Wall time spent before this checkpoint (s).
    pub wall_s: f64,
    /// Each output's section: its name and length in bytes, in file order.
    pub sections: Vec<(String, u64)>,
}

pub struct Checkpoint {
    pub header: Header,
    /// The outputs' sections, by name, in the header's order.
    pub sections: Vec<(String, Vec<u8>)>,
    pub state: Vec<u8>,
}

impl Checkpoint {
    pub fn section(&self, name: &str) -> Option<&[u8]> {
        self.sections
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, b)| b.as_slice())
    }
}

pub fn dir(run: &Path) -> PathBuf {
    run.join("checkpoint")
}

pub fn write(run: &Path, c: &Checkpoint, keep: usize) -> Result<PathBuf> {
    let d = dir(run);
    std::fs::create_dir_all(&d).map_err(|e| Error::output_io(&d, e))?;
    let header = serde_json::to_vec(&c.header).expect("checkpoint header serialises");
    let body: usize = c.sections.iter().map(|(_, b)| b.len()).sum();
    let mut b = Vec::with_capacity(16 + header.len() + body + c.state.len());
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&(header.len() as u64).to_le_bytes());
    b.extend_from_slice(&header);
    for (_, s) in &c.sections {
        b.extend_from_slice(s);
    }
    b.extend_from_slice(&c.state);
    let path = d.join(format!("ckpt-{:012}.bin", c.header.step));
    write_atomic(&path, &b)?;
    let mut all = list(run);
    while all.len() > keep.max(1) {
        let _ = std::fs::remove_file(all.remove(0));
    }
    Ok(path)
}

/// Checkpoint files, oldest first.
pub fn list(run: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir(run))
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("ckpt-") && n.ends_with(".bin"))
        })
        .collect();
    v.sort();
    v
}

pub fn read(path: &Path) -> Result<Checkpoint> {
    let b = std::fs::read(path).map_err(|e| Error::input_io(path, e))?;
    parse(&b).map_err(|why| Error::bad(format!("{}: {why}", path.display())))
}

/// Decodes a checkpoint's bytes; the error says what is wrong with them.
pub fn parse(b: &[u8]) -> std::result::Result<Checkpoint, String> {
    if b.len() < 16 || &b[..8] != MAGIC {
        return Err("not a freshet checkpoint of this version (bad magic)".into());
    }
    let hl = u64::from_le_bytes(b[8..16].try_into().expect("8 bytes"));
    let mut c = Cursor { b, at: 16 };
    let header: Header = serde_json::from_slice(c.take(hl, "the header")?)
        .map_err(|e| format!("bad header: {e}"))?;
    let mut sections = Vec::new();
    for (name, len) in &header.sections {
        sections.push((name.clone(), c.take(*len, name)?.to_vec()));
    }
    Ok(Checkpoint {
        header,
        sections,
        state: b[c.at..].to_vec(),
    })
}

struct Cursor<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    /// The next `n` bytes; a length from the file is checked before it is added.
    fn take(&mut self, n: u64, what: &str) -> std::result::Result<&'a [u8], String> {
        let end = usize::try_from(n)
            .ok()
            .and_then(|n| self.at.checked_add(n))
            .filter(|&e| e <= self.b.len())
            .ok_or_else(|| {
                format!(
                    "truncated: {what} needs {n} bytes at offset {}, the file has {}",
                    self.at,
                    self.b.len()
                )
            })?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
}

/// When checkpoints are due: every `frames` output frames or every `minutes` of wall time.
pub struct Schedule {
    frames: u64,
    minutes: f64,
    since_frames: u64,
    since: Instant,
}

impl Schedule {
    pub fn new(frames: u64, minutes: f64) -> Schedule {
        Schedule {
            frames,
            minutes,
            since_frames: 0,
            since: Instant::now(),
        }
    }

    /// Counts a frame; true when a checkpoint is due.
    pub fn frame(&mut self) -> bool {
        self.since_frames += 1;
        let by_frames = self.frames > 0 && self.since_frames >= self.frames;
        let by_time =
            self.minutes > 0.0 && self.since.elapsed().as_secs_f64() >= 60.0 * self.minutes;
        by_frames || by_time
    }

    pub fn taken(&mut self) {
        self.since_frames = 0;
        self.since = Instant::now();
    }
}
