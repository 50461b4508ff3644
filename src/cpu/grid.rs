//! Uniform-grid neighbour search by counting sort (Hoetzlein 2014): count per cell, prefix sum,
//! scatter. The CPU twin of the GPU sort pass. Cells are at least as large as every support
//! radius, so the 3 × 3 block around a point holds all its neighbours.

use glam::DVec2;

pub struct NeighbourGrid {
    origin: DVec2,
    cell: f64,
    nx: usize,
    ny: usize,
    /// `start[c]..start[c + 1]` indexes `items` for cell c.
    start: Vec<u32>,
    items: Vec<u32>,
}

impl NeighbourGrid {
    /// A grid over [lo, hi] (points outside are clamped into the border cells).
    pub fn build(pos: &[DVec2], cell: f64, lo: DVec2, hi: DVec2) -> NeighbourGrid {
        let nx = (((hi.x - lo.x) / cell).ceil() as usize).max(1);
        let ny = (((hi.y - lo.y) / cell).ceil() as usize).max(1);
        let mut g = NeighbourGrid {
            origin: lo,
            cell,
            nx,
            ny,
            start: vec![0; nx * ny + 1],
            items: vec![0; pos.len()],
        };
        let keys: Vec<usize> = pos.iter().map(|p| g.key(*p)).collect();
        for &k in &keys {
            g.start[k + 1] += 1;
        }
        for c in 0..nx * ny {
            g.start[c + 1] += g.start[c];
        }
        let mut fill = g.start.clone();
        for (i, &k) in keys.iter().enumerate() {
            g.items[fill[k] as usize] = i as u32;
            fill[k] += 1;
        }
        g
    }

    #[inline]
    fn coords(&self, p: DVec2) -> (usize, usize) {
        let i = ((p.x - self.origin.x) / self.cell)
            .floor()
            .clamp(0.0, (self.nx - 1) as f64) as usize;
        let j = ((p.y - self.origin.y) / self.cell)
            .floor()
            .clamp(0.0, (self.ny - 1) as f64) as usize;
        (i, j)
    }

    #[inline]
    fn key(&self, p: DVec2) -> usize {
        let (i, j) = self.coords(p);
        j * self.nx + i
    }

    pub fn cell_size(&self) -> f64 {
        self.cell
    }

    /// (origin, cell, nx, ny, cell starts, items): the grid as the GPU passes bind it.
    pub fn raw(&self) -> (DVec2, f64, usize, usize, &[u32], &[u32]) {
        (
            self.origin,
            self.cell,
            self.nx,
            self.ny,
            &self.start,
            &self.items,
        )
    }

    /// Calls `f(j)` for every item in the 3 × 3 cells around `p`, in a fixed order.
    #[inline]
    pub fn for_each_near(&self, p: DVec2, mut f: impl FnMut(usize)) {
        let (i, j) = self.coords(p);
        for jj in j.saturating_sub(1)..=(j + 1).min(self.ny - 1) {
            let row = jj * self.nx;
            let (a, b) = (i.saturating_sub(1), (i + 1).min(self.nx - 1));
            let s = self.start[row + a] as usize;
            let e = self.start[row + b + 1] as usize;
            for &k in &self.items[s..e] {
                f(k as usize);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_exactly_the_brute_force_neighbours() {
        let mut s = 7u64;
        let pts: Vec<DVec2> = (0..500)
            .map(|_| {
                DVec2::new(
                    crate::model::rng::uniform(&mut s) * 10.0,
                    crate::model::rng::uniform(&mut s) * 5.0,
                )
            })
            .collect();
        let h = 0.8;
        let g = NeighbourGrid::build(&pts, h, DVec2::ZERO, DVec2::new(10.0, 5.0));
        for p in pts.iter().take(50) {
            let mut got = Vec::new();
            g.for_each_near(*p, |j| {
                if pts[j].distance(*p) < h {
                    got.push(j)
                }
            });
            got.sort();
            let want: Vec<usize> = (0..pts.len())
                .filter(|&j| pts[j].distance(*p) < h)
                .collect();
            assert_eq!(got, want);
        }
    }
}
