//! The paper's Fig. 9: a dam break past a cylinder and a box made of static boundary particles
//! (`scenes/obstacles.toml`, flowing east). The paper claims the water does not penetrate them
//! and flows around them and on. Here, checked every [`CHECK_EVERY`] s (less time than a
//! particle at 5 m/s needs to cross a tenth of the cylinder):
//!
//! - particles inside an obstacle (counted over every check: must be 0), and the closest any
//!   particle came to an obstacle's outline;
//! - the flow around each: the peak depth at four probes 2Δx off its upstream (west) face, its
//!   lee (east) face and its two flanks, so a bow wave and a wake read as numbers;
//! - the particles downstream of each obstacle at the end, and the share of the water that left
//!   through the open east edge.

use super::{Claim, Request, Written};
use crate::backend::{make_backend, BackendChoice};
use crate::error::{Error, Result};
use crate::scene::region::Region;
use crate::scene::Scene;
use glam::DVec2;
use serde::Serialize;
use std::fmt::Write as _;
use std::time::Instant;

pub const SCENE: &str = "obstacles.toml";
/// Seconds between penetration checks.
pub const CHECK_EVERY: f64 = 0.05;

/// One obstacle on one backend.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub backend: String,
    /// Whether the geometric guard was on (`model.obstacle_guard`), or the boundary particles
    /// stopped the water alone.
    pub guard: bool,
    pub obstacle: String,
    /// Particle-checks inside the obstacle over the run (must be 0 with the guard).
    pub inside: u64,
    /// Distinct particles found inside at some check.
    pub entered: u64,
    /// The smallest distance of a particle from the outline over the run (m; negative inside).
    pub closest_m: f64,
    /// Peak depth (m) at the probes: upstream, lee, north flank, south flank.
    pub upstream_peak: f64,
    pub lee_peak: f64,
    pub north_peak: f64,
    pub south_peak: f64,
    /// Particles east of the obstacle at the end.
    pub downstream_end: u64,
}

/// One backend's run.
#[derive(Debug, Clone, Serialize)]
pub struct Run {
    pub backend: String,
    pub guard: bool,
    pub particles: u64,
    pub boundary_checks: u64,
    pub steps: u64,
    pub wall_s: f64,
    pub ledger_max: f64,
    /// Volume out through the open edge over the volume released.
    pub outflow_share: f64,
    pub nan: u64,
}

#[derive(Debug, Serialize)]
pub struct Fig9 {
    pub scene: String,
    pub spacing: f64,
    pub runs: Vec<Run>,
    pub rows: Vec<Row>,
}

/// How an obstacle is named in the table.
fn describe(r: &Region) -> String {
    match r {
        Region::Circle { center, radius } => {
            format!("cylinder r {radius} m at ({}, {})", center.x, center.y)
        }
        Region::Rect { min, max } => format!(
            "box {} × {} m at ({}, {})",
            max.x - min.x,
            max.y - min.y,
            0.5 * (min.x + max.x),
            0.5 * (min.y + max.y)
        ),
        Region::Polygon(v) => format!("polygon of {} vertices", v.len()),
    }
}

/// Signed distance from the outline (negative inside).
fn clearance(r: &Region, p: DVec2) -> f64 {
    let (q, _) = r.nearest_on_outline(p);
    let d = p.distance(q);
    if r.contains(p) {
        -d
    } else {
        d
    }
}

/// The four probes around an obstacle: west, east, north, south, `off` beyond its box.
fn probes(r: &Region, off: f64) -> [DVec2; 4] {
    let (lo, hi) = r.bbox();
    let c = 0.5 * (lo + hi);
    [
        DVec2::new(lo.x - off, c.y),
        DVec2::new(hi.x + off, c.y),
        DVec2::new(c.x, hi.y + off),
        DVec2::new(c.x, lo.y - off),
    ]
}

pub fn run(req: &Request) -> Result<Fig9> {
    let mut out = Fig9 {
        scene: SCENE.into(),
        spacing: 0.0,
        runs: Vec::new(),
        rows: Vec::new(),
    };
    for &choice in &req.backends {
        for guard in [true, false] {
            let set = format!("model.obstacle_guard={guard}");
            let scene = super::load(&req.scenes, SCENE, &[set])?;
            if scene.obstacles.is_empty() {
                return Err(Error::bad(format!(
                    "{SCENE}: the Fig. 9 scene has no obstacle"
                )));
            }
            out.spacing = scene.spacing;
            let (run, rows) = run_one(&scene, choice, guard)?;
            out.runs.push(run);
            out.rows.extend(rows);
        }
    }
    Ok(out)
}

fn run_one(scene: &Scene, choice: BackendChoice, guard: bool) -> Result<(Run, Vec<Row>)> {
    let start = Instant::now();
    let mut b = make_backend(scene, choice)?;
    let backend = crate::backend::short_name(&b.name()).to_string();
    let mut rows: Vec<Row> = scene
        .obstacles
        .iter()
        .map(|o| Row {
            backend: backend.clone(),
            guard,
            obstacle: describe(o),
            inside: 0,
            entered: 0,
            closest_m: f64::INFINITY,
            upstream_peak: 0.0,
            lee_peak: 0.0,
            north_peak: 0.0,
            south_peak: 0.0,
            downstream_end: 0,
        })
        .collect();
    let points: Vec<DVec2> = scene
        .obstacles
        .iter()
        .flat_map(|o| probes(o, 2.0 * scene.spacing))
        .collect();
    let first = b.stats()?;
    let mut run = Run {
        backend: backend.clone(),
        guard,
        particles: first.active,
        boundary_checks: 0,
        steps: 0,
        wall_s: 0.0,
        ledger_max: 0.0,
        outflow_share: 0.0,
        nan: 0,
    };
    let end = scene.spec.time.end;
    let checks = (end / CHECK_EVERY).ceil() as u64;
    let mut last = None;
    let mut entered: Vec<std::collections::HashSet<u32>> = vec![Default::default(); rows.len()];
    for k in 1..=checks {
        let t = (k as f64 * CHECK_EVERY).min(end);
        b.advance_to(t)
            .map_err(|e| Error::run(format!("Fig. 9 ({backend}): {e}")))?;
        let snap = b.snapshot()?;
        let depth = b.depth_at(&points)?;
        for (j, (o, row)) in scene.obstacles.iter().zip(&mut rows).enumerate() {
            for (p, id) in snap.pos.iter().zip(&snap.id) {
                let d = clearance(o, *p);
                row.closest_m = row.closest_m.min(d);
                if d < 0.0 {
                    row.inside += 1;
                    entered[j].insert(*id);
                }
            }
            let peak = |v: &mut f64, k: usize| *v = v.max(depth[4 * j + k]);
            peak(&mut row.upstream_peak, 0);
            peak(&mut row.lee_peak, 1);
            peak(&mut row.north_peak, 2);
            peak(&mut row.south_peak, 3);
        }
        run.boundary_checks += 1;
        let st = b.stats()?;
        run.ledger_max = run.ledger_max.max(st.ledger_error);
        run.nan = run.nan.max(st.nan_count);
        last = Some((snap, st));
    }
    for (row, e) in rows.iter_mut().zip(&entered) {
        row.entered = e.len() as u64;
    }
    if let Some((snap, st)) = last {
        for (o, row) in scene.obstacles.iter().zip(&mut rows) {
            let east = o.bbox().1.x;
            row.downstream_end = snap.pos.iter().filter(|p| p.x > east).count() as u64;
        }
        run.outflow_share = st.volume_out / (st.volume_initial + st.volume_in).max(1e-300);
    }
    run.steps = b.steps();
    run.wall_s = start.elapsed().as_secs_f64();
    Ok((run, rows))
}

impl Fig9 {
    pub fn written(&self) -> Result<Written> {
        let on_off = |g: bool| if g { "on" } else { "off" };
        let mut md = format!(
            "# The paper's Fig. 9: flow past obstacles of static boundary particles\n\n\
             `scenes/{}` (spacing {} m), to its end, checked every {CHECK_EVERY} s; each backend \
             with freshet's geometric guard (`model.obstacle_guard`, on by default: a particle \
             found inside after the drift is put back outside) and without it (the boundary \
             particles alone, as in the paper). Probes 2Δx off each obstacle's west (upstream), \
             east (lee), north and south sides; peak depth over the run.\n\n\
             | backend | guard | obstacle | particles that entered | particle-checks inside | closest (m) | \
             upstream peak (m) | lee peak (m) | north peak (m) | south peak (m) | downstream at end |\n\
             |---|---|---|---|---|---|---|---|---|---|---|\n",
            self.scene, self.spacing
        );
        for r in &self.rows {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {} |",
                r.backend,
                on_off(r.guard),
                r.obstacle,
                r.entered,
                r.inside,
                r.closest_m,
                r.upstream_peak,
                r.lee_peak,
                r.north_peak,
                r.south_peak,
                r.downstream_end
            );
        }
        md.push_str(
            "\n| backend | guard | particles | checks | steps | ledger | out through the east edge | NaN | wall s |\n\
             |---|---|---|---|---|---|---|---|---|\n",
        );
        for r in &self.runs {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {:.1e} | {:.1} % | {} | {:.1} |",
                r.backend,
                on_off(r.guard),
                r.particles,
                r.boundary_checks,
                r.steps,
                r.ledger_max,
                100.0 * r.outflow_share,
                r.nan,
                r.wall_s
            );
        }
        // The claims are freshet's (with its guard, as every run has it); without the guard
        // the table measures the boundary particles alone and states it, pass or not.
        let mut claims = Vec::new();
        for r in self.rows.iter().filter(|r| r.guard) {
            let who = format!("{}: {}", r.backend, r.obstacle);
            claims.push(Claim::guarantee(
                format!("{who}: no particle ever inside ({} found)", r.inside),
                r.inside == 0,
            ));
            claims.push(Claim::guarantee(
                format!(
                    "{who}: the water reaches it and flows around both flanks (peaks {:.3} m upstream, {:.3} and {:.3} m beside)",
                    r.upstream_peak, r.north_peak, r.south_peak
                ),
                r.upstream_peak > 0.01 && r.north_peak > 0.01 && r.south_peak > 0.01,
            ));
            claims.push(Claim::guarantee(
                format!(
                    "{who}: and on downstream ({} particles east of it at the end)",
                    r.downstream_end
                ),
                r.downstream_end > 0,
            ));
        }
        for r in &self.runs {
            claims.push(Claim::guarantee(
                format!(
                    "{} (guard {}): no NaN, ledger ≤ 1e-6 ({:.1e})",
                    r.backend,
                    on_off(r.guard),
                    r.ledger_max
                ),
                r.nan == 0 && r.ledger_max <= 1e-6,
            ));
        }
        let alone: Vec<String> = self
            .rows
            .iter()
            .filter(|r| !r.guard)
            .map(|r| {
                format!(
                    "{}, {}: {} particles entered, the deepest {:.2} m inside",
                    r.backend,
                    r.obstacle,
                    r.entered,
                    (-r.closest_m).max(0.0)
                )
            })
            .collect();
        if !alone.is_empty() {
            let _ = writeln!(
                md,
                "\nThe boundary particles alone (guard off; measured, not a pass criterion): {}.",
                alone.join("; ")
            );
        }
        Ok(Written {
            markdown: md,
            csv: super::csv_of(&self.rows)?,
            json: serde_json::to_value(self).unwrap_or_default(),
            claims,
        })
    }
}
