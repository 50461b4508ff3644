//! Checkpoints: `checkpoint/ckpt-<step>.bin`, written atomically; the newest few are kept.
//!
//! Layout: b"FRCKPT01", header length u64, a JSON header ([`Header`]), the max-depth raster as
//! f64 values, then the backend's own state ([`crate::backend::Backend::save_state`]).

use crate::error::{Error, Result};
use crate::report::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"FRCKPT01";

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Header {
    pub version: String,
    pub backend: String,
    /// Index of the next output target (frame or field time) not yet written.
    pub next_target: usize,
    pub t: f64,
    pub step: u64,
    /// Lengths of the line streams when the checkpoint was taken: a resumed run truncates them
    /// there, so no frame is written twice.
    pub stats_bytes: u64,
    pub gauges_bytes: u64,
    /// Wall time spent before this checkpoint (s).
    pub wall_s: f64,
    pub max_depth_len: usize,
}

pub struct Checkpoint {
    pub header: Header,
    pub max_depth: Vec<f64>,
    pub state: Vec<u8>,
}

pub fn dir(run: &Path) -> PathBuf {
    run.join("checkpoint")
}

pub fn write(run: &Path, c: &Checkpoint, keep: usize) -> Result<PathBuf> {
    let d = dir(run);
    std::fs::create_dir_all(&d).map_err(|e| Error::output_io(&d, e))?;
    let header = serde_json::to_vec(&c.header).unwrap();
    let mut b = Vec::with_capacity(16 + header.len() + 8 * c.max_depth.len() + c.state.len());
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&(header.len() as u64).to_le_bytes());
    b.extend_from_slice(&header);
    for v in &c.max_depth {
        b.extend_from_slice(&v.to_le_bytes());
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
    let bad = |why: &str| Error::bad(format!("{}: {why}", path.display()));
    if b.len() < 16 || &b[..8] != MAGIC {
        return Err(bad("not a freshet checkpoint"));
    }
    let hl = u64::from_le_bytes(b[8..16].try_into().unwrap()) as usize;
    let header: Header =
        serde_json::from_slice(b.get(16..16 + hl).ok_or_else(|| bad("truncated header"))?)
            .map_err(|e| bad(&format!("bad header: {e}")))?;
    let start = 16 + hl;
    let end = start + 8 * header.max_depth_len;
    let raw = b
        .get(start..end)
        .ok_or_else(|| bad("truncated max-depth raster"))?;
    let max_depth = raw
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    Ok(Checkpoint {
        header,
        max_depth,
        state: b[end..].to_vec(),
    })
}
