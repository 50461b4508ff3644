//! The paper's Fig. 8: water released onto noisy terrain that drains into a pit, with the
//! terrain-difference restraint and without it (`scenes/noisy_restraint.toml`). The paper shows
//! pictures and claims that the restraint evens out density and pressure, stops the disordered
//! splashing and eases the pile-up at the bottom of the pit; here each is a number per output
//! frame, averaged over the run:
//!
//! - density spread: std(ρ)/mean(ρ) over the particles on the sheet (the run's own statistic);
//! - pressure spread: the same for the depth-integrated SWE pressure P = g ρ²/(2 ρw);
//! - the 99th-percentile and the largest speed (splashing shows as a fast tail);
//! - the pit: particles within the pit's radius, and the largest compression ρ/ρ0 among them
//!   (ρ0_i = m_i/Δx², the density of the initial lattice): a pile-up packs them above 1.

use super::{mean, spread, Claim, Request, Written};
use crate::backend::make_backend;
use crate::error::{Error, Result};
use crate::scene::Scene;
use glam::DVec2;
use serde::Serialize;
use std::fmt::Write as _;
use std::time::Instant;

pub const SCENE: &str = "noisy_restraint.toml";

/// One run: one backend, the restraint on or off.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub backend: String,
    pub restraint: bool,
    pub particles: u64,
    pub steps: u64,
    pub wall_s: f64,
    /// Means over the output frames after the first.
    pub density_spread: f64,
    pub pressure_spread: f64,
    pub p99_speed: f64,
    /// The largest over the frames.
    pub max_speed: f64,
    pub restraint_mean: f64,
    /// At the end: particles in the pit, and their share of all.
    pub pit_particles: u64,
    pub pit_share: f64,
    /// The largest ρ/ρ0 in the pit: the mean over frames of each frame's largest, and the
    /// largest over the run.
    pub pit_compression_mean: f64,
    pub pit_compression_max: f64,
    /// The standard deviation of the water level η = d + H over the pit's particles (m),
    /// mean over frames: still water in a pit has one level, clumped particles do not.
    pub pit_level_std: f64,
    pub ledger_max: f64,
}

#[derive(Debug, Serialize)]
pub struct Fig8 {
    pub scene: String,
    pub pit_center: [f64; 2],
    pub pit_radius: f64,
    pub rows: Vec<Row>,
}

/// The pit: the scene's deepest negative bump (centre, radius).
fn pit(scene: &Scene) -> Result<(DVec2, f64)> {
    scene
        .spec
        .terrain
        .bumps
        .iter()
        .filter(|b| b.height < 0.0)
        .min_by(|a, b| a.height.total_cmp(&b.height))
        .map(|b| (DVec2::from(b.center), b.radius))
        .ok_or_else(|| {
            Error::bad(format!(
                "{SCENE}: the Fig. 8 scene has no pit (a bump of negative height)"
            ))
        })
}

pub fn run(req: &Request) -> Result<Fig8> {
    let mut rows = Vec::new();
    let mut place = (DVec2::ZERO, 0.0);
    for &choice in &req.backends {
        for on in [true, false] {
            let set = format!("model.restraint.enabled={on}");
            let scene = super::load(&req.scenes, SCENE, &[set])?;
            place = pit(&scene)?;
            rows.push(run_one(&scene, choice, place, on)?);
        }
    }
    Ok(Fig8 {
        scene: SCENE.into(),
        pit_center: place.0.into(),
        pit_radius: place.1,
        rows,
    })
}

fn run_one(
    scene: &Scene,
    choice: crate::backend::BackendChoice,
    (centre, radius): (DVec2, f64),
    restraint: bool,
) -> Result<Row> {
    let start = Instant::now();
    let mut b = make_backend(scene, choice)?;
    let g = scene.params.gravity as f64;
    let rho_w = scene.params.water_density as f64;
    let cell = scene.spacing * scene.spacing;
    let (every, end) = (scene.spec.time.output_every, scene.spec.time.end);
    let mut row = Row {
        backend: crate::backend::short_name(&b.name()).to_string(),
        restraint,
        particles: b.stats()?.active,
        steps: 0,
        wall_s: 0.0,
        density_spread: 0.0,
        pressure_spread: 0.0,
        p99_speed: 0.0,
        max_speed: 0.0,
        restraint_mean: 0.0,
        pit_particles: 0,
        pit_share: 0.0,
        pit_compression_mean: 0.0,
        pit_compression_max: 0.0,
        pit_level_std: 0.0,
        ledger_max: 0.0,
    };
    let mut frames: Vec<[f64; 6]> = Vec::new();
    let mut k = 1u64;
    loop {
        let t = (k as f64 * every).min(end);
        b.advance_to(t)
            .map_err(|e| Error::run(format!("Fig. 8 ({}): {e}", row.backend)))?;
        let st = b.stats()?;
        let snap = b.snapshot()?;
        let wet: Vec<usize> = (0..snap.pos.len()).filter(|&i| !snap.airborne[i]).collect();
        let pressure: Vec<f64> = wet
            .iter()
            .map(|&i| 0.5 * g * snap.rho[i] * snap.rho[i] / rho_w)
            .collect();
        let in_pit: Vec<usize> = wet
            .iter()
            .copied()
            .filter(|&i| snap.pos[i].distance(centre) <= radius)
            .collect();
        let compression = in_pit
            .iter()
            .map(|&i| snap.rho[i] * cell / snap.mass[i])
            .fold(0.0, f64::max);
        let levels: Vec<f64> = in_pit
            .iter()
            .map(|&i| snap.rho[i] / rho_w + scene.terrain.height_at(snap.pos[i]))
            .collect();
        let level_mean = mean(levels.iter().copied());
        let level_std = mean(levels.iter().map(|l| (l - level_mean).powi(2))).sqrt();
        frames.push([
            st.density_spread,
            spread(&pressure),
            st.p99_speed,
            st.restraint_mean,
            compression,
            if levels.is_empty() { 0.0 } else { level_std },
        ]);
        row.max_speed = row.max_speed.max(st.max_speed);
        row.ledger_max = row.ledger_max.max(st.ledger_error);
        row.pit_compression_max = row.pit_compression_max.max(compression);
        row.pit_particles = in_pit.len() as u64;
        row.pit_share = in_pit.len() as f64 / snap.pos.len().max(1) as f64;
        if st.nan_count > 0 {
            return Err(Error::run(format!(
                "Fig. 8 ({}): {} NaN at t = {t} s",
                row.backend, st.nan_count
            )));
        }
        if t >= end {
            break;
        }
        k += 1;
    }
    let col = |j: usize| mean(frames.iter().map(|f| f[j]));
    row.density_spread = col(0);
    row.pressure_spread = col(1);
    row.p99_speed = col(2);
    row.restraint_mean = col(3);
    row.pit_compression_mean = col(4);
    row.pit_level_std = col(5);
    row.steps = b.steps();
    row.wall_s = start.elapsed().as_secs_f64();
    Ok(row)
}

impl Fig8 {
    pub fn written(&self) -> Result<Written> {
        let mut md = format!(
            "# The paper's Fig. 8: the terrain-difference restraint on and off\n\n\
             `scenes/{}`, to its end; means over the output frames (1 s apart) after the first. \
             Spreads are std/mean over the particles on the sheet; pressure P = g ρ²/(2ρw). \
             Pit: the particles within {:.1} m of ({:.1}, {:.1}); compression ρ/ρ0 with ρ0 the \
             initial lattice's density (1 = as released; deep water in the pit raises it too); \
             level roughness: std of η = d + H over the pit's particles.\n\n\
             | backend | restraint | particles | density spread | pressure spread | p99 speed (m/s) | \
             max speed (m/s) | restraint (m/s²) | in pit at end | pit ρ/ρ0 (mean of max) | pit ρ/ρ0 (max) | \
             pit level std (m) | ledger | steps | wall s |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            self.scene, self.pit_radius, self.pit_center[0], self.pit_center[1]
        );
        for r in &self.rows {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {:.4} | {:.4} | {:.3} | {:.2} | {:.3} | {} ({:.1} %) | {:.2} | {:.2} | {:.3} | {:.1e} | {} | {:.1} |",
                r.backend,
                if r.restraint { "on" } else { "off" },
                r.particles,
                r.density_spread,
                r.pressure_spread,
                r.p99_speed,
                r.max_speed,
                r.restraint_mean,
                r.pit_particles,
                100.0 * r.pit_share,
                r.pit_compression_mean,
                r.pit_compression_max,
                r.pit_level_std,
                r.ledger_max,
                r.steps,
                r.wall_s
            );
        }
        let mut claims = Vec::new();
        let backends: Vec<&str> = self.rows.iter().map(|r| r.backend.as_str()).collect();
        let mut seen = Vec::new();
        for b in backends {
            if seen.contains(&b) {
                continue;
            }
            seen.push(b);
            let pick = |on: bool| {
                self.rows
                    .iter()
                    .find(|r| r.backend == b && r.restraint == on)
            };
            let (Some(on), Some(off)) = (pick(true), pick(false)) else {
                continue;
            };
            let less = |what: &str, a: f64, z: f64| {
                Claim::paper(
                    format!("{b}: the restraint lowers the {what} ({a:.4} against {z:.4})"),
                    a < z,
                )
            };
            claims.push(less(
                "density spread",
                on.density_spread,
                off.density_spread,
            ));
            claims.push(less(
                "pressure spread",
                on.pressure_spread,
                off.pressure_spread,
            ));
            claims.push(less("p99 speed", on.p99_speed, off.p99_speed));
            claims.push(less(
                "pile-up in the pit (the largest ρ/ρ0 there, mean over frames)",
                on.pit_compression_mean,
                off.pit_compression_mean,
            ));
            claims.push(less(
                "pile-up in the pit (the largest ρ/ρ0 there over the run)",
                on.pit_compression_max,
                off.pit_compression_max,
            ));
            claims.push(less(
                "roughness of the pit's water level (std of η, mean over frames)",
                on.pit_level_std,
                off.pit_level_std,
            ));
            claims.push(Claim::guarantee(
                format!(
                    "{b}: the ledger holds to 1e-6 ({:.1e}, {:.1e})",
                    on.ledger_max, off.ledger_max
                ),
                on.ledger_max <= 1e-6 && off.ledger_max <= 1e-6,
            ));
        }
        Ok(Written {
            markdown: md,
            csv: super::csv_of(&self.rows)?,
            json: serde_json::to_value(self).unwrap_or_default(),
            claims,
        })
    }
}
