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
