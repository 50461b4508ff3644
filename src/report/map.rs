//! PNG maps of a raster over the terrain: a north-west hillshade of the bed in grey beneath,
//! the raster's cells in viridis over it (cells without a value let the hillshade through),
//! a title and a labelled colour bar. North is up; one image pixel covers a whole number of
//! cells or a cell covers a whole number of pixels.

use super::write_atomic;
use crate::error::{Error, Result};
use crate::scene::terrain::Heightfield;
use crate::scene::GridSpec;
use glam::{DVec2, DVec3};
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;

/// The longest side the map part of an image is drawn at (pixels), about.
const MAP_SIDE: usize = 900;
const BAR_W: u32 = 170;
const TITLE_H: u32 = 34;

/// What a map shows.
pub struct MapSpec<'a> {
    pub title: &'a str,
    pub unit: &'a str,
    /// The value range the colours span; `None`: the values' own range.
    pub range: Option<(f64, f64)>,
}

/// The grey beneath a map: the bed's shade at each cell of a grid (NaN on NoData terrain).
pub struct Hillshade {
    shade: Vec<f64>,
}

impl Hillshade {
    /// Lambertian shade of `terrain` at each cell centre of `grid`, lit from the north-west
    /// at 45°, the slope read over about one cell.
    pub fn of(terrain: &Heightfield, grid: &GridSpec) -> Hillshade {
        let t = terrain;
        let d = grid.dx.min(grid.dy).max(t.dx.min(t.dy));
        let light = DVec3::new(-1.0, 1.0, std::f64::consts::SQRT_2).normalize();
        let mut shade = Vec::with_capacity(grid.nx * grid.ny);
        for j in 0..grid.ny {
            for i in 0..grid.nx {
                let p = grid.center(i, j);
                if t.nodata_at(p) {
                    shade.push(f64::NAN);
                    continue;
                }
                let dzdx =
                    (t.height_at(p + DVec2::X * d) - t.height_at(p - DVec2::X * d)) / (2.0 * d);
                let dzdy =
                    (t.height_at(p + DVec2::Y * d) - t.height_at(p - DVec2::Y * d)) / (2.0 * d);
                let n = DVec3::new(-dzdx, -dzdy, 1.0).normalize();
                shade.push(n.dot(light).clamp(0.0, 1.0));
            }
        }
        Hillshade { shade }
    }
}

/// Draws `values` (row 0 south; NaN where there is nothing to show) on `grid` over its
/// hillshade into a PNG at `path`.
pub fn write_png(
    path: &std::path::Path,
    grid: &GridSpec,
    values: &[f64],
    hillshade: &Hillshade,
    spec: &MapSpec,
) -> Result<()> {
    let (nx, ny) = (grid.nx, grid.ny);
    let longest = nx.max(ny).max(1);
    // Whole pixels per cell when the grid is small, whole cells per pixel when it is large.
    let (up, down) = if longest <= MAP_SIDE {
        ((MAP_SIDE / longest).max(1), 1)
    } else {
        (1, longest.div_ceil(MAP_SIDE))
    };
    let (mw, mh) = (nx.div_ceil(down) * up, ny.div_ceil(down) * up);
    let (w, h) = (mw as u32 + BAR_W, (mh as u32 + TITLE_H).max(320));
    let (lo, hi) = spec.range.unwrap_or_else(|| finite_range(values));
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut rgb = vec![255u8; (w * h * 3) as usize];
    for py in 0..mh {
        // Image rows run south from the top.
        let j = ny - 1 - ((py / up) * down).min(ny - 1);
        for px in 0..mw {
            let i = ((px / up) * down).min(nx - 1);
            let shade = hillshade.shade[j * nx + i];
            let base = if shade.is_nan() {
                [215.0, 215.0, 215.0]
            } else {
                let g = 70.0 + 170.0 * shade;
                [g, g, g]
            };
            let v = values[j * nx + i];
            let c = if v.is_finite() {
                let f = ((v - lo) / span).clamp(0.0, 1.0);
                let RGBColor(r, g, b) = ViridisRGB::get_color(f as f32);
                let a = 0.85;
                [
                    a * r as f64 + (1.0 - a) * base[0],
                    a * g as f64 + (1.0 - a) * base[1],
                    a * b as f64 + (1.0 - a) * base[2],
                ]
            } else {
                base
            };
            let k = (((py as u32 + TITLE_H) * w + px as u32) * 3) as usize;
            for (o, x) in rgb[k..k + 3].iter_mut().zip(c) {
                *o = x.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    crate::report::plot_font();
    let fail = |e: Box<dyn std::error::Error>| {
        Error::run(format!("{}: drawing the map: {e}", path.display()))
    };
    draw_labels(&mut rgb, (w, h), mw as u32, spec, (lo, hi)).map_err(fail)?;
    let rgba: Vec<u8> = rgb
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect();
    let bytes = crate::render::frames::encode_png(w, h, &rgba)?;
    write_atomic(path, &bytes)
}

/// The title above the map and the colour bar with its labels to the right of it.
fn draw_labels(
    rgb: &mut [u8],
    (w, h): (u32, u32),
    mw: u32,
    spec: &MapSpec,
    (lo, hi): (f64, f64),
) -> std::result::Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(rgb, (w, h)).into_drawing_area();
    let font = ("sans-serif", 18).into_font().color(&BLACK);
    root.draw(&Text::new(spec.title.to_string(), (8, 8), font.clone()))?;
    let (x0, y0, bw, bh) = (mw as i32 + 20, TITLE_H as i32 + 10, 24, 240);
    for k in 0..bh {
        let f = 1.0 - k as f32 / (bh - 1) as f32;
        let c = ViridisRGB::get_color(f);
        root.draw(&Rectangle::new(
            [(x0, y0 + k), (x0 + bw, y0 + k + 1)],
            c.filled(),
        ))?;
    }
    root.draw(&Rectangle::new(
        [(x0, y0), (x0 + bw, y0 + bh)],
        BLACK.stroke_width(1),
    ))?;
    let small = ("sans-serif", 15).into_font().color(&BLACK);
    for (f, v) in [(0.0, hi), (0.5, 0.5 * (lo + hi)), (1.0, lo)] {
        let y = y0 + (f * (bh - 1) as f64) as i32 - 7;
        root.draw(&Text::new(
            format!("{} {}", label(v), spec.unit),
            (x0 + bw + 8, y),
            small.clone(),
        ))?;
    }
    root.present()?;
    Ok(())
}

fn label(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-2..1e5).contains(&a) {
        format!("{v:.2e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.3}")
    }
}

/// The smallest and largest finite values (0, 1 when there is none).
pub fn finite_range(values: &[f64]) -> (f64, f64) {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if lo <= hi {
        (lo, hi)
    } else {
        (0.0, 1.0)
    }
}
