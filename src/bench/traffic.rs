//! What one GPU step moves through memory, per particle, and the time a reference GPU's memory
//! bandwidth would need for it: the bench's explanation of its own figures.
//!
//! Per pass group, two figures in bytes per particle-step:
//! - **streamed**: every per-particle buffer an entry point binds, counted once per particle
//!   (writes back are not counted separately, so this is a lower bound); grid and table buffers
//!   are left out (they scale with cells, not particles). This is the traffic of a pass whose
//!   neighbour reads all hit the cache.
//! - **gathered**: the neighbour reads the census counts, one 16-byte texel of a neighbour view
//!   per fetch (density: (x, y, m) per candidate read from the view by a search; forces:
//!   (x, y, m, h) per candidate, (vx, vy, ρ, Ω) per accepted, and 1/(1 − B) per accepted with
//!   the balanced bed's wall term; both: (x, y, V) per boundary particle visited). This is the
//!   extra traffic if none of them hit the cache.

use crate::gpu::bindings;
use crate::gpu::resident::per_particle_bytes;
use crate::gpu::Census;
use serde::Serialize;

/// The H100 SXM's HBM3 bandwidth (NVIDIA's data sheet), the reference for the bound.
pub const REFERENCE_GPU: &str = "NVIDIA H100 SXM (3.35 TB/s)";
pub const REFERENCE_BYTES_PER_S: f64 = 3.35e12;

#[derive(Debug, Clone, Serialize)]
pub struct PassTraffic {
    pub pass: &'static str,
    pub streamed_bytes: f64,
    pub gathered_bytes: f64,
}

impl PassTraffic {
    /// Milliseconds per step for `particles` at the reference bandwidth: streamed only, and
    /// with every gather from memory.
    pub fn reference_ms(&self, particles: u64) -> (f64, f64) {
        let ms = |bytes: f64| bytes * particles as f64 / REFERENCE_BYTES_PER_S * 1e3;
        (
            ms(self.streamed_bytes),
            ms(self.streamed_bytes + self.gathered_bytes),
        )
    }
}

/// The entry points of each pass group as `GpuBackend::profile` times them ("kick + drift" is
/// the step's first half kick and drift, "kick" the closing half kick; the one-thread entry
/// points stream nothing per particle).
const GROUPS: [(&str, &str, &[&str]); 5] = [
    ("kick + drift", "integrate.wgsl", &["kick_drift"]),
    (
        "sort + reorder",
        "sort.wgsl",
        &[
            "bounds",
            "clear",
            "count",
            "scan_blocks",
            "scan_totals",
            "add_offsets",
            "scatter",
            "order_cells",
            "reorder_motion",
            "reorder_rest",
            "counts",
        ],
    ),
    ("density", "density.wgsl", &["density"]),
    (
        "forces",
        "forces.wgsl",
        &["forces_views", "forces", "forces_walls"],
    ),
    ("kick", "integrate.wgsl", &["kick"]),
];

/// The traffic of each pass group, from the binding plan and the census.
pub fn traffic(census: &Census) -> Vec<PassTraffic> {
    let plan = bindings::plan();
    let per = per_particle_bytes();
    GROUPS
        .iter()
        .map(|&(pass, file, entries)| {
            let streamed: u64 = entries
                .iter()
                .map(|e| {
                    let usage = plan.slots[plan.slot(file, e)];
                    (0..per.len())
                        .filter(|&b| usage.group0 & (1 << b) != 0)
                        .map(|b| per[b])
                        .sum::<u64>()
                })
                .sum();
            let gathered = match pass {
                "density" => 16.0 * (census.density_read + census.density_boundary_visited),
                "forces" => {
                    16.0 * (census.forces_visited
                        + census.forces_texels_accepted * census.forces_accepted
                        + census.walls_boundary_visited)
                }
                _ => 0.0,
            };
            PassTraffic {
                pass,
                streamed_bytes: streamed as f64,
                gathered_bytes: gathered,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_traffic_model_counts_bound_buffers_and_census_gathers() {
        let census = Census {
            particles: 1,
            density_evaluations: 3.0,
            density_visited: 40.0,
            density_accepted: 20.0,
            density_read: 45.0,
            forces_visited: 50.0,
            forces_accepted: 25.0,
            forces_texels_accepted: 1.0,
            density_boundary_visited: 0.0,
            density_boundary_accepted: 0.0,
            walls_boundary_visited: 0.0,
            walls_boundary_accepted: 0.0,
            grid_reach: 2,
            grid_cell: 1.0,
            grid_cells: 1,
        };
        let t = traffic(&census);
        let density = t.iter().find(|p| p.pass == "density").unwrap();
        assert_eq!(density.gathered_bytes, 16.0 * 45.0);
        let forces = t.iter().find(|p| p.pass == "forces").unwrap();
        assert_eq!(forces.gathered_bytes, 16.0 * (50.0 + 25.0));
        // The wall term reads each accepted neighbour's 1/(1 − B) as well.
        let walled = traffic(&Census {
            forces_texels_accepted: 2.0,
            ..census.clone()
        });
        let forces = walled.iter().find(|p| p.pass == "forces").unwrap();
        assert_eq!(forces.gathered_bytes, 16.0 * (50.0 + 2.0 * 25.0));
        // Boundary particles are one texel each where a search visits them.
        let bounded = traffic(&Census {
            density_boundary_visited: 12.0,
            walls_boundary_visited: 7.0,
            ..census.clone()
        });
        let density = bounded.iter().find(|p| p.pass == "density").unwrap();
        assert_eq!(density.gathered_bytes, 16.0 * (45.0 + 12.0));
        let forces = bounded.iter().find(|p| p.pass == "forces").unwrap();
        assert_eq!(forces.gathered_bytes, 16.0 * (50.0 + 25.0 + 7.0));
        // density binds positions, masses and accelerations (16 bytes each per particle); its
        // neighbour reads are gathers.
        assert_eq!(density.streamed_bytes, 48.0);
        let sort = t.iter().find(|p| p.pass == "sort + reorder").unwrap();
        assert_eq!(sort.gathered_bytes, 0.0);
        assert!(sort.streamed_bytes > density.streamed_bytes);
        let (lo, hi) = density.reference_ms(1_000_000);
        assert!(lo < hi && (lo - 48e6 / 3.35e12 * 1e3).abs() < 1e-12);
    }
}
