//! The paper's Table 3: the average frame rate of its scenes at 12k and 60k particles, before
//! and after rendering. Its frames are simulation steps (fixed dt 0.02 s, one step per
//! displayed frame), so here each row is steps per second of wall time on the real-terrain
//! scenes (`jacksboro.toml`, the paper's Fig. 10; `zurich.toml`, its Fig. 11) from their start,
//! on each backend:
//!
//! - without rendering: the backend steps `steps` times in one call;
//! - with rendering: after every step the state is drawn offscreen with SSFR at `size` and the
//!   image read back to the host, as `freshet render` does (a GPU backend's particles stay on
//!   its device; the CPU backend's go through a snapshot to the render adapter). No PNG is
//!   encoded: the paper's frames went to a screen.
//!
//! The 60k rows refine the spacing by √(n₁₂ₖ/60k); two warm-up steps (and frames) are not timed.

use super::{Claim, Request, Written};
use crate::backend::{make_backend, Backend, BackendChoice};
use crate::error::{Error, Result};
use crate::render::feed::{renderer_for, submit_state};
use crate::render::RenderSettings;
use crate::scene::Scene;
use serde::Serialize;
use std::fmt::Write as _;
use std::time::Instant;

/// The real-terrain scenes of the paper's Figs. 10 and 11.
pub const SCENES: [&str; 2] = ["jacksboro.toml", "zurich.toml"];

#[derive(Debug, Clone)]
pub struct Options {
    /// Particle counts to aim for (the spacing is refined to reach each).
    pub particles: Vec<u64>,
    /// Timed steps per row.
    pub steps: u64,
    /// Frame size of the rendered rows.
    pub size: (u32, u32),
    /// Also time the rows with rendering (needs an adapter).
    pub render: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub scene: String,
    pub terrain: String,
    pub spacing: f64,
    pub particles: u64,
    pub backend: String,
    pub adapter: String,
    pub rendered: bool,
    pub steps: u64,
    pub wall_s: f64,
    pub steps_per_s: f64,
    /// Simulated time at the end of the timed steps.
    pub sim_time: f64,
    /// Rendered rows: frames whose particles came from the solver's device (the rest through
    /// the host).
    pub device_frames: u64,
}

#[derive(Debug, Serialize)]
pub struct Table3 {
    pub width: u32,
    pub height: u32,
    pub rows: Vec<Row>,
}

/// The spacing that gives about `target` particles, from the scene's own.
fn spacing_for(scene: &Scene, target: u64) -> f64 {
    let n = scene.estimated_particles().max(1) as f64;
    let s = scene.spacing * (n / target as f64).sqrt();
    // Keep the scene's own where it is within 5 % of the target (the shipped 12k scenes).
    if (n / target as f64 - 1.0).abs() <= 0.05 {
        scene.spacing
    } else {
        (s * 1000.0).round() / 1000.0
    }
}

pub fn run(req: &Request) -> Result<Table3> {
    let o = &req.table3;
    if o.steps == 0 {
        return Err(Error::bad("--steps: time at least one step"));
    }
    if o.particles.contains(&0) {
        return Err(Error::bad("--particles: counts must be positive"));
    }
    if o.render {
        // Said before any row runs, not after the first.
        crate::render::feed::render_context()?;
    }
    let mut rows = Vec::new();
    for file in SCENES {
        let base = super::load(&req.scenes, file, &[])?;
        for &target in &o.particles {
            let spacing = spacing_for(&base, target);
            let scene = super::load(&req.scenes, file, &[format!("particles.spacing={spacing}")])?;
            for &choice in &req.backends {
                for rendered in [false, true] {
                    if rendered && !o.render {
                        continue;
                    }
                    let row = run_one(&scene, file, choice, rendered, o)?;
                    eprintln!(
                        "table3: {file} {} particles, {}{}: {:.2} steps/s",
                        row.particles,
                        row.backend,
                        if rendered { " + rendering" } else { "" },
                        row.steps_per_s
                    );
                    rows.push(row);
                }
            }
        }
    }
    Ok(Table3 {
        width: o.size.0,
        height: o.size.1,
        rows,
    })
}

fn run_one(
    scene: &Scene,
    file: &str,
    choice: BackendChoice,
    rendered: bool,
    o: &Options,
) -> Result<Row> {
    let mut b = make_backend(scene, choice)?;
    let end = scene.spec.time.end;
    let fail = |e: crate::backend::Instability| Error::run(format!("Table 3 ({file}): {e}"));
    let particles = {
        let st = b.stats()?;
        st.active + st.airborne
    };
    let mut renderer = None;
    if rendered {
        let settings = RenderSettings::for_scene(scene, o.size.0, o.size.1);
        renderer = Some(renderer_for(scene, settings, b.device_particles())?);
    }
    let mut frame = 0u64;
    // Steps n times (drawing each step when rendering); returns the frames drawn from the
    // solver's device.
    let mut step_and_draw = |b: &mut Box<dyn Backend>, n: u64| -> Result<u64> {
        let mut device_frames = 0;
        match &mut renderer {
            None => {
                b.advance(end, n).map_err(fail)?;
            }
            Some((r, on_device)) => {
                for _ in 0..n {
                    b.advance(end, 1).map_err(fail)?;
                    let f = b.time() / end.max(1e-9);
                    let fed = submit_state(r, &**b, scene, frame, f, *on_device)?;
                    device_frames += u64::from(fed == crate::render::feed::Fed::Device);
                    frame += 1;
                    r.poll(false)?;
                }
                r.poll(true)?;
            }
        }
        Ok(device_frames)
    };
    step_and_draw(&mut b, 2)?;
    let s0 = b.steps();
    let start = Instant::now();
    let device_frames = step_and_draw(&mut b, o.steps)?;
    let wall_s = start.elapsed().as_secs_f64();
    let steps = b.steps() - s0;
    let name = b.name();
    let t = &scene.terrain;
    Ok(Row {
        scene: file.into(),
        terrain: format!("{} × {}", t.nx, t.ny),
        spacing: scene.spacing,
        particles,
        backend: crate::backend::short_name(&name).to_string(),
        adapter: name,
        rendered,
        steps,
        wall_s,
        steps_per_s: steps as f64 / wall_s.max(1e-12),
        sim_time: b.time(),
        device_frames,
    })
}

impl Table3 {
    pub fn written(&self) -> Result<Written> {
        let mut md = format!(
            "# The paper's Table 3: steps per second, before and after rendering\n\n\
             From each scene's start; rendering: SSFR at {} × {} after every step, read back to \
             the host (no PNG encoding).\n\n\
             | scene | terrain | spacing (m) | particles | backend | steps/s | steps/s with rendering | \
             steps timed | sim time reached (s) | adapter |\n|---|---|---|---|---|---|---|---|---|---|\n",
            self.width, self.height
        );
        for r in self.rows.iter().filter(|r| !r.rendered) {
            let with = self.rows.iter().find(|x| {
                x.rendered && x.scene == r.scene && x.spacing == r.spacing && x.backend == r.backend
            });
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {:.2} | {} | {} | {:.2} | {} |",
                r.scene,
                r.terrain,
                r.spacing,
                r.particles,
                r.backend,
                r.steps_per_s,
                with.map_or("not run".into(), |w| format!("{:.2}", w.steps_per_s)),
                r.steps,
                r.sim_time,
                r.adapter
            );
        }
        // Table 3 makes no claim freshet could fail but that every row ran: a row that
        // took no step (a scene that ended at once) would be a figure of nothing.
        let claims = vec![Claim::guarantee(
            format!("every row timed steps ({} rows)", self.rows.len()),
            self.rows.iter().all(|r| r.steps > 0),
        )];
        Ok(Written {
            markdown: md,
            csv: super::csv_of(&self.rows)?,
            json: serde_json::to_value(self).unwrap_or_default(),
            claims,
        })
    }
}
