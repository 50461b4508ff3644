//! The solver state both backends share, independent of either: the particles, the clock and
//! ledger, the emission state (pattern positions, pending volumes, points drawn ahead), and the
//! checkpoint codec that writes them. The CPU backend steps this state in f64; the GPU backend
//! uploads it, steps its own f32 copy and downloads it again for checkpoints, so a checkpoint
//! of either resumes on either.

pub mod codec;
pub mod emission;

use glam::DVec2;

pub use emission::Emitter;

/// Everything kept per particle, in particle order.
#[derive(Debug, Clone, Default, PartialEq)]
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
    /// Height above datum of a falling particle; NaN on the sheet.
    pub z: Vec<f64>,
    pub vz: Vec<f64>,
    pub restraint: Vec<f64>,
    /// Rest area A_i (m²): the bed area the particle covers at its rest density ρ0_i = m_i/A_i,
    /// which sets its smoothing length h = h0 (ρ0_i/ρ_i)^½ (paper eq 10). Δx² as placed or
    /// emitted; m_i/ρ_i after a lake is balanced (`cpu::balance`), so h stays h0 at rest.
    pub area: Vec<f64>,
    /// Rest level η̂_i (m) of a sheet particle: its level η_i relaxed over `model.rest_time`
    /// (docs/architecture.md §4.6, the still-water form); NaN until the particle's first forces
    /// evaluation on the sheet, and for falling water.
    pub rest_level: Vec<f64>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.id.len()
    }
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
    /// Whether particle `i` is on the water sheet (not falling).
    pub fn on_sheet(&self, i: usize) -> bool {
        self.z[i].is_nan()
    }

    /// Keeps the particles for which `keep` is true, in order.
    pub fn retain(&mut self, keep: &[bool]) {
        macro_rules! compact {
            ($($v:ident),*) => {$( retain_marked(&mut self.$v, keep); )*};
        }
        compact!(id, pos, prev, vel, acc, mass, rho, h, omega, z, vz, restraint, area, rest_level);
    }

    /// The lengths of every array agree.
    pub fn consistent(&self) -> bool {
        let n = self.id.len();
        [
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
            self.area.len(),
            self.rest_level.len(),
        ]
        .iter()
        .all(|&l| l == n)
    }
}

/// Keeps the entries of `v` that `keep` marks, in order (`keep` has one flag per entry).
pub fn retain_marked<T>(v: &mut Vec<T>, keep: &[bool]) {
    let mut k = 0;
    v.retain(|_| {
        let kept = keep[k];
        k += 1;
        kept
    });
}

/// The non-particle part of the solver state: time, counters and the volume ledger.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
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
    /// Particles absorbed by heavier ones that overran them (`cpu::merge`).
    pub merged: u64,
    /// The fastest sheet particle in the initial state and at the end of every step since
    /// (m/s): what frames sample, without the gaps between them.
    pub peak_speed: f64,
    /// The id the next particle gets.
    pub next_id: u32,
}

impl Clock {
    /// The volume ledger: |current − (initial + in − out)| / (initial + in).
    pub fn ledger_error(&self, volume: f64) -> f64 {
        let expected = self.vol_initial + self.vol_in - self.vol_out;
        (volume - expected).abs() / (self.vol_initial + self.vol_in).max(1e-300)
    }
}

impl SolverState {
    /// The state of a backend: its clock, grid cell and particles, and the emission state.
    pub fn capture(clock: Clock, cell: f64, emitter: &Emitter, particles: Particles) -> Self {
        SolverState {
            clock,
            cell,
            drawn: emitter.drawn.clone(),
            pending: emitter.pending.clone(),
            queued: emitter
                .queued
                .iter()
                .map(|q| q.iter().copied().collect())
                .collect(),
            particles,
        }
    }

    /// Gives the emission state back to `emitter` (the points drawn ahead come first, then
    /// the pattern continues after them) and returns the rest.
    pub fn release(self, emitter: &mut Emitter) -> (Clock, f64, Particles) {
        emitter.drawn = self.drawn;
        emitter.pending = self.pending;
        emitter.queued = self.queued.into_iter().map(Into::into).collect();
        (self.clock, self.cell, self.particles)
    }
}

/// One complete solver state: what a checkpoint holds (see [`codec`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SolverState {
    pub clock: Clock,
    /// Cell size of the neighbour grid the state was last sorted on (a resumed CPU run
    /// rebuilds the same grid).
    pub cell: f64,
    /// Per inflow: pattern positions used, pending volume and points drawn ahead.
    pub drawn: Vec<u64>,
    pub pending: Vec<f64>,
    pub queued: Vec<Vec<DVec2>>,
    pub particles: Particles,
}
