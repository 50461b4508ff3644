//! The CPU reference backend (rayon): readable, deterministic, and the oracle that GPU passes are
//! tested against. Each module is the twin of one GPU pass: `grid` (sort), `density` (density and
//! smoothing length), `forces`, `integrate`, and the emission/removal and field code here.
//!
//! Particles are kept in a stable order (emission appends, removal compacts in order), so a run
//! is bit-identical from the same state whatever the thread count.

pub mod balance;
pub mod density;
pub mod forces;
pub mod grid;
pub mod integrate;
pub mod merge;
pub mod modes;
mod placement;
mod probe;
mod state;

use crate::backend::{Backend, FrameStats, Instability, Snapshot};
use crate::model::params::{grid_cell, sheet_hmax, SimParams, EAST, NORTH, SOUTH, WEST};
use crate::scene::obstacles::boundary_particles;
use crate::scene::region::Region;
use crate::scene::terrain::Heightfield;
use crate::scene::{GridSpec, Scene};
use crate::state::emission::emitted_age;
use crate::state::{codec, Clock, Emitter, Particles, SolverState};
use glam::DVec2;
use grid::NeighbourGrid;
use rayon::prelude::*;
use std::sync::Arc;

/// The particles that density and forces see: the water sheet plus mirror ghosts across closed
/// domain edges (which make walls exact reflections), with one neighbour grid over them.
pub struct Sheet {
    pub pos: Vec<DVec2>,
    pub vel: Vec<DVec2>,
    pub mass: Vec<f64>,
    pub rho: Vec<f64>,
    pub h: Vec<f64>,
    pub omega: Vec<f64>,
    /// 1 − Σ_k V_k W of each entry (a ghost's is its source's), from the density pass.
    pub fill: Vec<f64>,
    /// Bed height under the real particle each entry copies (a ghost's is its source's); empty
    /// unless the bed is balanced.
    pub bed: Vec<f64>,
    /// Rest level of the real particle each entry copies; empty unless the still-water form is
    /// on (`Scene::rest_time` > 0).
    pub rest_level: Vec<f64>,
    /// Index of the real particle each entry copies; `flip` mirrors its velocity.
    pub src: Vec<u32>,
    pub flip: Vec<DVec2>,
    /// Entries `0..n_real` are the real sheet particles, in particle order.
    pub n_real: usize,
    pub grid: NeighbourGrid,
}

/// Static boundary particles (obstacles, NoData walls).
pub struct Boundary {
    pub pos: Vec<DVec2>,
    pub volume: Vec<f64>,
    pub grid: Option<NeighbourGrid>,
}

pub struct CpuBackend {
    prm: SimParams,
    terrain: Arc<Heightfield>,
    spacing: f64,
    obstacles: Vec<Region>,
    outflows: Vec<Region>,
    friction_zones: Vec<(Region, f64)>,
    bnd: Boundary,
    parts: Particles,
    clock: Clock,
    emitter: Emitter,
    sheet: Sheet,
    fixed_dt: Option<f64>,
    allow_substep: bool,
    /// Cell size of the current sheet grid (kept so a restored state rebuilds the same grid).
    cell: f64,
    /// Why this backend was chosen, when `auto` fell back to it (shown with its name).
    note: Option<String>,
    /// What mass balancing did to the initial water, when a block asked for it.
    balance: Option<balance::BalanceReport>,
    /// How overrun particles are absorbed; None where no particle can be.
    merge: Option<merge::MergeRule>,
    /// τ of the still-water form (s); 0 where it is off.
    rest_time: f64,
}

impl CpuBackend {
    /// The CPU backend, its name carrying `note` (why `auto` chose it).
    pub fn with_note(scene: &Scene, note: String) -> crate::error::Result<CpuBackend> {
        let mut b = CpuBackend::new(scene)?;
        b.note = Some(note);
        Ok(b)
    }

    /// Places the scene's water and balances its lakes; refused when a lake cannot be balanced.
    pub fn new(scene: &Scene) -> crate::error::Result<CpuBackend> {
        let prm = scene.params;
        let terrain = Arc::new(scene.terrain.clone());
        let bp = boundary_particles(
            &scene.obstacles,
            &terrain,
            scene.nodata_walls,
            scene.spacing,
            prm.h0 as f64,
            prm.kernel_kind(),
        );
        let bgrid = (!bp.pos.is_empty()).then(|| {
            let (lo, hi) = bounds(&prm, prm.h_max as f64);
            NeighbourGrid::build(&bp.pos, prm.h_max as f64, lo, hi)
        });
        let mut b = CpuBackend {
            prm,
            terrain: terrain.clone(),
            spacing: scene.spacing,
            // The guard's regions (the GPU backend takes its geometry table from here too);
            // the boundary particles above are sampled from the scene's obstacles either way.
            obstacles: if scene.spec.model.obstacle_guard {
                scene.obstacles.clone()
            } else {
                Vec::new()
            },
            outflows: scene.outflows.clone(),
            friction_zones: scene.friction_zones.clone(),
            bnd: Boundary {
                pos: bp.pos,
                volume: bp.volume,
                grid: bgrid,
            },
            parts: Particles::default(),
            clock: Clock::default(),
            emitter: Emitter::new(
                &scene.inflows,
                scene.seed,
                scene.spacing,
                &scene.obstacles,
                terrain.clone(),
                glam::DVec2::new(prm.width as f64, prm.height as f64),
            ),
            sheet: empty_sheet(&prm),
            fixed_dt: scene.spec.time.dt,
            allow_substep: scene.spec.time.substep,
            cell: prm.h0 as f64,
            note: None,
            balance: None,
            merge: None,
            rest_time: scene.rest_time(),
        };
        b.place_initial_water(scene);
        b.rebuild_sheet();
        b.density_pass();
        b.balance = b.balance_masses(scene)?;
        b.merge = b.scene_merge_rule();
        b.clock.vol_initial = b.volume();
        b.relax_rest_levels(0.0);
        b.forces_pass();
        b.note_peak_speed();
        Ok(b)
    }

    /// Raises `Clock::peak_speed` to the fastest sheet particle now (the initial state; each
    /// step's closing kick raises it as it goes).
    fn note_peak_speed(&mut self) {
        for i in 0..self.parts.pos.len() {
            if self.on_sheet(i) {
                self.clock.peak_speed = self.clock.peak_speed.max(self.parts.vel[i].length());
            }
        }
    }

    /// What mass balancing did to the initial water (None when no block asked for it).
    pub fn balance_report(&self) -> Option<&balance::BalanceReport> {
        self.balance.as_ref()
    }

    /// Appends a particle of mass `mass` and rest area `area` at depth `depth`.
    fn push_particle(&mut self, p: DVec2, v: DVec2, mass: f64, area: f64, depth: f64, z: f64) {
        self.parts.id.push(self.clock.next_id);
        self.clock.next_id += 1;
        self.parts.pos.push(p);
        self.parts.prev.push(p);
        self.parts.vel.push(v);
        self.parts.acc.push(DVec2::ZERO);
        self.parts.mass.push(mass);
        self.parts.rho.push(depth * self.prm.water_density as f64);
        self.parts.h.push(self.prm.h0 as f64);
        self.parts.omega.push(1.0);
        self.parts.z.push(z);
        self.parts.vz.push(0.0);
        self.parts.restraint.push(0.0);
        self.parts.area.push(area);
        self.parts.rest_level.push(f64::NAN);
    }

    fn volume(&self) -> f64 {
        self.parts.mass.iter().sum::<f64>() / self.prm.water_density as f64 + 0.0
    }

    fn on_sheet(&self, i: usize) -> bool {
        self.parts.z[i].is_nan()
    }

    /// Rebuilds the sheet (real particles + mirror ghosts) and its grid from current positions.
    fn rebuild_sheet(&mut self) {
        self.cell = grid_cell(sheet_hmax(&self.parts, self.prm.h0 as f64), &self.prm);
        self.rebuild_sheet_with(self.cell);
    }

    fn rebuild_sheet_with(&mut self, cell: f64) {
        let prm = &self.prm;
        let (w, hh) = (prm.width as f64, prm.height as f64);
        let mut s = empty_sheet(prm);
        for i in 0..self.parts.pos.len() {
            if self.on_sheet(i) {
                s.src.push(i as u32);
                s.pos.push(self.parts.pos[i]);
                s.flip.push(DVec2::ONE);
            }
        }
        s.n_real = s.src.len();
        // Mirror ghosts across closed edges (and their corners).
        let closed = |bit: u32| !prm.edge_open(bit);
        for k in 0..s.n_real {
            let i = s.src[k] as usize;
            let p = self.parts.pos[i];
            let mut xs: [Option<f64>; 2] = [None, None];
            let mut ys: [Option<f64>; 2] = [None, None];
            if closed(WEST) && p.x < cell {
                xs[0] = Some(-p.x);
            }
            if closed(EAST) && p.x > w - cell {
                xs[1] = Some(2.0 * w - p.x);
            }
            if closed(SOUTH) && p.y < cell {
                ys[0] = Some(-p.y);
            }
            if closed(NORTH) && p.y > hh - cell {
                ys[1] = Some(2.0 * hh - p.y);
            }
            for x in xs.iter().flatten() {
                s.src.push(i as u32);
                s.pos.push(DVec2::new(*x, p.y));
                s.flip.push(DVec2::new(-1.0, 1.0));
            }
            for y in ys.iter().flatten() {
                s.src.push(i as u32);
                s.pos.push(DVec2::new(p.x, *y));
                s.flip.push(DVec2::new(1.0, -1.0));
                for x in xs.iter().flatten() {
                    s.src.push(i as u32);
                    s.pos.push(DVec2::new(*x, *y));
                    s.flip.push(DVec2::new(-1.0, -1.0));
                }
            }
        }
        s.mass = s.src.iter().map(|&j| self.parts.mass[j as usize]).collect();
        // Only the surface-gradient form reads the bed per pair (the analytic one samples it once).
        if prm.bed().is_surface_gradient() {
            let beds: Vec<f64> = self
                .parts
                .pos
                .iter()
                .map(|&p| self.terrain.height_at(p))
                .collect();
            s.bed = s.src.iter().map(|&j| beds[j as usize]).collect();
        }
        let (lo, hi) = bounds(prm, cell);
        s.grid = NeighbourGrid::build(&s.pos, cell, lo, hi);
        self.sheet = s;
        self.copy_to_ghosts();
        self.copy_rest_levels();
    }

    /// Moves each sheet particle's rest level toward its level η_i by dt/τ (a particle without
    /// one takes η_i): once a step, before the forces (docs/architecture.md §4.6).
    fn relax_rest_levels(&mut self, dt: f64) {
        if self.rest_time == 0.0 {
            return;
        }
        let rw = self.prm.water_density as f64;
        let a = (dt / self.rest_time).min(1.0);
        for k in 0..self.sheet.n_real {
            let i = self.sheet.src[k] as usize;
            let eta = self.sheet.bed[k] + self.parts.rho[i] / rw;
            let level = &mut self.parts.rest_level[i];
            *level = if level.is_nan() {
                eta
            } else {
                *level + a * (eta - *level)
            };
        }
        self.copy_rest_levels();
    }

    fn copy_rest_levels(&mut self) {
        if self.rest_time > 0.0 {
            let levels = &self.parts.rest_level;
            self.sheet.rest_level = self.sheet.src.iter().map(|&j| levels[j as usize]).collect();
        }
    }

    /// Copies velocity, density, h and Ω from the real particles into the sheet (ghosts too).
    fn copy_to_ghosts(&mut self) {
        let s = &mut self.sheet;
        s.vel = s
            .src
            .iter()
            .zip(&s.flip)
            .map(|(&j, f)| self.parts.vel[j as usize] * *f)
            .collect();
        s.rho = s.src.iter().map(|&j| self.parts.rho[j as usize]).collect();
        s.h = s.src.iter().map(|&j| self.parts.h[j as usize]).collect();
        s.omega = s
            .src
            .iter()
            .map(|&j| self.parts.omega[j as usize])
            .collect();
    }

    fn density_pass(&mut self) {
        self.density_pass_pinning(&[]);
    }

    /// The density pass, with h held at `pinned[i]` where that is a number (mass balancing).
    fn density_pass_pinning(&mut self, pinned: &[f64]) {
        let cap = self.sheet.grid.cell_size();
        let (sheet, bnd, prm) = (&self.sheet, &self.bnd, &self.prm);
        let mut fixed = *prm;
        fixed.smoothing = crate::model::params::Smoothing::Fixed.code();
        let out: Vec<density::DensityOut> = (0..sheet.n_real)
            .into_par_iter()
            .map(|k| {
                let i = sheet.src[k] as usize;
                {
                    let q = density::Query {
                        pos: sheet.pos[k],
                        mass: sheet.mass[k],
                        h_prev: self.parts.h[i],
                        rho_prev: self.parts.rho[i],
                        area: self.parts.area[i],
                        h_cap: cap,
                    };
                    match pinned.get(i).copied().filter(|h| h.is_finite()) {
                        Some(h) => {
                            let mut at = fixed;
                            at.h0 = h as f32;
                            density::density(&q, &at, sheet, bnd)
                        }
                        None => density::density(&q, prm, sheet, bnd),
                    }
                }
            })
            .collect();
        let mut fill = vec![1.0; self.parts.pos.len()];
        for (k, d) in out.into_iter().enumerate() {
            let i = self.sheet.src[k] as usize;
            self.parts.rho[i] = d.rho;
            self.parts.h[i] = d.h;
            self.parts.omega[i] = d.omega;
            fill[i] = d.fill;
        }
        self.sheet.fill = self.sheet.src.iter().map(|&j| fill[j as usize]).collect();
        self.copy_to_ghosts();
    }

    fn forces_pass(&mut self) {
        let (sheet, bnd, prm, terrain) = (&self.sheet, &self.bnd, &self.prm, &self.terrain);
        let acc: Vec<DVec2> = (0..sheet.n_real)
            .into_par_iter()
            .map(|k| {
                let i = sheet.src[k] as usize;
                let me = forces::Me {
                    sheet_index: k,
                    pos: sheet.pos[k],
                    vel: sheet.vel[k],
                    rho: self.parts.rho[i],
                    h: self.parts.h[i],
                    omega: self.parts.omega[i],
                };
                forces::acceleration(&me, prm, sheet, bnd, terrain)
            })
            .collect();
        for (k, a) in acc.into_iter().enumerate() {
            self.parts.acc[self.sheet.src[k] as usize] = a;
        }
    }

    fn manning_at(&self, p: DVec2) -> f64 {
        self.friction_zones
            .iter()
            .rev()
            .find(|z| z.0.contains(p))
            .map_or(self.prm.manning as f64, |z| z.1)
    }

    /// The largest stable step now: C · min h/(c + |v|), and a quarter of √(h/|a|).
    pub fn stable_dt(&self) -> (f64, f64) {
        let g = self.prm.gravity as f64;
        let rw = self.prm.water_density as f64;
        let mut rate: f64 = 0.0; // max (c + |v|)/h
        let mut acc_dt = f64::INFINITY;
        let h0 = self.prm.h0 as f64;
        for i in 0..self.parts.pos.len() {
            if !self.on_sheet(i) {
                // Falling particles move at most C·h0 a step, so they meet the surface.
                rate = rate.max(
                    (self.parts.vel[i].length() + self.parts.vz[i].abs() + (g * h0).sqrt()) / h0,
                );
                continue;
            }
            let c = forces::wave_speed(g, self.parts.rho[i] / rw);
            rate = rate.max((c + self.parts.vel[i].length()) / self.parts.h[i]);
            let a = self.parts.acc[i].length();
            if a > 0.0 {
                acc_dt = acc_dt.min(0.25 * (self.parts.h[i] / a).sqrt());
            }
        }
        // Freshly emitted water must be resolved from its first step.
        rate = rate.max(self.emitter.rate(g, h0));
        let cfl = if rate > 0.0 {
            self.prm.cfl as f64 / rate
        } else {
            f64::INFINITY
        };
        (cfl.min(acc_dt), rate)
    }

    fn check(&self) -> Result<(), Instability> {
        let bad = |i: usize, q: &str, v: String| Instability {
            step: self.clock.step,
            t: self.clock.t,
            particle: self.parts.id[i],
            quantity: q.to_string(),
            value: v,
        };
        for i in 0..self.parts.pos.len() {
            if !self.parts.pos[i].is_finite() {
                return Err(bad(i, "position", format!("{:?}", self.parts.pos[i])));
            }
            if !self.parts.vel[i].is_finite() || self.parts.vel[i].length() > 1e4 {
                return Err(bad(i, "velocity", format!("{:?} m/s", self.parts.vel[i])));
            }
            if !(self.parts.rho[i].is_finite() && self.parts.rho[i] >= 0.0) {
                return Err(bad(i, "density", format!("{} kg/m²", self.parts.rho[i])));
            }
            if !self.parts.h[i].is_finite() {
                return Err(bad(i, "smoothing length", format!("{}", self.parts.h[i])));
            }
        }
        Ok(())
    }

    /// Removes the particles for which `gone` is true, keeping the order; counts outflow.
    fn remove(&mut self, gone: &[bool]) {
        if !gone.iter().any(|&g| g) {
            return;
        }
        let rw = self.prm.water_density as f64;
        for (i, &g) in gone.iter().enumerate() {
            if g {
                self.clock.vol_out += self.parts.mass[i] / rw;
                self.clock.removed += 1;
            }
        }
        let keep: Vec<bool> = gone.iter().map(|g| !g).collect();
        self.parts.retain(&keep);
    }

    fn emit(&mut self, dt: f64) {
        let rw = self.prm.water_density as f64;
        let t0 = self.clock.t;
        for f in 0..self.emitter.inflows.len() {
            let inflow = &self.emitter.inflows[f];
            let (vel, depth) = (inflow.velocity, inflow.emit_depth);
            self.emitter.pending[f] += inflow.hydrograph.volume(t0, t0 + dt);
            let q1 = inflow.hydrograph.discharge(t0 + dt);
            let vp = self.emitter.particle_volume(f, self.spacing);
            while self.emitter.pending[f] >= vp {
                let Some(p) = self.emitter.next_point(f) else {
                    break;
                };
                self.emitter.pending[f] -= vp;
                let p = p + vel * emitted_age(self.emitter.pending[f], q1, dt);
                self.clock.vol_in += vp;
                self.clock.emitted += 1;
                let area = self.spacing * self.spacing;
                self.push_particle(p, vel, rw * vp, area, depth, f64::NAN);
            }
        }
    }

    /// The scene's rule for overrun particles, from the masses of its initial water (after
    /// balancing) and of what its inflows emit.
    fn scene_merge_rule(&self) -> Option<merge::MergeRule> {
        let rw = self.prm.water_density as f64;
        let inflow = (0..self.emitter.inflows.len())
            .map(|f| rw * self.emitter.particle_volume(f, self.spacing));
        merge::MergeRule::for_masses(
            self.prm.merge_ratio as f64,
            self.parts.mass.iter().copied().chain(inflow),
            self.prm.gravity as f64,
            rw,
        )
    }

    /// One kick–drift–kick step of length dt.
    fn step_once(&mut self, dt: f64) -> Result<(), Instability> {
        let prm = self.prm;
        let g = prm.gravity as f64;
        let rw = prm.water_density as f64;
        // Overrun particles join their absorbers first, on the sheet the last step left.
        if let Some(rule) = self.merge {
            self.clock.merged += merge::absorb(&rule, &self.sheet, &mut self.parts);
        }
        let n = self.parts.pos.len();
        // Kick (half) with friction and the restraint; ballistic fall for airborne particles.
        for i in 0..n {
            if self.on_sheet(i) {
                let d = self.parts.rho[i] / rw;
                let mut v = self.parts.vel[i] + 0.5 * dt * self.parts.acc[i];
                if prm.friction_on != 0 {
                    v = integrate::manning(
                        v,
                        d,
                        self.manning_at(self.parts.pos[i]),
                        0.5 * dt,
                        &prm,
                    );
                }
                if prm.restraint_on != 0 {
                    let m = integrate::Motion {
                        v,
                        pos: self.parts.pos[i],
                        prev: self.parts.prev[i],
                        depth: d,
                        h: self.parts.h[i],
                    };
                    let (vr, mag) = integrate::restraint(&m, dt, &prm, &self.terrain);
                    v = vr;
                    self.parts.restraint[i] = mag;
                }
                self.parts.vel[i] = v;
            } else {
                self.parts.z[i] += self.parts.vz[i] * dt - 0.5 * g * dt * dt;
                self.parts.vz[i] -= g * dt;
            }
        }
        // Drift, with walls, obstacles, NoData cells and open edges.
        let clearance = integrate::GUARD_CLEARANCE * self.spacing;
        let mut gone = vec![false; n];
        for (i, gone) in gone.iter_mut().enumerate() {
            self.parts.prev[i] = self.parts.pos[i];
            let mut p = self.parts.pos[i] + self.parts.vel[i] * dt;
            let mut v = self.parts.vel[i];
            if !integrate::domain_edges(&mut p, &mut v, &prm) {
                *gone = true;
                continue;
            }
            // Pushed out of one obstacle into another (or the same one at a narrow notch), or
            // off the domain: back where it was, as at NoData.
            if integrate::push_out(&mut p, &mut v, &self.obstacles, clearance)
                && (!integrate::in_domain(p, &prm) || self.obstacles.iter().any(|o| o.contains(p)))
            {
                p = self.parts.pos[i];
                v = -v;
            }
            if self.terrain.is_nodata_at(p) {
                p = self.parts.pos[i];
                v = -v;
            }
            if self.outflows.iter().any(|o| o.contains(p)) {
                *gone = true;
            }
            self.parts.pos[i] = p;
            self.parts.vel[i] = v;
        }
        self.remove(&gone);
        // Falling water joins the sheet where it reaches the surface.
        for i in 0..self.parts.pos.len() {
            if !self.on_sheet(i) {
                let surface =
                    self.terrain.height_at(self.parts.pos[i]) + self.depth_point(self.parts.pos[i]);
                if self.parts.z[i] <= surface {
                    self.parts.z[i] = f64::NAN;
                    self.parts.vz[i] = 0.0;
                    self.parts.h[i] = prm.h0 as f64;
                    self.parts.rho[i] = self.parts.mass[i] / (self.spacing * self.spacing);
                }
            }
        }
        self.emit(dt);
        // New density and forces at the new positions; the kick's velocity is v(n+½).
        self.rebuild_sheet();
        self.density_pass();
        self.relax_rest_levels(dt);
        self.forces_pass();
        for i in 0..self.parts.pos.len() {
            if self.on_sheet(i) {
                let mut v = self.parts.vel[i] + 0.5 * dt * self.parts.acc[i];
                if prm.friction_on != 0 {
                    v = integrate::manning(
                        v,
                        self.parts.rho[i] / rw,
                        self.manning_at(self.parts.pos[i]),
                        0.5 * dt,
                        &prm,
                    );
                }
                self.parts.vel[i] = v;
                self.clock.peak_speed = self.clock.peak_speed.max(v.length());
            }
        }
        self.copy_to_ghosts();
        self.clock.t += dt;
        self.clock.step += 1;
        self.clock.dt_last = dt;
        self.check()
    }
}

fn bounds(prm: &SimParams, margin: f64) -> (DVec2, DVec2) {
    (
        DVec2::splat(-margin),
        DVec2::new(prm.width as f64 + margin, prm.height as f64 + margin),
    )
}

fn empty_sheet(prm: &SimParams) -> Sheet {
    let (lo, hi) = bounds(prm, prm.h0 as f64);
    Sheet {
        pos: vec![],
        vel: vec![],
        mass: vec![],
        rho: vec![],
        h: vec![],
        omega: vec![],
        fill: vec![],
        bed: vec![],
        rest_level: vec![],
        src: vec![],
        flip: vec![],
        n_real: 0,
        grid: NeighbourGrid::build(&[], prm.h0 as f64, lo, hi),
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> String {
        let base = format!("cpu (rayon, {} threads)", rayon::current_num_threads());
        match &self.note {
            Some(n) => format!("{base}; {n}"),
            None => base,
        }
    }

    fn notes(&self) -> Vec<String> {
        self.balance.as_ref().map(|b| b.lines()).unwrap_or_default()
    }

    fn time(&self) -> f64 {
        self.clock.t
    }

    fn steps(&self) -> u64 {
        self.clock.step
    }

    fn advance(&mut self, target: f64, max_steps: u64) -> Result<bool, Instability> {
        let mut taken = 0u64;
        while self.clock.t < target - 1e-12 * target.max(1.0) {
            if taken == max_steps {
                return Ok(false);
            }
            taken += 1;
            let (stable, rate) = self.stable_dt();
            let remaining = target - self.clock.t;
            let dt = match self.fixed_dt {
                Some(fixed) => {
                    if fixed > stable * 1.0000001 && !self.allow_substep {
                        return Err(Instability::fixed_dt_too_large(
                            self.clock.step,
                            self.clock.t,
                            self.fastest(),
                            fixed,
                            stable,
                        ));
                    }
                    let n = (fixed / stable).ceil().max(1.0);
                    (fixed / n).min(remaining)
                }
                None => {
                    let mut dt = stable.min(remaining);
                    // Avoid a sliver of a last step: split the remainder in two.
                    if dt < remaining && remaining < 1.5 * dt {
                        dt = 0.5 * remaining;
                    }
                    dt
                }
            };
            self.clock.cfl_last = dt * rate;
            if remaining - dt < 1e-12 * target.max(1.0) {
                let dt = remaining;
                self.step_once(dt)?;
                self.clock.t = target;
            } else {
                self.step_once(dt)?;
            }
        }
        Ok(true)
    }

    fn stats(&self) -> crate::error::Result<FrameStats> {
        Ok(self.frame_stats())
    }

    fn depth_field(&self, grid: &GridSpec) -> crate::error::Result<Vec<f64>> {
        Ok((0..grid.ny)
            .into_par_iter()
            .flat_map_iter(|j| (0..grid.nx).map(move |i| (i, j)))
            .map(|(i, j)| self.depth_point(grid.center(i, j)))
            .collect())
    }

    fn speed_field(&self, grid: &GridSpec) -> crate::error::Result<Vec<f64>> {
        Ok((0..grid.ny)
            .into_par_iter()
            .flat_map_iter(|j| (0..grid.nx).map(move |i| (i, j)))
            .map(|(i, j)| self.speed_point(grid.center(i, j)))
            .collect())
    }

    fn save_state(&self) -> crate::error::Result<Vec<u8>> {
        Ok(codec::encode(&SolverState::capture(
            self.clock,
            self.cell,
            &self.emitter,
            self.parts.clone(),
        )))
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let s = codec::decode(bytes, self.emitter.inflows.len())?;
        self.restore(s);
        Ok(())
    }

    fn depth_at(&self, points: &[DVec2]) -> crate::error::Result<Vec<f64>> {
        Ok(points.iter().map(|&p| self.depth_point(p)).collect())
    }

    fn snapshot(&self) -> crate::error::Result<Snapshot> {
        Ok(Snapshot {
            id: self.parts.id.clone(),
            pos: self.parts.pos.clone(),
            vel: self.parts.vel.clone(),
            mass: self.parts.mass.clone(),
            rho: self.parts.rho.clone(),
            h: self.parts.h.clone(),
            airborne: self.parts.z.iter().map(|z| !z.is_nan()).collect(),
        })
    }
}
