//! Rasters on a run's field grid, in the formats a GIS opens: ESRI ASCII (rows north first,
//! with the DEM's `.prj` copied beside it) and float32 GeoTIFF (`geotiff`). Coordinates are the
//! terrain's own system's (for a DEM given in degrees, degrees again).

use super::{geotiff, write_atomic};
use crate::error::Result;
use crate::scene::georef::Georef;
use crate::scene::GridSpec;
use glam::DVec2;
use serde::{Deserialize, Serialize};
use std::fmt::Write;
use std::path::Path;

/// The NoData value of every raster freshet writes.
pub const NODATA: f64 = -9999.0;

/// Which files a raster is written as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// ESRI ASCII grid (`.asc`, and `.prj` where the DEM had one).
    #[default]
    Asc,
    /// Float32 GeoTIFF (`.tif`).
    Geotiff,
    /// Both.
    Both,
}

impl Format {
    fn asc(self) -> bool {
        self != Format::Geotiff
    }
    fn tif(self) -> bool {
        self != Format::Asc
    }
}

/// `<stem>.<ext>`: the extension added, not substituted (a stem like `depth_2.24285` keeps its
/// decimals).
pub fn with_ext(stem: &Path, ext: &str) -> std::path::PathBuf {
    let mut s = stem.as_os_str().to_os_string();
    s.push(".");
    s.push(ext);
    s.into()
}

/// Writes `values` (row 0 south) as `<stem>.asc` and/or `<stem>.tif`, each atomically.
pub fn write(
    stem: &Path,
    grid: &GridSpec,
    values: &[f64],
    georef: Option<&Georef>,
    format: Format,
) -> Result<()> {
    if format.asc() {
        write_atomic(
            &with_ext(stem, "asc"),
            asc(grid, values, NODATA, georef).as_bytes(),
        )?;
        if let Some(prj) = georef.and_then(|g| g.prj.as_deref()) {
            write_atomic(&with_ext(stem, "prj"), prj.as_bytes())?;
        }
    }
    if format.tif() {
        let path = with_ext(stem, "tif");
        let bytes = geotiff::encode(grid, values, NODATA, georef)
            .map_err(|e| crate::error::Error::run(format!("{}: {e}", path.display())))?;
        write_atomic(&path, &bytes)?;
    }
    Ok(())
}

/// An ESRI ASCII grid. Non-finite values are written as `nodata`.
pub fn asc(grid: &GridSpec, values: &[f64], nodata: f64, georef: Option<&Georef>) -> String {
    let identity = Georef::identity();
    let g = georef.unwrap_or(&identity);
    let corner = g.to_crs(grid.origin);
    let cell = g.scale * DVec2::new(grid.dx, grid.dy);
    let mut s = String::with_capacity(values.len() * 10 + 200);
    let _ = writeln!(s, "ncols        {}", grid.nx);
    let _ = writeln!(s, "nrows        {}", grid.ny);
    let _ = writeln!(s, "xllcorner    {}", corner.x);
    let _ = writeln!(s, "yllcorner    {}", corner.y);
    if (cell.x - cell.y).abs() <= 1e-9 * cell.x {
        let _ = writeln!(s, "cellsize     {}", cell.x);
    } else {
        let _ = writeln!(s, "dx           {}", cell.x);
        let _ = writeln!(s, "dy           {}", cell.y);
    }
    let _ = writeln!(s, "NODATA_value {nodata}");
    for j in (0..grid.ny).rev() {
        let row = &values[j * grid.nx..(j + 1) * grid.nx];
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                s.push(' ');
            }
            let v = if v.is_finite() { *v } else { nodata };
            let _ = write!(s, "{:.6e}", v);
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_extension_is_added_to_a_stem_with_decimals() {
        let p = with_ext(Path::new("fields/depth_2.24285"), "tif");
        assert_eq!(p, Path::new("fields/depth_2.24285.tif"));
    }
}
