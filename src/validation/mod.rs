//! Analytic validation (DESIGN §8): `freshet validate` runs the shipped SWASHES scenes over a
//! resolution sweep, on each backend, with freshet's defaults and with the paper's parameters,
//! and reports the error against the exact solutions against the run time.
//!
//! - [`cases`]: which scenes, when to look, the exact depth and the limits;
//! - [`sweep`]: the runs (models, spacings, the guard against runs gone wrong);
//! - [`results`]: rows, profiles and convergence orders from the runs;
//! - [`report`] and [`plots`]: `report.md`, `results.csv`, `validate.json`, the figures;
//! - [`measure`]: the measuring helpers the tests use too.

pub mod cases;
pub mod measure;
pub mod plots;
pub mod report;
pub mod results;
pub mod sweep;

pub use measure::*;

use crate::backend::BackendChoice;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use cases::{Case, CASES};
use indicatif::{ProgressBar, ProgressStyle};
use results::{Row, Trace, Yardstick};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;
use sweep::{Engine, Guard, Model};

/// What `freshet validate` was asked for.
#[derive(Debug, Clone)]
pub struct Request {
    pub scenes: PathBuf,
    pub out: PathBuf,
    pub json: Option<PathBuf>,
    pub quick: bool,
    pub backends: Vec<BackendChoice>,
    pub models: Vec<Model>,
    pub cases: Vec<String>,
}

/// The paper's runs are given up after this many times the steps they should need: freshet's
/// steps scaled by the ratio of the gas law's sound speed √k to √(g d) (at least 1000).
const PAPER_STEP_FACTOR: f64 = 3.0;

/// Whether `model` runs at `factor` times a scene's spacing ([`sweep::spacing_factors`]).
fn runs_model(quick: bool, model: Model, factor: f64) -> bool {
    sweep::spacing_factors(model, quick).contains(&factor)
}

/// The engines `choices` name: `auto` is the CPU and, where an adapter can run the solver,
/// the GPU; `gpu` without one is bad input (under CI too: the adapter must be there).
fn engines(choices: &[BackendChoice], notes: &mut Vec<String>) -> Result<Vec<Engine>> {
    let mut out = Vec::new();
    let gpu = |required: bool, out: &mut Vec<Engine>, notes: &mut Vec<String>| -> Result<()> {
        if out.iter().any(|e| matches!(e, Engine::Gpu(_))) {
            return Ok(());
        }
        match GpuContext::new() {
            Ok(Some(ctx)) => out.push(Engine::Gpu(Box::new(ctx))),
            Ok(None) if required || std::env::var_os("CI").is_some() => {
                return Err(Error::bad(
                    "--backend gpu: no GPU adapter found (install a Vulkan driver, e.g. mesa-vulkan-drivers for lavapipe, or use --backend cpu)",
                ))
            }
            Ok(None) => notes.push("gpu: not run, no GPU adapter found".into()),
            Err(e) if required => return Err(e),
            Err(e) => notes.push(format!("gpu: not run: {e}")),
        }
        Ok(())
    };
    for c in choices {
        match c {
            BackendChoice::Cpu => {
                if !out.iter().any(|e| matches!(e, Engine::Cpu)) {
                    out.push(Engine::Cpu)
                }
            }
            BackendChoice::Gpu => gpu(true, &mut out, notes)?,
            BackendChoice::Auto => {
                if !out.iter().any(|e| matches!(e, Engine::Cpu)) {
                    out.push(Engine::Cpu)
                }
                gpu(false, &mut out, notes)?;
            }
        }
    }
    Ok(out)
}

fn select_cases(names: &[String]) -> Result<Vec<Case>> {
    if names.is_empty() {
        return Ok(CASES.to_vec());
    }
    let mut unique: Vec<&String> = Vec::new();
    for n in names {
        if !unique.contains(&n) {
            unique.push(n);
        }
    }
    unique
        .into_iter()
        .map(|n| {
            Case::by_name(n).ok_or_else(|| {
                let known: Vec<&str> = CASES.iter().map(|c| c.name).collect();
                Error::bad(format!(
                    "--case {n}: no such validation case (known: {})",
                    known.join(", ")
                ))
            })
        })
        .collect()
}

/// Progress on a terminal (a bar with each finished run printed above it), log lines otherwise.
struct Progress {
    bar: Option<ProgressBar>,
}

impl Progress {
    fn new(total: u64) -> Progress {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{bar:30} {pos}/{len} runs, {elapsed_precise} (eta {eta}) {msg}",
                )
                .expect("a valid template"),
            );
            b
        });
        Progress { bar }
    }

    fn start(&self, what: &str) {
        if let Some(b) = &self.bar {
            b.set_message(what.to_string());
        }
    }

    fn done(&self, line: &str) {
        match &self.bar {
            Some(b) => {
                b.println(line);
                b.inc(1);
            }
            None => println!("{line}"),
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

fn describe(r: &Row) -> String {
    let front = r.front_error_m.map_or("—".into(), |e| format!("{e:.2e} m"));
    format!(
        "{:<15} {:>4} {} {:<7} Δx {:<6} {:>6} particles {:>7} steps {:>8.2} s  L1 {:.3e}  L∞ {:.3e}  front {front}  {}{}",
        r.case,
        r.at,
        r.backend,
        r.model.label(),
        r.spacing,
        r.particles,
        r.steps,
        r.wall_s,
        r.l1,
        r.linf,
        r.status,
        match r.pass {
            Some(true) => "  pass",
            Some(false) => "  FAIL",
            None => "",
        }
    )
}

/// `freshet validate`: the sweep, then `report.md`, `results.csv`, `validate.json` and the plots
/// in `out`. Every scene is loaded before anything runs or is written, so bad input leaves
/// nothing behind. Exits with an error when a row held to a limit fails (convergence orders
/// are reported, not held).
pub fn cmd_validate(req: &Request, command: String) -> Result<()> {
    let cases = select_cases(&req.cases)?;
    let mut models = req.models.clone();
    models.sort_by_key(|m| *m as u8);
    models.dedup();
    let factors = sweep::all_factors(&models, req.quick);
    for case in &cases {
        for &model in &models {
            for &factor in sweep::spacing_factors(model, req.quick) {
                // Everything a case reads from its scene, so bad input stops the sweep here.
                let scene = sweep::scene_for(&req.scenes, case, model, factor)?;
                let _exact = case.exact(&scene)?;
                case.front(&scene)?;
                case.speed_bound(&scene)?;
            }
        }
    }
    if let Some(j) = &req.json {
        let parent = j.parent().filter(|p| !p.as_os_str().is_empty());
        if parent.is_some_and(|p| !p.is_dir()) {
            return Err(Error::bad(format!(
                "--json {}: its directory does not exist",
                j.display()
            )));
        }
    }
    let mut notes = Vec::new();
    let engines = engines(&req.backends, &mut notes)?;
    // The output directory before hours of runs, not after.
    std::fs::create_dir_all(&req.out).map_err(|e| Error::output_io(&req.out, e))?;
    let per_engine: usize = models
        .iter()
        .map(|&m| sweep::spacing_factors(m, req.quick).len())
        .sum();
    let total = cases.len() * engines.len() * per_engine;
    let progress = Progress::new(total as u64);
    let started = Instant::now();
    let mut rows: Vec<Row> = Vec::new();
    let mut traces: Vec<Trace> = Vec::new();
    for case in &cases {
        for &factor in &factors {
            for engine in &engines {
                let mut freshet_steps: Option<u64> = None;
                for &model in models.iter().filter(|&&m| runs_model(req.quick, m, factor)) {
                    let scene = sweep::scene_for(&req.scenes, case, model, factor)?;
                    progress.start(&format!(
                        "{} {} {} Δx {}",
                        case.name,
                        engine.label(),
                        model.label(),
                        scene.spacing
                    ));
                    let looks = case.looks(&scene);
                    let times: Vec<f64> = looks.iter().map(|l| l.t).collect();
                    let guard = Guard {
                        speed_bound: case.speed_bound(&scene)?,
                        max_steps: match model {
                            Model::Paper => freshet_steps.map(|s| {
                                let g = scene.params.gravity as f64;
                                let c = (g * case.reference_depth(&scene).unwrap_or(1.0)).sqrt();
                                let ratio = (scene.spec.model.gas_k.sqrt() / c).max(1.0);
                                (PAPER_STEP_FACTOR * ratio * s as f64).max(1000.0) as u64
                            }),
                            Model::Freshet => None,
                        },
                    };
                    let run = sweep::run(engine, &scene, &times, guard)
                        .map_err(|e| e.with_context(&format!("(validation case {})", case.name)))?;
                    if model == Model::Freshet {
                        // Only a finished run says how many steps a case needs.
                        freshet_steps =
                            matches!(run.ended, sweep::Ended::Completed).then_some(run.steps);
                    }
                    let exact = case.exact(&scene)?;
                    let yardstick = Yardstick {
                        case,
                        scene: &scene,
                        exact: &exact,
                        engine,
                        model,
                        factor,
                    };
                    for (row, trace) in yardstick.rows(&looks, &run)? {
                        progress.done(&describe(&row));
                        rows.push(row);
                        traces.extend(trace);
                    }
                }
            }
        }
    }
    progress.finish();
    let conv = results::convergence(&rows);
    write_outputs(
        req, command, &engines, notes, started, &rows, &traces, &conv,
    )?;
    let failed = rows.iter().filter(|r| r.pass == Some(false)).count();
    println!("report: {}", req.out.join("report.md").display());
    if failed > 0 {
        return Err(Error::run(format!(
            "{failed} validation checks failed their limits (see {})",
            req.out.join("report.md").display()
        )));
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn write_outputs(
    req: &Request,
    command: String,
    engines: &[Engine],
    notes: Vec<String>,
    started: Instant,
    rows: &[Row],
    traces: &[Trace],
    conv: &[results::Convergence],
) -> Result<()> {
    let out = &req.out;
    std::fs::create_dir_all(out).map_err(|e| Error::output_io(out, e))?;
    let plots = plots::write(out, rows, traces)?;
    let devices = engines
        .iter()
        .map(|e| {
            let name = rows
                .iter()
                .find(|r| r.backend == e.label())
                .map_or("", |r| r.device.as_str());
            format!("{}: {name}", e.label())
        })
        .collect();
    let header = report::Header {
        command,
        quick: req.quick,
        devices,
        notes,
        wall_s: started.elapsed().as_secs_f64(),
        plots,
    };
    report::write_csv(&out.join("results.csv"), rows)?;
    report::write_json(&out.join("validate.json"), rows, conv)?;
    if let Some(j) = &req.json {
        report::write_json(j, rows, conv)?;
    }
    report::write_markdown(&out.join("report.md"), &header, rows, conv)
}
