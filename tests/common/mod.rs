//! Helpers shared by the integration tests.
#![allow(dead_code)]

use freshet::scene::{Override, Scene};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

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

/// Whether a GPU adapter exists, for a GPU test to run or skip; under CI one must exist
/// (lavapipe).
pub fn gpu_available() -> bool {
    match freshet::gpu::GpuContext::new() {
        Ok(Some(_)) => true,
        other => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI: no GPU adapter ({:?}); lavapipe (mesa-vulkan-drivers) must be installed",
                other.err()
            );
            eprintln!("no GPU adapter: skipping the GPU");
            false
        }
    }
}

/// The backends to run a backend-generic test on: the CPU, and the GPU when an adapter exists
/// (under CI an adapter must exist: lavapipe).
pub fn backends() -> Vec<freshet::backend::BackendChoice> {
    use freshet::backend::BackendChoice;
    let mut v = vec![BackendChoice::Cpu];
    if gpu_available() {
        v.push(BackendChoice::Gpu);
    }
    v
}

/// A backend for `scene`.
pub fn backend(
    scene: &Scene,
    choice: freshet::backend::BackendChoice,
) -> Box<dyn freshet::backend::Backend> {
    freshet::backend::make_backend(scene, choice).unwrap_or_else(|e| panic!("{choice:?}: {e}"))
}

/// Every scene file shipped in scenes/, sorted.
pub fn shipped_scene_files() -> Vec<String> {
    let mut files: Vec<String> = std::fs::read_dir(scenes_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|f| f.ends_with(".toml"))
        .collect();
    files.sort();
    files
}

/// The one run directory under `out`.
pub fn only_run_dir(out: &Path) -> PathBuf {
    let v: Vec<PathBuf> = std::fs::read_dir(out)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir() && !p.ends_with("lost+found"))
        .collect();
    assert_eq!(v.len(), 1, "{v:?}");
    v.into_iter().next().unwrap()
}

/// Polls `f` until it holds, failing after `timeout`.
pub fn wait_for(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let start = Instant::now();
    while !f() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A `.npy` file: header (padded as NumPy pads it) and body.
pub fn npy(descr: &str, shape: &str, body: &[u8]) -> Vec<u8> {
    let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend_from_slice(&(h.len() as u16).to_le_bytes());
    b.extend_from_slice(h.as_bytes());
    b.extend_from_slice(body);
    b
}

/// A `.npz` archive of `(name, .npy bytes)`.
pub fn npz(arrays: &[(&str, Vec<u8>)]) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut zip = zip::ZipWriter::new(std::io::Cursor::new(&mut out));
        for (name, bytes) in arrays {
            zip.start_file(
                format!("{name}.npy"),
                zip::write::SimpleFileOptions::default()
                    .compression_method(zip::CompressionMethod::Stored),
            )
            .unwrap();
            zip.write_all(bytes).unwrap();
        }
        zip.finish().unwrap();
    }
    out
}

/// Parses and validates a WGSL module with naga (no adapter needed), naming it on failure.
#[allow(dead_code)]
pub fn validate_wgsl(name: &str, src: &str) {
    let module = naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: {e:?}"));
}

/// stats.jsonl without the wall-clock fields.
pub fn stats_without_wall(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("stats.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("wall_s");
            v.as_object_mut().unwrap().remove("steps_per_s");
            v
        })
        .collect()
}
