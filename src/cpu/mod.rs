//! The CPU reference backend (rayon): readable, deterministic, and the oracle that GPU passes are
//! tested against. Each module is the twin of one GPU pass: `grid` (sort), `density` (density and
//! smoothing length), `forces`, `integrate`, and the emission/removal and field code here.
//!
//! Particles are kept in a stable order (emission appends, removal compacts in order), so a run
//! is bit-identical from the same state whatever the thread count.

pub mod density;
pub mod forces;
pub mod grid;
pub mod integrate;
pub mod state;

use crate::backend::{Backend, FrameStats, Instability, Snapshot};
use crate::model::kernels::KernelKind;
use crate::model::params::{SimParams, EAST, NORTH, SOUTH, WEST};
use crate::model::rng;
use crate::scene::obstacles::boundary_particles;
use crate::scene::region::Region;
use crate::scene::terrain::Heightfield;
use crate::scene::{GridSpec, Inflow, Scene};
use glam::DVec2;
use grid::NeighbourGrid;
use rayon::prelude::*;
use std::collections::VecDeque;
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

struct InflowState {
    inflow: Inflow,
    /// Volume asked for but not yet emitted (less than one particle's).
    pending: f64,
    /// Points drawn from the random stream but not yet emitted, taken before new draws. Empty
    /// in a CPU run; a GPU checkpoint carries the points its device queue still held.
    queued: VecDeque<DVec2>,
}

pub struct CpuBackend {
    prm: SimParams,
    terrain: Arc<Heightfield>,
    spacing: f64,
    obstacles: Vec<Region>,
    outflows: Vec<Region>,
    inflows: Vec<InflowState>,
    friction_zones: Vec<(Region, f64)>,
    bnd: Boundary,
    // Particle state, one entry per particle.
    id: Vec<u32>,
    pos: Vec<DVec2>,
    prev: Vec<DVec2>,
    vel: Vec<DVec2>,
    acc: Vec<DVec2>,
    mass: Vec<f64>,
    rho: Vec<f64>,
    h: Vec<f64>,
    omega: Vec<f64>,
    /// Height above datum of a falling particle; NaN on the sheet.
    z: Vec<f64>,
    vz: Vec<f64>,
    restraint: Vec<f64>,
    sheet: Sheet,
    t: f64,
    step: u64,
    dt_last: f64,
    cfl_last: f64,
    next_id: u32,
    rng: u64,
    vol_initial: f64,
    vol_in: f64,
    vol_out: f64,
    emitted: u64,
    removed: u64,
    fixed_dt: Option<f64>,
    allow_substep: bool,
    /// Cell size of the current sheet grid (kept so a restored state rebuilds the same grid).
    cell: f64,
}

impl CpuBackend {
    pub fn new(scene: &Scene) -> CpuBackend {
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
            terrain,
            spacing: scene.spacing,
            obstacles: scene.obstacles.clone(),
            outflows: scene.outflows.clone(),
            inflows: scene
                .inflows
                .iter()
                .map(|f| InflowState {
                    inflow: f.clone(),
                    pending: 0.0,
                    queued: VecDeque::new(),
                })
                .collect(),
            friction_zones: scene.friction_zones.clone(),
            bnd: Boundary {
                pos: bp.pos,
                volume: bp.volume,
                grid: bgrid,
            },
            id: vec![],
            pos: vec![],
            prev: vec![],
            vel: vec![],
            acc: vec![],
            mass: vec![],
            rho: vec![],
            h: vec![],
            omega: vec![],
            z: vec![],
            vz: vec![],
            restraint: vec![],
            sheet: empty_sheet(&prm),
            t: 0.0,
            step: 0,
            dt_last: 0.0,
            cfl_last: 0.0,
            next_id: 0,
            rng: scene.seed ^ 0x5EED,
            vol_initial: 0.0,
            vol_in: 0.0,
            vol_out: 0.0,
            emitted: 0,
            removed: 0,
            fixed_dt: scene.spec.time.dt,
            allow_substep: scene.spec.time.substep,
            cell: prm.h0 as f64,
        };
        b.place_initial_water(scene);
        b.rebuild_sheet();
        b.density_pass();
        b.balance_masses(scene);
        b.vol_initial = b.volume();
        b.forces_pass();
        b
    }

    fn push_particle(&mut self, p: DVec2, v: DVec2, mass: f64, depth: f64, z: f64) {
        self.id.push(self.next_id);
        self.next_id += 1;
        self.pos.push(p);
        self.prev.push(p);
        self.vel.push(v);
        self.acc.push(DVec2::ZERO);
        self.mass.push(mass);
        self.rho.push(depth * self.prm.water_density as f64);
        self.h.push(self.prm.h0 as f64);
        self.omega.push(1.0);
        self.z.push(z);
        self.vz.push(0.0);
        self.restraint.push(0.0);
    }

    fn blocked(&self, p: DVec2) -> bool {
        let (w, h) = (self.prm.width as f64, self.prm.height as f64);
        p.x < 0.0
            || p.y < 0.0
            || p.x > w
            || p.y > h
            || self.obstacles.iter().any(|o| o.contains(p))
            || self.terrain.is_nodata_at(p)
    }

    fn place_initial_water(&mut self, scene: &Scene) {
        let dx = self.spacing;
        let rw = self.prm.water_density as f64;
        for wb in &scene.water {
            let (lo, hi) = wb.region.bbox();
            // Lattice aligned to the global grid of spacing dx, at cell centres.
            let i0 = (lo.x / dx).floor() as i64;
            let j0 = (lo.y / dx).floor() as i64;
            let i1 = (hi.x / dx).ceil() as i64;
            let j1 = (hi.y / dx).ceil() as i64;
            for j in j0..j1 {
                for i in i0..i1 {
                    let p = DVec2::new((i as f64 + 0.5) * dx, (j as f64 + 0.5) * dx);
                    if !wb.region.contains(p) || self.blocked(p) {
                        continue;
                    }
                    let bed = self.terrain.height_at(p);
                    let d = wb.depth.at(p, bed);
                    if d <= 1e-9 {
                        continue;
                    }
                    let z = if wb.drop_height > 0.0 {
                        bed + d + wb.drop_height
                    } else {
                        f64::NAN
                    };
                    self.push_particle(p, wb.velocity, rw * d * dx * dx, d, z);
                }
            }
        }
    }

    /// For `balance = true` blocks: scale the masses until the SPH depth equals the stated
    /// depth at each particle (a lake at rest starts at rest).
    fn balance_masses(&mut self, scene: &Scene) {
        let rw = self.prm.water_density as f64;
        let targets: Vec<Option<f64>> = self
            .pos
            .iter()
            .map(|&p| {
                scene
                    .water
                    .iter()
                    .find(|w| w.balance && w.region.contains(p))
                    .map(|w| w.depth.at(p, self.terrain.height_at(p)) * rw)
            })
            .collect();
        if targets.iter().all(Option::is_none) {
            return;
        }
        for _ in 0..200 {
            let mut worst: f64 = 0.0;
            for (i, t) in targets.iter().enumerate() {
                if let Some(t) = t {
                    let r = t / self.rho[i];
                    worst = worst.max((r - 1.0).abs());
                    self.mass[i] *= r;
                }
            }
            self.rebuild_sheet();
            self.density_pass();
            if worst < 1e-13 {
                break;
            }
        }
    }

    fn volume(&self) -> f64 {
        self.mass.iter().sum::<f64>() / self.prm.water_density as f64 + 0.0
    }

    fn on_sheet(&self, i: usize) -> bool {
        self.z[i].is_nan()
    }

    /// Rebuilds the sheet (real particles + mirror ghosts) and its grid from current positions.
    fn rebuild_sheet(&mut self) {
        let prm = &self.prm;
        let hmax_now = (0..self.pos.len())
            .filter(|&i| self.on_sheet(i))
            .map(|i| self.h[i])
            .fold(prm.h0 as f64, f64::max);
        self.cell = (1.25 * hmax_now).clamp(prm.h0 as f64, prm.h_max as f64);
        self.rebuild_sheet_with(self.cell);
    }

    fn rebuild_sheet_with(&mut self, cell: f64) {
        let prm = &self.prm;
        let (w, hh) = (prm.width as f64, prm.height as f64);
        let mut s = empty_sheet(prm);
        for i in 0..self.pos.len() {
            if self.on_sheet(i) {
                s.src.push(i as u32);
                s.pos.push(self.pos[i]);
                s.flip.push(DVec2::ONE);
            }
        }
        s.n_real = s.src.len();
        // Mirror ghosts across closed edges (and their corners).
        let closed = |bit: u32| !prm.edge_open(bit);
        for k in 0..s.n_real {
            let i = s.src[k] as usize;
            let p = self.pos[i];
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
        s.mass = s.src.iter().map(|&j| self.mass[j as usize]).collect();
        let (lo, hi) = bounds(prm, cell);
        s.grid = NeighbourGrid::build(&s.pos, cell, lo, hi);
        self.sheet = s;
        self.copy_to_ghosts();
    }

    /// Copies velocity, density, h and Ω from the real particles into the sheet (ghosts too).
    fn copy_to_ghosts(&mut self) {
        let s = &mut self.sheet;
        s.vel = s
            .src
            .iter()
            .zip(&s.flip)
            .map(|(&j, f)| self.vel[j as usize] * *f)
            .collect();
        s.rho = s.src.iter().map(|&j| self.rho[j as usize]).collect();
        s.h = s.src.iter().map(|&j| self.h[j as usize]).collect();
        s.omega = s.src.iter().map(|&j| self.omega[j as usize]).collect();
    }

    fn density_pass(&mut self) {
        let cap = self.sheet.grid.cell_size();
        let (sheet, bnd, prm) = (&self.sheet, &self.bnd, &self.prm);
        let out: Vec<density::DensityOut> = (0..sheet.n_real)
            .into_par_iter()
            .map(|k| {
                let i = sheet.src[k] as usize;
                {
                    let q = density::Query {
                        pos: sheet.pos[k],
                        mass: sheet.mass[k],
                        h_prev: self.h[i],
                        rho_prev: self.rho[i],
                        h_cap: cap,
                    };
                    density::density(&q, prm, sheet, bnd)
                }
            })
            .collect();
        for (k, d) in out.into_iter().enumerate() {
            let i = self.sheet.src[k] as usize;
            self.rho[i] = d.rho;
            self.h[i] = d.h;
            self.omega[i] = d.omega;
        }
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
                    rho: self.rho[i],
                    h: self.h[i],
                    omega: self.omega[i],
                };
                forces::acceleration(&me, prm, sheet, bnd, terrain)
            })
            .collect();
        for (k, a) in acc.into_iter().enumerate() {
            self.acc[self.sheet.src[k] as usize] = a;
        }
    }

    fn manning_at(&self, p: DVec2) -> f64 {
        self.friction_zones
            .iter()
            .rev()
            .find(|z| z.0.contains(p))
            .map_or(self.prm.manning as f64, |z| z.1)
    }

    /// Sheet depth at a point: Σ_j m_j W(x − x_j, h_j) / ρw.
    fn depth_point(&self, p: DVec2) -> f64 {
        let s = &self.sheet;
        let k = self.prm.kernel_kind();
        let mut d = 0.0;
        s.grid.for_each_near(p, |j| {
            let r = p.distance(s.pos[j]);
            if r < s.h[j] {
                d += s.mass[j] * k.w(r, s.h[j]);
            }
        });
        d / self.prm.water_density as f64
    }

    /// Σ m_j |v_j| W / Σ m_j W at a point: the speed of the water there.
    fn speed_point(&self, p: DVec2) -> f64 {
        let s = &self.sheet;
        let k = self.prm.kernel_kind();
        let (mut num, mut den) = (0.0, 0.0);
        s.grid.for_each_near(p, |j| {
            let r = p.distance(s.pos[j]);
            if r < s.h[j] {
                let w = s.mass[j] * k.w(r, s.h[j]);
                num += w * s.vel[j].length();
                den += w;
            }
        });
        if den > self.prm.wet_depth as f64 * self.prm.water_density as f64 {
            num / den
        } else {
            0.0
        }
    }

    /// The largest stable step now: C · min h/(c + |v|), and a quarter of √(h/|a|).
    pub fn stable_dt(&self) -> (f64, f64) {
        let g = self.prm.gravity as f64;
        let rw = self.prm.water_density as f64;
        let mut rate: f64 = 0.0; // max (c + |v|)/h
        let mut acc_dt = f64::INFINITY;
        let h0 = self.prm.h0 as f64;
        for i in 0..self.pos.len() {
            if !self.on_sheet(i) {
                // Falling particles move at most C·h0 a step, so they meet the surface.
                rate = rate.max((self.vel[i].length() + self.vz[i].abs() + (g * h0).sqrt()) / h0);
                continue;
            }
            let c = forces::wave_speed(g, self.rho[i] / rw);
            rate = rate.max((c + self.vel[i].length()) / self.h[i]);
            let a = self.acc[i].length();
            if a > 0.0 {
                acc_dt = acc_dt.min(0.25 * (self.h[i] / a).sqrt());
            }
        }
        // Freshly emitted water must be resolved from its first step.
        for f in &self.inflows {
            rate = rate.max(((g * f.inflow.emit_depth).sqrt() + f.inflow.velocity.length()) / h0);
        }
        let cfl = if rate > 0.0 {
            self.prm.cfl as f64 / rate
        } else {
            f64::INFINITY
        };
        (cfl.min(acc_dt), rate)
    }

    fn check(&self) -> Result<(), Instability> {
        let bad = |i: usize, q: &str, v: String| Instability {
            step: self.step,
            t: self.t,
            particle: self.id[i],
            quantity: q.to_string(),
            value: v,
        };
        for i in 0..self.pos.len() {
            if !self.pos[i].is_finite() {
                return Err(bad(i, "position", format!("{:?}", self.pos[i])));
            }
            if !self.vel[i].is_finite() || self.vel[i].length() > 1e4 {
                return Err(bad(i, "velocity", format!("{:?} m/s", self.vel[i])));
            }
            if !(self.rho[i].is_finite() && self.rho[i] >= 0.0) {
                return Err(bad(i, "density", format!("{} kg/m²", self.rho[i])));
            }
            if !self.h[i].is_finite() {
                return Err(bad(i, "smoothing length", format!("{}", self.h[i])));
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
                self.vol_out += self.mass[i] / rw;
                self.removed += 1;
            }
        }
        macro_rules! compact {
            ($($v:ident),*) => {$(
                let mut k = 0;
                self.$v.retain(|_| { let keep = !gone[k]; k += 1; keep });
            )*};
        }
        compact!(id, pos, prev, vel, acc, mass, rho, h, omega, z, vz, restraint);
    }

    /// Rejection-samples a free point of inflow `f`'s region (64 tries) from the run's random
    /// stream. The GPU backend draws its emission queue from the same sampler.
    pub fn sample_emission_point(&mut self, f: usize) -> Option<DVec2> {
        let reg = &self.inflows[f].inflow.region;
        let (lo, hi) = reg.bbox();
        for _ in 0..64 {
            let q = lo
                + (hi - lo) * DVec2::new(rng::uniform(&mut self.rng), rng::uniform(&mut self.rng));
            if reg.contains(q) && !self.blocked(q) {
                return Some(q);
            }
        }
        None
    }

    fn emit(&mut self, dt: f64) {
        let a = self.spacing * self.spacing;
        let rw = self.prm.water_density as f64;
        let t0 = self.t;
        for f in 0..self.inflows.len() {
            let (vp, vel) = {
                let st = &mut self.inflows[f];
                st.pending += st.inflow.hydrograph.volume(t0, t0 + dt);
                (st.inflow.emit_depth * a, st.inflow.velocity)
            };
            while self.inflows[f].pending >= vp {
                let queued = self.inflows[f].queued.pop_front();
                let Some(p) = queued.or_else(|| self.sample_emission_point(f)) else {
                    break;
                };
                self.inflows[f].pending -= vp;
                self.vol_in += vp;
                self.emitted += 1;
                let d = self.inflows[f].inflow.emit_depth;
                self.push_particle(p, vel, rw * vp, d, f64::NAN);
            }
        }
    }

    /// One kick–drift–kick step of length dt.
    fn step_once(&mut self, dt: f64) -> Result<(), Instability> {
        let prm = self.prm;
        let g = prm.gravity as f64;
        let rw = prm.water_density as f64;
        let n = self.pos.len();
        // Kick (half) with friction and the restraint; ballistic fall for airborne particles.
        for i in 0..n {
            if self.on_sheet(i) {
                let d = self.rho[i] / rw;
                let mut v = self.vel[i] + 0.5 * dt * self.acc[i];
                if prm.friction_on != 0 {
                    v = integrate::manning(v, d, self.manning_at(self.pos[i]), 0.5 * dt, &prm);
                }
                if prm.restraint_on != 0 {
                    let m = integrate::Motion {
                        v,
                        pos: self.pos[i],
                        prev: self.prev[i],
                        depth: d,
                        h: self.h[i],
                    };
                    let (vr, mag) = integrate::restraint(&m, dt, &prm, &self.terrain);
                    v = vr;
                    self.restraint[i] = mag;
                }
                self.vel[i] = v;
            } else {
                self.z[i] += self.vz[i] * dt - 0.5 * g * dt * dt;
                self.vz[i] -= g * dt;
            }
        }
        // Drift, with walls, obstacles, NoData cells and open edges.
        let margin = 0.05 * self.spacing;
        let mut gone = vec![false; n];
        for (i, gone) in gone.iter_mut().enumerate() {
            self.prev[i] = self.pos[i];
            let mut p = self.pos[i] + self.vel[i] * dt;
            let mut v = self.vel[i];
            if !integrate::domain_edges(&mut p, &mut v, &prm) {
                *gone = true;
                continue;
            }
            integrate::push_out(&mut p, &mut v, &self.obstacles, margin);
            if self.terrain.is_nodata_at(p) {
                p = self.pos[i];
                v = -v;
            }
            if self.outflows.iter().any(|o| o.contains(p)) {
                *gone = true;
            }
            self.pos[i] = p;
            self.vel[i] = v;
        }
        self.remove(&gone);
        // Falling water joins the sheet where it reaches the surface.
        for i in 0..self.pos.len() {
            if !self.on_sheet(i) {
                let surface = self.terrain.height_at(self.pos[i]) + self.depth_point(self.pos[i]);
                if self.z[i] <= surface {
                    self.z[i] = f64::NAN;
                    self.vz[i] = 0.0;
                    self.h[i] = prm.h0 as f64;
                    self.rho[i] = self.mass[i] / (self.spacing * self.spacing);
                }
            }
        }
        self.emit(dt);
        // New density and forces at the new positions; the kick's velocity is v(n+½).
        self.rebuild_sheet();
        self.density_pass();
        self.forces_pass();
        for i in 0..self.pos.len() {
            if self.on_sheet(i) {
                let mut v = self.vel[i] + 0.5 * dt * self.acc[i];
                if prm.friction_on != 0 {
                    v = integrate::manning(
                        v,
                        self.rho[i] / rw,
                        self.manning_at(self.pos[i]),
                        0.5 * dt,
                        &prm,
                    );
                }
                self.vel[i] = v;
            }
        }
        self.copy_to_ghosts();
        self.t += dt;
        self.step += 1;
        self.dt_last = dt;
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
        src: vec![],
        flip: vec![],
        n_real: 0,
        grid: NeighbourGrid::build(&[], prm.h0 as f64, lo, hi),
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> String {
        format!("cpu (rayon, {} threads)", rayon::current_num_threads())
    }

    fn time(&self) -> f64 {
        self.t
    }

    fn steps(&self) -> u64 {
        self.step
    }

    fn advance(&mut self, target: f64, max_steps: u64) -> Result<bool, Instability> {
        let mut taken = 0u64;
        while self.t < target - 1e-12 * target.max(1.0) {
            if taken == max_steps {
                return Ok(false);
            }
            taken += 1;
            let (stable, rate) = self.stable_dt();
            let remaining = target - self.t;
            let dt = match self.fixed_dt {
                Some(fixed) => {
                    if fixed > stable * 1.0000001 && !self.allow_substep {
                        return Err(Instability {
                            step: self.step,
                            t: self.t,
                            particle: self.fastest(),
                            quantity: "CFL bound (fixed dt too large)".into(),
                            value: format!("dt = {fixed} s > stable {stable:.4e} s; set time.substep = true or lower time.dt"),
                        });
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
            self.cfl_last = dt * rate;
            if remaining - dt < 1e-12 * target.max(1.0) {
                let dt = remaining;
                self.step_once(dt)?;
                self.t = target;
            } else {
                self.step_once(dt)?;
            }
        }
        Ok(true)
    }

    fn stats(&self) -> crate::error::Result<FrameStats> {
        let rw = self.prm.water_density as f64;
        let g = self.prm.gravity as f64;
        let a = self.spacing * self.spacing;
        let wet = self.prm.wet_depth as f64 * rw;
        let mut st = FrameStats {
            t: self.t,
            step: self.step,
            dt: self.dt_last,
            emitted: self.emitted,
            removed: self.removed,
            volume_initial: self.vol_initial,
            volume_in: self.vol_in,
            volume_out: self.vol_out,
            cfl: self.cfl_last,
            neighbours_min: u32::MAX,
            rho_ratio_min: f64::INFINITY,
            rho_ratio_max: 0.0,
            ..Default::default()
        };
        let (mut sum, mut sum2, mut nwet) = (0.0, 0.0, 0usize);
        let mut speeds = Vec::new();
        let mut nsum = 0u64;
        for i in 0..self.pos.len() {
            let bad =
                !(self.pos[i].is_finite() && self.vel[i].is_finite() && self.rho[i].is_finite());
            st.nan_count += bad as u64;
            let v2 = self.vel[i].length_squared();
            let bed = self.terrain.height_at(self.pos[i]);
            if !self.on_sheet(i) {
                st.airborne += 1;
                st.energy += self.mass[i] * (0.5 * (v2 + self.vz[i] * self.vz[i]) + g * self.z[i]);
                continue;
            }
            st.active += 1;
            let d = self.rho[i] / rw;
            st.energy += self.mass[i] * (0.5 * v2 + g * (bed + 0.5 * d));
            st.max_speed = st.max_speed.max(v2.sqrt());
            if self.rho[i] > wet {
                sum += self.rho[i];
                sum2 += self.rho[i] * self.rho[i];
                nwet += 1;
                speeds.push(v2.sqrt());
                st.restraint_mean += self.restraint[i];
                st.restraint_max = st.restraint_max.max(self.restraint[i]);
                let r0 = self.mass[i] / a;
                st.rho_ratio_min = st.rho_ratio_min.min(self.rho[i] / r0);
                st.rho_ratio_max = st.rho_ratio_max.max(self.rho[i] / r0);
            }
        }
        let counts: Vec<u32> = (0..self.sheet.n_real)
            .into_par_iter()
            .map(|k| {
                density::neighbour_count(
                    self.sheet.pos[k],
                    self.h[self.sheet.src[k] as usize],
                    &self.sheet,
                )
            })
            .collect();
        for &c in &counts {
            st.neighbours_min = st.neighbours_min.min(c);
            st.neighbours_max = st.neighbours_max.max(c);
            nsum += c as u64;
        }
        if counts.is_empty() {
            st.neighbours_min = 0;
        } else {
            st.neighbours_mean = nsum as f64 / counts.len() as f64;
        }
        if nwet > 0 {
            let mean = sum / nwet as f64;
            st.density_spread = ((sum2 / nwet as f64 - mean * mean).max(0.0)).sqrt() / mean;
            st.restraint_mean /= nwet as f64;
            speeds.sort_by(f64::total_cmp);
            st.p99_speed = speeds[((speeds.len() - 1) as f64 * 0.99).round() as usize];
        } else {
            st.rho_ratio_min = 0.0;
        }
        st.volume = self.volume();
        let expected = self.vol_initial + self.vol_in - self.vol_out;
        st.ledger_error =
            (st.volume - expected).abs() / (self.vol_initial + self.vol_in).max(1e-300);
        Ok(st)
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
        let mut w = state::Writer(state::MAGIC.to_vec());
        for v in [
            self.t,
            self.dt_last,
            self.cfl_last,
            self.vol_initial,
            self.vol_in,
            self.vol_out,
            self.cell,
        ] {
            w.f64(v);
        }
        for v in [
            self.step,
            self.next_id as u64,
            self.rng,
            self.emitted,
            self.removed,
        ] {
            w.u64(v);
        }
        w.f64s(&self.inflows.iter().map(|f| f.pending).collect::<Vec<_>>());
        for f in &self.inflows {
            w.vec2s(&f.queued.iter().copied().collect::<Vec<_>>());
        }
        w.u32s(&self.id);
        for v in [&self.pos, &self.prev, &self.vel, &self.acc] {
            w.vec2s(v);
        }
        for v in [
            &self.mass,
            &self.rho,
            &self.h,
            &self.omega,
            &self.z,
            &self.vz,
            &self.restraint,
        ] {
            w.f64s(v);
        }
        Ok(w.0)
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = state::Reader::new(bytes)?;
        let mut f = [0.0; 7];
        for v in f.iter_mut() {
            *v = r.f64()?;
        }
        [
            self.t,
            self.dt_last,
            self.cfl_last,
            self.vol_initial,
            self.vol_in,
            self.vol_out,
            self.cell,
        ] = f;
        self.step = r.u64()?;
        self.next_id = r.u64()? as u32;
        self.rng = r.u64()?;
        self.emitted = r.u64()?;
        self.removed = r.u64()?;
        let pending = r.f64s()?;
        if pending.len() != self.inflows.len() {
            return Err(format!(
                "checkpoint has {} inflows, the scene {}",
                pending.len(),
                self.inflows.len()
            ));
        }
        for (f, p) in self.inflows.iter_mut().zip(pending) {
            f.pending = p;
        }
        for f in self.inflows.iter_mut() {
            f.queued = r.vec2s()?.into();
        }
        self.id = r.u32s()?;
        self.pos = r.vec2s()?;
        self.prev = r.vec2s()?;
        self.vel = r.vec2s()?;
        self.acc = r.vec2s()?;
        self.mass = r.f64s()?;
        self.rho = r.f64s()?;
        self.h = r.f64s()?;
        self.omega = r.f64s()?;
        self.z = r.f64s()?;
        self.vz = r.f64s()?;
        self.restraint = r.f64s()?;
        r.done()?;
        let n = self.id.len();
        let lens = [
            self.pos.len(),
            self.prev.len(),
            self.vel.len(),
            self.acc.len(),
            self.mass.len(),
            self.rho.len(),
            self.h.len(),
            self.omega.len(),
            self.z.len(),
            self.vz.len(),
            self.restraint.len(),
        ];
        if lens.iter().any(|&l| l != n) {
            return Err("checkpoint arrays disagree in length".into());
        }
        self.rebuild_sheet_with(self.cell);
        Ok(())
    }

    fn depth_at(&self, points: &[DVec2]) -> crate::error::Result<Vec<f64>> {
        Ok(points.iter().map(|&p| self.depth_point(p)).collect())
    }

    fn snapshot(&self) -> crate::error::Result<Snapshot> {
        Ok(Snapshot {
            id: self.id.clone(),
            pos: self.pos.clone(),
            vel: self.vel.clone(),
            mass: self.mass.clone(),
            rho: self.rho.clone(),
            h: self.h.clone(),
            airborne: self.z.iter().map(|z| !z.is_nan()).collect(),
        })
    }
}

/// Everything kept per particle, in particle order: what the GPU backend uploads and downloads,
/// so that both backends share one initial state, one emission sampler and one checkpoint format.
#[derive(Debug, Clone, Default)]
pub struct Particles {
    pub id: Vec<u32>,
    pub pos: Vec<DVec2>,
    pub prev: Vec<DVec2>,
    pub vel: Vec<DVec2>,
    pub acc: Vec<DVec2>,
    pub mass: Vec<f64>,
    pub rho: Vec<f64>,
    pub h: Vec<f64>,
    pub omega: Vec<f64>,
    /// Height of a falling particle; NaN on the sheet.
    pub z: Vec<f64>,
    pub vz: Vec<f64>,
    pub restraint: Vec<f64>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.id.len()
    }
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
}

/// The non-particle part of the solver state (time, counters, ledger).
#[derive(Debug, Clone, Copy, Default)]
pub struct Clock {
    pub t: f64,
    pub step: u64,
    pub dt_last: f64,
    pub cfl_last: f64,
    pub vol_initial: f64,
    pub vol_in: f64,
    pub vol_out: f64,
    pub emitted: u64,
    pub removed: u64,
}

impl CpuBackend {
    /// Moves the particles out (leaving none), e.g. to upload them to the GPU.
    pub fn take_particles(&mut self) -> Particles {
        let p = Particles {
            id: std::mem::take(&mut self.id),
            pos: std::mem::take(&mut self.pos),
            prev: std::mem::take(&mut self.prev),
            vel: std::mem::take(&mut self.vel),
            acc: std::mem::take(&mut self.acc),
            mass: std::mem::take(&mut self.mass),
            rho: std::mem::take(&mut self.rho),
            h: std::mem::take(&mut self.h),
            omega: std::mem::take(&mut self.omega),
            z: std::mem::take(&mut self.z),
            vz: std::mem::take(&mut self.vz),
            restraint: std::mem::take(&mut self.restraint),
        };
        self.sheet = empty_sheet(&self.prm);
        p
    }

    /// Replaces the particles (e.g. downloaded from the GPU) and rebuilds the sheet.
    pub fn set_particles(&mut self, p: Particles) {
        self.id = p.id;
        self.pos = p.pos;
        self.prev = p.prev;
        self.vel = p.vel;
        self.acc = p.acc;
        self.mass = p.mass;
        self.rho = p.rho;
        self.h = p.h;
        self.omega = p.omega;
        self.z = p.z;
        self.vz = p.vz;
        self.restraint = p.restraint;
        self.rebuild_sheet();
    }

    pub fn clock(&self) -> Clock {
        Clock {
            t: self.t,
            step: self.step,
            dt_last: self.dt_last,
            cfl_last: self.cfl_last,
            vol_initial: self.vol_initial,
            vol_in: self.vol_in,
            vol_out: self.vol_out,
            emitted: self.emitted,
            removed: self.removed,
        }
    }

    pub fn set_clock(&mut self, c: Clock) {
        self.t = c.t;
        self.step = c.step;
        self.dt_last = c.dt_last;
        self.cfl_last = c.cfl_last;
        self.vol_initial = c.vol_initial;
        self.vol_in = c.vol_in;
        self.vol_out = c.vol_out;
        self.emitted = c.emitted;
        self.removed = c.removed;
    }

    /// Inflow volume asked for but not yet emitted, per inflow.
    pub fn inflow_pending(&self) -> Vec<f64> {
        self.inflows.iter().map(|f| f.pending).collect()
    }

    pub fn set_inflow_pending(&mut self, pending: &[f64]) {
        for (f, p) in self.inflows.iter_mut().zip(pending) {
            f.pending = *p;
        }
    }

    /// The emission points each inflow has drawn ahead (see [`InflowState::queued`]).
    pub fn set_emission_queues(&mut self, queues: &[VecDeque<DVec2>]) {
        for (f, q) in self.inflows.iter_mut().zip(queues) {
            f.queued.clone_from(q);
        }
    }

    pub fn take_emission_queues(&mut self) -> Vec<VecDeque<DVec2>> {
        self.inflows
            .iter_mut()
            .map(|f| std::mem::take(&mut f.queued))
            .collect()
    }

    /// The id the next emitted particle gets.
    pub fn next_id(&self) -> u32 {
        self.next_id
    }

    pub fn set_next_id(&mut self, id: u32) {
        self.next_id = id;
    }

    /// The fastest rate (c + |v|)/h0 of freshly emitted water, which bounds dt from the start.
    pub fn emission_rate(&self) -> f64 {
        let g = self.prm.gravity as f64;
        let h0 = self.prm.h0 as f64;
        self.inflows
            .iter()
            .map(|f| ((g * f.inflow.emit_depth).sqrt() + f.inflow.velocity.length()) / h0)
            .fold(0.0, f64::max)
    }

    /// Boundary particles (position, Akinci volume).
    pub fn boundary(&self) -> (&[DVec2], &[f64]) {
        (&self.bnd.pos, &self.bnd.volume)
    }

    /// Obstacle, outflow and friction-zone regions, as the scene gave them.
    pub fn regions(&self) -> (&[Region], &[Region], &[(Region, f64)]) {
        (&self.obstacles, &self.outflows, &self.friction_zones)
    }

    pub fn terrain(&self) -> &Heightfield {
        &self.terrain
    }

    pub fn spacing(&self) -> f64 {
        self.spacing
    }

    /// The time-step rule: a fixed dt (if any) and whether it may be sub-stepped.
    pub fn dt_rule(&self) -> (Option<f64>, bool) {
        (self.fixed_dt, self.allow_substep)
    }

    fn fastest(&self) -> u32 {
        (0..self.pos.len())
            .max_by(|&a, &b| self.vel[a].length().total_cmp(&self.vel[b].length()))
            .map_or(0, |i| self.id[i])
    }

    pub fn params(&self) -> &SimParams {
        &self.prm
    }

    /// Boundary particles (for tests and `check`).
    pub fn boundary_count(&self) -> usize {
        self.bnd.pos.len()
    }

    pub fn kernel(&self) -> KernelKind {
        self.prm.kernel_kind()
    }
}
