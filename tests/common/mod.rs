//! Helpers shared by the integration tests.
#![allow(dead_code)]

use freshet::scene::{Override, Scene};
use std::path::PathBuf;

pub fn scenes_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes")
}

pub fn scene(file: &str, sets: &[&str]) -> Scene {
    let o: Vec<Override> = sets.iter().map(|s| Override::parse(s).unwrap()).collect();
    Scene::load(&scenes_dir().join(file), &o).unwrap_or_else(|e| panic!("{file}: {e}"))
}

/// The shared data directory, from FRESHET_DATA. Under CI a missing directory is a failure, not
/// a skip; elsewhere the test is skipped with a message.
pub fn data_dir() -> Option<PathBuf> {
    match std::env::var_os("FRESHET_DATA").map(PathBuf::from) {
        Some(d) if d.is_dir() => Some(d),
        other => {
            let msg = format!(
                "FRESHET_DATA is {other:?}: the shared data directory (../shared/data) is needed"
            );
            if std::env::var_os("CI").is_some() {
                panic!("{msg}");
            }
            eprintln!("skipping: {msg}");
            None
        }
    }
}
