//! `freshet bench`: throughput of the solver backends on one standard scene (docs/architecture.md §8:
//! particle-steps/s = particles × steps / wall seconds of stepping).
//!
//! The standard scene is a dam break in a closed flat basin: a square water block of N
//! particles at spacing 0.5 m and depth 1 m fills the left half of a 2L × L basin
//! (L = 0.5 m · √N), with the default model (Wendland C2, Newton smoothing, SWE pressure,
//! artificial viscosity, adaptive dt). Every particle is wet and moving from the first step, so
//! the neighbour loops do their full work. Stepping starts after two warm-up steps; the clock
//! stops after the last batch has completed on the device.

pub mod render_bench;
pub mod scene_bench;
pub mod traffic;

use crate::backend::make_backend;
use crate::backend::Backend;
use crate::backend::BackendChoice;
use crate::error::{Error, Result};
use crate::gpu::GpuBackend;
use crate::scene::Scene;
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// The standard bench scene with about `n` particles.
pub fn scene(n: u64) -> Result<Scene> {
    let dx = 0.5;
    let side = (n as f64).sqrt().round().max(2.0);
    let l = side * dx;
    let text = format!(
        r#"name = "bench"
description = "freshet bench: dam break in a closed flat basin"
[terrain]
kind = "flat"
size = [{w}, {l}]
cell = {cell}
[particles]
spacing = {dx}
[model]
kernel = "wendland"
smoothing = "newton"
pressure = "swe"
bed = "analytic"
viscosity = "artificial"
alpha = 0.3
[time]
end = 1.0e6
output_every = 1.0e6
fields = []
[[water]]
region = {{ rect = [0.0, 0.0, {l}, {l}] }}
depth = 1.0
"#,
        w = 2.0 * l,
        cell = (l / 256.0).max(dx),
    );
    Scene::from_text(&text, "<bench scene>", "bench", Path::new("."), &[])
}

#[derive(Debug, Serialize)]
pub struct BenchRow {
    pub backend: String,
    pub adapter: String,
    pub particles: u64,
    pub steps: u64,
    pub wall_s: f64,
    pub particle_steps_per_s: f64,
    /// Per pass group (GPU): time per step, and the traffic model's bytes and reference time.
    pub passes: Vec<PassRow>,
    /// Neighbour candidates per particle (GPU: a counting density and forces pass).
    pub census: Option<crate::gpu::Census>,
    /// The whole step's traffic at the reference GPU's bandwidth: particle-steps/s bounds,
    /// streamed bytes only and with every gather from memory.
    pub reference_bound: Option<(f64, f64)>,
    /// GPU memory of the resident buffers per particle slot (0 for the CPU).
    pub gpu_bytes_per_particle: f64,
    pub gpu_bytes: u64,
    /// Blocking device readbacks per step while stepping.
    pub readbacks_per_step: f64,
    pub build_s: f64,
}

/// One pass group of a GPU row.
#[derive(Debug, Serialize)]
pub struct PassRow {
    pub pass: String,
    /// The pass group this row is a stage of (its time is part of that group's).
    pub stage_of: Option<String>,
    /// Wall clock of the group repeated alone, device sync included.
    pub wall_ms: f64,
    /// The device's timestamps around it, where the adapter has them.
    pub device_ms: Option<f64>,
    /// The traffic model's bytes per particle (None for a stage of a pass, which the model
    /// counts with its pass).
    pub streamed_bytes_per_particle: Option<f64>,
    pub gathered_bytes_per_particle: Option<f64>,
    /// Time per step at the reference bandwidth: streamed only, and with every gather.
    pub reference_ms: Option<(f64, f64)>,
}

#[derive(Debug, Serialize)]
pub struct BenchReport {
    pub scene: &'static str,
    /// The GPU whose bandwidth the reference figures assume.
    pub reference_gpu: &'static str,
    pub rows: Vec<BenchRow>,
    /// t(largest N) / t(N/10) per backend, where both were run (linear scaling gives 10).
    pub cost_ratios: Vec<(String, u64, u64, f64)>,
}

/// A backend under test; the GPU one is kept concrete for its counters and profile.
enum Subject {
    Gpu(Box<GpuBackend>),
    Other(Box<dyn Backend>),
}

impl Subject {
    fn backend(&mut self) -> &mut dyn Backend {
        match self {
            Subject::Gpu(g) => g.as_mut(),
            Subject::Other(b) => b.as_mut(),
        }
    }
}

pub fn run_one(choice: BackendChoice, n: u64, steps: u64) -> Result<BenchRow> {
    let s = scene(n)?;
    let t0 = Instant::now();
    let mut subject = match choice {
        BackendChoice::Gpu => Subject::Gpu(Box::new(GpuBackend::new(&s)?)),
        other => Subject::Other(make_backend(&s, other)?),
    };
    let build_s = t0.elapsed().as_secs_f64();
    let end = s.spec.time.end;
    let fail = |e: crate::backend::Instability| Error::run(format!("bench: {e}"));
    let b = subject.backend();
    let particles = b.stats()?.active;
    b.advance(end, 2).map_err(fail)?;
    let reads0 = match &subject {
        Subject::Gpu(g) => g.device_readbacks().map_or(0, |r| r.stepping),
        Subject::Other(_) => 0,
    };
    let b = subject.backend();
    let step0 = b.steps();
    let t1 = Instant::now();
    b.advance(end, steps).map_err(fail)?;
    let wall_s = t1.elapsed().as_secs_f64();
    let taken = b.steps() - step0;
    let name = b.name();
    let mut row = BenchRow {
        backend: crate::backend::short_name(&name).to_string(),
        adapter: name,
        particles,
        steps: taken,
        wall_s,
        particle_steps_per_s: particles as f64 * taken as f64 / wall_s.max(1e-12),
        passes: vec![],
        census: None,
        reference_bound: None,
        gpu_bytes_per_particle: 0.0,
        gpu_bytes: 0,
        readbacks_per_step: 0.0,
        build_s,
    };
    if let Subject::Gpu(g) = &mut subject {
        let stepping = g.device_readbacks().map_or(0, |r| r.stepping);
        row.readbacks_per_step = (stepping - reads0) as f64 / taken.max(1) as f64;
        let (bytes, per) = g.memory();
        row.gpu_bytes = bytes;
        row.gpu_bytes_per_particle = per;
        row.adapter = g.adapter();
        let explained = explain(g, particles)?;
        row.passes = explained.passes;
        row.census = Some(explained.census);
        row.reference_bound = Some(explained.reference_bound);
    }
    Ok(row)
}

/// What `freshet bench` says of a GPU backend's step in its current state: each pass group's
/// time, the neighbour census and the traffic model's figures at the reference bandwidth.
struct Explained {
    passes: Vec<PassRow>,
    census: crate::gpu::Census,
    reference_bound: (f64, f64),
}

/// Profiles the backend's passes in its current state (`particles` live) and takes a census
/// step: the state moves on by one step, so a bench, not a run, comes after it.
fn explain(g: &mut GpuBackend, particles: u64) -> Result<Explained> {
    let times = g.profile(5)?;
    let census = g.census()?;
    let model = traffic::traffic(&census);
    let total: f64 = model.iter().map(|t| t.streamed_bytes).sum();
    let gathered: f64 = model.iter().map(|t| t.gathered_bytes).sum();
    let bw = traffic::REFERENCE_BYTES_PER_S;
    let passes = times
        .iter()
        .map(|t| {
            let m = model.iter().find(|m| m.pass == t.name);
            PassRow {
                pass: t.name.to_string(),
                stage_of: t.stage_of.map(str::to_string),
                wall_ms: t.wall_ms,
                device_ms: t.device_ms,
                streamed_bytes_per_particle: m.map(|m| m.streamed_bytes),
                gathered_bytes_per_particle: m.map(|m| m.gathered_bytes),
                reference_ms: m.map(|m| m.reference_ms(particles)),
            }
        })
        .collect();
    Ok(Explained {
        passes,
        census,
        reference_bound: (bw / total, bw / (total + gathered)),
    })
}

pub fn cmd_bench(
    backends: &[BackendChoice],
    particles: &[u64],
    steps: u64,
    json: bool,
    out: Option<&Path>,
) -> Result<()> {
    let mut rows = Vec::new();
    for &choice in backends {
        for &n in particles {
            let r = run_one(choice, n, steps)?;
            if !json {
                println!(
                    "{:<5} {:>9} particles {:>4} steps {:>8.3} s {:>12.4e} particle-steps/s  {}",
                    r.backend, r.particles, r.steps, r.wall_s, r.particle_steps_per_s, r.adapter
                );
                print_explained(
                    &r.passes,
                    r.census.as_ref(),
                    r.reference_bound,
                    r.particle_steps_per_s,
                );
                if r.gpu_bytes > 0 {
                    println!(
                        "        GPU memory {:.1} MiB, {:.0} B/particle, {:.4} readbacks/step",
                        r.gpu_bytes as f64 / (1 << 20) as f64,
                        r.gpu_bytes_per_particle,
                        r.readbacks_per_step
                    );
                }
            }
            rows.push(r);
        }
    }
    let mut ratios = Vec::new();
    for b in ["gpu", "cpu"] {
        let mine: Vec<&BenchRow> = rows.iter().filter(|r| r.backend == b).collect();
        for big in &mine {
            if let Some(small) = mine
                .iter()
                .find(|r| (r.particles as f64 * 10.0 / big.particles as f64 - 1.0).abs() < 0.05)
            {
                let per_step = |r: &BenchRow| r.wall_s / r.steps.max(1) as f64;
                ratios.push((
                    b.to_string(),
                    big.particles,
                    small.particles,
                    per_step(big) / per_step(small),
                ));
            }
        }
    }
    if !json {
        for (b, big, small, r) in &ratios {
            println!("{b}: t({big}) / t({small}) per step = {r:.2} (linear: 10)");
        }
    }
    let report = BenchReport {
        scene: "dam break in a closed flat basin, spacing 0.5 m, depth 1 m (src/bench/mod.rs)",
        reference_gpu: traffic::REFERENCE_GPU,
        rows,
        cost_ratios: ratios,
    };
    emit_report(&report, json, out)
}

/// A report as JSON: on stdout with `--json`, and into `--out` (atomically) when given.
pub(crate) fn emit_report(report: &impl Serialize, json: bool, out: Option<&Path>) -> Result<()> {
    let text = serde_json::to_string_pretty(report).map_err(|e| Error::run(e.to_string()))?;
    if json {
        println!("{text}");
    }
    if let Some(p) = out {
        crate::report::write_atomic(p, text.as_bytes())?;
    }
    Ok(())
}

/// The per-pass table, the census and the bandwidth bound of a GPU row (nothing for the CPU).
fn print_explained(
    passes: &[PassRow],
    census: Option<&crate::gpu::Census>,
    bound: Option<(f64, f64)>,
    measured: f64,
) {
    if passes.is_empty() {
        return;
    }
    println!(
        "        {:<26} {:>9} {:>9} {:>9} {:>9} {:>10}",
        "pass (ms/step)", "wall", "device", "B/p read", "B/p gath", "H100 ms"
    );
    let or_dash = |v: Option<String>| v.unwrap_or_else(|| "-".to_string());
    for p in passes {
        let label = match p.stage_of {
            Some(_) => format!("  {}", p.pass),
            None => p.pass.clone(),
        };
        println!(
            "        {:<26} {:>9.3} {:>9} {:>9} {:>9} {:>10}",
            label,
            p.wall_ms,
            or_dash(p.device_ms.map(|d| format!("{d:.3}"))),
            or_dash(p.streamed_bytes_per_particle.map(|b| format!("{b:.0}"))),
            or_dash(p.gathered_bytes_per_particle.map(|b| format!("{b:.0}"))),
            or_dash(p.reference_ms.map(|(lo, hi)| format!("{lo:.3}–{hi:.3}"))),
        );
    }
    if let Some(c) = census {
        println!(
            "        neighbours per particle: density {:.2} evaluations × {:.1} examined / {:.1} accepted ({:.0} %), {:.1} read from the view; forces {:.1} visited / {:.1} accepted ({:.0} %)",
            c.density_evaluations,
            c.density_visited,
            c.density_accepted,
            100.0 * c.density_accepted / c.density_visited.max(1e-9),
            c.density_read,
            c.forces_visited,
            c.forces_accepted,
            100.0 * c.forces_accepted / c.forces_visited.max(1e-9)
        );
        if c.density_boundary_visited + c.walls_boundary_visited > 0.0 {
            println!(
                "        boundary particles per particle: density {:.1} visited / {:.1} accepted, walls {:.1} / {:.1}",
                c.density_boundary_visited,
                c.density_boundary_accepted,
                c.walls_boundary_visited,
                c.walls_boundary_accepted
            );
        }
        println!(
            "        grid: {} cells per search radius, cells of {:.4} m, {} in the window",
            c.grid_reach, c.grid_cell, c.grid_cells
        );
    }
    if let Some((lo, hi)) = bound {
        println!(
            "        bandwidth bound on {}: {:.3e} particle-steps/s (streamed only), {:.3e} (every gather from memory); measured {:.3e}",
            traffic::REFERENCE_GPU,
            lo,
            hi,
            measured
        );
    }
}
