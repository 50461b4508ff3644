//! The emission state of a scene's inflows: each inflow's pending volume, the run's random
//! stream, and points drawn ahead but not yet emitted. Both backends emit through it: the CPU
//! draws one point per particle as it emits; the GPU draws ahead into device queues and keeps
//! what the device has not yet taken here, so a checkpoint carries it.

use crate::model::rng;
use crate::scene::region::Region;
use crate::scene::terrain::Heightfield;
use crate::scene::Inflow;
use glam::DVec2;
use std::collections::VecDeque;
use std::sync::Arc;

/// Tries per emission point before an inflow waits for the next step.
const TRIES: usize = 64;

#[derive(Debug, Clone)]
pub struct Emitter {
    pub inflows: Vec<Inflow>,
    /// Volume asked for but not yet emitted (less than one particle's), per inflow.
    pub pending: Vec<f64>,
    /// Points drawn but not yet emitted, per inflow, taken before new draws.
    pub queued: Vec<VecDeque<DVec2>>,
    pub rng: u64,
    /// Where water may not be placed: outside the domain, in obstacles, on NoData.
    obstacles: Vec<Region>,
    terrain: Arc<Heightfield>,
    size: DVec2,
}

impl Emitter {
    pub fn new(
        inflows: &[Inflow],
        seed: u64,
        obstacles: &[Region],
        terrain: Arc<Heightfield>,
        size: DVec2,
    ) -> Emitter {
        Emitter {
            inflows: inflows.to_vec(),
            pending: vec![0.0; inflows.len()],
            queued: vec![VecDeque::new(); inflows.len()],
            rng: seed ^ 0x5EED,
            obstacles: obstacles.to_vec(),
            terrain,
            size,
        }
    }

    /// Whether water may not be placed at `p`.
    pub fn blocked(&self, p: DVec2) -> bool {
        p.x < 0.0
            || p.y < 0.0
            || p.x > self.size.x
            || p.y > self.size.y
            || self.obstacles.iter().any(|o| o.contains(p))
            || self.terrain.is_nodata_at(p)
    }

    /// Rejection-samples a free point of inflow `f`'s region from the random stream.
    pub fn draw(&mut self, f: usize) -> Option<DVec2> {
        let (lo, hi) = self.inflows[f].region.bbox();
        let (lo, hi) = (lo.max(DVec2::ZERO), hi.min(self.size).max(lo));
        for _ in 0..TRIES {
            let u = DVec2::new(rng::uniform(&mut self.rng), rng::uniform(&mut self.rng));
            let q = lo + (hi - lo) * u;
            if self.inflows[f].region.contains(q) && !self.blocked(q) {
                return Some(q);
            }
        }
        None
    }

    /// The next point inflow `f` emits at: one drawn ahead, or a new draw.
    pub fn next_point(&mut self, f: usize) -> Option<DVec2> {
        self.queued[f].pop_front().or_else(|| self.draw(f))
    }

    /// Volume of one particle of inflow `f` at particle spacing `spacing`.
    pub fn particle_volume(&self, f: usize, spacing: f64) -> f64 {
        self.inflows[f].emit_depth * (spacing * spacing)
    }

    /// The fastest rate (c + |v|)/h0 of freshly emitted water, which bounds dt from the start.
    pub fn rate(&self, gravity: f64, h0: f64) -> f64 {
        self.inflows
            .iter()
            .map(|f| ((gravity * f.emit_depth).sqrt() + f.velocity.length()) / h0)
            .fold(0.0, f64::max)
    }
}
