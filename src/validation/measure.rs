//! Measuring a run against an exact solution: one run sampled at a time, strip means, dam-break
//! and Thacker errors, fronts and shorelines as threshold crossings of a depth profile.

use crate::backend::BackendChoice;
use crate::backend::{Backend, FrameStats};
use crate::cpu::CpuBackend;
use crate::error::{Error, Result};
use crate::model::analytic::{relative_l1, ritter, Stoker, ThackerPlanar, ThackerRadial};
use crate::scene::region::Region;
use crate::scene::{Depth, GridSpec, Scene};
use std::time::Instant;

/// One run sampled at one time.
pub struct Outcome {
    pub field: Vec<f64>,
    pub grid: GridSpec,
    pub stats: FrameStats,
    pub wall_s: f64,
    pub particles: u64,
    /// Largest speed seen at any output frame.
    pub peak_speed: f64,
}

/// Runs `scene` on the CPU backend to time `t` and samples the depth field there.
pub fn simulate(scene: &Scene, t: f64) -> Result<Outcome> {
    simulate_with(Box::new(CpuBackend::new(scene)?), scene, t)
}

/// [`simulate`] on the backend `choice` resolves to.
pub fn simulate_on(scene: &Scene, t: f64, choice: BackendChoice) -> Result<Outcome> {
    let b = crate::backend::make_backend(scene, choice)?;
    simulate_with(b, scene, t).map_err(|e| e.with_context(&format!("(scene {})", scene.name)))
}

/// [`simulate`] on a given backend built from `scene`.
pub fn simulate_with(mut b: Box<dyn Backend>, scene: &Scene, t: f64) -> Result<Outcome> {
    let particles = b.stats()?.active;
    let start = Instant::now();
    let every = scene.spec.time.output_every;
    let mut peak: f64 = 0.0;
    let mut k = 1;
    while (k as f64) * every < t - 1e-12 {
        b.advance_to(k as f64 * every)?;
        peak = peak.max(b.stats()?.max_speed);
        k += 1;
    }
    b.advance_to(t)?;
    let wall_s = start.elapsed().as_secs_f64();
    let stats = b.stats()?;
    peak = peak.max(stats.max_speed);
    Ok(Outcome {
        field: b.depth_field(&scene.field_grid)?,
        grid: scene.field_grid,
        stats,
        wall_s,
        particles,
        peak_speed: peak,
    })
}

/// Depth averaged across the strip (over rows), one value per column.
pub fn column_means(o: &Outcome) -> Vec<f64> {
    strip_means(&o.grid, &o.field)
}

/// A field on `g` averaged over its rows: one value per column.
pub fn strip_means(g: &GridSpec, field: &[f64]) -> Vec<f64> {
    (0..g.nx)
        .map(|i| (0..g.ny).map(|j| field[j * g.nx + i]).sum::<f64>() / g.ny as f64)
        .collect()
}

/// (dam x, upstream depth, downstream depth) of a dam-break scene: the first water block is the
/// reservoir (a rect), an optional second one the downstream water.
/// A scene of another shape (a polygon, a level, no water) is refused as bad input: the
/// analytic solutions need exactly this shape.
pub fn dam_of(scene: &Scene) -> Result<(f64, f64, f64)> {
    let refuse = |what: &str| {
        Error::bad(format!(
            "{}: a dam-break validation case needs water[0] to be a rectangular reservoir of uniform depth (and water[1], if any, of uniform depth); {what}",
            scene.name
        ))
    };
    let first = scene
        .water
        .first()
        .ok_or_else(|| refuse("this scene has no water"))?;
    let (x0, hl) = match (&first.region, first.depth) {
        (Region::Rect { max, .. }, Depth::Uniform(d)) => (max.x, d),
        (Region::Rect { .. }, _) => return Err(refuse("its water[0] is given by a level")),
        _ => return Err(refuse("its water[0] is not a rect")),
    };
    let hr = match scene.water.get(1).map(|w| w.depth) {
        None => 0.0,
        Some(Depth::Uniform(d)) => d,
        Some(_) => return Err(refuse("its water[1] is given by a level")),
    };
    Ok((x0, hl, hr))
}

/// Relative L1 error of a dam break against Ritter (dry) or Stoker (wet) at time t.
pub fn dam_break_l1(scene: &Scene, o: &Outcome, t: f64) -> Result<f64> {
    let (x0, hl, hr) = dam_of(scene)?;
    let g = scene.params.gravity as f64;
    let got = column_means(o);
    let st = Stoker::new(x0, hl, hr.max(1e-300), g);
    let exact: Vec<f64> = (0..o.grid.nx)
        .map(|i| {
            let x = o.grid.center(i, 0).x;
            if hr > 0.0 {
                st.at(x, t).0
            } else {
                ritter(x, t, x0, hl, g).0
            }
        })
        .collect();
    Ok(relative_l1(&got, &exact))
}

/// The furthest x where the strip-averaged depth is above `threshold`.
pub fn front_position(o: &Outcome, threshold: f64) -> f64 {
    let d = column_means(o);
    (0..o.grid.nx)
        .rev()
        .find(|&i| d[i] > threshold)
        .map_or(0.0, |i| {
            // Interpolate between cell centres i and i + 1.
            let x = o.grid.center(i, 0).x;
            if i + 1 < d.len() {
                x + o.grid.dx * (d[i] - threshold) / (d[i] - d[i + 1])
            } else {
                x
            }
        })
        + o.grid.origin.x
}

pub const THACKER_RADIAL: ThackerRadial = ThackerRadial {
    h0: 0.1,
    a: 1.0,
    r0: 0.8,
    g: 9.81,
};
pub const THACKER_PLANAR: ThackerPlanar = ThackerPlanar {
    h0: 0.1,
    a: 1.0,
    eta: 0.5,
    g: 9.81,
};

/// Relative L1 of the SWASHES Thacker cases (bowl centred at (2, 2)) at time t.
pub fn thacker_l1(o: &Outcome, t: f64, planar: bool) -> f64 {
    let g = &o.grid;
    let mut exact = Vec::with_capacity(o.field.len());
    for j in 0..g.ny {
        for i in 0..g.nx {
            let p = g.center(i, j) - glam::DVec2::new(2.0, 2.0);
            exact.push(if planar {
                THACKER_PLANAR.depth(p.x, p.y, t)
            } else {
                THACKER_RADIAL.depth(p.length(), t)
            });
        }
    }
    relative_l1(&o.field, &exact)
}

/// Relative L∞ error: the largest pointwise difference over the largest exact value.
pub fn relative_linf(got: &[f64], exact: &[f64]) -> f64 {
    let num = got
        .iter()
        .zip(exact)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let den = exact.iter().copied().fold(0.0, f64::max);
    num / den
}

/// Where a depth profile `(x, d)` (x increasing) crosses `threshold`: the first and the last
/// crossing, each interpolated linearly between samples. None when the profile never crosses.
pub fn outer_crossings(x: &[f64], d: &[f64], threshold: f64) -> Option<(f64, f64)> {
    let at = |i: usize| x[i] + (x[i + 1] - x[i]) * (threshold - d[i]) / (d[i + 1] - d[i]);
    let crosses = |i: usize| (d[i] > threshold) != (d[i + 1] > threshold);
    let n = x.len().min(d.len());
    if n < 2 {
        return None;
    }
    let first = (0..n - 1).find(|&i| crosses(i))?;
    let last = (0..n - 1).rev().find(|&i| crosses(i))?;
    Some((at(first), at(last)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossings_are_interpolated_and_outermost() {
        let x = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        // Wet between 1 and 4 with a dry dip at 2.5: the outer crossings only.
        let d = [0.0, 1.0, 0.0, 1.0, 1.0, 0.0];
        let (a, b) = outer_crossings(&x, &d, 0.5).unwrap();
        assert!(
            (a - 0.5).abs() < 1e-12 && (b - 4.5).abs() < 1e-12,
            "{a} {b}"
        );
        assert_eq!(outer_crossings(&x, &[1.0; 6], 0.5), None);
        // A dam break: wet at the left wall, one crossing.
        let (a, b) = outer_crossings(&x, &[1.0, 1.0, 0.6, 0.2, 0.0, 0.0], 0.4).unwrap();
        assert!((a - 2.5).abs() < 1e-12 && a == b);
    }

    #[test]
    fn linf_is_relative_to_the_largest_exact_value() {
        let e = relative_linf(&[1.0, 2.5, 0.0], &[1.0, 2.0, 0.5]);
        assert!((e - 0.25).abs() < 1e-12, "{e}");
    }
}
