//! The emission state of a scene's inflows: each inflow's pending volume, how far along its
//! point pattern it is, and points drawn ahead but not yet emitted. Both backends emit through
//! it: the CPU draws one point per particle as it emits; the GPU draws ahead into device queues
//! and keeps what the device has not yet taken here, so a checkpoint carries it.
//!
//! The points follow a pattern, not a random draw: two particles placed a fraction of Δx apart
//! meet with a pressure far above the flow's and fly apart (a random draw did that, and shot
//! particles out of a Froude 5 jet at 4 × its speed). A moving inflow emits in lanes Δx apart
//! across its velocity, each from the region's upstream edge, so that water of the emission
//! depth leaves as a lattice; a still one (a source) follows a low-discrepancy sequence, so
//! that consecutive points lie far apart and any run of them covers the region evenly.

use crate::model::rng;
use crate::scene::region::Region;
use crate::scene::terrain::Heightfield;
use crate::scene::Inflow;
use glam::DVec2;
use std::collections::VecDeque;
use std::sync::Arc;

/// Tries per emission point before an inflow waits for the next step.
const TRIES: usize = 64;

/// Where one inflow puts its particles, in order.
#[derive(Debug, Clone)]
enum Pattern {
    /// A moving inflow: each lane's entry point (upstream edge), taken in turn.
    Lanes(Vec<DVec2>),
    /// A still inflow: Roberts' R2 sequence over the region's box from a seeded start,
    /// rejecting points outside the region or blocked.
    Spread { start: DVec2 },
}

/// The R2 sequence's steps: 1/g and 1/g² for g the plastic number (g³ = g + 1).
const R2: DVec2 = DVec2::new(0.754_877_666_246_692_8, 0.569_840_290_998_053_3);

#[derive(Debug, Clone)]
pub struct Emitter {
    pub inflows: Vec<Inflow>,
    /// Volume asked for but not yet emitted (less than one particle's), per inflow.
    pub pending: Vec<f64>,
    /// Points drawn but not yet emitted, per inflow, taken before new draws.
    pub queued: Vec<VecDeque<DVec2>>,
    /// Pattern positions used so far, per inflow (points drawn and points rejected).
    pub drawn: Vec<u64>,
    patterns: Vec<Pattern>,
    /// Where water may not be placed: outside the domain, in obstacles, on NoData.
    obstacles: Vec<Region>,
    terrain: Arc<Heightfield>,
    size: DVec2,
}

impl Emitter {
    /// `spacing` is the particle spacing Δx, the lanes' pitch.
    pub fn new(
        inflows: &[Inflow],
        seed: u64,
        spacing: f64,
        obstacles: &[Region],
        terrain: Arc<Heightfield>,
        size: DVec2,
    ) -> Emitter {
        let mut e = Emitter {
            inflows: inflows.to_vec(),
            pending: vec![0.0; inflows.len()],
            queued: vec![VecDeque::new(); inflows.len()],
            drawn: vec![0; inflows.len()],
            patterns: Vec::new(),
            obstacles: obstacles.to_vec(),
            terrain,
            size,
        };
        let mut rng = seed ^ 0x5EED;
        e.patterns = (0..inflows.len())
            .map(|f| {
                let start = DVec2::new(rng::uniform(&mut rng), rng::uniform(&mut rng));
                if inflows[f].velocity.length() > 0.0 {
                    Pattern::Lanes(e.lanes(f, spacing))
                } else {
                    Pattern::Spread { start }
                }
            })
            .collect();
        e
    }

    /// The region's box, clipped to the domain.
    fn clipped_box(&self, f: usize) -> (DVec2, DVec2) {
        let (lo, hi) = self.inflows[f].region.bbox();
        (lo.max(DVec2::ZERO), hi.min(self.size).max(lo))
    }

    /// Whether inflow `f` may put water at `q`.
    fn free(&self, f: usize, q: DVec2) -> bool {
        self.inflows[f].region.contains(q) && !self.blocked(q)
    }

    /// Entry points of inflow `f`'s lanes: lines along its velocity, about `spacing` apart
    /// across it (the width over the nearest whole number of lanes, at least one), each entered
    /// at its first free point upstream.
    fn lanes(&self, f: usize, spacing: f64) -> Vec<DVec2> {
        let along = self.inflows[f].velocity.normalize();
        let across = along.perp();
        let (lo, hi) = self.clipped_box(f);
        let corners = [lo, hi, DVec2::new(lo.x, hi.y), DVec2::new(hi.x, lo.y)];
        let span = |d: DVec2| {
            corners
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
                    (a.min(c.dot(d)), b.max(c.dot(d)))
                })
        };
        let ((s0, s1), (c0, c1)) = (span(along), span(across));
        let n = ((c1 - c0) / spacing).round().max(1.0) as usize;
        let pitch = (c1 - c0) / n as f64;
        let step = spacing / 16.0;
        (0..n)
            .filter_map(|k| {
                let c = c0 + (k as f64 + 0.5) * pitch;
                let steps = ((s1 - s0) / step).ceil() as usize;
                (0..=steps)
                    .map(|j| (s0 + (j as f64 + 0.5) * step) * along + c * across)
                    .find(|&q| self.free(f, q))
            })
            .collect()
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

    /// The next free point of inflow `f`'s pattern (None: its region is blocked).
    pub fn draw(&mut self, f: usize) -> Option<DVec2> {
        let (lo, hi) = self.clipped_box(f);
        match &self.patterns[f] {
            Pattern::Lanes(entries) if entries.is_empty() => None,
            Pattern::Lanes(entries) => {
                let q = entries[(self.drawn[f] % entries.len() as u64) as usize];
                self.drawn[f] += 1;
                Some(q)
            }
            &Pattern::Spread { start } => {
                for _ in 0..TRIES {
                    let k = self.drawn[f] as f64;
                    self.drawn[f] += 1;
                    let u = (start + k * R2).fract();
                    let q = lo + (hi - lo) * u;
                    if self.free(f, q) {
                        return Some(q);
                    }
                }
                None
            }
        }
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

/// How long ago, at the end of a step of length `dt`, a particle became due, when `left` is
/// the volume still pending after it and `q` the discharge at the step's end: the volume that
/// arrived since, over the rate. Emitting it that far downstream keeps the lanes' rows Δx
/// apart whatever the step (twin: `emitted_age` in emit.wgsl).
pub fn emitted_age(left: f64, q: f64, dt: f64) -> f64 {
    if q > 0.0 {
        (left / q).clamp(0.0, dt)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::sources::Hydrograph;

    fn emitter(region: Region, velocity: DVec2) -> Emitter {
        let inflow = Inflow {
            region,
            hydrograph: Hydrograph::Constant(1.0),
            emit_depth: 0.1,
            velocity,
        };
        let terrain = Arc::new(Heightfield::from_fn(11, 11, 1.0, 1.0, |_, _| 0.0));
        Emitter::new(&[inflow], 7, 0.1, &[], terrain, DVec2::splat(10.0))
    }

    #[test]
    fn a_moving_inflow_emits_in_lanes_one_spacing_apart_from_its_upstream_edge() {
        let rect = Region::Rect {
            min: DVec2::new(0.2, 1.6),
            max: DVec2::new(0.6, 2.4),
        };
        let mut e = emitter(rect, DVec2::new(4.95, 0.0));
        let first: Vec<DVec2> = (0..8).map(|_| e.draw(0).unwrap()).collect();
        for (k, p) in first.iter().enumerate() {
            assert!((p.x - 0.2).abs() < 0.01, "lane {k} enters at x = {}", p.x);
            assert!(
                (p.y - (1.65 + 0.1 * k as f64)).abs() < 1e-9,
                "lane {k} at y = {}",
                p.y
            );
        }
        // The ninth point starts the next row in the first lane.
        assert_eq!(e.draw(0).unwrap(), first[0]);
        assert_eq!(e.drawn[0], 9);
    }

    #[test]
    fn a_still_inflow_spreads_consecutive_points_over_its_region() {
        let circle = Region::Circle {
            center: DVec2::splat(5.0),
            radius: 1.0,
        };
        let mut e = emitter(circle.clone(), DVec2::ZERO);
        let pts: Vec<DVec2> = (0..400).map(|_| e.draw(0).unwrap()).collect();
        assert!(pts.iter().all(|p| circle.contains(*p)));
        // Any 8 consecutive points lie at least 0.2 radii apart (uniform random points would
        // come closer than that in most runs of 8).
        for w in pts.windows(8) {
            for a in 0..8 {
                for b in a + 1..8 {
                    let d = w[a].distance(w[b]);
                    assert!(d >= 0.2, "points {d} apart");
                }
            }
        }
    }

    #[test]
    fn the_age_of_a_due_particle_is_the_volume_since_over_the_rate() {
        assert_eq!(emitted_age(0.5, 2.0, 1.0), 0.25);
        assert_eq!(emitted_age(5.0, 2.0, 1.0), 1.0);
        assert_eq!(emitted_age(0.5, 0.0, 1.0), 0.0);
    }
}
