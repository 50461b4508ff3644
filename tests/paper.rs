//! `freshet paper`: the paper's Fig. 8 (restraint on/off), Fig. 9 (obstacles) and Table 3
//! (steps/s with and without rendering), on the CPU and (with an adapter) the GPU backend,
//! through the same code that writes the tables.

mod common;
use common::{backends, scenes_dir};
use freshet::backend::BackendChoice;
use freshet::paper::{fig8, fig9, table3, Experiment, Request};
use std::path::Path;
use std::process::Command;

fn request(experiments: &[Experiment], backends: Vec<BackendChoice>, out: &Path) -> Request {
    Request {
        experiments: experiments.to_vec(),
        backends,
        scenes: scenes_dir(),
        out: out.to_path_buf(),
        table3: table3::Options {
            particles: vec![12_000],
            steps: 3,
            size: (320, 180),
            render: true,
        },
    }
}

/// The paper's Fig. 8 claims, as freshet reads them: with the restraint the density and the
/// pressure are more even, the fast tail (splashing) is slower and the water in the pit lies
/// flatter; the ledger holds either way.
#[test]
fn fig8_restraint_evens_density_and_pressure_and_calms_the_pit() {
    let dir = tempfile::tempdir().unwrap();
    let r = fig8::run(&request(&[Experiment::Fig8], backends(), dir.path())).unwrap();
    assert_eq!(r.rows.len(), 2 * backends().len());
    for on in r.rows.iter().filter(|r| r.restraint) {
        let off = r
            .rows
            .iter()
            .find(|x| !x.restraint && x.backend == on.backend)
            .unwrap();
        eprintln!("{on:?}\n{off:?}");
        let b = &on.backend;
        assert!(
            on.density_spread < off.density_spread,
            "{b}: density spread"
        );
        assert!(
            on.pressure_spread < off.pressure_spread,
            "{b}: pressure spread"
        );
        assert!(on.p99_speed < off.p99_speed, "{b}: p99 speed");
        assert!(on.pit_level_std < off.pit_level_std, "{b}: the pit's level");
        assert!(on.restraint_mean > 0.0 && off.restraint_mean == 0.0);
        assert!(on.pit_particles > 0, "{b}: the water reaches the pit");
        assert!(on.ledger_max <= 1e-6 && off.ledger_max <= 1e-6);
    }
    let w = r.written().unwrap();
    assert!(w.claims.iter().filter(|c| c.guarantee).all(|c| c.holds));
    assert_eq!(w.csv.lines().count(), 1 + r.rows.len());
}

/// The paper's Fig. 9: the dam break reaches the cylinder and the box, flows around both flanks
/// and on downstream, and with freshet's guard no particle is ever inside either (checked every
/// 0.05 s). Without the guard the same table measures the boundary particles alone.
#[test]
fn fig9_no_particle_inside_obstacles_and_the_flow_goes_around() {
    let dir = tempfile::tempdir().unwrap();
    let r = fig9::run(&request(&[Experiment::Fig9], backends(), dir.path())).unwrap();
    let s = common::scene("obstacles.toml", &[]);
    assert_eq!(r.rows.len(), 2 * s.obstacles.len() * backends().len());
    for row in &r.rows {
        eprintln!("{row:?}");
        assert!(row.upstream_peak > 0.05, "{row:?}: the water reaches it");
        assert!(
            row.north_peak > 0.01 && row.south_peak > 0.01,
            "{row:?}: flanks"
        );
        assert!(row.downstream_end > 100, "{row:?}: and goes on");
        if row.guard {
            assert_eq!(row.inside, 0, "{row:?}: inside an obstacle");
            assert!(row.closest_m >= 0.0);
        }
    }
    for run in &r.runs {
        assert_eq!(run.nan, 0);
        assert!(run.ledger_max <= 1e-6, "{run:?}");
        assert!(
            run.outflow_share > 0.05,
            "{run:?}: water leaves by the open east edge"
        );
    }
}

/// Table 3's rows: each scene, backend and rendering timed; a GPU backend's rendered frames are
/// drawn from its own buffers (only the calibrating warm-up frame comes through the host).
#[test]
fn table3_times_each_scene_backend_and_rendering() {
    if common::data_dir().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let on = backends();
    let gpu = on.contains(&BackendChoice::Gpu);
    let mut req = request(&[Experiment::Table3], on.clone(), dir.path());
    req.table3.render = gpu;
    let r = table3::run(&req).unwrap();
    let per_backend = if gpu { 2 } else { 1 };
    assert_eq!(r.rows.len(), table3::SCENES.len() * on.len() * per_backend);
    for row in &r.rows {
        eprintln!("{row:?}");
        assert_eq!(row.steps, 3, "{row:?}");
        assert!(row.steps_per_s > 0.0 && row.sim_time > 0.0);
        assert!(
            (11_000..13_000).contains(&row.particles),
            "{row:?}: about 12k"
        );
        let expect = if row.rendered && row.backend == "gpu" {
            3
        } else {
            0
        };
        assert_eq!(row.device_frames, expect, "{row:?}");
    }
    assert!(r.written().unwrap().claims.iter().all(|c| c.holds));
}

/// The command: files written for what ran, exit 0; scenes missing: exit 2, nothing written.
#[test]
fn paper_command_writes_its_tables_and_refuses_a_missing_scene_dir() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_freshet"))
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .env("XDG_RUNTIME_DIR", dir.path())
            .output()
            .unwrap()
    };
    let missing = dir.path().join("no-scenes");
    let o = run(&[
        "paper",
        "fig9",
        "--scenes",
        missing.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("obstacles.toml"));
    assert!(!out.exists(), "nothing written for bad input");
    let o = run(&[
        "paper",
        "fig9",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{o:?}");
    for f in ["fig9.md", "fig9.csv", "fig9.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let md = std::fs::read_to_string(out.join("fig9.md")).unwrap();
    assert!(md.contains("| cpu | on | cylinder") && md.contains("| cpu | off | box"));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("fig9.json")).unwrap()).unwrap();
    assert_eq!(json["experiment"], "fig9");
    assert!(!out.join("fig8.md").exists(), "only what was asked for");
}
