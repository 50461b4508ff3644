//! `freshet bench --render`: milliseconds per rendered frame and per render pass, on the
//! standard bench scene's particles, at a given frame size.

use crate::backend::Backend;
use crate::cpu::CpuBackend;
use crate::error::Result;
use crate::render::{instances, RenderSettings, Renderer, Water, PASSES};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

#[derive(Debug, Serialize)]
pub struct RenderRow {
    pub particles: usize,
    pub width: u32,
    pub height: u32,
    pub adapter: String,
    pub frames: u32,
    /// Wall time of one frame drawn and read back alone (ms).
    pub frame_ms: f64,
    /// Frames per second with the ring of staging buffers kept full (the render loop's rate).
    pub pipelined_fps: f64,
    /// Device time per pass (ms), where the adapter has timestamps.
    pub passes: Vec<(&'static str, f64)>,
}

/// One row: `frames` frames of the bench scene's initial state with about `n` particles.
pub fn run_one(n: u64, width: u32, height: u32, frames: u32) -> Result<RenderRow> {
    let scene = super::scene(n)?;
    let snap = CpuBackend::new(&scene)?.snapshot()?;
    let water = instances(&scene, &snap);
    let ctx = crate::render::feed::render_context()?;
    let settings = RenderSettings::for_scene(&scene, width, height);
    let mut r = Renderer::new(ctx, &scene, settings)?;
    for _ in 0..2 {
        r.render(&water, 0.0)?;
    }
    let mut sums = vec![(0.0, 0u32); PASSES.len()];
    let start = Instant::now();
    for _ in 0..frames {
        let f = r.render(&water, 0.0)?;
        for (k, ms) in r.pass_ms(&f).into_iter().enumerate() {
            if let Some(ms) = ms {
                sums[k] = (sums[k].0 + ms, sums[k].1 + 1);
            }
        }
    }
    let frame_ms = start.elapsed().as_secs_f64() * 1e3 / frames as f64;
    let start = Instant::now();
    for k in 0..frames {
        r.submit(k as u64, Water::Particles(&water), 0.0)?;
        r.poll(false)?;
    }
    r.poll(true)?;
    let pipelined_fps = frames as f64 / start.elapsed().as_secs_f64();
    Ok(RenderRow {
        particles: water.len(),
        width,
        height,
        adapter: r.adapter(),
        frames,
        frame_ms,
        pipelined_fps,
        passes: PASSES
            .iter()
            .zip(&sums)
            .filter(|(_, s)| s.1 > 0)
            .map(|(p, s)| (*p, s.0 / s.1 as f64))
            .collect(),
    })
}

pub fn cmd_render_bench(
    particles: &[u64],
    (width, height): (u32, u32),
    frames: u32,
    json: bool,
    out: Option<&Path>,
) -> Result<()> {
    let mut rows = Vec::new();
    for &n in particles {
        let row = run_one(n, width, height, frames)?;
        if !json {
            let passes: Vec<String> = row
                .passes
                .iter()
                .map(|(p, ms)| format!("{p} {ms:.1}"))
                .collect();
            println!(
                "{:>9} particles  {}×{}  {:>8.1} ms/frame  {:>6.2} frames/s pipelined  device ms: {}  ({})",
                row.particles,
                row.width,
                row.height,
                row.frame_ms,
                row.pipelined_fps,
                if passes.is_empty() { "-".to_string() } else { passes.join(", ") },
                row.adapter
            );
        }
        rows.push(row);
    }
    super::emit_report(&rows, json, out)
}
