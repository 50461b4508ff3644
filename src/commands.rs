//! One function per command.

use crate::backend::Backend;
use crate::cli::{BackendChoice, Cli, Command, RunArgs, SceneArgs};
use crate::cpu::CpuBackend;
use crate::error::{Error, Result};
use crate::model::plan::Plan;
use crate::run::{run, RunOptions};
use crate::scene::{Override, Scene};
use std::io::IsTerminal;
use std::path::Path;

pub fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        None => cmd_run(RunArgs {
            scene: None,
            scene_args: SceneArgs {
                set: vec![],
                seed: None,
            },
            backend: BackendChoice::Auto,
            out: "out".into(),
            until: None,
            headless: false,
        }),
        Some(Command::Run(a)) => cmd_run(a),
        Some(Command::Check { scene, scene_args }) => cmd_check(&scene, &scene_args),
        Some(Command::Validate {
            scenes,
            backend,
            out,
            json,
        }) => {
            make_backend_kind(backend)?;
            crate::validation::cmd_validate(&scenes, &out, json.as_deref())
        }
    }
}

pub fn load_scene(path: Option<&Path>, args: &SceneArgs) -> Result<Scene> {
    let mut overrides: Vec<Override> = args
        .set
        .iter()
        .map(|s| Override::parse(s))
        .collect::<Result<_>>()?;
    if let Some(seed) = args.seed {
        overrides.push(Override::parse(&format!("terrain.seed={seed}"))?);
    }
    match path {
        Some(p) => Scene::load(p, &overrides),
        None => Scene::builtin_default(&overrides),
    }
}

/// The backend a choice resolves to. The wgpu backend is not built yet, so `auto` means the CPU
/// and `gpu` is refused.
fn make_backend_kind(choice: BackendChoice) -> Result<()> {
    match choice {
        BackendChoice::Gpu => Err(Error::bad(
            "--backend gpu: this build has no GPU backend yet; use --backend cpu (or auto, which falls back to the CPU)",
        )),
        BackendChoice::Auto | BackendChoice::Cpu => Ok(()),
    }
}

pub fn make_backend(scene: &Scene, choice: BackendChoice) -> Result<Box<dyn Backend>> {
    make_backend_kind(choice)?;
    Ok(Box::new(CpuBackend::new(scene)))
}

fn cmd_run(a: RunArgs) -> Result<()> {
    let scene = load_scene(a.scene.as_deref(), &a.scene_args)?;
    if let Some(u) = a.until {
        if u.is_nan() || u <= 0.0 {
            return Err(Error::bad(format!(
                "--until {u}: must be a positive time in seconds"
            )));
        }
    }
    let mut backend = make_backend(&scene, a.backend)?;
    // The dashboard comes with the TUI work; until then a TTY gets the same log lines.
    let _tty = std::io::stdout().is_terminal() && !a.headless;
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    println!(
        "freshet {}: scene '{}', backend {}, {} particles, until t = {} s",
        env!("CARGO_PKG_VERSION"),
        scene.name,
        backend.name(),
        backend.stats().active + backend.stats().airborne,
        a.until
            .unwrap_or(scene.spec.time.end)
            .min(scene.spec.time.end)
    );
    let summary = run(
        &scene,
        backend.as_mut(),
        &RunOptions {
            out: a.out,
            until: a.until,
            log: true,
            command,
        },
    )?;
    println!(
        "finished: t = {} s, {} steps in {:.2} s wall; run directory {}",
        summary.last.t,
        summary.last.step,
        summary.wall_s,
        summary.dir.display()
    );
    Ok(())
}

fn cmd_check(path: &Path, args: &SceneArgs) -> Result<()> {
    let scene = load_scene(Some(path), args)?;
    let backend = CpuBackend::new(&scene);
    let plan = Plan::for_scene(&scene, backend.boundary_count());
    let st = backend.stats();
    let (dt, _) = backend.stable_dt();
    let t = &scene.terrain;
    let (zmin, zmax) = t.min_max();
    println!("scene '{}' is valid", scene.name);
    println!(
        "terrain: {} × {} cells of {} × {} m, heights {zmin:.3} … {zmax:.3} m, lower-left corner ({}, {}){}",
        t.nx,
        t.ny,
        t.dx,
        t.dy,
        t.origin.x,
        t.origin.y,
        if t.has_nodata() { format!(", {} NoData cells", t.nodata.iter().filter(|&&b| b).count()) } else { String::new() }
    );
    println!(
        "particles: {} initial ({} airborne), about {} over the run, {} boundary particles; spacing {} m, h0 {} m",
        st.active + st.airborne,
        st.airborne,
        plan.particles.max(st.active + st.airborne),
        plan.boundary_particles,
        scene.spacing,
        scene.params.h0
    );
    println!(
        "initial volume {:.6e} m³; neighbours min/mean/max {}/{:.1}/{}",
        st.volume, st.neighbours_min, st.neighbours_mean, st.neighbours_max
    );
    println!(
        "time: end {} s, output every {} s, {}; stable dt now {:.4e} s (C = {})",
        scene.spec.time.end,
        scene.spec.time.output_every,
        match scene.spec.time.dt {
            Some(d) => format!("fixed dt {d} s"),
            None => "adaptive dt".into(),
        },
        dt,
        scene.params.cfl
    );
    let n = plan.particles.max(st.active + st.airborne);
    println!(
        "memory: {} bytes per particle on the GPU layout → {:.1} MiB for {} particles",
        plan.bytes_per_particle,
        (plan.bytes_per_particle as u64 * n) as f64 / 1048576.0,
        n
    );
    print!("{plan}");
    Ok(())
}
