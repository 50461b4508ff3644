//! Long runs over SSH: the dashboard under tmux (p, q), SIGKILL then `--resume` (bit-identical
//! on the CPU), and `watch` following a live headless run.

mod common;
use common::{only_run_dir, wait_for};
use freshet::run::checkpoint;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_freshet")
}

/// A scene long enough to interrupt: the default scene, run for a while, frames every 0.5 s.
const LONG: [&str; 6] = [
    "--set",
    "time.end=30",
    "--set",
    "time.output_every=0.5",
    "--set",
    "time.fields=[30.0]",
];

fn headless(out: &Path, extra: &[&str]) -> Child {
    headless_on("cpu", out, extra)
}

fn headless_on(backend: &str, out: &Path, extra: &[&str]) -> Child {
    let mut args = vec!["--backend", backend, "--out", out.to_str().unwrap()];
    args.extend(extra);
    spawn_run(&LONG, &args)
}

/// `freshet run --headless` with the scene arguments, then `extra`.
fn spawn_run(scene: &[&str], extra: &[&str]) -> Child {
    let mut args = vec!["run", "--headless"];
    args.extend(scene);
    args.extend(extra);
    Command::new(bin())
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Every file under its final name parses whole.
fn assert_no_partial_files(run: &Path) {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap())
            .expect("run.json whole");
    assert!(json["status"].is_string());
    let stats = std::fs::read_to_string(run.join("stats.jsonl")).unwrap();
    assert!(
        stats.is_empty() || stats.ends_with('\n'),
        "stats.jsonl ends in a whole line"
    );
    for l in stats.lines() {
        serde_json::from_str::<serde_json::Value>(l).expect("whole stats line");
    }
    if run.join("depth.bin").exists() {
        let b = std::fs::read(run.join("depth.bin")).unwrap();
        assert!(
            freshet::run::mapfile::MapLayers::from_bytes(&b).is_some(),
            "depth.bin whole"
        );
    }
    for c in checkpoint::list(run) {
        checkpoint::read(&c).expect("checkpoint whole");
    }
    if let Ok(text) = std::fs::read_to_string(run.join("gauges.csv")) {
        assert!(text.ends_with('\n'));
    }
}

fn final_state(run: &Path) -> Vec<u8> {
    let newest = checkpoint::list(run).pop().expect("final checkpoint");
    checkpoint::read(&newest).unwrap().state
}

#[test]
fn sigkill_then_resume_is_bit_identical() {
    sigkill_then_resume_on("cpu", &LONG, "fields/depth_30.asc");
}

/// The same on the GPU backend: cells ordered by particle id make its runs reproducible.
#[test]
fn sigkill_then_resume_is_bit_identical_on_the_gpu() {
    if !common::gpu_available() {
        return;
    }
    sigkill_then_resume_on("gpu", &LONG, "fields/depth_30.asc");
}

/// With inflows, on both backends: the Merewether flood's first 60 s (its inflow, open edges
/// and houses), killed and resumed. The emission state (pending volume, random stream, the
/// points a GPU drew ahead) is in the checkpoint, so the resumed run is bit-identical.
#[test]
fn sigkill_then_resume_with_inflows_is_bit_identical_on_both_backends() {
    let Some(_) = common::data_dir() else { return };
    let scene = common::scenes_dir().join("merewether.toml");
    let args = [
        scene.to_str().unwrap(),
        "--set",
        "time.end=60",
        "--set",
        "time.output_every=2",
        "--set",
        "time.fields=[60.0]",
    ];
    let mut backends = vec!["cpu"];
    if common::gpu_available() {
        backends.push("gpu");
    }
    for b in backends {
        sigkill_then_resume_on(b, &args, "fields/depth_60.asc");
    }
}

fn sigkill_then_resume_on(backend: &str, scene: &[&str], field: &str) {
    let headless = |out: &Path, extra: &[&str]| {
        let mut args = vec!["--backend", backend, "--out", out.to_str().unwrap()];
        args.extend(extra);
        spawn_run(scene, &args)
    };
    let dir = tempfile::tempdir().unwrap();
    // The uninterrupted run.
    let a = dir.path().join("a");
    let o = headless(&a, &[]).wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run_a = only_run_dir(&a);
    // The same run, killed with SIGKILL after a few checkpoints, then resumed.
    let b = dir.path().join("b");
    let mut child = headless(&b, &["--checkpoint-every", "3"]);
    wait_for("two checkpoints", Duration::from_secs(120), || {
        b.is_dir()
            && std::fs::read_dir(&b)
                .unwrap()
                .flatten()
                .any(|r| checkpoint::list(&r.path()).len() >= 2)
    });
    child.kill().unwrap();
    child.wait().unwrap();
    let run_b = only_run_dir(&b);
    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_b.join("run.json")).unwrap()).unwrap();
    assert_eq!(st["status"], "running", "killed mid-run");
    assert_no_partial_files(&run_b);
    let o = Command::new(bin())
        .args(["run", "--resume", run_b.to_str().unwrap(), "--headless"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("(resumed)"));
    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_b.join("run.json")).unwrap()).unwrap();
    assert_eq!(st["status"], "finished");
    assert_no_partial_files(&run_b);
    // Bit-identical: the whole final solver state, the final depth field, every frame's figures.
    assert!(
        final_state(&run_a) == final_state(&run_b),
        "final solver states differ"
    );
    for f in [
        field,
        "max_depth.asc",
        "max_speed.tif",
        "max_stage.tif",
        "arrival_time.asc",
    ] {
        assert_eq!(
            std::fs::read(run_a.join(f)).unwrap(),
            std::fs::read(run_b.join(f)).unwrap(),
            "{f} differs"
        );
    }
    let (sa, sb) = (
        common::stats_without_wall(&run_a),
        common::stats_without_wall(&run_b),
    );
    assert_eq!(sa.len(), sb.len(), "{backend}: frame counts");
    for (k, (x, y)) in sa.iter().zip(&sb).enumerate() {
        assert_eq!(x, y, "{backend}: frame {k} differs");
    }
    // A finished run cannot be resumed again.
    let o = Command::new(bin())
        .args(["run", "--resume", run_b.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn sigterm_stops_cleanly_with_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let child = headless(&out, &["--checkpoint-every", "0"]);
    wait_for("a few frames", Duration::from_secs(60), || {
        out.is_dir()
            && std::fs::read_dir(&out).unwrap().flatten().any(|r| {
                std::fs::read_to_string(r.path().join("stats.jsonl"))
                    .map(|s| s.lines().count() >= 3)
                    .unwrap_or(false)
            })
    });
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("resume with: freshet run --resume"));
    let run = only_run_dir(&out);
    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(st["status"], "stopped");
    assert_eq!(checkpoint::list(&run).len(), 1, "the stop's checkpoint");
    assert!(run.join("max_depth.asc").is_file());
    assert_no_partial_files(&run);
}

#[test]
fn watch_follows_a_live_headless_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let mut child = headless(&out, &[]);
    wait_for("the run directory", Duration::from_secs(60), || {
        out.is_dir()
            && std::fs::read_dir(&out)
                .unwrap()
                .flatten()
                .any(|r| r.path().join("run.json").is_file())
    });
    let run = only_run_dir(&out);
    let w = Command::new(bin())
        .args(["watch", run.to_str().unwrap()])
        .output()
        .unwrap();
    child.wait().unwrap();
    let text = String::from_utf8_lossy(&w.stdout);
    assert!(w.status.success(), "{}", String::from_utf8_lossy(&w.stderr));
    assert!(text.contains("watching 'default'"), "{text}");
    let frames = text.lines().filter(|l| l.starts_with("t=")).count();
    assert!(frames >= 50, "watch saw {frames} of the 61 frames:\n{text}");
    assert!(text.contains("t=  30.0000s"), "saw the last frame");
    assert!(text.trim_end().ends_with("run finished"), "{text}");
}

fn tmux_available() -> bool {
    let ok = Command::new("tmux")
        .arg("-V")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "tmux is needed for the dashboard test under CI"
        );
        eprintln!("skipping: tmux is not installed");
    }
    ok
}

fn capture(session: &str) -> String {
    let o = Command::new("tmux")
        .args(["capture-pane", "-p", "-t", session])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn dashboard_under_tmux_pauses_and_quits_cleanly() {
    if !tmux_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let session = format!("freshet-test-{}", std::process::id());
    let marker = dir.path().join("exit");
    let cmd = format!(
        "{} run --backend cpu --out {} --set time.end=600 --set time.fields=[] ; echo $? > {}",
        bin(),
        out.display(),
        marker.display()
    );
    let st = Command::new("tmux")
        .args([
            "new-session",
            "-d",
            "-s",
            &session,
            "-x",
            "120",
            "-y",
            "40",
            &cmd,
        ])
        .env("TERM", "xterm-256color")
        .status()
        .unwrap();
    assert!(st.success());
    let kill = || {
        let _ = Command::new("tmux")
            .args(["kill-session", "-t", &session])
            .status();
    };
    let result = std::panic::catch_unwind(|| {
        wait_for("the dashboard", Duration::from_secs(60), || {
            let s = capture(&session);
            s.contains("[RUNNING]") && s.contains("default") && s.contains("depth (m)")
        });
        let screen = capture(&session);
        for want in [
            "freshet",
            "default",
            "steps/s",
            "neighbours",
            "depth (m)",
            "q quit",
        ] {
            assert!(screen.contains(want), "dashboard lacks '{want}':\n{screen}");
        }
        Command::new("tmux")
            .args(["send-keys", "-t", &session, "p"])
            .status()
            .unwrap();
        wait_for("PAUSED", Duration::from_secs(10), || {
            capture(&session).contains("[PAUSED]")
        });
        // The step counter on screen; a dashboard that no longer shows one fails here, not
        // later as two equal `None`s.
        let step = |s: &str| -> u64 {
            s.lines()
                .find_map(|l| l.split("step ").nth(1))
                .and_then(|r| r.split_whitespace().next())
                .and_then(|n| n.trim_end_matches(',').parse().ok())
                .unwrap_or_else(|| panic!("no 'step N' on the dashboard:\n{s}"))
        };
        let before = step(&capture(&session));
        std::thread::sleep(Duration::from_millis(800));
        assert_eq!(
            before,
            step(&capture(&session)),
            "the solver waits while paused"
        );
        Command::new("tmux")
            .args(["send-keys", "-t", &session, "p"])
            .status()
            .unwrap();
        wait_for("RUNNING again", Duration::from_secs(10), || {
            capture(&session).contains("[RUNNING]")
        });
        Command::new("tmux")
            .args(["send-keys", "-t", &session, "q"])
            .status()
            .unwrap();
        wait_for("the process to exit", Duration::from_secs(60), || {
            marker.exists()
        });
        assert_eq!(std::fs::read_to_string(&marker).unwrap().trim(), "0");
    });
    kill();
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
    let run = only_run_dir(&out);
    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(st["status"], "stopped");
    for f in ["scene.toml", "stats.jsonl", "depth.bin", "max_depth.asc"] {
        assert!(run.join(f).is_file(), "{f}");
    }
    assert_eq!(checkpoint::list(&run).len(), 1);
    assert_no_partial_files(&run);
}
