//! The shape grid: a static grid over the domain that lists, per cell, the shapes (obstacles,
//! outflows, friction zones) that a test at a point of the cell could find: those whose
//! outline, grown by the guard's clearance, meets the cell, and those that hold the whole cell,
//! flagged as such. It is appended to the geometry table (`shapes_near` in common.wgsl), so
//! that a particle's shape tests visit its cell's few shapes instead of every shape of the
//! scene, and a friction zone or outflow that holds the cell answers without its polygon test.
//! The tests and their order are unchanged (a list is in shape order; a shape left out would
//! fail its test at every point of the cell, a flagged one pass its containment test, by more
//! than the clearance and the f32 slack), so results are the same bits; what changes is the
//! cost on lavapipe, where a branch costs its body in every lane: the guard paid for all 60
//! Merewether houses per particle, and the friction lookup for the 95-vertex road twice a step.

use crate::scene::region::Region;
use glam::DVec2;

/// Most cells along the longer side of the domain.
const MAX_SIDE: f64 = 512.0;

/// Cells of at least this many particle spacings.
const MIN_CELL_SPACINGS: f64 = 4.0;

/// The grid and its lists as words: `nx · ny + 1` cell starts (offsets into the lists), then
/// the lists' entries, `2 · shape + INSIDE` where the shape holds the whole cell and `2 · shape`
/// where its outline meets the cell.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeGrid {
    pub cell: f64,
    pub nx: usize,
    pub ny: usize,
    pub words: Vec<u32>,
    /// The band tables of the polygons: (shape, its third `geo` texel), which is
    /// (first word of the band table, first band, bands, 0). Band k of the table holds the
    /// word span of the polygon's edges (`i`: from vertex i − 1 to vertex i) whose y range,
    /// grown by the slack, meets grid row `first band + k`: the only edges the crossing test
    /// at a point of that row can count.
    pub bands: Vec<(usize, [f32; 4])>,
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
                    // An edge cell also answers for the points beyond the domain: it keeps
                    // every shape its box reaches, unflagged.
                    let edge = cx == 0 || cy == 0 || cx == nx - 1 || cy == ny - 1;
                    let min = DVec2::new(cx as f64, cy as f64) * cell - DVec2::splat(grow);
                    let max = min + DVec2::splat(cell + 2.0 * grow);
                    let entry = match (edge, cover(r, min, max)) {
                        (false, Cover::None) => continue,
                        (false, Cover::Whole) => 2 * s as u32 + INSIDE,
                        _ => 2 * s as u32,
                    };
                    lists[cy * nx + cx].push(entry);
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
        let mut bands = Vec::new();
        for (s, r) in shapes.iter().enumerate() {
            let Region::Polygon(v) = r else { continue };
            let (lo, hi) = r.bbox();
            let (b0, b1) = (
                cell_of(lo - DVec2::splat(grow), cell, nx, ny).1,
                cell_of(hi + DVec2::splat(grow), cell, nx, ny).1,
            );
            let table = words.len();
            let count = b1 - b0 + 1;
            words.resize(table + count + 1, 0);
            for cy in b0..=b1 {
                words[table + cy - b0] = words.len() as u32;
                // The first and last rows also answer for points beyond the domain.
                let y0 = if cy == 0 {
                    f64::NEG_INFINITY
                } else {
                    cy as f64 * cell - grow
                };
                let y1 = if cy == ny - 1 {
                    f64::INFINITY
                } else {
                    (cy + 1) as f64 * cell + grow
                };
                let n = v.len();
                for i in 0..n {
                    let (a, b) = (v[i], v[(i + n - 1) % n]);
                    if a.y.max(b.y) >= y0 && a.y.min(b.y) <= y1 {
                        words.push(i as u32);
                    }
                }
            }
            words[table + count] = words.len() as u32;
            bands.push((s, [table as f32, b0 as f32, count as f32, 0.0]));
        }
        ShapeGrid {
            cell,
            nx,
            ny,
            words,
            bands,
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

/// The flag of a list entry whose shape holds the whole cell.
pub const INSIDE: u32 = 1;

/// How a shape covers a closed rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cover {
    /// Not one point of it.
    None,
    /// Every point of it.
    Whole,
    /// The outline crosses it.
    Part,
}

/// How `r` covers the rectangle `[min, max]`: where its outline stays off the rectangle, the
/// rectangle is all inside or all outside, as its centre is.
fn cover(r: &Region, min: DVec2, max: DVec2) -> Cover {
    let crosses = match r {
        Region::Circle { center, radius } => {
            let near = center.clamp(min, max).distance(*center);
            let far = (*center - min).abs().max((*center - max).abs()).length();
            near <= *radius && *radius <= far
        }
        Region::Rect { min: a, max: b } => {
            let v = [*a, DVec2::new(b.x, a.y), *b, DVec2::new(a.x, b.y)];
            (0..4).any(|k| segment_meets_box(v[k], v[(k + 1) % 4], min, max))
        }
        Region::Polygon(v) => {
            (0..v.len()).any(|k| segment_meets_box(v[k], v[(k + 1) % v.len()], min, max))
        }
    };
    match (crosses, r.contains(0.5 * (min + max))) {
        (true, _) => Cover::Part,
        (false, true) => Cover::Whole,
        (false, false) => Cover::None,
    }
}

/// Whether the segment `a`–`b` meets the closed box `[min, max]` (the segment clipped to the
/// box's slabs, Liang–Barsky).
fn segment_meets_box(a: DVec2, b: DVec2, min: DVec2, max: DVec2) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-d.x, a.x - min.x),
        (d.x, max.x - a.x),
        (-d.y, a.y - min.y),
        (d.y, max.y - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    t0 <= t1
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

    /// The device's even–odd test over a polygon's band table (`shape_contains`).
    fn contains_by_bands(g: &ShapeGrid, band: [f32; 4], v: &[DVec2], p: DVec2) -> bool {
        let row = ((p.y / g.cell).floor().clamp(0.0, (g.ny - 1) as f64)) as i64 - band[1] as i64;
        if row < 0 || row >= band[2] as i64 {
            return false;
        }
        let at = band[0] as usize + row as usize;
        let n = v.len();
        let mut inside = false;
        for &i in &g.words[g.words[at] as usize..g.words[at + 1] as usize] {
            let (a, b) = (v[i as usize], v[(i as usize + n - 1) % n]);
            if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
                inside = !inside;
            }
        }
        inside
    }

    #[test]
    fn a_polygon_tested_over_its_band_edges_answers_as_over_all_of_them() {
        let star: Vec<DVec2> = (0..14)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 14.0;
                let r = if k % 2 == 0 { 17.0 } else { 6.0 };
                DVec2::new(30.0 + r * a.cos(), 25.0 + r * a.sin())
            })
            .collect();
        let shapes = [
            Region::Polygon(star.clone()),
            Region::Circle {
                center: DVec2::new(5.0, 5.0),
                radius: 3.0,
            },
            square(-6.0, 40.0, 12.0),
        ];
        let refs: Vec<&Region> = shapes.iter().collect();
        let g = ShapeGrid::build(&refs, 60.0, 50.0, 1.0, 0.3);
        // Bands for the two polygons, none for the circle.
        let bands: Vec<usize> = g.bands.iter().map(|b| b.0).collect();
        assert_eq!(bands, [0, 2]);
        let mut listed = 0;
        for iy in -20..=220 {
            for ix in -30..=250 {
                let p = DVec2::new(ix as f64 * 0.25 + 0.01, iy as f64 * 0.25 + 0.003);
                for &(s, band) in &g.bands {
                    let Region::Polygon(v) = &shapes[s] else {
                        unreachable!()
                    };
                    assert_eq!(
                        contains_by_bands(&g, band, v, p),
                        shapes[s].contains(p),
                        "{p}"
                    );
                }
            }
        }
        // A band lists few of the star's 14 edges.
        let [at, _, count, _] = g.bands[0].1;
        for k in 0..count as usize {
            let a = at as usize + k;
            listed = listed.max(g.words[a + 1] - g.words[a]);
        }
        assert!(listed <= 8, "{listed}");
    }

    #[test]
    fn a_point_finds_every_shape_it_may_meet_in_shape_order_and_flags_only_those_that_hold_it() {
        // An L whose notch, inside its box, is far from its outline.
        let ell = Region::Polygon(vec![
            DVec2::new(20.0, 2.0),
            DVec2::new(58.0, 2.0),
            DVec2::new(58.0, 8.0),
            DVec2::new(26.0, 8.0),
            DVec2::new(26.0, 30.0),
            DVec2::new(20.0, 30.0),
        ]);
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
            ell,
        ];
        let refs: Vec<&Region> = shapes.iter().collect();
        let (w, h, dx, margin) = (60.0, 50.0, 1.0, 0.3);
        let g = ShapeGrid::build(&refs, w, h, dx, margin);
        assert_eq!((g.cell, g.nx, g.ny), (4.0, 15, 13));
        let (mut met, mut whole, mut pruned) = (0, 0, 0);
        for iy in -4..=104 {
            for ix in -4..=124 {
                let p = DVec2::new(ix as f64 * 0.5, iy as f64 * 0.5);
                let listed = g.near(p);
                assert!(listed.windows(2).all(|w| w[0] < w[1]), "{listed:?}");
                for (s, r) in shapes.iter().enumerate() {
                    let entry = listed.iter().find(|&&e| e >> 1 == s as u32);
                    let (inside, d) = (r.contains(p), r.outline_distance(p));
                    if inside || d < margin {
                        assert!(entry.is_some(), "{p} misses shape {s}");
                        met += 1;
                    }
                    if entry.is_some_and(|e| e & INSIDE != 0) {
                        assert!(inside && d >= margin, "{p} flagged inside shape {s}");
                        whole += 1;
                    }
                    let (lo, hi) = r.bbox();
                    let in_box = p.cmpge(lo - margin).all() && p.cmple(hi + margin).all();
                    if in_box && entry.is_none() {
                        pruned += 1;
                    }
                }
            }
        }
        assert!(
            met > 1000 && whole > 1000 && pruned > 500,
            "{met} {whole} {pruned}"
        );
        // In the L's notch, a cell within the large square lists only that square, flagged, and
        // one beyond it lists nothing; so does a cell far from every shape. The texels hold the
        // words in order.
        assert_eq!(g.near(DVec2::new(34.0, 29.0)), &[2 * 3 + INSIDE]);
        assert!(g.near(DVec2::new(49.0, 25.0)).is_empty());
        assert!(g.near(DVec2::new(55.0, 45.0)).is_empty());
        let t = g.texels();
        assert_eq!(t.len(), g.words.len().div_ceil(4));
        assert_eq!(t[1][2], g.words[6] as f32);
    }
}
