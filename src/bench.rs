//! `freshet bench`: throughput of the solver backends on one standard scene (docs/architecture.md §8:
//! particle-steps/s = particles × steps / wall seconds of stepping).
//!
//! The standard scene is a dam break in a closed flat basin: a square water block of N
//! particles at spacing 0.5 m and depth 1 m fills the left half of a 2L × L basin
//! (L = 0.5 m · √N), with the default model (Wendland C2, Newton smoothing, SWE pressure,
//! artificial viscosity, adaptive dt). Every particle is wet and moving from the first step, so
//! the neighbour loops do their full work. Stepping starts after two warm-up steps; the clock
//! stops after the last batch has completed on the device.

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
    /// Milliseconds per step of each pass (GPU: each pass group repeated alone, wall clock).
    pub pass_ms: Vec<(String, f64)>,
    /// GPU memory of the resident buffers per particle slot (0 for the CPU).
    pub gpu_bytes_per_particle: f64,
    pub gpu_bytes: u64,
    /// Blocking device readbacks per step while stepping.
    pub readbacks_per_step: f64,
    pub build_s: f64,
}

#[derive(Debug, Serialize)]
pub struct BenchReport {
    pub scene: &'static str,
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
        backend: name.split(' ').next().unwrap_or("").to_string(),
        adapter: name,
        particles,
        steps: taken,
        wall_s,
        particle_steps_per_s: particles as f64 * taken as f64 / wall_s.max(1e-12),
        pass_ms: vec![],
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
        row.pass_ms = g
            .profile(5)?
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
    }
    Ok(row)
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
                for (k, v) in &r.pass_ms {
                    println!("        {k:<26} {v:>10.3} ms/step");
                }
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
        scene: "dam break in a closed flat basin, spacing 0.5 m, depth 1 m (src/bench.rs)",
        rows,
        cost_ratios: ratios,
    };
    let text = serde_json::to_string_pretty(&report).map_err(|e| Error::run(e.to_string()))?;
    if json {
        println!("{text}");
    }
    if let Some(p) = out {
        crate::report::write_atomic(p, text.as_bytes())?;
    }
    Ok(())
}
