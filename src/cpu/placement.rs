//! Where the initial water goes: a lattice of cell centres, kept clear of boundary particles.

use super::CpuBackend;
use crate::scene::Scene;
use glam::DVec2;

/// Fraction of Δx that initial water keeps clear of boundary particles. A lattice particle at an
/// arbitrary distance from an outline (down to 0.01 Δx on Merewether's houses) sits where a
/// wall's density contribution is steepest, and seeds an instability of the rest state.
const WALL_GAP: f64 = 0.5;

impl CpuBackend {
    /// Places the water blocks on a lattice of cell centres that spans the domain with a whole
    /// number of cells on each axis (spacing within ½ cell of Δx): every closed edge then lies
    /// half a spacing from the nearest particles, so an edge's mirror images continue the
    /// lattice without a gap (a gap is a hole in the water that a lake at rest would fill).
    pub(super) fn place_initial_water(&mut self, scene: &Scene) {
        // The extent in f64 (the f32 one in `prm` would move a lattice of exact cells).
        let extent = DVec2::new(self.terrain.width(), self.terrain.height());
        let cells = (extent / self.spacing).round().max(DVec2::ONE);
        let cell = extent / cells;
        let area = cell.x * cell.y;
        let gap = WALL_GAP * cell.min_element();
        for wb in &scene.water {
            let (lo, hi) = wb.region.bbox();
            // Only the part of the region on the terrain holds water.
            let (lo, hi) = (lo.max(DVec2::ZERO), hi.min(extent));
            let i0 = (lo.x / cell.x).floor() as i64;
            let j0 = (lo.y / cell.y).floor() as i64;
            let i1 = (hi.x / cell.x).ceil() as i64;
            let j1 = (hi.y / cell.y).ceil() as i64;
            for j in j0..j1 {
                for i in i0..i1 {
                    let mut p = DVec2::new((i as f64 + 0.5) * cell.x, (j as f64 + 0.5) * cell.y);
                    if wb.balance {
                        // On the f32 grid, so that both backends hold the state that balancing
                        // makes: rounded after it, Jacksboro's lake 30 km from the origin moved
                        // by up to 2 mm on the GPU and left rest from that (0.79 m/s by 300 s).
                        p = p.as_vec2().as_dvec2();
                    }
                    if !wb.region.contains(p) || self.emitter.blocked(p) || self.hugs_a_wall(p, gap)
                    {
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
                    let mass = self.prm.water_density as f64 * d * area;
                    self.push_particle(p, wb.velocity, mass, area, d, z);
                }
            }
        }
    }

    /// Whether a boundary particle lies within `gap` of `p`.
    pub(super) fn hugs_a_wall(&self, p: DVec2, gap: f64) -> bool {
        let Some(g) = &self.bnd.grid else {
            return false;
        };
        let mut near = false;
        g.for_each_near(p, |b| near |= p.distance(self.bnd.pos[b]) < gap);
        near
    }
}
