//! Float32 GeoTIFF rasters: one band, north row first, PixelIsArea, with ModelPixelScale,
//! ModelTiepoint (the north-west corner), a GeoKeyDirectory naming the terrain's coordinate
//! system where the DEM named one, and GDAL_NODATA, so QGIS and GDAL place them on the DEM.

use crate::error::{Error, Result};
use crate::scene::dem::geokey;
use crate::scene::georef::Georef;
use crate::scene::GridSpec;
use glam::DVec2;
use std::io::Cursor;
use tiff::encoder::{colortype::Gray32Float, TiffEncoder};
use tiff::tags::Tag;

/// The GDAL_NODATA tag (an ASCII number).
pub const GDAL_NODATA_TAG: u16 = 42113;

/// The bytes of a GeoTIFF of `values` (row 0 south, as every field in freshet) on `grid`.
/// Non-finite values and `nodata` itself are written as `nodata`.
pub fn encode(
    grid: &GridSpec,
    values: &[f64],
    nodata: f64,
    georef: Option<&Georef>,
) -> Result<Vec<u8>> {
    let (nx, ny) = (grid.nx, grid.ny);
    assert_eq!(values.len(), nx * ny, "raster values do not fit the grid");
    let mut data = Vec::with_capacity(nx * ny);
    for j in (0..ny).rev() {
        for v in &values[j * nx..(j + 1) * nx] {
            data.push(if v.is_finite() {
                *v as f32
            } else {
                nodata as f32
            });
        }
    }
    let identity = Georef::identity();
    let g = georef.unwrap_or(&identity);
    // The north-west corner and the cell size in the system's own units.
    let nw = g.to_crs(grid.origin + DVec2::new(0.0, ny as f64 * grid.dy));
    let cell = g.scale * DVec2::new(grid.dx, grid.dy);
    let (keys, ascii) = directory(georef);
    let err = |e: tiff::TiffError| Error::run(format!("GeoTIFF encoding failed: {e}"));
    let mut buf = Cursor::new(Vec::new());
    {
        let mut enc = TiffEncoder::new(&mut buf).map_err(err)?;
        let mut img = enc
            .new_image::<Gray32Float>(nx as u32, ny as u32)
            .map_err(err)?;
        let e = img.encoder();
        e.write_tag(Tag::Unknown(33550), &[cell.x, cell.y, 0.0][..])
            .map_err(err)?;
        e.write_tag(Tag::Unknown(33922), &[0.0, 0.0, 0.0, nw.x, nw.y, 0.0][..])
            .map_err(err)?;
        e.write_tag(Tag::Unknown(geokey::DIRECTORY_TAG), &keys[..])
            .map_err(err)?;
        if !ascii.is_empty() {
            e.write_tag(Tag::Unknown(geokey::ASCII_PARAMS_TAG), ascii.as_str())
                .map_err(err)?;
        }
        e.write_tag(Tag::Unknown(GDAL_NODATA_TAG), format!("{nodata}").as_str())
            .map_err(err)?;
        img.write_data(&data).map_err(err)?;
    }
    Ok(buf.into_inner())
}

/// The GeoKeyDirectory (version 1.1.0, keys in ascending order) and its ASCII parameters.
fn directory(georef: Option<&Georef>) -> (Vec<u16>, String) {
    let mut entries: Vec<[u16; 4]> = Vec::new();
    let mut ascii = String::new();
    if let Some(g) = georef.filter(|g| g.epsg.is_some() || g.citation.is_some()) {
        let model = if g.geographic {
            geokey::MODEL_GEOGRAPHIC
        } else {
            geokey::MODEL_PROJECTED
        };
        entries.push([geokey::MODEL_TYPE, 0, 1, model]);
        entries.push([geokey::RASTER_TYPE, 0, 1, geokey::PIXEL_IS_AREA]);
        if let Some(c) = &g.citation {
            // GeoAsciiParams is ASCII: other characters (a "Zürich" in a .prj) become '?'.
            let clean: String = c
                .chars()
                .map(|ch| match ch {
                    '|' => '/',
                    ' '..='~' => ch,
                    _ => '?',
                })
                .collect();
            let text = format!("{clean}|");
            entries.push([
                geokey::CITATION,
                geokey::ASCII_PARAMS_TAG,
                text.len() as u16,
                ascii.len() as u16,
            ]);
            ascii.push_str(&text);
        }
        // Without a code the system is left to the citation: a "user-defined" 32767 would
        // need its parameters written out too.
        if let Some(code) = g.epsg {
            let id = if g.geographic {
                geokey::GEOGRAPHIC_TYPE
            } else {
                geokey::PROJECTED_TYPE
            };
            entries.push([id, 0, 1, code]);
        }
    } else {
        entries.push([geokey::RASTER_TYPE, 0, 1, geokey::PIXEL_IS_AREA]);
    }
    entries.sort_by_key(|e| e[0]);
    let mut keys = vec![1, 1, 0, entries.len() as u16];
    keys.extend(entries.iter().flatten());
    (keys, ascii)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directory_lists_keys_in_order_with_their_citation() {
        let g = Georef {
            epsg: Some(32756),
            citation: Some("UTM 56 | WGS84".into()),
            ..Georef::identity()
        };
        let (keys, ascii) = directory(Some(&g));
        assert_eq!(&keys[..4], &[1, 1, 0, 4]);
        let ids: Vec<u16> = keys[4..].chunks(4).map(|k| k[0]).collect();
        assert_eq!(ids, vec![1024, 1025, 1026, 3072]);
        assert_eq!(ascii, "UTM 56 / WGS84|");
        assert_eq!(keys[4 + 3 * 4 + 3], 32756);
        let (bare, text) = directory(None);
        assert_eq!(bare, vec![1, 1, 0, 1, 1025, 0, 1, 1]);
        assert!(text.is_empty());
    }
}
