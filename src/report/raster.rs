//! ESRI ASCII grids: the format every GIS opens. Rows are written north first.

use crate::scene::GridSpec;
use std::fmt::Write;

pub fn asc(grid: &GridSpec, values: &[f64], nodata: f64) -> String {
    let mut s = String::with_capacity(values.len() * 10 + 200);
    let _ = writeln!(s, "ncols        {}", grid.nx);
    let _ = writeln!(s, "nrows        {}", grid.ny);
    let _ = writeln!(s, "xllcorner    {}", grid.origin.x);
    let _ = writeln!(s, "yllcorner    {}", grid.origin.y);
    if (grid.dx - grid.dy).abs() <= 1e-9 * grid.dx {
        let _ = writeln!(s, "cellsize     {}", grid.dx);
    } else {
        let _ = writeln!(s, "dx           {}", grid.dx);
        let _ = writeln!(s, "dy           {}", grid.dy);
    }
    let _ = writeln!(s, "NODATA_value {nodata}");
    for j in (0..grid.ny).rev() {
        let row = &values[j * grid.nx..(j + 1) * grid.nx];
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                s.push(' ');
            }
            let _ = write!(s, "{:.6e}", v);
        }
        s.push('\n');
    }
    s
}

/// Reads back a grid written by [`asc`] (or any ESRI ASCII grid with square cells), row 0 south.
pub fn read_asc_values(text: &str) -> Option<(usize, usize, Vec<f64>)> {
    let mut nx = 0;
    let mut ny = 0;
    let mut vals = Vec::new();
    let mut rows = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("ncols") => nx = it.next()?.parse().ok()?,
            Some("nrows") => ny = it.next()?.parse().ok()?,
            Some(k) if k.chars().next()?.is_ascii_alphabetic() => {}
            Some(_) => rows.push(
                line.split_whitespace()
                    .map(|v| v.parse::<f64>().ok())
                    .collect::<Option<Vec<_>>>()?,
            ),
            None => {}
        }
    }
    for r in rows.into_iter().rev() {
        vals.extend(r);
    }
    (vals.len() == nx * ny).then_some((nx, ny, vals))
}
