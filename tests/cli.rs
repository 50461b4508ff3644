//! The command line: bad input exits 2 with a message that says what and where, and leaves no
//! run directory; the default scene runs headless with no files; `check` prints the plan.

mod common;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn freshet(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_freshet"))
        .args(args)
        .current_dir(cwd)
        .env_remove("FRESHET_DATA")
        .output()
        .expect("run freshet")
}

const GOOD: &str = r#"[terrain]
kind = "flat"
size = [2.0, 1.0]
cell = 0.05
[particles]
spacing = 0.05
[time]
end = 0.5
output_every = 0.25
[[water]]
region = { rect = [0.0, 0.0, 1.0, 1.0] }
depth = 0.05
"#;

struct Case {
    name: &'static str,
    scene: String,
    extra: Vec<&'static str>,
    /// Fragments the error message must contain.
    expect: Vec<&'static str>,
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `freshet run` on a bad scene: exit code 2, the expected message, no run directory.
fn assert_refused(c: &Case) {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "bad.toml", &c.scene);
    write(dir.path(), "nodata.asc", "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\nNODATA_value -9999\n-9999 -9999 -9999\n-9999 -9999 -9999\n");
    write(
        dir.path(),
        "malformed.asc",
        "ncols 3\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n4 x5 6\n",
    );
    write(dir.path(), "hydro.csv", "t,Q\n0,1\n10,2\n5,3\n");
    write(dir.path(), "words.csv", "t,Q\nzero,one\n");
    write(dir.path(), "negative.csv", "t,Q\n0,1\n10,-2\n");
    write(dir.path(), "shape.csv", "x,y\na,b\n");
    write_fixture_dems(dir.path());
    let mut args = vec!["run", "bad.toml", "--headless", "--out", "out"];
    args.extend(&c.extra);
    let o = freshet(&args, dir.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}: exit {:?}, stderr: {err}",
        c.name,
        o.status.code()
    );
    for e in &c.expect {
        assert!(err.contains(e), "{}: message lacks '{e}':\n{err}", c.name);
    }
    let out = dir.path().join("out");
    let left: Vec<_> = std::fs::read_dir(&out)
        .map(|d| d.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    assert!(left.is_empty(), "{}: left {left:?} behind", c.name);
}

/// Broken DEMs of each format, beside the bad scene.
fn write_fixture_dems(dir: &Path) {
    let png = |color: png::ColorType, bytes_per: usize| {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, 4, 3);
            enc.set_color(color);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().unwrap();
            w.write_image_data(&vec![7u8; 4 * 3 * bytes_per]).unwrap();
        }
        out
    };
    std::fs::write(dir.join("grey.png"), png(png::ColorType::Grayscale, 1)).unwrap();
    std::fs::write(dir.join("rgb.png"), png(png::ColorType::Rgb, 3)).unwrap();
    std::fs::write(dir.join("cut.tif"), b"II*\x00\x08\x00\x00\x00\x0b\x00").unwrap();
    std::fs::write(dir.join("dem.xyz"), "1 2 3\n").unwrap();
    let one = 1.0f64.to_le_bytes();
    let npz = |arrays: &[(&str, &str, &[u8])]| {
        let files: Vec<(&str, Vec<u8>)> = arrays
            .iter()
            .map(|(name, shape, body)| (*name, common::npy("<f8", shape, body)))
            .collect();
        common::npz(&files)
    };
    std::fs::write(dir.join("noelev.npz"), npz(&[("dx", "()", &one)])).unwrap();
    let row: Vec<u8> = (0..4).flat_map(|v| (v as f64).to_le_bytes()).collect();
    std::fs::write(dir.join("flat.npz"), npz(&[("elevation", "(4,)", &row)])).unwrap();
    std::fs::write(
        dir.join("flatgrid.npz"),
        npz(&[("elevation", "(2, 2)", &row)]),
    )
    .unwrap();
}

fn case(name: &'static str, scene: String, expect: Vec<&'static str>) -> Case {
    Case {
        name,
        scene,
        extra: vec![],
        expect,
    }
}

/// Bad scenes and flags whose message must give the place: file:line:col, the file, the flag or
/// the key.
fn located_cases() -> Vec<Case> {
    vec![
        case("unknown key", GOOD.replace("spacing = 0.05", "spacing = 0.05\nspacin = 1"), vec!["bad.toml:7:1", "unknown field `spacin`"]),
        case("wrong type", GOOD.replace("depth = 0.05", "depth = \"deep\""), vec!["bad.toml:12:9", "expected"]),
        case("negative spacing", GOOD.replace("spacing = 0.05", "spacing = -0.05"), vec!["bad.toml:6:11", "particles.spacing", "-0.05"]),
        case("TOML syntax", GOOD.replace("[time]", "[time"), vec!["bad.toml:7:"]),
        case(
            "camera keyframes out of order",
            format!("{GOOD}[render]\nkeyframe = [{{ t = 0.4, eye = [0.0, -1.0, 1.0], target = [1.0, 0.5, 0.0] }}, {{ t = 0.2, eye = [2.0, -1.0, 1.0], target = [1.0, 0.5, 0.0] }}]\n"),
            vec!["bad.toml:14:", "render.keyframe", "0.2 is not after the keyframe before it"],
        ),
        case(
            "a camera path and an orbit",
            format!("{GOOD}[render]\norbit = 90.0\nkeyframe = [{{ t = 0.0, eye = [0.0, -1.0, 1.0], target = [1.0, 0.5, 0.0] }}]\n"),
            vec!["render.keyframe", "replaces render.eye, render.target and render.orbit"],
        ),
        case(
            "missing DEM",
            GOOD.replace("kind = \"flat\"\nsize = [2.0, 1.0]\ncell = 0.05", "kind = \"file\"\npath = \"nowhere.asc\""),
            vec!["bad.toml:3:8", "nowhere.asc", "does not exist"],
        ),
        case(
            "malformed DEM",
            GOOD.replace("kind = \"flat\"\nsize = [2.0, 1.0]\ncell = 0.05", "kind = \"file\"\npath = \"malformed.asc\""),
            vec!["malformed.asc:7", "cell 2 of row 2", "x5"],
        ),
        case(
            "all-NoData DEM",
            GOOD.replace("kind = \"flat\"\nsize = [2.0, 1.0]\ncell = 0.05", "kind = \"file\"\npath = \"nodata.asc\""),
            vec!["nodata.asc", "every one of its 3 × 2 cells is NoData"],
        ),
        case(
            "inflow outside the terrain",
            format!("{GOOD}[[inflow]]\nregion = {{ circle = [5.0, 0.5, 0.2] }}\ndischarge = 1.0\n"),
            vec!["bad.toml:14:", "inflow[0].region", "inside the terrain"],
        ),
        case("fixed dt above CFL", GOOD.replace("end = 0.5", "end = 0.5\ndt = 0.5"), vec!["bad.toml:9:6", "time.dt", "CFL bound"]),
        case(
            "too many particles",
            GOOD.replace("spacing = 0.05", "spacing = 0.05\nmax_particles = 100"),
            vec!["particles.spacing", "about 400 particles", "max_particles = 100", "would fit"],
        ),
        case("region with two shapes", GOOD.replace("rect = [0.0, 0.0, 1.0, 1.0]", "rect = [0.0, 0.0, 1.0, 1.0], circle = [0.5, 0.5, 0.1]"), vec!["bad.toml:11:", "exactly one of rect, circle"]),
        case("empty rect", GOOD.replace("rect = [0.0, 0.0, 1.0, 1.0]", "rect = [1.0, 0.0, 0.0, 1.0]"), vec!["water[0].region.rect", "is empty"]),
        case("field after the end", GOOD.replace("output_every = 0.25", "output_every = 0.25\nfields = [3.0]"), vec!["bad.toml:10:", "field time 3 s"]),
        case("gauge outside", format!("{GOOD}[[gauge]]\nname = \"g\"\nat = [9.0, 9.0]\n"), vec!["bad.toml:15:", "gauge 'g'", "outside the terrain"]),
        case(
            "hydrograph out of order",
            format!("{GOOD}[[inflow]]\nregion = {{ circle = [1.5, 0.5, 0.2] }}\nhydrograph = \"hydro.csv\"\n"),
            vec!["hydro.csv:4", "times must increase"],
        ),
        case("h_factor out of range", GOOD.replace("spacing = 0.05", "spacing = 0.05\nh_factor = 9"), vec!["bad.toml:7:12", "particles.h_factor"]),
        Case { name: "bad --set value", scene: GOOD.into(), extra: vec!["--set", "particles.spacing=\"x\""], expect: vec!["--set"] },
        Case { name: "--set on a non-table", scene: GOOD.into(), extra: vec!["--set", "time.end.x=1"], expect: vec!["--set time.end.x=1", "not inside a table"] },
        Case { name: "--set negative", scene: GOOD.into(), extra: vec!["--set", "water.0.depth=-1"], expect: vec!["--set water.0.depth=-1", "water[0].depth"] },
        Case { name: "--until negative", scene: GOOD.into(), extra: vec!["--until=-1"], expect: vec!["--until -1"] },
        Case { name: "data: without FRESHET_DATA", scene: GOOD.replace("kind = \"flat\"\nsize = [2.0, 1.0]\ncell = 0.05", "kind = \"file\"\npath = \"data:terrain/zh_dem_25.tif\""), extra: vec![], expect: vec!["bad.toml:3:8", "FRESHET_DATA"] },
    ]
}

#[test]
fn bad_inputs_are_refused_with_located_messages() {
    let cases = located_cases();
    // "Located": each case expects the place of the error: file:line:col, the file, the
    // flag, or the key.
    for c in &cases {
        assert!(
            c.expect.iter().any(|e| e.contains(".toml:")
                || e.contains(".asc")
                || e.contains(".csv")
                || e.starts_with("--")
                || (e.contains('.') && !e.contains(' '))),
            "{}: the expectation names no place",
            c.name
        );
    }
    for c in &cases {
        assert_refused(c);
    }
}

#[test]
fn a_missing_scene_file_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let o = freshet(&["run", "nope.toml", "--out", "out"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.toml: cannot read"));
    assert!(!dir.path().join("out").exists());
}

#[test]
fn truncated_and_foreign_geotiffs_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let tif = dir.path().join("dem.tif");
    // A TIFF without georeferencing, and the same file cut short.
    let mut bytes = Vec::new();
    {
        let mut enc = tiff::encoder::TiffEncoder::new(std::io::Cursor::new(&mut bytes)).unwrap();
        enc.write_image::<tiff::encoder::colortype::Gray16>(4, 3, &[1u16; 12])
            .unwrap();
    }
    std::fs::write(&tif, &bytes).unwrap();
    let scene = GOOD.replace(
        "kind = \"flat\"\nsize = [2.0, 1.0]\ncell = 0.05",
        "kind = \"file\"\npath = \"dem.tif\"",
    );
    write(dir.path(), "s.toml", &scene);
    let o = freshet(&["check", "s.toml"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("not a GeoTIFF"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::write(&tif, &bytes[..bytes.len() / 3]).unwrap();
    let o = freshet(&["check", "s.toml"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("dem.tif"));
    // The real DEM, truncated.
    if let Some(data) = common::data_dir() {
        let real = std::fs::read(data.join("terrain/zh_dem_25.tif")).unwrap();
        std::fs::write(&tif, &real[..real.len() / 2]).unwrap();
        let o = freshet(&["check", "s.toml"], dir.path());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("dem.tif") && err.contains("not a readable GeoTIFF"),
            "{err}"
        );
    }
}

#[test]
fn default_scene_runs_headless_without_files() {
    let dir = tempfile::tempdir().unwrap();
    let o = freshet(&[], dir.path());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.contains("scene 'default'") && out.contains("finished: t = 20 s"),
        "{out}"
    );
    let runs: Vec<PathBuf> = std::fs::read_dir(dir.path().join("out"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    assert_eq!(runs.len(), 1);
    let run = &runs[0];
    for f in [
        "scene.toml",
        "run.json",
        "stats.jsonl",
        "gauges.csv",
        "gauges_summary.csv",
        "gauges_stage.png",
        "report.md",
        "max_depth.asc",
        "max_depth.tif",
        "max_depth.png",
        "max_speed.tif",
        "max_stage.asc",
        "arrival_time.tif",
        "arrival_time.png",
        "fields/depth_20.asc",
    ] {
        assert!(run.join(f).is_file(), "missing {f}");
    }
    // No temporary files left behind.
    for e in walk(run) {
        assert!(
            !e.file_name().unwrap().to_string_lossy().contains(".tmp"),
            "{e:?}"
        );
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("run.json")).unwrap()).unwrap();
    assert_eq!(json["status"], "finished");
    let stats = std::fs::read_to_string(run.join("stats.jsonl")).unwrap();
    assert_eq!(
        stats.lines().count(),
        21,
        "one line per output frame, t = 0 … 20 s"
    );
    for l in stats.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        for k in [
            "t",
            "step",
            "dt",
            "steps_per_s",
            "active",
            "airborne",
            "emitted",
            "removed",
            "neighbours_min",
            "neighbours_mean",
            "neighbours_max",
            "density_spread",
            "restraint_mean",
            "restraint_max",
            "max_speed",
            "volume",
            "ledger_error",
            "energy",
            "nan_count",
        ] {
            assert!(!v[k].is_null(), "stats line lacks {k}: {l}");
        }
    }
    // The resolved scene reloads as it is.
    let again = freshet(
        &["check", run.join("scene.toml").to_str().unwrap()],
        dir.path(),
    );
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
}

fn walk(d: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(d).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            v.extend(walk(&p));
        } else {
            v.push(p);
        }
    }
    v
}

#[test]
fn ritter_run_writes_fields_in_scene_coordinates() {
    let dir = tempfile::tempdir().unwrap();
    let scene = common::scenes_dir().join("ritter.toml");
    let o = freshet(
        &[
            "run",
            scene.to_str().unwrap(),
            "--backend",
            "cpu",
            "--headless",
            "--out",
            "out",
            "--set",
            "particles.spacing=0.02",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run = std::fs::read_dir(dir.path().join("out"))
        .unwrap()
        .flatten()
        .next()
        .unwrap()
        .path();
    let asc = std::fs::read_to_string(run.join("fields/depth_6.asc")).unwrap();
    assert!(
        asc.contains("xllcorner    0\n")
            && asc.contains("ncols        1000\n")
            && asc.contains("nrows        8\n"),
        "{}",
        &asc[..200]
    );
    let scene_toml = std::fs::read_to_string(run.join("scene.toml")).unwrap();
    assert!(
        scene_toml.contains("spacing = 0.02"),
        "overrides are recorded in the resolved scene"
    );
}

#[test]
fn check_prints_the_plan() {
    let dir = tempfile::tempdir().unwrap();
    let scene = common::scenes_dir().join("obstacles.toml");
    let o = freshet(&["check", scene.to_str().unwrap()], dir.path());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    for want in [
        "scene 'obstacles' is valid",
        "boundary particles",
        "passes (per step, in order)",
        "removal",
        "forces",
        "bytes per particle",
        "stable dt",
    ] {
        assert!(out.contains(want), "check output lacks '{want}':\n{out}");
    }
    assert!(!dir.path().join("out").exists(), "check writes nothing");
}

#[test]
fn gpu_backend_runs_or_says_there_is_no_adapter() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.toml"), GOOD).unwrap();
    let o = freshet(
        &[
            "run",
            "s.toml",
            "--backend",
            "gpu",
            "--headless",
            "--out",
            "out",
            "--until",
            "0.2",
        ],
        dir.path(),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    let have_adapter = freshet::gpu::GpuContext::new().unwrap().is_some();
    if have_adapter {
        assert_eq!(o.status.code(), Some(0), "{err}");
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(out.contains("backend gpu ("), "{out}");
    } else {
        assert!(std::env::var_os("CI").is_none(), "CI needs an adapter");
        assert_eq!(o.status.code(), Some(2));
        assert!(err.contains("no GPU adapter"), "{err}");
    }
}

/// Without a Vulkan driver the only adapter may be OpenGL's (16 storage buffers per stage; every
/// pipeline binds at most 8): `auto` and `--backend gpu` run the solver on it, and it agrees with
/// the CPU backend. Without any adapter, `auto` runs on the CPU and `--backend gpu` says there is
/// none. Under CI the GL adapter must be there (the workflow installs Mesa's EGL).
#[test]
fn without_vulkan_the_gl_adapter_runs_the_solver() {
    let dir = tempfile::tempdir().unwrap();
    let no_vulkan = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_freshet"))
            .args(args)
            .current_dir(dir.path())
            .env("VK_ICD_FILENAMES", "/nonexistent")
            .env_remove("WGPU_BACKEND")
            .output()
            .unwrap()
    };
    let listed = String::from_utf8_lossy(&no_vulkan(&["adapters"]).stdout).to_string();
    let gl = listed.contains("Gl");
    eprintln!("adapters without Vulkan:\n{listed}");
    if std::env::var_os("CI").is_some() {
        assert!(
            gl,
            "CI needs Mesa's GL adapter (libegl1, libgl1-mesa-dri): {listed}"
        );
    }
    assert!(!listed.contains("cannot run"), "{listed}");
    let run = |backend: &str, out: &str| {
        let o = no_vulkan(&[
            "run",
            "--headless",
            "--until",
            "1",
            "--backend",
            backend,
            "--out",
            out,
        ]);
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).to_string(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let (code, out, err) = run("auto", "auto");
    assert_eq!(code, Some(0), "{err}");
    let (gcode, gout, gerr) = run("gpu", "gpu");
    if !gl {
        assert!(out.contains("backend cpu"), "auto runs on the CPU: {out}");
        assert_eq!(gcode, Some(2), "{gerr}");
        assert!(gerr.contains("no GPU adapter"), "{gerr}");
        return;
    }
    assert!(
        out.contains("backend gpu (") && out.contains("Gl"),
        "auto runs on GL: {out}"
    );
    assert_eq!(gcode, Some(0), "{gerr}");
    assert!(gout.contains("Gl"), "{gout}");
    // The GL run agrees with the CPU reference (f32 against f64, 1 s of the default scene).
    let (ccode, _, cerr) = run("cpu", "cpu");
    assert_eq!(ccode, Some(0), "{cerr}");
    let last = |sub: &str| -> serde_json::Value {
        let d = std::fs::read_dir(dir.path().join(sub))
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path();
        let text = std::fs::read_to_string(d.join("stats.jsonl")).unwrap();
        serde_json::from_str(text.lines().last().unwrap()).unwrap()
    };
    let (g, c) = (last("gpu"), last("cpu"));
    for key in ["max_speed", "density_spread", "energy", "volume"] {
        let (a, b) = (g[key].as_f64().unwrap(), c[key].as_f64().unwrap());
        assert!(
            (a - b).abs() <= 1e-3 * b.abs().max(1e-9),
            "{key}: GL {a} against CPU {b}"
        );
    }
    assert_eq!(g["active"], c["active"]);
}

/// More malformed inputs, one of each kind a user can hand over: scene keys out of range,
/// missing or contradictory keys, DEMs of all four formats, hydrograph and polygon CSVs, and
/// `--set`. Each exits 2, names the place, and leaves nothing behind.
#[test]
fn malformed_inputs_of_every_kind_are_refused() {
    let terrain = |t: &str| {
        GOOD.replace(
            "kind = \"flat\"\nsize = [2.0, 1.0]\ncell = 0.05",
            &format!("kind = \"file\"\npath = \"{t}\""),
        )
    };
    let with = |from: &str, to: &str| GOOD.replace(from, to);
    let add = |extra: &str| format!("{GOOD}{extra}");
    let cases = vec![
        case("h_min zero", with("spacing = 0.05", "spacing = 0.05\nh_min = 0.0"), vec!["bad.toml:", "particles.h_min"]),
        case("h_max too large", with("spacing = 0.05", "spacing = 0.05\nh_max = 20.0"), vec!["bad.toml:", "particles.h_max"]),
        case("cfl above 1", with("end = 0.5", "end = 0.5\ncfl = 2.0"), vec!["bad.toml:", "time.cfl"]),
        case("output_every zero", with("output_every = 0.25", "output_every = 0.0"), vec!["bad.toml:", "time.output_every"]),
        case("end negative", with("end = 0.5", "end = -1.0"), vec!["bad.toml:", "time.end"]),
        case("gravity zero", add("[model]\ngravity = 0.0\n"), vec!["bad.toml:", "model.gravity"]),
        case("water density negative", add("[model]\nwater_density = -1.0\n"), vec!["bad.toml:", "model.water_density"]),
        case("viscosity negative", add("[model]\nalpha = -0.5\n"), vec!["bad.toml:", "model.alpha"]),
        case("rest time negative", add("[model]\nrest_time = -1.0\n"), vec!["bad.toml:", "model.rest_time"]),
        case("unknown kernel", add("[model]\nkernel = \"gauss\"\n"), vec!["bad.toml:", "kernel"]),
        case("manning negative", add("[friction]\nmanning = -0.01\n"), vec!["bad.toml:", "friction.manning"]),
        case("wet depth zero", add("[output]\nwet_depth = 0.0\n"), vec!["bad.toml:", "output.wet_depth"]),
        case("field cell zero", add("[output]\nfield_cell = 0.0\n"), vec!["bad.toml:", "output.field_cell"]),
        case("depth and level", with("depth = 0.05", "depth = 0.05\nlevel = 0.1"), vec!["bad.toml:", "water[0]", "exactly one of depth and level"]),
        case("neither depth nor level", with("depth = 0.05", ""), vec!["bad.toml:", "water[0]", "exactly one of depth and level"]),
        case("depth negative", with("depth = 0.05", "depth = -0.05"), vec!["bad.toml:", "water[0].depth"]),
        case("drop height negative", with("depth = 0.05", "depth = 0.05\ndrop_height = -1.0"), vec!["bad.toml:", "water[0].drop_height"]),
        case("water outside the terrain", with("rect = [0.0, 0.0, 1.0, 1.0]", "rect = [5.0, 5.0, 6.0, 6.0]"), vec!["bad.toml:", "water[0].region", "outside the terrain"]),
        case("polygon of two vertices", with("rect = [0.0, 0.0, 1.0, 1.0]", "polygon = [[0.0, 0.0], [1.0, 1.0]]"), vec!["bad.toml:", "water[0].region.polygon", "at least 3"]),
        case("circle radius zero", with("rect = [0.0, 0.0, 1.0, 1.0]", "circle = [0.5, 0.5, 0.0]"), vec!["bad.toml:", "water[0].region.circle"]),
        case("region with no shape", with("region = { rect = [0.0, 0.0, 1.0, 1.0] }", "region = { }"), vec!["bad.toml:", "exactly one of rect, circle"]),
        case("no water at all", GOOD.split("[[water]]").next().unwrap().to_string(), vec!["bad.toml:", "no water"]),
        case("unknown terrain kind", with("kind = \"flat\"", "kind = \"hills\""), vec!["bad.toml:", "kind"]),
        case("slope without slope", with("kind = \"flat\"", "kind = \"slope\""), vec!["bad.toml:", "terrain.slope"]),
        case("bowl without depth", with("kind = \"flat\"", "kind = \"bowl\"\nbowl_radius = 1.0"), vec!["bad.toml:", "terrain.bowl_depth"]),
        case("noise without amplitude", with("kind = \"flat\"", "kind = \"noise\"\nfeature = 1.0"), vec!["bad.toml:", "terrain.amplitude"]),
        case("terrain size negative", with("size = [2.0, 1.0]", "size = [-2.0, 1.0]"), vec!["bad.toml:", "terrain.size"]),
        case("bump radius zero", with("cell = 0.05", "cell = 0.05\nbumps = [{ center = [1.0, 0.5], radius = 0.0, height = 0.1 }]"), vec!["bad.toml:", "bumps[0].radius"]),
        case("file terrain without path", with("kind = \"flat\"\nsize = [2.0, 1.0]\ncell = 0.05", "kind = \"file\""), vec!["bad.toml:", "terrain.path"]),
        case("inflow without discharge", add("[[inflow]]\nregion = { circle = [1.5, 0.5, 0.2] }\n"), vec!["bad.toml:", "inflow[0]", "exactly one of discharge and hydrograph"]),
        case("inflow discharge negative", add("[[inflow]]\nregion = { circle = [1.5, 0.5, 0.2] }\ndischarge = -1.0\n"), vec!["bad.toml:", "inflow[0].discharge"]),
        case("inflow emit depth zero", add("[[inflow]]\nregion = { circle = [1.5, 0.5, 0.2] }\ndischarge = 1.0\nemit_depth = 0.0\n"), vec!["bad.toml:", "inflow[0].emit_depth"]),
        case("hydrograph file missing", add("[[inflow]]\nregion = { circle = [1.5, 0.5, 0.2] }\nhydrograph = \"nowhere.csv\"\n"), vec!["nowhere.csv"]),
        case("hydrograph not numbers", add("[[inflow]]\nregion = { circle = [1.5, 0.5, 0.2] }\nhydrograph = \"words.csv\"\n"), vec!["words.csv:2"]),
        case("hydrograph negative discharge", add("[[inflow]]\nregion = { circle = [1.5, 0.5, 0.2] }\nhydrograph = \"negative.csv\"\n"), vec!["negative.csv:3"]),
        case("cylinder without radius", add("[[obstacle]]\nkind = \"cylinder\"\ncenter = [1.5, 0.5]\n"), vec!["bad.toml:", "obstacle[0]", "radius"]),
        case("box without rect", add("[[obstacle]]\nkind = \"box\"\n"), vec!["bad.toml:", "obstacle[0]", "rect"]),
        case("polygon obstacle without vertices", add("[[obstacle]]\nkind = \"polygon\"\n"), vec!["bad.toml:", "obstacle[0]", "vertices"]),
        case("polygon files matching nothing", add("[[obstacle]]\nkind = \"polygon\"\nfiles = \"houses/*.csv\"\n"), vec!["bad.toml:", "obstacle[0].files", "no file matches"]),
        case("polygon CSV not numbers", add("[[obstacle]]\nkind = \"polygon\"\nfiles = \"shape.csv\"\n"), vec!["shape.csv:2"]),
        case("friction zone negative", add("[friction]\nzone = [{ region = { rect = [0.0, 0.0, 1.0, 1.0] }, manning = -1.0 }]\n"), vec!["bad.toml:", "friction.zone[0].manning"]),
        case("PNG without height_scale", terrain("grey.png"), vec!["grey.png", "height_scale"]),
        case("PNG in colour", terrain("rgb.png").replace("path = \"rgb.png\"", "path = \"rgb.png\"\nheight_scale = 0.1\ncell = 1.0"), vec!["rgb.png", "greyscale"]),
        case("truncated GeoTIFF", terrain("cut.tif"), vec!["cut.tif"]),
        case("npz without elevation", terrain("noelev.npz"), vec!["noelev.npz", "no elevation array", "the archive holds 'dx'"]),
        case("npz array named but absent", terrain("noelev.npz").replace("path = \"noelev.npz\"", "path = \"noelev.npz\"\narray = \"heights\""), vec!["noelev.npz", "no array 'heights'", "'dx'"]),
        case("npz elevation without geometry", terrain("flatgrid.npz"), vec!["flatgrid.npz", "no grid geometry", "lon/lat"]),
        case("npz elevation not 2-D", terrain("flat.npz"), vec!["flat.npz", "2-D"]),
        case("DEM of unknown format", terrain("dem.xyz"), vec!["dem.xyz"]),
        Case { name: "--set unknown key", scene: GOOD.into(), extra: vec!["--set", "particles.spacingg=0.1"], expect: vec!["spacingg"] },
        Case { name: "--set without =", scene: GOOD.into(), extra: vec!["--set", "particles.spacing"], expect: vec!["--set 'particles.spacing'", "key.path=value"] },
        Case { name: "--set index out of range", scene: GOOD.into(), extra: vec!["--set", "water.7.depth=0.1"], expect: vec!["--set water.7.depth=0.1"] },
        Case { name: "--checkpoint-minutes negative", scene: GOOD.into(), extra: vec!["--checkpoint-minutes=-1"], expect: vec!["--checkpoint-minutes"] },
    ];
    eprintln!(
        "{} malformed inputs here, {} in bad_inputs_are_refused_with_located_messages",
        cases.len(),
        located_cases().len()
    );
    for c in &cases {
        assert_refused(c);
    }
}

/// Leaving naga's runtime checks out on Vulkan (`FRESHET_SHADER_CHECKS`, `gpu::resident`)
/// changes the speed, not the results: the same GPU run (obstacles, so boundary particles and
/// the guard; closed edges, so mirror images) writes the same statistics and depth fields.
#[test]
fn shader_runtime_checks_do_not_change_a_gpu_run() {
    if !common::gpu_available() {
        return;
    }
    let scene = common::scenes_dir().join("obstacles.toml");
    let dir = tempfile::tempdir().unwrap();
    let run = |checks: &str| {
        let out = dir.path().join(format!("checks{checks}"));
        let o = Command::new(env!("CARGO_BIN_EXE_freshet"))
            .args([
                "run",
                scene.to_str().unwrap(),
                "--backend",
                "gpu",
                "--headless",
            ])
            .args(["--until", "2", "--out", out.to_str().unwrap()])
            .env("FRESHET_SHADER_CHECKS", checks)
            .output()
            .expect("run freshet");
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let run_dir = common::only_run_dir(&out);
        (
            common::stats_without_wall(&run_dir),
            std::fs::read(run_dir.join("depth.bin")).unwrap(),
        )
    };
    let (checked, unchecked) = (run("1"), run("0"));
    assert!(checked.0.len() > 2, "frames were written");
    assert_eq!(checked.0, unchecked.0, "stats.jsonl differs");
    assert!(checked.1 == unchecked.1, "depth.bin differs");
}

/// `check --rest-mode` says whether the water as placed stays at rest: the house pocket (the
/// smallest lake known to leave rest with the pairwise surface gradient) has a growing static
/// mode beside a house, with the balanced gradient none that matters, without houses none, and
/// a dam break is not a state at rest at all.
#[test]
fn check_rest_mode_says_whether_a_lake_stays_at_rest() {
    let dir = tempfile::tempdir().unwrap();
    let check_with = |scene: &Path, set: &[&str]| {
        let mut args = vec!["check", scene.to_str().unwrap(), "--rest-mode"];
        args.extend(set);
        let o = freshet(&args, dir.path());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let check = |scene: &Path| check_with(scene, &[]);
    let pocket = common::scenes_dir().join("lakes/house_pocket.toml");
    let out = check(&pocket);
    assert!(
        out.contains("the lake leaves rest from round-off") && out.contains("m from a wall"),
        "{out}"
    );
    // The balanced gradient's wall term: no mode that leaves rest within the run.
    let out = check_with(&pocket, &["--set", "model.bed=balanced"]);
    assert!(
        out.contains("no static mode found") || out.contains("round-off stays below 1e-3 m/s"),
        "{out}"
    );
    let text = std::fs::read_to_string(&pocket).unwrap();
    let open = dir.path().join("open.toml");
    std::fs::write(&open, &text[..text.find("[[obstacle]]").unwrap()]).unwrap();
    let out = check(&open);
    assert!(out.contains("no static mode found"), "{out}");
    let dam = dir.path().join("dam.toml");
    let dam_text = text[..text.find("[[water]]").unwrap()].to_string()
        + "[[water]]\nregion = { rect = [0.0, 0.0, 20.0, 60.0] }\ndepth = 1.0\n";
    std::fs::write(&dam, dam_text).unwrap();
    let out = check(&dam);
    assert!(out.contains("does not start at rest"), "{out}");
}

/// A session without XDG_RUNTIME_DIR (fresh SSH, container, cron) gets a private one, so Mesa
/// does not print "XDG_RUNTIME_DIR is invalid or not set" on each adapter it opens (lavapipe and
/// llvmpipe both do), and the directory is gone when the command ends.
#[test]
fn without_xdg_runtime_dir_mesa_stays_quiet() {
    let dir = tempfile::tempdir().unwrap();
    let tmp = dir.path().join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_freshet"))
        .arg("adapters")
        .current_dir(dir.path())
        .env_remove("XDG_RUNTIME_DIR")
        .env("TMPDIR", &tmp)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
    let left: Vec<_> = std::fs::read_dir(&tmp).unwrap().collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// The real-scene bench explains its GPU step at the end time as the standard bench does (its
/// pass groups, the neighbour census, the bandwidth bound) and gives both backends' throughput;
/// the CPU row has no passes.
#[test]
fn the_scene_bench_explains_its_gpu_step() {
    if !common::gpu_available() {
        return;
    }
    let scene = common::scenes_dir().join("obstacles.toml");
    let dir = tempfile::tempdir().unwrap();
    let o = freshet(
        &[
            "bench",
            "--scene",
            scene.to_str().unwrap(),
            "--until",
            "1",
            "--backend",
            "gpu,cpu",
            "--json",
        ],
        dir.path(),
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON report");
    let rows = report["rows"].as_array().unwrap();
    let row = |b: &str| rows.iter().find(|r| r["backend"] == b).expect(b);
    let gpu = row("gpu");
    let passes = gpu["passes"].as_array().unwrap();
    let names: Vec<&str> = passes.iter().map(|p| p["pass"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "kick + drift",
            "sort + reorder",
            "density",
            "forces",
            "forces: cell reach",
            "forces: views",
            "forces: pair loop",
            "forces: walls and bed",
            "kick"
        ]
    );
    // The forces' stages are timed alone as well, and say whose they are.
    let stages: Vec<&serde_json::Value> =
        passes.iter().filter(|p| !p["stage_of"].is_null()).collect();
    assert_eq!(stages.len(), 4);
    assert!(stages.iter().all(|p| p["stage_of"] == "forces"));
    assert!(passes.iter().all(|p| p["wall_ms"].as_f64().unwrap() > 0.0));
    let census = &gpu["census"];
    let (visited, accepted) = (
        census["forces_visited"].as_f64().unwrap(),
        census["forces_accepted"].as_f64().unwrap(),
    );
    assert!(accepted > 5.0 && visited >= accepted, "{census}");
    assert!(census["density_evaluations"].as_f64().unwrap() >= 1.0);
    // Every accepted neighbour was read from the view by some search.
    assert!(
        census["density_read"].as_f64().unwrap() >= census["density_accepted"].as_f64().unwrap(),
        "{census}"
    );
    let reach = census["grid_reach"].as_i64().unwrap();
    assert!((2..=4).contains(&reach), "{census}");
    for part in ["density", "walls"] {
        let (v, a) = (
            census[format!("{part}_boundary_visited")].as_f64().unwrap(),
            census[format!("{part}_boundary_accepted")]
                .as_f64()
                .unwrap(),
        );
        assert!(v >= a && a >= 0.0, "{census}");
    }
    assert!(gpu["reference_bound"][0].as_f64().unwrap() > 0.0);
    assert_eq!(gpu["particles_end"], 2400);
    let cpu = row("cpu");
    assert!(cpu["passes"].as_array().unwrap().is_empty());
    assert!(cpu["census"].is_null());
    assert!(report["gpu_over_cpu"].as_f64().unwrap() > 0.0);
}
