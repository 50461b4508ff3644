//! The static boundary grid's cell table for the device: per cell, its first boundary particle
//! and the box its particles occupy within it, so that a search skips the cells whose
//! particles all lie beyond its disc (`bnd_span` in common.wgsl); and per chunk of [`CHUNK`]
//! consecutive particles the same box, so that the loop over a span passes over a chunk in one
//! iteration (`bnd_next`). Houses are outlined by boundary particles half a spacing apart in
//! cells of h_max: a support of about h0 meets a few of a cell's particles, along one wall, and
//! the boxes let it pass over the cells and runs of wall it does not reach. A skipped particle
//! lies at r ≥ the support, so it would add nothing, and the sums over the rest keep their
//! order: the same bits.

/// Steps of a cell's side in a box coordinate (16 bits).
const BOX_STEPS: f64 = 65535.0;

/// Boundary particles per chunk (`BND_CHUNK` in common.wgsl).
pub const CHUNK: usize = 8;

/// The texels of the cell table: (first particle, box low corner, box high corner, 0) per
/// cell, then (particle count, -, -, -); a corner is two 16-bit fractions of the cell's side
/// (x low, y high), rounded outward. An empty cell's box has its low corner above its high.
/// Then one texel per chunk of [`CHUNK`] consecutive particles: the f32 bits of its box's
/// (x low, y low, x high, y high), exact.
/// `start` is the grid's cell starts (one past the cells), `boundary` its particles in cell
/// order as the device reads them (x, y in f32), `origin` and `cell` the grid's as the
/// device's `prm.borigin_*` and `prm.bcell`.
pub fn cell_table(
    start: &[u32],
    boundary: &[[f32; 4]],
    nx: usize,
    origin: [f32; 2],
    cell: f32,
) -> Vec<[u32; 4]> {
    let cells = start.len() - 1;
    let mut out = Vec::with_capacity(cells + 1);
    for c in 0..cells {
        let (cx, cy) = ((c % nx) as f64, (c / nx) as f64);
        let mut lo = [u32::MAX; 2];
        let mut hi = [0u32; 2];
        for p in &boundary[start[c] as usize..start[c + 1] as usize] {
            for (axis, corner) in [cx, cy].into_iter().enumerate() {
                // The offset as the device forms it (f32), in cells from the cell's corner.
                let o = (p[axis] - origin[axis]) as f64 / cell as f64 - corner;
                let f = (o * BOX_STEPS).clamp(0.0, BOX_STEPS);
                lo[axis] = lo[axis].min(f.floor() as u32);
                hi[axis] = hi[axis].max(f.ceil() as u32);
            }
        }
        let corner = |v: [u32; 2]| v[0].min(0xffff) | (v[1].min(0xffff) << 16);
        if start[c] == start[c + 1] {
            out.push([start[c], 0xffff_ffff, 0, 0]);
        } else {
            out.push([start[c], corner(lo), corner(hi), 0]);
        }
    }
    out.push([start[cells], 0, 0, 0]);
    for chunk in boundary.chunks(CHUNK) {
        let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
        for p in chunk {
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        out.push([lo[0], lo[1], hi[0], hi[1]].map(f32::to_bits));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decodes a corner as the device does (common.wgsl `bnd_box`), in cells.
    fn corner(w: u32) -> [f64; 2] {
        [
            (w & 0xffff) as f64 / BOX_STEPS,
            (w >> 16) as f64 / BOX_STEPS,
        ]
    }

    #[test]
    fn every_cells_box_holds_its_particles_and_an_empty_cell_has_none() {
        // Two cells along x of side 2 from (-1, -1): the first holds three particles, the
        // second none.
        let boundary = [
            [-0.5f32, 0.25, 1.0, 0.0],
            [0.75, -0.99, 1.0, 0.0],
            [0.1, 0.9, 1.0, 0.0],
        ];
        let t = cell_table(&[0, 3, 3], &boundary, 2, [-1.0, -1.0], 2.0);
        assert_eq!(t.len(), 4);
        // The one chunk's box, exact.
        let b = t[3].map(f32::from_bits);
        assert_eq!(b, [-0.5, -0.99, 0.75, 0.9]);
        assert_eq!([t[0][0], t[1][0], t[2][0]], [0, 3, 3]);
        let (lo, hi) = (corner(t[0][1]), corner(t[0][2]));
        for p in &boundary {
            let o = [(p[0] as f64 + 1.0) / 2.0, (p[1] as f64 + 1.0) / 2.0];
            for a in 0..2 {
                assert!(
                    lo[a] <= o[a] && o[a] <= hi[a],
                    "{p:?} outside {lo:?}–{hi:?}"
                );
            }
        }
        // Tight: within a step of the extreme particles.
        assert!((lo[0] - 0.25).abs() <= 1.0 / BOX_STEPS);
        assert!((hi[1] - 0.95).abs() <= 1.0 / BOX_STEPS);
        let (elo, ehi) = (corner(t[1][1]), corner(t[1][2]));
        assert!(elo[0] > ehi[0] && elo[1] > ehi[1]);
    }
}
