//! The shape grid: a static grid over the domain that lists, per cell, the shapes (obstacles,
//! outflows, friction zones) whose bounding box, grown by the guard's clearance, meets the cell.
//! It is appended to the geometry table (`shapes_near` in common.wgsl), so that a particle's
//! shape tests visit its cell's few shapes instead of every shape of the scene. The tests and
//! their order are unchanged (a list is in shape order, and every shape a test could pass is
//! in it), so results are the same bits; what changes is the cost on lavapipe, where a branch
//! costs its body in every lane and the guard paid for all 60 Merewether houses per particle.

use crate::scene::region::Region;
use glam::DVec2;

/// Most cells along the longer side of the domain.
const MAX_SIDE: f64 = 512.0;

/// Cells of at least this many particle spacings.
const MIN_CELL_SPACINGS: f64 = 4.0;

/// The grid and its lists as words: `nx · ny + 1` cell starts (offsets into the lists), then
/// the lists of shape indices.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeGrid {
    pub cell: f64,
    pub nx: usize,
    pub ny: usize,
    pub words: Vec<u32>,
}

impl ShapeGrid {
    /// The grid over a `width × height` domain for shapes in geometry-table order; `margin` is
    /// how far past a bounding box a test may reach (the guard's clearance).
    pub fn build(shapes: &[&Region], width: f64, height: f64, spacing: f64, margin: f64) -> Self {
        let cell = (width.max(height) / MAX_SIDE).max(MIN_CELL_SPACINGS * spacing);
        let nx = (width / cell).ceil().max(1.0) as usize;
        let ny = (height / cell).ceil().max(1.0) as usize;
        // Past f32 rounding of the bounding boxes and of the device's cell arithmetic.
        let grow = margin + 1e-3 * spacing + 1e-6 * (width + height);
        let mut lists = vec![Vec::new(); nx * ny];
        for (s, r) in shapes.iter().enumerate() {
            let (lo, hi) = r.bbox();
            let (a, b) = (
                cell_of(lo - DVec2::splat(grow), cell, nx, ny),
                cell_of(hi + DVec2::splat(grow), cell, nx, ny),
            );
            for cy in a.1..=b.1 {
                for cx in a.0..=b.0 {
                    lists[cy * nx + cx].push(s as u32);
                }
            }
        }
        let mut words = Vec::with_capacity(nx * ny + 1);
        let mut at = 0u32;
        for l in &lists {
            words.push(at);
            at += l.len() as u32;
        }
        words.push(at);
        words.extend(lists.into_iter().flatten());
        ShapeGrid {
            cell,
            nx,
            ny,
            words,
        }
    }

    /// The shapes listed for the cell of `p` (clamped into the grid, as on the device).
    #[cfg(test)]
    pub fn near(&self, p: DVec2) -> &[u32] {
        let (cx, cy) = cell_of(p, self.cell, self.nx, self.ny);
        let c = cy * self.nx + cx;
        let first = self.nx * self.ny + 1;
        let (a, b) = (self.words[c] as usize, self.words[c + 1] as usize);
        &self.words[first + a..first + b]
    }

    /// The words four to a texel, as the geometry table holds them (integers below 2²⁴ are exact
    /// in f32).
    pub fn texels(&self) -> Vec<[f32; 4]> {
        assert!(
            self.words.len() < 1 << 24,
            "shape grid of {} words",
            self.words.len()
        );
        self.words
            .chunks(4)
            .map(|c| {
                let mut t = [0.0; 4];
                for (k, w) in c.iter().enumerate() {
                    t[k] = *w as f32;
                }
                t
            })
            .collect()
    }
}

/// The cell of a point, clamped into the grid (a shape beyond the domain is listed in the edge
/// cells, where a point beyond it is looked up).
fn cell_of(p: DVec2, cell: f64, nx: usize, ny: usize) -> (usize, usize) {
    let c = |v: f64, n: usize| ((v / cell).floor().max(0.0) as usize).min(n - 1);
    (c(p.x, nx), c(p.y, ny))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x: f64, y: f64, side: f64) -> Region {
        Region::Polygon(vec![
            DVec2::new(x, y),
            DVec2::new(x + side, y),
            DVec2::new(x + side, y + side),
            DVec2::new(x, y + side),
        ])
    }

    #[test]
    fn a_point_finds_every_shape_whose_grown_box_holds_it_in_shape_order() {
        let shapes = [
            square(10.0, 10.0, 5.0),
            Region::Circle {
                center: DVec2::new(40.0, 20.0),
                radius: 6.0,
            },
            Region::Rect {
                min: DVec2::new(-5.0, 30.0),
                max: DVec2::new(3.0, 45.0),
            },
            square(12.0, 12.0, 30.0),
        ];
        let refs: Vec<&Region> = shapes.iter().collect();
        let (w, h, dx, margin) = (60.0, 50.0, 1.0, 0.3);
        let g = ShapeGrid::build(&refs, w, h, dx, margin);
        assert_eq!((g.cell, g.nx, g.ny), (4.0, 15, 13));
        let mut seen = 0;
        for iy in -4..=104 {
            for ix in -4..=124 {
                let p = DVec2::new(ix as f64 * 0.5, iy as f64 * 0.5);
                let listed = g.near(p);
                assert!(listed.windows(2).all(|w| w[0] < w[1]), "{listed:?}");
                for (s, r) in shapes.iter().enumerate() {
                    let (lo, hi) = r.bbox();
                    let inside = p.cmpge(lo - margin).all() && p.cmple(hi + margin).all();
                    if inside {
                        assert!(listed.contains(&(s as u32)), "{p} misses shape {s}");
                        seen += 1;
                    }
                }
            }
        }
        assert!(seen > 1000);
        // A cell far from every shape lists none, and the texels hold the words in order.
        assert!(g.near(DVec2::new(55.0, 45.0)).is_empty());
        let t = g.texels();
        assert_eq!(t.len(), g.words.len().div_ceil(4));
        assert_eq!(t[1][2], g.words[6] as f32);
    }
}
