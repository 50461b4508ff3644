//! `freshet render` from the command line: frames, render.json and a video that ffprobe reads;
//! `--at` for a still; bad sizes and a missing adapter refused (exit 2) before anything is
//! written; the GL adapter renders too.

mod common;
use std::path::Path;
use std::process::{Command, Output};

const SCENE: &str = r#"[terrain]
kind = "slope"
size = [4.0, 2.0]
cell = 0.05
slope = [-0.05, 0.0]
[particles]
spacing = 0.05
[time]
end = 0.5
output_every = 0.25
[[water]]
region = { rect = [0.0, 0.0, 1.5, 2.0] }
depth = 0.1
[[obstacle]]
kind = "cylinder"
center = [2.5, 1.0]
radius = 0.2
"#;

fn freshet(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_freshet"));
    c.args(args).current_dir(dir);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run freshet")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// False (skip) outside CI when this machine has no adapter to render on.
fn can_render(o: &Output) -> bool {
    if o.status.code() == Some(2) && text(o).contains("rendering needs a GPU adapter") {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI has no adapter: {}",
            text(o)
        );
        eprintln!("skipping: no GPU adapter");
        return false;
    }
    true
}

fn pngs(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().to_string())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn render_writes_every_frame_render_json_and_a_video_that_ffprobe_reads() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), SCENE).unwrap();
    let o = freshet(
        dir.path(),
        &[
            "render",
            "s.toml",
            "--width",
            "160",
            "--height",
            "90",
            "--out",
            "out",
            "--video",
            "clip.mp4",
            "--backend",
            "cpu",
        ],
        &[],
    );
    if !can_render(&o) {
        return;
    }
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let run = common::only_run_dir(&dir.path().join("out"));
    let frames = pngs(&run.join("frames"));
    assert_eq!(
        frames,
        ["frame_000000.png", "frame_000001.png", "frame_000002.png"]
    );
    let (w, h, px) =
        freshet::render::frames::decode_png(&run.join("frames/frame_000002.png")).unwrap();
    assert_eq!((w, h, px.len()), (160, 90, 160 * 90 * 4));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("render.json")).unwrap()).unwrap();
    assert_eq!(report["frames"], 3, "{report}");
    assert_eq!(report["settings"]["width"], 160);
    assert_eq!(report["particles_from"], "host", "{report}");
    // On the GPU backend the frames are drawn from the solver's own buffers: only the first
    // (which fixes the colour range and the attenuation) comes through the host.
    let o = freshet(
        dir.path(),
        &[
            "render",
            "s.toml",
            "--width",
            "160",
            "--height",
            "90",
            "--out",
            "gpu",
            "--backend",
            "gpu",
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let gpu_run = common::only_run_dir(&dir.path().join("gpu"));
    let g: serde_json::Value =
        serde_json::from_slice(&std::fs::read(gpu_run.join("render.json")).unwrap()).unwrap();
    assert_eq!(
        (g["frames"].as_u64(), g["host_frames"].as_u64()),
        (Some(3), Some(1)),
        "{g}"
    );
    assert_eq!(g["particles_from"], "device", "{g}");
    let have_ffmpeg = Command::new("ffprobe").arg("-version").output().is_ok();
    if !have_ffmpeg {
        assert!(std::env::var_os("CI").is_none(), "CI installs ffmpeg");
        assert!(text(&o).contains("ffmpeg is not installed"), "{}", text(&o));
        return;
    }
    let probe = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=width,height,pix_fmt,nb_read_frames",
            "-of",
            "csv=p=0",
        ])
        .arg(dir.path().join("clip.mp4"))
        .output()
        .unwrap();
    let line = String::from_utf8_lossy(&probe.stdout).trim().to_string();
    assert_eq!(
        line,
        "160,90,yuv420p,3",
        "ffprobe: {line} {}",
        String::from_utf8_lossy(&probe.stderr)
    );
}

#[test]
fn render_at_a_time_writes_one_still() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), SCENE).unwrap();
    let o = freshet(
        dir.path(),
        &[
            "render",
            "s.toml",
            "--width",
            "64",
            "--height",
            "48",
            "--at",
            "0.25",
            "--out",
            "out",
            "--colour-by",
            "depth",
        ],
        &[],
    );
    if !can_render(&o) {
        return;
    }
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let run = common::only_run_dir(&dir.path().join("out"));
    assert_eq!(pngs(&run.join("frames")), ["frame_000000.png"]);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("render.json")).unwrap()).unwrap();
    // The colour map's range came from the frame: 0 to its deepest particle.
    let hi = report["colour_range"][1].as_f64().unwrap();
    assert!(hi > 0.05 && hi < 1.0, "{report}");
}

#[test]
fn bad_sizes_and_a_missing_adapter_are_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), SCENE).unwrap();
    /// Extra flags, environment, and what the message must say.
    type Case<'a> = (&'a [&'a str], &'a [(&'a str, &'a str)], &'a str);
    let cases: [Case; 5] = [
        (&["--width", "161"], &[], "must be even"),
        (
            &["--width", "70000", "--height", "2"],
            &[],
            "largest texture",
        ),
        (&["--at", "9"], &[], "after the scene's end"),
        (&["--filter-iterations", "51"], &[], "at most 50"),
        (
            &[],
            &[
                ("VK_ICD_FILENAMES", "/nonexistent"),
                ("WGPU_BACKEND", "vulkan"),
            ],
            "rendering needs a GPU adapter",
        ),
    ];
    for (extra, env, want) in cases {
        let mut args = vec!["render", "s.toml", "--out", "out"];
        args.extend_from_slice(extra);
        let o = freshet(dir.path(), &args, env);
        if want != "rendering needs a GPU adapter" && !can_render(&o) {
            continue;
        }
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(text(&o).contains(want), "{args:?}: {}", text(&o));
        assert!(
            !dir.path().join("out").exists(),
            "{args:?} wrote a run directory"
        );
    }
    // `run --frames` is held to the same: no adapter, exit 2, nothing written.
    let no_adapter = [
        ("VK_ICD_FILENAMES", "/nonexistent"),
        ("WGPU_BACKEND", "vulkan"),
    ];
    let o = freshet(
        dir.path(),
        &["run", "s.toml", "--frames", "--headless", "--out", "out"],
        &no_adapter,
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("rendering needs a GPU adapter"),
        "{}",
        text(&o)
    );
    assert!(
        !dir.path().join("out").exists(),
        "run --frames wrote a run directory"
    );
}

#[test]
fn the_gl_adapter_renders_too() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), SCENE).unwrap();
    let o = freshet(
        dir.path(),
        &[
            "render", "s.toml", "--width", "64", "--height", "48", "--until", "0.25", "--out",
            "out",
        ],
        &[("WGPU_BACKEND", "gl")],
    );
    if o.status.code() == Some(2) && std::env::var_os("CI").is_none() {
        eprintln!("skipping: no GL adapter ({})", text(&o));
        return;
    }
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let run = common::only_run_dir(&dir.path().join("out"));
    assert_eq!(pngs(&run.join("frames")).len(), 2);
    let report = std::fs::read_to_string(run.join("render.json")).unwrap();
    assert!(report.contains("Gl"), "{report}");
}
