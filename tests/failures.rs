//! Failures that tell the truth: a device readback that fails, a run directory that becomes
//! read-only, a disk that fills, and inputs that once panicked. Each ends with the right exit
//! code, a message that says what happened, and `run.json` saying "failed" with the reason.

mod common;
use common::{only_run_dir, wait_for};
use freshet::backend::{Backend, FrameStats, Instability, Snapshot};
use freshet::error::Result;
use freshet::run::{run, Control, RunOptions};
use freshet::scene::GridSpec;
use glam::DVec2;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_freshet")
}

fn run_json(run: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap()
}

/// Runs `scene` on `backend` into `out` (checkpoints only at the end) and returns its error.
fn run_expecting_failure(
    scene: &freshet::scene::Scene,
    backend: &mut dyn Backend,
    out: &Path,
) -> freshet::error::Error {
    let opts = RunOptions {
        out: out.to_path_buf(),
        checkpoint_frames: 0,
        checkpoint_minutes: 0.0,
        ..Default::default()
    };
    run(
        scene,
        backend,
        &opts,
        &Control::default(),
        None,
        &mut |_| {},
    )
    .expect_err("the run must fail")
}

/// A failed device readback reaches the caller, `run.json` and the exit code, and nothing is
/// invented in its place (before, a failed `stats()` became "1 NaN" and a failed download an
/// empty final checkpoint marked "finished").
#[test]
fn a_failed_gpu_readback_fails_the_run_with_its_own_message() {
    let Some(ctx) = gpu_context() else { return };
    let scene = common::scene(
        "default.toml",
        &["time.end=3", "time.output_every=0.5", "time.fields=[]"],
    );
    let mut b = freshet::gpu::GpuBackend::with_context(ctx, &scene).unwrap();
    // Some frames go out, then every readback fails, as on a lost device.
    b.inject_readback_failure(12);
    let dir = tempfile::tempdir().unwrap();
    let e = run_expecting_failure(&scene, &mut b, dir.path());
    assert_eq!(e.exit_code(), 1);
    let msg = e.to_string();
    assert!(msg.contains("injected readback failure"), "{msg}");
    assert!(
        !msg.contains("NaN"),
        "the real reason, not an invented one: {msg}"
    );
    let run_dir = only_run_dir(dir.path());
    let meta = run_json(&run_dir);
    assert_eq!(meta["status"], "failed");
    assert!(
        meta["error"]
            .as_str()
            .unwrap()
            .contains("injected readback failure"),
        "{meta}"
    );
    // No checkpoint was written from a failed download, and the frames before it are kept.
    assert!(freshet::run::checkpoint::list(&run_dir).is_empty());
    let frames = std::fs::read_to_string(run_dir.join("stats.jsonl")).unwrap();
    assert!(
        frames.lines().count() >= 1,
        "the frames before the failure are kept"
    );
}

/// The CPU backend with a fault: `save_state` fails (a failed download), or `advance` panics
/// past a time (a bug in the solver).
struct Faulty {
    inner: freshet::cpu::CpuBackend,
    fail_save: bool,
    panic_after: f64,
}

impl Faulty {
    fn failing_save(inner: freshet::cpu::CpuBackend) -> Faulty {
        Faulty {
            inner,
            fail_save: true,
            panic_after: f64::INFINITY,
        }
    }
    fn panicking_after(inner: freshet::cpu::CpuBackend, t: f64) -> Faulty {
        Faulty {
            inner,
            fail_save: false,
            panic_after: t,
        }
    }
}

impl Backend for Faulty {
    fn name(&self) -> String {
        "faulty".into()
    }
    fn time(&self) -> f64 {
        self.inner.time()
    }
    fn steps(&self) -> u64 {
        self.inner.steps()
    }
    fn advance(&mut self, t: f64, max: u64) -> std::result::Result<bool, Instability> {
        assert!(
            self.inner.time() < self.panic_after,
            "a bug in the solver (test)"
        );
        self.inner.advance(t, max)
    }
    fn stats(&self) -> Result<FrameStats> {
        self.inner.stats()
    }
    fn depth_field(&self, g: &GridSpec) -> Result<Vec<f64>> {
        self.inner.depth_field(g)
    }
    fn speed_field(&self, g: &GridSpec) -> Result<Vec<f64>> {
        self.inner.speed_field(g)
    }
    fn depth_at(&self, p: &[DVec2]) -> Result<Vec<f64>> {
        self.inner.depth_at(p)
    }
    fn snapshot(&self) -> Result<Snapshot> {
        self.inner.snapshot()
    }
    fn save_state(&self) -> Result<Vec<u8>> {
        if self.fail_save {
            return Err(freshet::error::Error::run("download failed (test)"));
        }
        self.inner.save_state()
    }
    fn load_state(&mut self, b: &[u8]) -> std::result::Result<(), String> {
        self.inner.load_state(b)
    }
}

#[test]
fn a_failed_final_download_is_not_a_finished_run() {
    let scene = common::scene(
        "default.toml",
        &["time.end=1", "time.output_every=0.5", "time.fields=[]"],
    );
    let mut b = Faulty::failing_save(freshet::cpu::CpuBackend::new(&scene).unwrap());
    let dir = tempfile::tempdir().unwrap();
    let e = run_expecting_failure(&scene, &mut b, dir.path());
    assert_eq!(e.exit_code(), 1);
    assert!(e.to_string().contains("download failed (test)"), "{e}");
    let run_dir = only_run_dir(dir.path());
    let meta = run_json(&run_dir);
    assert_eq!(meta["status"], "failed", "{meta}");
    assert!(freshet::run::checkpoint::list(&run_dir).is_empty());
    // The outputs that do not need the state are complete.
    assert!(run_dir.join("max_depth.asc").is_file() || !scene.spec.output.rasters);
}

/// A solver that panics mid-run (a bug, not an input): the run still ends with run.json
/// "failed" and the panic's message, and exit 1.
#[test]
fn a_panic_in_the_solver_is_a_failed_run_on_record() {
    let scene = common::scene(
        "default.toml",
        &["time.end=2", "time.output_every=0.5", "time.fields=[]"],
    );
    let mut b = Faulty::panicking_after(freshet::cpu::CpuBackend::new(&scene).unwrap(), 0.6);
    let dir = tempfile::tempdir().unwrap();
    let e = run_expecting_failure(&scene, &mut b, dir.path());
    assert_eq!(e.exit_code(), 1);
    assert!(e.to_string().contains("a bug in the solver (test)"), "{e}");
    let meta = run_json(&only_run_dir(dir.path()));
    assert_eq!(meta["status"], "failed", "{meta}");
    assert!(meta["error"].as_str().unwrap().contains("internal error"));
}

/// Under CI an adapter must exist (lavapipe); elsewhere the GPU test is skipped without one.
fn gpu_context() -> Option<freshet::gpu::GpuContext> {
    match freshet::gpu::GpuContext::new().unwrap() {
        Some(c) => Some(c),
        None => {
            assert!(std::env::var_os("CI").is_none(), "CI: no GPU adapter");
            eprintln!("no GPU adapter: skipped");
            None
        }
    }
}

fn is_root() -> bool {
    // SAFETY-free: the effective uid from /proc, without libc.
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(2).map(|u| u == "0"))
        })
        .unwrap_or(false)
}

/// A headless run of the default scene into `out`, long enough to interrupt. As root (CI) it
/// runs as `nobody`, for whom directory permissions hold.
fn headless(out: &Path, as_nobody: bool) -> Child {
    let args = [
        "run",
        "--headless",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "time.end=60",
        "--set",
        "time.output_every=0.25",
    ];
    let mut cmd = if as_nobody {
        // `nobody` may not reach the build directory (a checkout under /root): run a copy
        // from beside the output directory, in it.
        use std::os::unix::fs::PermissionsExt;
        let parent = out.parent().unwrap();
        let copy = parent.join("freshet");
        std::fs::copy(bin(), &copy).unwrap();
        std::fs::set_permissions(&copy, std::fs::Permissions::from_mode(0o755)).unwrap();
        let mut c = Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(&copy)
            .current_dir(parent);
        c
    } else {
        Command::new(bin())
    };
    cmd.args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The run exited 1 saying `said` on stderr, and its run.json says "failed" with `reason`.
fn assert_failed(o: &std::process::Output, run: &Path, said: &str, reason: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr: {err}");
    assert!(err.contains(said), "{err}");
    let meta = run_json(run);
    assert_eq!(meta["status"], "failed", "{meta}");
    let error = meta["error"].as_str().unwrap_or("");
    assert!(error.contains(reason), "{meta}");
}

fn frames(run: &Path) -> usize {
    std::fs::read_to_string(run.join("stats.jsonl"))
        .map(|s| s.lines().count())
        .unwrap_or(0)
}

/// The run directory under `out`, once its run has written `n` frames.
fn run_after_frames(out: &Path, n: usize) -> PathBuf {
    let mut run = None;
    wait_for(&format!("{n} frames"), Duration::from_secs(60), || {
        run = first_run_dir(out);
        run.as_ref().is_some_and(|r| frames(r) >= n)
    });
    run.unwrap()
}

/// What `freshet watch` prints for `run`.
fn watch_output(run: &Path) -> String {
    let w = Command::new(bin())
        .args(["watch", run.to_str().unwrap()])
        .output()
        .unwrap();
    String::from_utf8_lossy(&w.stdout).into_owned()
}

fn first_run_dir(out: &Path) -> Option<PathBuf> {
    std::fs::read_dir(out)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .find(|p| p.join("run.json").is_file())
}

/// The run directory made read-only mid-run: the run stops with exit 1, says which file it
/// could not write, and `run.json` (rewritten in place, which needs no new directory entry)
/// says "failed" with that reason; `watch` reports it and exits.
#[test]
fn a_run_directory_made_read_only_mid_run_fails_the_run_and_says_so() {
    use std::os::unix::fs::PermissionsExt;
    let root = is_root();
    let dir = tempfile::tempdir().unwrap();
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o777)).unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o777)).unwrap();
    let child = headless(&out, root);
    let run = run_after_frames(&out, 3);
    std::fs::set_permissions(&run, std::fs::Permissions::from_mode(0o555)).unwrap();
    let o = child.wait_with_output().unwrap();
    std::fs::set_permissions(&run, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert_failed(&o, &run, "cannot write", "Permission denied");
    let text = watch_output(&run);
    assert!(
        text.contains("failed"),
        "watch says how the run ended: {text}"
    );
}

/// A disk that fills mid-run (a 3 MiB tmpfs, then filled to the last byte): exit 1, "No space
/// left on device", and `run.json` says so.
#[test]
fn a_full_disk_mid_run_fails_the_run_and_says_so() {
    if !is_root() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI runs as root and must mount the tmpfs"
        );
        eprintln!("not root: cannot mount a tmpfs; skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("small");
    std::fs::create_dir(&mnt).unwrap();
    let ok = Command::new("mount")
        .args([
            "-t",
            "tmpfs",
            "-o",
            "size=3m",
            "tmpfs",
            mnt.to_str().unwrap(),
        ])
        .status()
        .unwrap()
        .success();
    assert!(ok, "mount a tmpfs");
    struct Unmount(PathBuf);
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(&self.0).status();
        }
    }
    let _guard = Unmount(mnt.clone());
    let child = headless(&mnt, false);
    let run = run_after_frames(&mnt, 3);
    // Fill what is left.
    let _ = Command::new("dd")
        .args([
            "if=/dev/zero",
            &format!("of={}", mnt.join("filler").display()),
            "bs=64k",
        ])
        .stderr(Stdio::null())
        .status();
    let o = child.wait_with_output().unwrap();
    assert_failed(
        &o,
        &run,
        "No space left on device",
        "No space left on device",
    );
}

/// `watch` on a run whose process died without a final status (SIGKILL) says so and exits,
/// instead of waiting for ever.
#[test]
fn watch_reports_a_run_whose_process_died() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut child = headless(&out, false);
    let run = run_after_frames(&out, 2);
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(run_json(&run)["status"], "running");
    let text = watch_output(&run);
    assert!(
        text.contains("ended without recording a final status"),
        "{text}"
    );
}

fn freshet_in(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(bin())
        .args(args)
        .current_dir(dir)
        .env("FRESHET_DATA", dir)
        .output()
        .unwrap()
}

/// `freshet validate --scenes DIR` with a dam-break scene whose water is a polygon, or a level:
/// exit 2 naming the scene and what it needs (it panicked).
#[test]
fn validate_refuses_dam_breaks_of_another_shape() {
    let ritter = std::fs::read_to_string(common::scenes_dir().join("ritter.toml")).unwrap();
    let rect = ritter
        .lines()
        .find(|l| l.trim_start().starts_with("region") && l.contains("rect"))
        .expect("ritter.toml's reservoir is a rect")
        .to_string();
    for (what, replacement) in [
        (
            "a polygon",
            "region = { polygon = [[0.0, 0.0], [5.0, 0.0], [5.0, 0.1], [0.0, 0.1]] }".to_string(),
        ),
        ("a level", format!("{rect}\nlevel = 0.005")),
    ] {
        let dir = tempfile::tempdir().unwrap();
        for f in std::fs::read_dir(common::scenes_dir()).unwrap().flatten() {
            if f.path().is_file() {
                std::fs::copy(f.path(), dir.path().join(f.file_name())).unwrap();
            }
        }
        let mut text = ritter.replacen(&rect, &replacement, 1);
        if what == "a level" {
            // The level replaces the depth.
            text = text
                .lines()
                .filter(|l| !l.trim_start().starts_with("depth"))
                .collect::<Vec<_>>()
                .join("\n");
        }
        std::fs::write(dir.path().join("ritter.toml"), text).unwrap();
        let o = freshet_in(
            dir.path(),
            &[
                "validate",
                "--scenes",
                ".",
                "--out",
                "v",
                "--backend",
                "cpu",
            ],
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(
            err.contains("rectangular reservoir of uniform depth"),
            "{what}: {err}"
        );
        assert!(!err.contains("panicked"), "{what}: {err}");
        assert!(!dir.path().join("v").exists(), "{what}: wrote v/");
    }
}

/// A `.npz` DEM whose array has an empty, or a non-ASCII, dtype string: exit 2 naming the file
/// and the array (the reader sliced `descr[1..]` and panicked).
#[test]
fn npz_with_a_bad_dtype_is_bad_input() {
    for descr in ["", "ü", "<U4"] {
        let dir = tempfile::tempdir().unwrap();
        let body = [0u8; 64];
        let archive = common::npz(&[("elevation", common::npy(descr, "(2, 2)", &body))]);
        std::fs::write(dir.path().join("dem.npz"), archive).unwrap();
        std::fs::write(
            dir.path().join("s.toml"),
            "[terrain]\nkind = \"file\"\npath = \"dem.npz\"\n[particles]\nspacing = 1.0\n",
        )
        .unwrap();
        let o = freshet_in(dir.path(), &["check", "s.toml"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "descr '{descr}': {err}");
        assert!(
            err.contains("dem.npz") && err.contains("elevation"),
            "descr '{descr}': {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// Lengths read from a damaged checkpoint are checked before use: `--resume` on a run whose
/// checkpoint claims a header or a section of 2⁶⁴ − 1 bytes is refused (exit 2), never a
/// panic or an allocation of that size.
#[test]
fn resume_from_a_checkpoint_with_impossible_lengths_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let o = Command::new(bin())
        .args([
            "run",
            "--headless",
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
            "--until",
            "1",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run = only_run_dir(&out);
    let ckpt = freshet::run::checkpoint::list(&run).pop().unwrap();
    let good = std::fs::read(&ckpt).unwrap();
    // Mark the run resumable again, then damage its checkpoint two ways.
    let meta = std::fs::read_to_string(run.join("run.json"))
        .unwrap()
        .replace("\"finished\"", "\"stopped\"");
    std::fs::write(run.join("run.json"), meta).unwrap();
    let header_len = u64::from_le_bytes(good[8..16].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&good[16..16 + header_len]).unwrap();
    header["sections"][0][1] = serde_json::json!(u64::MAX);
    let header = serde_json::to_vec(&header).unwrap();
    let mut damaged_section = good[..8].to_vec();
    damaged_section.extend_from_slice(&(header.len() as u64).to_le_bytes());
    damaged_section.extend_from_slice(&header);
    damaged_section.extend_from_slice(&good[16 + header_len..]);
    let mut damaged_header = good.clone();
    damaged_header[8..16].copy_from_slice(&u64::MAX.to_le_bytes());
    for (what, bytes) in [
        ("header length", damaged_header),
        ("section length", damaged_section),
    ] {
        std::fs::write(&ckpt, &bytes).unwrap();
        let o = Command::new(bin())
            .args(["run", "--resume", run.to_str().unwrap(), "--headless"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains(ckpt.to_str().unwrap()), "{what}: {err}");
        assert!(!err.contains("panicked"), "{what}: {err}");
    }
    // A checkpoint that parses but whose max-depth raster does not fit the scene's grid: refused
    // before anything is touched, so the streams are not truncated, max_depth.asc is not
    // replaced, and run.json still says the run can be resumed.
    let mut header: serde_json::Value = serde_json::from_slice(&good[16..16 + header_len]).unwrap();
    let sections = header["sections"].as_array().unwrap().clone();
    let k = sections
        .iter()
        .position(|s| s[0] == "rasters")
        .expect("a rasters section");
    let offset: u64 = sections[..k].iter().map(|s| s[1].as_u64().unwrap()).sum();
    let len = sections[k][1].as_u64().unwrap();
    header["sections"][k][1] = serde_json::json!(8);
    let header = serde_json::to_vec(&header).unwrap();
    let body = &good[16 + header_len..];
    let mut short_raster = good[..8].to_vec();
    short_raster.extend_from_slice(&(header.len() as u64).to_le_bytes());
    short_raster.extend_from_slice(&header);
    short_raster.extend_from_slice(&body[..offset as usize + 8]);
    short_raster.extend_from_slice(&body[(offset + len) as usize..]);
    std::fs::write(&ckpt, &short_raster).unwrap();
    let before: Vec<Vec<u8>> = ["stats.jsonl", "max_depth.asc", "run.json"]
        .iter()
        .map(|f| std::fs::read(run.join(f)).unwrap())
        .collect();
    let o = Command::new(bin())
        .args(["run", "--resume", run.to_str().unwrap(), "--headless"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "short raster: {err}");
    assert!(err.contains("flood rasters"), "{err}");
    for (f, b) in ["stats.jsonl", "max_depth.asc", "run.json"]
        .iter()
        .zip(&before)
    {
        assert_eq!(&std::fs::read(run.join(f)).unwrap(), b, "{f} was changed");
    }
    // A checkpoint without the rasters' section (an older freshet's, or `output.rasters` off):
    // refused, not resumed with the maxima restarted over the rasters already written.
    let mut header: serde_json::Value = serde_json::from_slice(&good[16..16 + header_len]).unwrap();
    header["sections"].as_array_mut().unwrap().remove(k);
    let header = serde_json::to_vec(&header).unwrap();
    let mut no_rasters = good[..8].to_vec();
    no_rasters.extend_from_slice(&(header.len() as u64).to_le_bytes());
    no_rasters.extend_from_slice(&header);
    no_rasters.extend_from_slice(&body[..offset as usize]);
    no_rasters.extend_from_slice(&body[(offset + len) as usize..]);
    std::fs::write(&ckpt, &no_rasters).unwrap();
    let o = Command::new(bin())
        .args(["run", "--resume", run.to_str().unwrap(), "--headless"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "no rasters section: {err}");
    assert!(err.contains("no 'rasters' section"), "{err}");
    for (f, b) in ["stats.jsonl", "max_depth.asc", "run.json"]
        .iter()
        .zip(&before)
    {
        assert_eq!(&std::fs::read(run.join(f)).unwrap(), b, "{f} was changed");
    }
}

/// `depth.bin` with a size that overflows: refused, never a panic.
#[test]
fn a_depth_map_with_overflowing_dimensions_is_refused() {
    use freshet::run::mapfile::MapLayers;
    let mut b = b"FRDEPTH1".to_vec();
    b.extend_from_slice(&u32::MAX.to_le_bytes());
    b.extend_from_slice(&u32::MAX.to_le_bytes());
    b.extend_from_slice(&[0u8; 16]);
    assert!(MapLayers::from_bytes(&b).is_none());
    let mut b2 = b"FRDEPTH1".to_vec();
    b2.extend_from_slice(&(1u32 << 31).to_le_bytes());
    b2.extend_from_slice(&(1u32 << 31).to_le_bytes());
    b2.extend_from_slice(&[0u8; 16]);
    assert!(MapLayers::from_bytes(&b2).is_none());
}

/// A DEM header or a procedural terrain asking for 10¹² cells: refused with exit 2 before
/// anything is allocated (both aborted on a failed allocation before).
#[test]
fn oversized_terrains_are_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("big.asc"),
        "ncols 1000000\nnrows 1000000\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n",
    )
    .unwrap();
    let water =
        "[particles]\nspacing = 1.0\n[[water]]\nregion = { rect = [0, 0, 10, 10] }\ndepth = 1.0\n";
    for (name, terrain, expect) in [
        (
            "dem.toml",
            "[terrain]\nkind = \"file\"\npath = \"big.asc\"\n",
            "big.asc: header: a grid of 1000000 × 1000000 cells",
        ),
        (
            "flat.toml",
            "[terrain]\nkind = \"flat\"\nsize = [1e6, 1e6]\ncell = 0.001\n",
            "flat.toml:4:8: terrain.cell",
        ),
    ] {
        std::fs::write(dir.path().join(name), format!("{terrain}{water}")).unwrap();
        let o = freshet_in(dir.path(), &["check", name]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(expect), "{name}: {err}");
    }
}

/// `freshet run --headless | head -1`: a closed stdout stops the log, not the run, which
/// finishes with its files and exit 0 (it used to panic into "internal error: Broken pipe").
#[test]
fn a_closed_stdout_stops_the_log_not_the_run() {
    use std::io::{BufRead, BufReader};
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(bin())
        // 500 log lines of about 200 bytes: more than the pipe holds once it is closed.
        .args(["run", "--headless", "--backend", "cpu", "--until", "2"])
        .args(["--set", "time.output_every=0.004", "--out"])
        .arg(dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // The reader is dropped here: the pipe is closed.
    assert!(first.starts_with("freshet "), "{first}");
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = run_json(&only_run_dir(dir.path()));
    assert_eq!(run["status"], "finished");
    assert_eq!(run["last"]["t"], 2.0);
}
