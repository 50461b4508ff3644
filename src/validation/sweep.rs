//! The resolution sweep of `freshet validate`: each case at several spacings, on each backend,
//! with freshet's defaults and with the paper's parameter set, each run sampled at the case's
//! looks and guarded against runs that have gone wrong.

use super::cases::Case;
use crate::backend::{Backend, FrameStats};
use crate::cpu::CpuBackend;
use crate::error::Result;
use crate::gpu::{GpuBackend, GpuContext};
use crate::scene::{Override, Scene};
use std::path::Path;
use std::time::Instant;

/// A backend the sweep runs on; the GPU one shares one device across its runs.
#[derive(Clone)]
pub enum Engine {
    Cpu,
    Gpu(Box<GpuContext>),
}

impl Engine {
    pub fn label(&self) -> &'static str {
        match self {
            Engine::Cpu => "cpu",
            Engine::Gpu(_) => "gpu",
        }
    }

    pub fn build(&self, scene: &Scene) -> Result<Box<dyn Backend>> {
        Ok(match self {
            Engine::Cpu => Box::new(CpuBackend::new(scene)?),
            Engine::Gpu(ctx) => Box::new(GpuBackend::with_context((**ctx).clone(), scene)?),
        })
    }
}

/// The parameter set a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// The shipped scene as it is: freshet's defaults (Wendland kernel, Newton smoothing, SWE
    /// pressure, artificial viscosity, adaptive CFL step).
    Freshet,
    /// The paper's Table 1: poly6/spiky kernels, eq 10 smoothing, gas law k = 10, Müller's
    /// μ = 0.1, the analytic bed term, fixed dt = 0.02 s.
    Paper,
}

impl Model {
    pub fn label(self) -> &'static str {
        match self {
            Model::Freshet => "freshet",
            Model::Paper => "paper",
        }
    }

    /// The overrides that turn a shipped scene into this model. The paper's ρ0 = m/r0² is the
    /// particles' density at rest (Table 1: 1000 kg/m² for its 1 m of water), so here it is
    /// ρw times the case's deepest initial water. Its dt = 0.02 s is far above the stable
    /// step at these scales (centimetres of water), so it is sub-stepped to the CFL bound
    /// where it breaks it instead of being refused.
    pub fn overrides(self, rho0: f64) -> Vec<String> {
        match self {
            Model::Freshet => vec![],
            Model::Paper => vec![
                "model.kernel=\"paper\"".into(),
                "model.smoothing=\"paper\"".into(),
                "model.pressure=\"gas\"".into(),
                "model.gas_k=10.0".into(),
                format!("model.gas_rho0={rho0}"),
                "model.viscosity=\"paper\"".into(),
                "model.mu=0.1".into(),
                "model.bed=\"analytic\"".into(),
                "time.dt=0.02".into(),
                "time.substep=true".into(),
                // The paper starts from the lattice masses: no mass balancing.
                "water.0.balance=false".into(),
            ],
        }
    }
}

/// Spacings relative to the scene's own, coarse to fine. freshet's defaults: the full sweep
/// doubles and halves it, the quick one (CI's few minutes) only doubles it. The paper's set
/// needs √k / √(g d) (up to 14) times freshet's steps at the same spacing, so its full sweep
/// goes coarser instead (four, two and one times), and the quick one runs the scene's own only.
pub fn spacing_factors(model: Model, quick: bool) -> &'static [f64] {
    match (model, quick) {
        (Model::Freshet, false) => &[2.0, 1.0, 0.5],
        (Model::Freshet, true) => &[2.0, 1.0],
        (Model::Paper, false) => &[4.0, 2.0, 1.0],
        (Model::Paper, true) => &[1.0],
    }
}

/// Every spacing factor either model runs, coarse to fine.
pub fn all_factors(models: &[Model], quick: bool) -> Vec<f64> {
    let mut f: Vec<f64> = models
        .iter()
        .flat_map(|&m| spacing_factors(m, quick).iter().copied())
        .collect();
    f.sort_by(|a, b| b.total_cmp(a));
    f.dedup();
    f
}

/// Loads a shipped scene with `sets` applied.
pub fn load(dir: &Path, file: &str, sets: &[String]) -> Result<Scene> {
    let o: Vec<Override> = sets
        .iter()
        .map(|s| Override::parse(s))
        .collect::<Result<_>>()?;
    Scene::load(&dir.join(file), &o)
}

/// When a run is given up as gone wrong.
#[derive(Debug, Clone, Copy)]
pub struct Guard {
    /// Largest plausible speed (m/s): [`Case::speed_bound`].
    pub speed_bound: f64,
    /// Most steps (the paper's runs: a few times what freshet's took).
    pub max_steps: Option<u64>,
}

/// The state of a run at one look.
#[derive(Debug, Clone)]
pub struct Sample {
    pub t: f64,
    /// Wall time of the stepping up to here (field sampling excluded).
    pub wall_s: f64,
    pub stats: FrameStats,
    pub field: Vec<f64>,
}

/// How a run ended.
#[derive(Debug, Clone)]
pub enum Ended {
    Completed,
    /// The solver's own health check stopped it (its message names step, particle, quantity).
    Unstable(String),
    /// Faster than the guard's bound: the run has blown up.
    Diverged {
        t: f64,
        step: u64,
        speed: f64,
        bound: f64,
    },
    /// More steps than the guard allows (dt has collapsed far below the stable step).
    StepCap {
        t: f64,
        steps: u64,
    },
    /// The mean step over a whole chunk fell a thousandfold below the largest one before, or
    /// time stopped advancing.
    Collapsed {
        t: f64,
        step: u64,
        dt: f64,
        first: f64,
    },
    /// The backend could not be built from the scene (e.g. mass balancing did not converge).
    NotBuilt(String),
}

impl Ended {
    pub fn describe(&self) -> String {
        match self {
            Ended::Completed => "ok".into(),
            Ended::Unstable(why) => format!("unstable: {why}"),
            Ended::Diverged {
                t,
                step,
                speed,
                bound,
            } => format!(
                "diverged: max speed {speed:.3} m/s > {bound:.3} m/s at t = {t:.4} s, step {step}"
            ),
            Ended::StepCap { t, steps } => {
                format!("abandoned: {steps} steps by t = {t:.4} s, over its step budget")
            }
            Ended::Collapsed { t, step, dt, first } => format!(
                "abandoned: mean dt collapsed to {dt:.2e} s from {first:.2e} s at t = {t:.4} s, step {step}"
            ),
            Ended::NotBuilt(why) => format!("not built: {why}"),
        }
    }
}

/// One run of the sweep.
pub struct Run {
    pub particles: u64,
    /// Steps taken when the run ended, and the wall time of the stepping to there.
    pub steps: u64,
    pub wall_s: f64,
    pub device: String,
    pub samples: Vec<Sample>,
    pub ended: Ended,
}

/// Steps taken between checks of the guard.
const CHUNK: u64 = 1000;

/// Runs `scene` on `engine`, sampling the depth field at each of `times` (increasing) and
/// checking the guard at every output frame and every [`CHUNK`] steps. A run that goes wrong
/// keeps the samples it reached.
pub fn run(engine: &Engine, scene: &Scene, times: &[f64], guard: Guard) -> Result<Run> {
    let mut b = match engine.build(scene) {
        Ok(b) => b,
        Err(e) => {
            return Ok(Run {
                particles: 0,
                steps: 0,
                wall_s: 0.0,
                device: engine.label().into(),
                samples: vec![],
                ended: Ended::NotBuilt(e.to_string()),
            })
        }
    };
    let particles = b.stats()?.active;
    let device = b.name();
    let every = scene.spec.time.output_every;
    let mut samples = Vec::new();
    let mut wall = 0.0;
    let out = |samples, ended, steps, wall_s| Run {
        particles,
        steps,
        wall_s,
        device: device.clone(),
        samples,
        ended,
    };
    // The largest mean step of a chunk so far: a run whose mean step over a whole chunk falls
    // a thousandfold below it has collapsed. (A chunk that lands on its target ends with a
    // shortened step, so only chunks that ran their CHUNK steps are judged.)
    let mut typical_dt: f64 = 0.0;
    for &t in times {
        while b.time() < t - 1e-12 {
            let frame = ((b.time() / every + 1e-9).floor() + 1.0) * every;
            let target = frame.min(t);
            let (before, steps_before, start) = (b.time(), b.steps(), Instant::now());
            let reached = match b.advance(target, CHUNK) {
                Ok(reached) => reached,
                Err(e) => {
                    let ended = Ended::Unstable(e.to_string());
                    return Ok(out(samples, ended, b.steps(), wall));
                }
            };
            let stats = b.stats()?;
            wall += start.elapsed().as_secs_f64();
            let mean_dt = (b.time() - before) / (b.steps() - steps_before).max(1) as f64;
            if reached {
                typical_dt = typical_dt.max(mean_dt);
            } else if mean_dt <= 1e-3 * typical_dt || b.time() <= before {
                let ended = Ended::Collapsed {
                    t: stats.t,
                    step: stats.step,
                    dt: mean_dt,
                    first: typical_dt,
                };
                return Ok(out(samples, ended, stats.step, wall));
            } else {
                typical_dt = typical_dt.max(mean_dt);
            }
            if stats.max_speed > guard.speed_bound || !stats.max_speed.is_finite() {
                let ended = Ended::Diverged {
                    t: stats.t,
                    step: stats.step,
                    speed: stats.max_speed,
                    bound: guard.speed_bound,
                };
                return Ok(out(samples, ended, stats.step, wall));
            }
            if guard.max_steps.is_some_and(|cap| stats.step > cap) {
                let ended = Ended::StepCap {
                    t: stats.t,
                    steps: stats.step,
                };
                return Ok(out(samples, ended, stats.step, wall));
            }
            if reached && target == t {
                break;
            }
        }
        let stats = b.stats()?;
        samples.push(Sample {
            t,
            wall_s: wall,
            field: b.depth_field(&scene.field_grid)?,
            stats,
        });
    }
    let steps = b.steps();
    Ok(out(samples, Ended::Completed, steps, wall))
}

/// The scene of `case` at `factor` times its own spacing under `model`, and the guard for it.
pub fn scene_for(dir: &Path, case: &Case, model: Model, factor: f64) -> Result<Scene> {
    let base = load(dir, case.file, &[])?;
    let rho0 = base.spec.model.water_density * case.reference_depth(&base)?;
    let mut sets = vec![format!("particles.spacing={}", base.spacing * factor)];
    sets.extend(model.overrides(rho0));
    load(dir, case.file, &sets)
}
