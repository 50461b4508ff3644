//! Obstacles (cylinders, boxes, building footprints) and the static boundary particles that
//! represent them (paper eqs 13–17, Akinci et al. 2012).
//!
//! Boundary particles sit on the outline and on a lattice inside it down to one support radius
//! from the outline, at half the fluid spacing (the paper samples obstacles more densely than
//! the fluid to stop penetration). Each gets the Akinci volume V_k = 1 / Σ_k' W(x_kk', h_b),
//! which makes irregular sampling harmless.

use super::region::Region;
use super::terrain::Heightfield;
use crate::model::kernels::KernelKind;
use glam::DVec2;

#[derive(Debug, Clone)]
pub struct BoundaryParticles {
    pub pos: Vec<DVec2>,
    pub volume: Vec<f64>,
}

/// Boundary particles for all obstacles and for the edges of NoData areas.
pub fn boundary_particles(
    obstacles: &[Region],
    terrain: &Heightfield,
    nodata_walls: bool,
    spacing: f64,
    h0: f64,
    kernel: KernelKind,
) -> BoundaryParticles {
    let b = 0.5 * spacing;
    let mut pos = Vec::new();
    for o in obstacles {
        pos.extend(o.outline_points(b));
        let (lo, hi) = o.bbox();
        let (ni, nj) = (
            ((hi.x - lo.x) / b).ceil() as usize,
            ((hi.y - lo.y) / b).ceil() as usize,
        );
        for j in 0..=nj {
            for i in 0..=ni {
                let p = lo + DVec2::new(i as f64 * b, j as f64 * b);
                let d = o.outline_distance(p);
                if o.contains(p) && d > 0.5 * b && d <= h0 {
                    pos.push(p);
                }
            }
        }
    }
    if nodata_walls && terrain.has_nodata() {
        // Lattice points inside NoData cells within h0 of a valid cell.
        let (w, h) = (terrain.width(), terrain.height());
        let reach = (h0 / terrain.dx.min(terrain.dy)).ceil() as isize;
        let (ni, nj) = ((w / b) as usize, (h / b) as usize);
        for j in 0..nj {
            for i in 0..ni {
                let p = DVec2::new((i as f64 + 0.5) * b, (j as f64 + 0.5) * b);
                let Some((ci, cj)) = terrain.cell_of(p) else {
                    continue;
                };
                if !terrain.nodata[cj * terrain.nx + ci] {
                    continue;
                }
                let near_valid = (-reach..=reach).any(|dj| {
                    (-reach..=reach).any(|di| {
                        let (ii, jj) = (ci as isize + di, cj as isize + dj);
                        ii >= 0
                            && jj >= 0
                            && (ii as usize) < terrain.nx
                            && (jj as usize) < terrain.ny
                            && !terrain.nodata[jj as usize * terrain.nx + ii as usize]
                    })
                });
                if near_valid {
                    pos.push(p);
                }
            }
        }
    }
    let volume = akinci_volumes(&pos, 2.0 * b * 1.3, kernel);
    BoundaryParticles { pos, volume }
}

/// V_k = 1 / Σ_k' W(x_kk', h_b), by a uniform-grid neighbour search.
fn akinci_volumes(pos: &[DVec2], hb: f64, kernel: KernelKind) -> Vec<f64> {
    use std::collections::HashMap;
    let key = |p: DVec2| ((p.x / hb).floor() as i64, (p.y / hb).floor() as i64);
    let mut cells: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (k, p) in pos.iter().enumerate() {
        cells.entry(key(*p)).or_default().push(k);
    }
    pos.iter()
        .map(|p| {
            let (ci, cj) = key(*p);
            let mut s = 0.0;
            for dj in -1..=1 {
                for di in -1..=1 {
                    if let Some(v) = cells.get(&(ci + di, cj + dj)) {
                        s += v
                            .iter()
                            .map(|&k| kernel.w(p.distance(pos[k]), hb))
                            .sum::<f64>();
                    }
                }
            }
            1.0 / s
        })
        .collect()
}
