//! `freshet bench --scene FILE --until T`: the backends on a real scene, in one run, from its
//! start to simulated time T (inflows, obstacles and all). Throughput is Σ (live particles ×
//! steps) over the run, taken per output interval, over the wall time of the stepping. The GPU
//! row then explains the step at T as the standard bench does (passes, census, bound).

use super::{explain, print_explained, PassRow, Subject};
use crate::backend::{make_backend, BackendChoice};
use crate::error::{Error, Result};
use crate::gpu::GpuBackend;
use crate::scene::Scene;
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

#[derive(Debug, Serialize)]
pub struct SceneRow {
    pub backend: String,
    pub adapter: String,
    pub sim_time: f64,
    pub steps: u64,
    pub particles_start: u64,
    pub particles_end: u64,
    pub wall_s: f64,
    pub particle_steps_per_s: f64,
    /// Steps per second of the stepping (the paper's Table 3 figure).
    pub steps_per_s: f64,
    pub build_s: f64,
    /// GPU: the pass groups of a step at `sim_time` (each repeated alone), its neighbour census
    /// and the whole step's bound at the reference bandwidth, as in the standard bench.
    pub passes: Vec<PassRow>,
    pub census: Option<crate::gpu::Census>,
    pub reference_bound: Option<(f64, f64)>,
}

#[derive(Debug, Serialize)]
pub struct SceneReport {
    pub scene: String,
    pub rows: Vec<SceneRow>,
    /// Throughput of the GPU backend over the CPU backend's, where both ran.
    pub gpu_over_cpu: Option<f64>,
}

fn run_one(scene: &Scene, choice: BackendChoice, until: f64) -> Result<SceneRow> {
    let t0 = Instant::now();
    let mut subject = match choice {
        BackendChoice::Gpu => Subject::Gpu(Box::new(GpuBackend::new(scene)?)),
        other => Subject::Other(make_backend(scene, other)?),
    };
    let build_s = t0.elapsed().as_secs_f64();
    let fail = |e: crate::backend::Instability| Error::run(format!("bench: {e}"));
    let b = subject.backend();
    let start = b.stats()?.active;
    let chunk = scene.spec.time.output_every.min(until).max(1e-9);
    let (mut work, mut wall, mut t) = (0.0, 0.0, 0.0);
    while t < until {
        t = (t + chunk).min(until);
        let s0 = b.steps();
        let t1 = Instant::now();
        b.advance_to(t).map_err(fail)?;
        wall += t1.elapsed().as_secs_f64();
        // Live particles at the interval's end (the stats readback is outside the clock).
        work += b.stats()?.active as f64 * (b.steps() - s0) as f64;
    }
    let name = b.name();
    let (steps, end) = (b.steps(), b.stats()?.active);
    let mut row = SceneRow {
        backend: crate::backend::short_name(&name).to_string(),
        adapter: name,
        sim_time: until,
        steps,
        particles_start: start,
        particles_end: end,
        wall_s: wall,
        particle_steps_per_s: work / wall.max(1e-12),
        steps_per_s: steps as f64 / wall.max(1e-12),
        build_s,
        passes: vec![],
        census: None,
        reference_bound: None,
    };
    if let Subject::Gpu(g) = &mut subject {
        let explained = explain(g, end)?;
        row.passes = explained.passes;
        row.census = Some(explained.census);
        row.reference_bound = Some(explained.reference_bound);
    }
    Ok(row)
}

pub fn cmd_scene_bench(
    backends: &[BackendChoice],
    scene: &Scene,
    label: &str,
    until: f64,
    json: bool,
    out: Option<&Path>,
) -> Result<()> {
    if !(until > 0.0 && until.is_finite()) {
        return Err(Error::bad(format!(
            "--until {until}: must be a positive time"
        )));
    }
    let mut rows = Vec::new();
    for &choice in backends {
        let r = run_one(scene, choice, until)?;
        if !json {
            println!(
                "{:<5} {} to t = {} s: {} steps, {} → {} particles, {:.3} s stepping, {:.2} steps/s, {:.4e} particle-steps/s  {}",
                r.backend,
                label,
                r.sim_time,
                r.steps,
                r.particles_start,
                r.particles_end,
                r.wall_s,
                r.steps_per_s,
                r.particle_steps_per_s,
                r.adapter
            );
            print_explained(
                &r.passes,
                r.census.as_ref(),
                r.reference_bound,
                r.particle_steps_per_s,
            );
        }
        rows.push(r);
    }
    let rate = |b: &str| {
        rows.iter()
            .find(|r| r.backend == b)
            .map(|r| r.particle_steps_per_s)
    };
    let gpu_over_cpu = rate("gpu").zip(rate("cpu")).map(|(g, c)| g / c);
    if let (Some(x), false) = (gpu_over_cpu, json) {
        println!("gpu / cpu throughput on {label}: {x:.2}");
    }
    let report = SceneReport {
        scene: label.to_string(),
        rows,
        gpu_over_cpu,
    };
    super::emit_report(&report, json, out)
}
