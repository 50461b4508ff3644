//! Terrain: a regular heightfield in *local* coordinates (metres from the grid's lower-left
//! corner; real DEMs have coordinates like 382250 m that f32 cannot hold to a millimetre), with
//! bilinear height and gradient, built procedurally or read from a DEM file (`dem`).
//!
//! Grid values sit at cell centres: node (i, j) is at ((i + ½) dx, (j + ½) dy); row 0 is the
//! southern row. Outside the nodes the height is clamped to the nearest edge node.

use crate::error::{Error, Result};
use glam::DVec2;

/// Most cells a terrain may have: 2²⁷ (an 11 585² grid, about 1.2 GB with its NoData mask).
/// A header or a scene that asks for more is refused before anything is allocated.
pub const MAX_CELLS: usize = 1 << 27;

/// Refuses a grid of `nx × ny` cells that overflows or exceeds [`MAX_CELLS`]; `what` names
/// where the size came from.
pub fn check_grid_size(nx: usize, ny: usize, what: &str) -> Result<()> {
    match nx.checked_mul(ny) {
        Some(n) if n <= MAX_CELLS => Ok(()),
        _ => Err(Error::bad(format!(
            "{what}: a grid of {nx} × {ny} cells is larger than the {MAX_CELLS} cells a terrain may have"
        ))),
    }
}

#[derive(Debug, Clone)]
pub struct Heightfield {
    pub nx: usize,
    pub ny: usize,
    pub dx: f64,
    pub dy: f64,
    /// World coordinates of the grid's lower-left corner.
    pub origin: DVec2,
    /// Heights, row-major, row 0 = south. NoData cells hold their nearest valid neighbour's
    /// height so that sampling stays smooth; `nodata` marks them.
    pub z: Vec<f64>,
    pub nodata: Vec<bool>,
    /// Where the DEM lies on the Earth, when its file said (GeoTIFF keys, a `.prj`, degrees).
    pub georef: Option<super::georef::Georef>,
}

impl Heightfield {
    /// A grid of `nx × ny` cells filled from `f(x, y)` at the cell centres (local coordinates).
    pub fn from_fn(nx: usize, ny: usize, dx: f64, dy: f64, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut z = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                z.push(f((i as f64 + 0.5) * dx, (j as f64 + 0.5) * dy));
            }
        }
        Heightfield {
            nx,
            ny,
            dx,
            dy,
            origin: DVec2::ZERO,
            z,
            nodata: vec![false; nx * ny],
            georef: None,
        }
    }

    pub fn width(&self) -> f64 {
        self.nx as f64 * self.dx
    }
    pub fn height(&self) -> f64 {
        self.ny as f64 * self.dy
    }
    pub fn has_nodata(&self) -> bool {
        self.nodata.iter().any(|&b| b)
    }

    #[inline]
    fn at(&self, i: usize, j: usize) -> f64 {
        self.z[j * self.nx + i]
    }

    /// Cell index containing local point `p`, if inside the grid.
    pub fn cell_of(&self, p: DVec2) -> Option<(usize, usize)> {
        if p.x < 0.0 || p.y < 0.0 {
            return None;
        }
        let (i, j) = ((p.x / self.dx) as usize, (p.y / self.dy) as usize);
        (i < self.nx && j < self.ny).then_some((i, j))
    }

    pub fn is_nodata_at(&self, p: DVec2) -> bool {
        self.cell_of(p)
            .is_some_and(|(i, j)| self.nodata[j * self.nx + i])
    }

    /// Bilinear height and its gradient at local point `p`.
    #[inline]
    pub fn sample(&self, p: DVec2) -> (f64, DVec2) {
        let fx = (p.x / self.dx - 0.5).clamp(0.0, (self.nx - 1) as f64);
        let fy = (p.y / self.dy - 0.5).clamp(0.0, (self.ny - 1) as f64);
        let i0 = (fx as usize).min(self.nx.saturating_sub(2));
        let j0 = (fy as usize).min(self.ny.saturating_sub(2));
        let i1 = (i0 + 1).min(self.nx - 1);
        let j1 = (j0 + 1).min(self.ny - 1);
        let tx = fx - i0 as f64;
        let ty = fy - j0 as f64;
        let (z00, z10, z01, z11) = (
            self.at(i0, j0),
            self.at(i1, j0),
            self.at(i0, j1),
            self.at(i1, j1),
        );
        let h = z00 * (1.0 - tx) * (1.0 - ty)
            + z10 * tx * (1.0 - ty)
            + z01 * (1.0 - tx) * ty
            + z11 * tx * ty;
        // Inside the clamped margin the surface is flat in the clamped direction.
        let inside_x = p.x / self.dx - 0.5 > 0.0 && p.x / self.dx - 0.5 < (self.nx - 1) as f64;
        let inside_y = p.y / self.dy - 0.5 > 0.0 && p.y / self.dy - 0.5 < (self.ny - 1) as f64;
        let gx = if inside_x && i1 != i0 {
            ((z10 - z00) * (1.0 - ty) + (z11 - z01) * ty) / self.dx
        } else {
            0.0
        };
        let gy = if inside_y && j1 != j0 {
            ((z01 - z00) * (1.0 - tx) + (z11 - z10) * tx) / self.dy
        } else {
            0.0
        };
        (h, DVec2::new(gx, gy))
    }

    #[inline]
    /// Whether the DEM cell under `p` (local coordinates, clamped to the grid) is NoData.
    pub fn nodata_at(&self, p: DVec2) -> bool {
        let i = ((p.x / self.dx).floor().max(0.0) as usize).min(self.nx - 1);
        let j = ((p.y / self.dy).floor().max(0.0) as usize).min(self.ny - 1);
        self.nodata[j * self.nx + i]
    }

    pub fn height_at(&self, p: DVec2) -> f64 {
        self.sample(p).0
    }

    /// The bed as particles of support `radius` see it (Vacondio et al. 2012 read the bed from
    /// DEM points through a Shepard-normalised kernel sum): a separable product of 1D Wendland
    /// C2 weights of support `radius`, normalised over the cells inside the grid. Features
    /// narrower than the kernel cannot be represented by the particles' depth, so a lake at rest
    /// over them cannot be balanced; over the smoothed bed it can. The NoData mask is kept.
    pub fn smoothed(&self, radius: f64) -> Heightfield {
        // Weights beyond the grid's own length would never be read: a radius far above the
        // grid (a huge spacing) must not ask for them.
        let weights = |cell: f64, n: usize| -> Vec<f64> {
            let reach = (radius / cell).floor().min(n as f64) as usize;
            (0..=reach)
                .map(|k| {
                    let q = k as f64 * cell / radius;
                    if q < 1.0 {
                        (1.0 - q).powi(3) * (1.0 + 3.0 * q)
                    } else {
                        0.0
                    }
                })
                .collect()
        };
        let pass =
            |src: &[f64], n: usize, m: usize, w: &[f64], at: &dyn Fn(usize, usize) -> usize| {
                // Smooths along the axis of length n for each of the m lines.
                let mut out = vec![0.0; src.len()];
                for line in 0..m {
                    for k in 0..n {
                        let (mut sum, mut norm) = (0.0, 0.0);
                        let lo = k.saturating_sub(w.len() - 1);
                        let hi = (k + w.len() - 1).min(n - 1);
                        for l in lo..=hi {
                            let wk = w[k.abs_diff(l)];
                            sum += wk * src[at(l, line)];
                            norm += wk;
                        }
                        out[at(k, line)] = sum / norm;
                    }
                }
                out
            };
        let nx = self.nx;
        let along_x = pass(
            &self.z,
            self.nx,
            self.ny,
            &weights(self.dx, self.nx),
            &|k, line| line * nx + k,
        );
        let z = pass(
            &along_x,
            self.ny,
            self.nx,
            &weights(self.dy, self.ny),
            &|k, line| k * nx + line,
        );
        Heightfield { z, ..self.clone() }
    }

    pub fn min_max(&self) -> (f64, f64) {
        self.z
            .iter()
            .zip(&self.nodata)
            .filter(|(_, &nd)| !nd)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (&z, _)| {
                (a.min(z), b.max(z))
            })
    }

    /// Replaces NoData heights by their nearest valid neighbour's (breadth-first), so that the
    /// bilinear sample near a NoData wall stays finite. Errors if every cell is NoData.
    pub(super) fn fill_nodata(&mut self, what: &str) -> Result<()> {
        let valid = self.nodata.iter().filter(|&&b| !b).count();
        if valid == 0 {
            return Err(Error::bad(format!(
                "{what}: every one of its {} × {} cells is NoData",
                self.nx, self.ny
            )));
        }
        if valid == self.z.len() {
            return Ok(());
        }
        let mut known: Vec<bool> = self.nodata.iter().map(|&b| !b).collect();
        let mut queue: std::collections::VecDeque<usize> =
            (0..self.z.len()).filter(|&k| known[k]).collect();
        while let Some(k) = queue.pop_front() {
            let (i, j) = (k % self.nx, k / self.nx);
            let mut visit = |ii: usize, jj: usize| {
                let kk = jj * self.nx + ii;
                if !known[kk] {
                    known[kk] = true;
                    self.z[kk] = self.z[k];
                    queue.push_back(kk);
                }
            };
            if i > 0 {
                visit(i - 1, j);
            }
            if i + 1 < self.nx {
                visit(i + 1, j);
            }
            if j > 0 {
                visit(i, j - 1);
            }
            if j + 1 < self.ny {
                visit(i, j + 1);
            }
        }
        Ok(())
    }

    /// Keeps the cells whose centres fall in the world rectangle [xmin, ymin, xmax, ymax].
    pub fn crop(&self, r: [f64; 4]) -> Option<Heightfield> {
        let i0 = ((r[0] - self.origin.x) / self.dx).floor().max(0.0) as usize;
        let j0 = ((r[1] - self.origin.y) / self.dy).floor().max(0.0) as usize;
        let i1 = (((r[2] - self.origin.x) / self.dx).ceil() as usize).min(self.nx);
        let j1 = (((r[3] - self.origin.y) / self.dy).ceil() as usize).min(self.ny);
        if i1 <= i0 + 1 || j1 <= j0 + 1 {
            return None;
        }
        let (nx, ny) = (i1 - i0, j1 - j0);
        let mut z = Vec::with_capacity(nx * ny);
        let mut nodata = Vec::with_capacity(nx * ny);
        for j in j0..j1 {
            for i in i0..i1 {
                z.push(self.z[j * self.nx + i]);
                nodata.push(self.nodata[j * self.nx + i]);
            }
        }
        Some(Heightfield {
            nx,
            ny,
            dx: self.dx,
            dy: self.dy,
            origin: self.origin + DVec2::new(i0 as f64 * self.dx, j0 as f64 * self.dy),
            z,
            nodata,
            georef: self.georef.clone(),
        })
    }
}

/// Seeded fractal value noise in [−½, ½]·amplitude (fBm: each octave halves the feature size and
/// the amplitude).
pub fn fbm_noise(x: f64, y: f64, feature: f64, octaves: u32, seed: u64) -> f64 {
    let mut sum = 0.0;
    let mut amp = 1.0;
    let mut norm = 0.0;
    let mut f = 1.0 / feature;
    for o in 0..octaves.max(1) {
        sum += amp * value_noise(x * f, y * f, seed.wrapping_add(o as u64 * 0x9E37));
        norm += amp;
        amp *= 0.5;
        f *= 2.0;
    }
    0.5 * sum / norm
}

fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (xi, yi) = (x.floor(), y.floor());
    let (tx, ty) = (x - xi, y - yi);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(tx), s(ty));
    let c = |i: f64, j: f64| lattice(i as i64, j as i64, seed);
    let a = c(xi, yi) * (1.0 - sx) + c(xi + 1.0, yi) * sx;
    let b = c(xi, yi + 1.0) * (1.0 - sx) + c(xi + 1.0, yi + 1.0) * sx;
    a * (1.0 - sy) + b * sy
}

/// A hash of a lattice point to [−1, 1].
fn lattice(i: i64, j: i64, seed: u64) -> f64 {
    let mut h = seed
        ^ (i as u64).wrapping_mul(0x9E3779B97F4A7C15)
        ^ (j as u64).wrapping_mul(0xC2B2AE3D27D4EB4F);
    h = crate::model::rng::splitmix64(&mut h);
    (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

// ---------------------------------------------------------------------------------------------
// DEM readers. Each returns a Heightfield in world coordinates (origin set) with NoData marked;
// the caller applies the scene's NoData policy.

#[cfg(test)]
mod tests {
    use super::*;

    /// A smoothing radius far above the grid (the fuzzed scene had a spacing of 1e20 m) flattens
    /// the terrain to its mean instead of asking for 1e20 weights ("capacity overflow").
    #[test]
    fn a_radius_far_above_the_grid_flattens_without_overflow() {
        let hf = Heightfield::from_fn(4, 3, 1.0, 1.0, |x, y| x + 10.0 * y);
        let flat = hf.smoothed(1e20);
        let mean = hf.z.iter().sum::<f64>() / hf.z.len() as f64;
        for z in &flat.z {
            assert!((z - mean).abs() < 1e-9, "{z} against {mean}");
        }
    }

    #[test]
    fn smoothing_keeps_planes_inside_and_levels_a_one_cell_pit() {
        let plane = Heightfield::from_fn(40, 30, 1.0, 1.0, |x, y| 2.0 + 0.3 * x - 0.1 * y);
        let s = plane.smoothed(4.0);
        // Symmetric weights: a plane is kept exactly away from the edges (4 cells in).
        for j in 4..26 {
            for i in 4..36 {
                assert!((s.at(i, j) - plane.at(i, j)).abs() < 1e-12, "({i}, {j})");
            }
        }
        // Shepard normalisation: a constant is kept everywhere, edges included.
        let flat = Heightfield::from_fn(10, 10, 1.0, 1.0, |_, _| 7.0).smoothed(3.0);
        assert!(flat.z.iter().all(|z| (z - 7.0).abs() < 1e-12));
        // A one-cell pit 10 m deep is spread over the kernel: far shallower, same volume.
        let mut pit = Heightfield::from_fn(21, 21, 1.0, 1.0, |_, _| 0.0);
        pit.z[10 * 21 + 10] = -10.0;
        pit.nodata[0] = true;
        let s = pit.smoothed(3.0);
        assert!(
            s.at(10, 10) > -3.0 && s.at(10, 10) < 0.0,
            "{}",
            s.at(10, 10)
        );
        assert!((s.z.iter().sum::<f64>() + 10.0).abs() < 1e-9);
        assert!(s.nodata[0], "the NoData mask is kept");
    }

    #[test]
    fn bilinear_is_exact_on_planes() {
        let hf = Heightfield::from_fn(20, 10, 0.5, 0.25, |x, y| 1.0 + 0.3 * x - 0.2 * y);
        for p in [
            DVec2::new(3.1, 1.2),
            DVec2::new(0.9, 2.0),
            DVec2::new(7.3, 0.7),
        ] {
            let (h, g) = hf.sample(p);
            assert!((h - (1.0 + 0.3 * p.x - 0.2 * p.y)).abs() < 1e-12);
            assert!((g - DVec2::new(0.3, -0.2)).length() < 1e-12);
        }
    }

    #[test]
    fn noise_is_seeded_and_bounded() {
        let a = fbm_noise(3.3, 4.4, 10.0, 5, 7);
        assert_eq!(a, fbm_noise(3.3, 4.4, 10.0, 5, 7));
        assert_ne!(a, fbm_noise(3.3, 4.4, 10.0, 5, 8));
        for k in 0..1000 {
            let v = fbm_noise(k as f64 * 0.37, k as f64 * 0.11, 5.0, 4, 1);
            assert!(v.abs() <= 0.5);
        }
    }

    #[test]
    fn nodata_fill_uses_neighbours_and_all_nodata_is_refused() {
        let mut hf = Heightfield::from_fn(3, 1, 1.0, 1.0, |x, _| x);
        hf.nodata[2] = true;
        hf.fill_nodata("t").unwrap();
        assert_eq!(hf.z[2], hf.z[1]);
        hf.nodata = vec![true; 3];
        assert!(hf
            .fill_nodata("t")
            .unwrap_err()
            .to_string()
            .contains("NoData"));
    }
}
