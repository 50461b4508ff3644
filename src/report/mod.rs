//! Output files: atomic writes, ESRI ASCII rasters, line streams.

pub mod geotiff;
pub mod map;
pub mod raster;

use crate::error::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Registers the embedded DejaVu Sans as plotters' "sans-serif" (once per process), so plots
/// and maps have text without system fonts or fontconfig.
pub fn plot_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid TrueType; a failure would only lose the labels.
        let _ = plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename, so a
/// reader (or a killed run) never sees a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_data()?;
        std::fs::rename(&tmp, path)
    })();
    res.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::output_io(path, e)
    })
}

/// An append-only stream of whole lines (`stats.jsonl`, `gauges.csv`). Each line goes out in
/// one `write(2)`, so a reader sees whole lines; it drops an unterminated last line.
pub struct LineStream {
    file: std::fs::File,
    path: std::path::PathBuf,
}

impl LineStream {
    pub fn create(path: &Path, header: Option<&str>) -> Result<LineStream> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| Error::output_io(path, e))?;
        let mut s = LineStream {
            file,
            path: path.to_path_buf(),
        };
        if let Some(h) = header {
            s.line(h)?;
        }
        Ok(s)
    }

    pub fn line(&mut self, line: &str) -> Result<()> {
        let mut buf = String::with_capacity(line.len() + 1);
        buf.push_str(line);
        buf.push('\n');
        self.file
            .write_all(buf.as_bytes())
            .map_err(|e| Error::output_io(&self.path, e))
    }
}
