//! The CPU backend's state in and out: to another backend (the GPU backend starts from the
//! reference's initial state), from a checkpoint, and the static data other code reads.

use super::CpuBackend;
use crate::model::params::SimParams;
use crate::scene::region::Region;
use crate::scene::terrain::Heightfield;
use crate::state::{Emitter, Particles, SolverState};
use glam::DVec2;

impl CpuBackend {
    /// The complete state, for another backend to start from (the GPU backend's initial state:
    /// the reference places the water and balances its masses).
    pub fn into_state(self) -> SolverState {
        SolverState::capture(self.clock, self.cell, &self.emitter, self.parts)
    }

    /// Replaces the whole state (e.g. from a checkpoint) and rebuilds the sheet on its grid.
    pub fn restore(&mut self, s: SolverState) {
        let (clock, cell, particles) = s.release(&mut self.emitter);
        self.clock = clock;
        self.cell = cell;
        self.parts = particles;
        self.rebuild_sheet_with(self.cell);
    }

    /// Replaces the particles (tests: a perturbed state) and rebuilds the sheet.
    pub fn set_particles(&mut self, p: Particles) {
        self.parts = p;
        self.rebuild_sheet();
    }

    /// The particles, in particle order.
    pub fn particles(&self) -> &Particles {
        &self.parts
    }

    /// The emission state (inflows, random stream), for a backend that emits on its own.
    pub fn emitter(&self) -> &Emitter {
        &self.emitter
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

    pub(super) fn fastest(&self) -> u32 {
        (0..self.parts.pos.len())
            .max_by(|&a, &b| {
                self.parts.vel[a]
                    .length()
                    .total_cmp(&self.parts.vel[b].length())
            })
            .map_or(0, |i| self.parts.id[i])
    }

    /// How overrun particles are absorbed (None where none can be).
    pub fn merge_rule(&self) -> Option<super::merge::MergeRule> {
        self.merge
    }

    pub fn params(&self) -> &SimParams {
        &self.prm
    }

    /// Boundary particles (for tests and `check`).
    pub fn boundary_count(&self) -> usize {
        self.bnd.pos.len()
    }
}
