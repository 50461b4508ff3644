//! The run directory: a fresh one (`out/<scene>-<yyyymmdd-hhmmss>`, with its `scene.toml`), or
//! a resumed one, cleaned of what a killed run left and with the backend restored.

use super::{checkpoint, Resume, RunOptions};
use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::report::write_atomic;
use crate::scene::Scene;
use std::path::{Path, PathBuf};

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

/// A fresh run directory with its `scene.toml`, or the resumed one with the backend restored
/// from its newest checkpoint.
pub(super) fn open(
    scene: &Scene,
    backend: &mut dyn Backend,
    opts: &RunOptions,
    resume: Option<Resume>,
) -> Result<(PathBuf, Option<checkpoint::Checkpoint>)> {
    match resume {
        None => {
            let dir = make_run_dir(&opts.out, &scene.name)?;
            let written = toml::to_string(&scene.spec)
                .map_err(|e| Error::run(format!("cannot serialise the scene: {e}")))
                .and_then(|text| write_atomic(&dir.join("scene.toml"), text.as_bytes()));
            if let Err(e) = written {
                // Nothing half-made: a run directory without its scene is no run.
                let _ = std::fs::remove_dir_all(&dir);
                return Err(e);
            }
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
