//! DEM readers: ESRI ASCII grids, GeoTIFF, greyscale PNG heightmaps and NumPy `.npz`, each
//! into a [`Heightfield`]. A malformed file is refused with the cell, tag or array it is about.

use super::georef::Georef;
use super::terrain::{check_grid_size, Heightfield};
use crate::error::{Error, Result};
use glam::DVec2;
use std::io::Read;
use std::path::Path;

/// Reads a DEM by extension: `.asc`, `.tif`/`.tiff`, `.png`, `.npz`.
pub fn read_dem(path: &Path, opts: &DemOptions) -> Result<Heightfield> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let mut hf = match ext.as_str() {
        "asc" => read_asc(path)?,
        "tif" | "tiff" => read_geotiff(path)?,
        "png" => read_png(path, opts)?,
        "npz" => read_npz(path, opts)?,
        _ => {
            return Err(Error::bad(format!(
                "{}: unknown DEM format '.{ext}' (expected .asc, .tif, .png or .npz)",
                path.display()
            )))
        }
    };
    if hf.nx < 2 || hf.ny < 2 {
        return Err(Error::bad(format!(
            "{}: a DEM needs at least 2 × 2 cells, this one has {} × {}",
            path.display(),
            hf.nx,
            hf.ny
        )));
    }
    if let Some(k) =
        hf.z.iter()
            .zip(&hf.nodata)
            .position(|(z, &nd)| !nd && !z.is_finite())
    {
        return Err(Error::bad(format!(
            "{}: cell (column {}, row {} from the south) is not a finite number",
            path.display(),
            k % hf.nx,
            k / hf.nx
        )));
    }
    hf.fill_nodata(&path.display().to_string())?;
    Ok(hf)
}

#[derive(Debug, Clone, Default)]
pub struct DemOptions {
    pub height_scale: Option<f64>,
    pub height_offset: Option<f64>,
    pub cell: Option<f64>,
    pub array: Option<String>,
}

/// ESRI ASCII grid. Errors name the line (and the cell) at fault.
pub fn read_asc(path: &Path) -> Result<Heightfield> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::input_io(path, e))?;
    let p = path.display();
    let mut lines = text.lines().enumerate().peekable();
    let mut header = std::collections::HashMap::new();
    while let Some((_, line)) = lines.peek() {
        let mut it = line.split_whitespace();
        let Some(key) = it.next() else {
            lines.next();
            continue;
        };
        if key.parse::<f64>().is_ok() || key.starts_with('-') {
            break;
        }
        let (ln, line) = lines.next().unwrap();
        let val = it.next().ok_or_else(|| {
            Error::bad(format!(
                "{p}:{}: header key '{key}' has no value: '{line}'",
                ln + 1
            ))
        })?;
        let v: f64 = val.parse().map_err(|_| {
            Error::bad(format!(
                "{p}:{}: header '{key}' value '{val}' is not a number",
                ln + 1
            ))
        })?;
        header.insert(key.to_ascii_lowercase(), v);
    }
    let get = |k: &str| {
        header
            .get(k)
            .copied()
            .ok_or_else(|| Error::bad(format!("{p}: ESRI ASCII header lacks '{k}'")))
    };
    let nx = get("ncols")? as usize;
    let ny = get("nrows")? as usize;
    let cell = get("cellsize")?;
    if cell <= 0.0 || nx == 0 || ny == 0 {
        return Err(Error::bad(format!(
            "{p}: header gives ncols {nx}, nrows {ny}, cellsize {cell}: all must be positive"
        )));
    }
    let (x0, y0) = match (header.get("xllcorner"), header.get("xllcenter")) {
        (Some(&x), _) => (x, get("yllcorner")?),
        (None, Some(&x)) => (x - 0.5 * cell, get("yllcenter")? - 0.5 * cell),
        _ => {
            return Err(Error::bad(format!(
                "{p}: header lacks 'xllcorner' or 'xllcenter'"
            )))
        }
    };
    let nodata_value = header.get("nodata_value").copied();
    check_grid_size(nx, ny, &format!("{p}: header"))?;
    let mut z = vec![0.0; nx * ny];
    let mut nodata = vec![false; nx * ny];
    let mut row = 0usize;
    for (ln, line) in lines {
        let vals: Vec<&str> = line.split_whitespace().collect();
        if vals.is_empty() {
            continue;
        }
        if row >= ny {
            return Err(Error::bad(format!(
                "{p}:{}: more data rows than nrows = {ny}",
                ln + 1
            )));
        }
        if vals.len() != nx {
            return Err(Error::bad(format!(
                "{p}:{}: data row {} has {} values, ncols = {nx}",
                ln + 1,
                row + 1,
                vals.len()
            )));
        }
        let j = ny - 1 - row; // first data row is the northern one
        for (i, s) in vals.iter().enumerate() {
            let v: f64 = s.parse().map_err(|_| {
                Error::bad(format!(
                    "{p}:{}: cell {} of row {} is '{s}', not a number",
                    ln + 1,
                    i + 1,
                    row + 1
                ))
            })?;
            let k = j * nx + i;
            if nodata_value.is_some_and(|nd| v == nd) {
                nodata[k] = true;
            } else {
                z[k] = v;
            }
        }
        row += 1;
    }
    if row != ny {
        return Err(Error::bad(format!(
            "{p}: {row} data rows, nrows = {ny} (file truncated?)"
        )));
    }
    Ok(Heightfield {
        nx,
        ny,
        dx: cell,
        dy: cell,
        origin: DVec2::new(x0, y0),
        z,
        nodata,
        georef: prj_beside(path),
    })
}

/// GeoTIFF with int16, uint16 or float32 samples; ModelPixelScale and ModelTiepoint give the
/// cell size and the corner, the GDAL_NODATA tag the NoData value.
pub fn read_geotiff(path: &Path) -> Result<Heightfield> {
    use tiff::decoder::{Decoder, DecodingResult};
    use tiff::tags::Tag;
    let p = path.display();
    let file = std::fs::File::open(path).map_err(|e| Error::input_io(path, e))?;
    let terr = |e: tiff::TiffError| Error::bad(format!("{p}: not a readable GeoTIFF: {e}"));
    let mut dec = Decoder::new(std::io::BufReader::new(file)).map_err(terr)?;
    let (w, h) = dec.dimensions().map_err(terr)?;
    let (nx, ny) = (w as usize, h as usize);
    let scale = dec
        .find_tag(Tag::Unknown(33550))
        .map_err(terr)?
        .map(|v| v.into_f64_vec())
        .transpose()
        .map_err(terr)?
        .ok_or_else(|| Error::bad(format!("{p}: no ModelPixelScaleTag (33550): not a GeoTIFF")))?;
    let tie = dec
        .find_tag(Tag::Unknown(33922))
        .map_err(terr)?
        .map(|v| v.into_f64_vec())
        .transpose()
        .map_err(terr)?
        .ok_or_else(|| Error::bad(format!("{p}: no ModelTiepointTag (33922): not a GeoTIFF")))?;
    if scale.len() < 2 || tie.len() < 6 || scale[0] <= 0.0 || scale[1] <= 0.0 {
        return Err(Error::bad(format!(
            "{p}: malformed georeferencing (pixel scale {scale:?}, tiepoint {tie:?})"
        )));
    }
    let nodata_value: Option<f64> = match dec.find_tag(Tag::Unknown(42113)) {
        Ok(Some(v)) => v
            .into_string()
            .ok()
            .and_then(|s| s.trim_matches(char::from(0)).trim().parse().ok()),
        _ => None,
    };
    let data: Vec<f64> = match dec.read_image().map_err(terr)? {
        DecodingResult::I16(v) => v.into_iter().map(f64::from).collect(),
        DecodingResult::U16(v) => v.into_iter().map(f64::from).collect(),
        DecodingResult::F32(v) => v.into_iter().map(f64::from).collect(),
        DecodingResult::F64(v) => v,
        DecodingResult::I32(v) => v.into_iter().map(f64::from).collect(),
        _ => {
            return Err(Error::bad(format!(
                "{p}: unsupported sample format (int16, uint16, int32, float32, float64 are read)"
            )))
        }
    };
    check_grid_size(nx, ny, &format!("{p}: ImageWidth × ImageLength"))?;
    if data.len() < nx * ny {
        return Err(Error::bad(format!(
            "{p}: image holds {} samples, {nx} × {ny} expected (one band)",
            data.len()
        )));
    }
    let (dx, dy) = (scale[0], scale[1]);
    let georef = geokeys(&mut dec, &p.to_string())?;
    // Tiepoint: raster (i, j) ↦ world (x, y), the top-left corner of that pixel; with
    // PixelIsPoint, its centre (the corner is then half a cell up and to the left).
    let half = if georef.source_pixel_is_point {
        0.5
    } else {
        0.0
    };
    let x0 = tie[3] - (tie[0] + half) * dx;
    let ytop = tie[4] + (tie[1] + half) * dy;
    let mut z = vec![0.0; nx * ny];
    let mut nodata = vec![false; nx * ny];
    for r in 0..ny {
        let j = ny - 1 - r;
        for i in 0..nx {
            let v = data[r * nx + i];
            if nodata_value.is_some_and(|nd| v == nd) {
                nodata[j * nx + i] = true;
            } else {
                z[j * nx + i] = v;
            }
        }
    }
    Ok(Heightfield {
        nx,
        ny,
        dx,
        dy,
        origin: DVec2::new(x0, ytop - ny as f64 * dy),
        z,
        nodata,
        georef: Some(georef),
    })
}

/// GeoKey ids this reader and the writer (`report::geotiff`) use.
pub mod geokey {
    pub const MODEL_TYPE: u16 = 1024;
    pub const RASTER_TYPE: u16 = 1025;
    pub const CITATION: u16 = 1026;
    pub const GEOGRAPHIC_TYPE: u16 = 2048;
    pub const GEOG_CITATION: u16 = 2049;
    pub const PROJECTED_TYPE: u16 = 3072;
    pub const PCS_CITATION: u16 = 3073;
    /// GTModelType values.
    pub const MODEL_PROJECTED: u16 = 1;
    pub const MODEL_GEOGRAPHIC: u16 = 2;
    /// GTRasterType values.
    pub const PIXEL_IS_AREA: u16 = 1;
    pub const PIXEL_IS_POINT: u16 = 2;
    /// TIFF tags holding the keys and their ASCII parameters.
    pub const DIRECTORY_TAG: u16 = 34735;
    pub const ASCII_PARAMS_TAG: u16 = 34737;
}

/// The coordinate system and raster type a GeoTIFF's GeoKeyDirectory states (absent keys: an
/// unknown system, PixelIsArea as the standard's default).
fn geokeys<R: std::io::Read + std::io::Seek>(
    dec: &mut tiff::decoder::Decoder<R>,
    p: &str,
) -> Result<Georef> {
    use tiff::tags::Tag;
    let mut g = Georef::identity();
    let Ok(Some(dir)) = dec.find_tag(Tag::Unknown(geokey::DIRECTORY_TAG)) else {
        return Ok(g);
    };
    let keys: Vec<u32> = dir
        .into_u32_vec()
        .map_err(|e| Error::bad(format!("{p}: GeoKeyDirectoryTag (34735) unreadable: {e}")))?;
    let ascii = match dec.find_tag(Tag::Unknown(geokey::ASCII_PARAMS_TAG)) {
        Ok(Some(v)) => v.into_string().unwrap_or_default(),
        _ => String::new(),
    };
    if keys.len() < 4 || keys.len() < 4 + 4 * keys[3] as usize {
        return Err(Error::bad(format!(
            "{p}: GeoKeyDirectoryTag (34735) holds {} values, its header announces {} keys",
            keys.len(),
            keys.get(3).copied().unwrap_or(0)
        )));
    }
    for k in keys[4..4 + 4 * keys[3] as usize].chunks_exact(4) {
        let (id, loc, count, val) = (k[0] as u16, k[1] as u16, k[2] as usize, k[3]);
        let text = || {
            (loc == geokey::ASCII_PARAMS_TAG)
                .then(|| ascii.get(val as usize..val as usize + count))
                .flatten()
                .map(|s| s.trim_end_matches(['|', '\0']).trim().to_string())
                .filter(|s| !s.is_empty())
        };
        match id {
            geokey::MODEL_TYPE if loc == 0 => g.geographic = val == geokey::MODEL_GEOGRAPHIC as u32,
            geokey::RASTER_TYPE if loc == 0 => {
                g.source_pixel_is_point = val == geokey::PIXEL_IS_POINT as u32
            }
            // 32767 is "user-defined": no code. A projected system's code wins over its datum's.
            geokey::PROJECTED_TYPE | geokey::GEOGRAPHIC_TYPE
                if loc == 0
                    && val > 0
                    && val < 32767
                    && (g.epsg.is_none() || id == geokey::PROJECTED_TYPE) =>
            {
                g.epsg = Some(val as u16);
            }
            geokey::CITATION | geokey::PCS_CITATION | geokey::GEOG_CITATION
                if g.citation.is_none() || id == geokey::PCS_CITATION =>
            {
                g.citation = text().or(g.citation.take());
            }
            _ => {}
        }
    }
    Ok(g)
}

/// An ESRI ASCII grid's coordinate system from the `.prj` beside it, when there is one.
fn prj_beside(path: &Path) -> Option<Georef> {
    let text = std::fs::read_to_string(path.with_extension("prj")).ok()?;
    let epsg = super::georef::epsg_from_prj(&text);
    let keyword_geographic = text
        .lines()
        .any(|l| l.split_whitespace().eq(["Projection", "GEOGRAPHIC"]));
    Some(Georef {
        epsg,
        geographic: (text.contains("GEOGCS[") && !text.contains("PROJCS["))
            || keyword_geographic
            || epsg.is_some_and(|c| (4001..5000).contains(&c)),
        citation: Some(super::georef::citation_from_prj(&text)),
        prj: Some(text),
        ..Georef::identity()
    })
}

/// Greyscale PNG (16-bit, or 8-bit): height = height_offset + grey · height_scale. The cell size
/// comes from the scene (`terrain.cell`); the origin is (0, 0).
pub fn read_png(path: &Path, opts: &DemOptions) -> Result<Heightfield> {
    let p = path.display();
    let scale = opts.height_scale.ok_or_else(|| {
        Error::bad(format!(
            "{p}: a PNG heightmap needs terrain.height_scale (metres per grey level)"
        ))
    })?;
    let cell = opts
        .cell
        .ok_or_else(|| Error::bad(format!("{p}: a PNG heightmap needs terrain.cell (metres)")))?;
    let file = std::fs::File::open(path).map_err(|e| Error::input_io(path, e))?;
    let perr = |e: png::DecodingError| Error::bad(format!("{p}: not a readable PNG: {e}"));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .map_err(perr)?;
    let info = reader.info();
    let (nx, ny) = (info.width as usize, info.height as usize);
    let (color, depth) = (info.color_type, info.bit_depth);
    if color != png::ColorType::Grayscale {
        return Err(Error::bad(format!(
            "{p}: heightmap must be greyscale, this PNG is {color:?}"
        )));
    }
    let mut buf = vec![0u8; reader.output_buffer_size().unwrap_or(0)];
    let frame = reader.next_frame(&mut buf).map_err(perr)?;
    let line = frame.line_size;
    let offset = opts.height_offset.unwrap_or(0.0);
    let grey = |r: usize, i: usize| -> f64 {
        match depth {
            png::BitDepth::Sixteen => {
                u16::from_be_bytes([buf[r * line + 2 * i], buf[r * line + 2 * i + 1]]) as f64
            }
            _ => buf[r * line + i] as f64,
        }
    };
    if !matches!(depth, png::BitDepth::Sixteen | png::BitDepth::Eight) {
        return Err(Error::bad(format!(
            "{p}: {depth:?}-bit PNG; 8 or 16 bits expected"
        )));
    }
    check_grid_size(nx, ny, &format!("{p}: PNG size"))?;
    let mut hf = Heightfield::from_fn(nx, ny, cell, cell, |_, _| 0.0);
    for r in 0..ny {
        for i in 0..nx {
            hf.z[(ny - 1 - r) * nx + i] = offset + scale * grey(r, i);
        }
    }
    Ok(hf)
}

/// NumPy `.npz`: a 2-D elevation array (`terrain.array`, else the first of
/// [`ELEVATION_NAMES`] present) and its geometry, either as scalars `dx`, `dy`, `xmin`, `ymin`
/// with row 0 north (the matplotlib Jacksboro sample), or as coordinate vectors of the cell
/// centres, `lon`/`lat` (or `longitude`/`latitude`, `x`/`y` in metres), in either order along
/// each axis. Geographic grids (lon/lat, or scalars with |xmin| ≤ 180 and a step under 0.1) are
/// converted to metres at the grid's mean latitude
/// (111 320 m · cos φ per degree east, 110 574 m north). A missing array is refused with the
/// arrays the archive holds.
pub fn read_npz(path: &Path, opts: &DemOptions) -> Result<Heightfield> {
    let p = path.display();
    let file = std::fs::File::open(path).map_err(|e| Error::input_io(path, e))?;
    let mut zip = zip::ZipArchive::new(file)
        .map_err(|e| Error::bad(format!("{p}: not a readable .npz (zip) archive: {e}")))?;
    let names: Vec<String> = zip
        .file_names()
        .map(|n| n.trim_end_matches(".npy").to_string())
        .collect();
    let found = || {
        let mut n: Vec<String> = names.iter().map(|n| format!("'{n}'")).collect();
        n.sort();
        match n.is_empty() {
            true => "the archive holds no arrays".to_string(),
            false => format!("the archive holds {}", n.join(", ")),
        }
    };
    let has = |n: &str| names.iter().any(|m| m == n);
    let mut read = |name: &str| -> Result<Npy> {
        let mut f = zip
            .by_name(&format!("{name}.npy"))
            .map_err(|_| Error::bad(format!("{p}: no array '{name}' in the archive")))?;
        let mut bytes = Vec::new();
        f.read_to_end(&mut bytes)
            .map_err(|e| Error::bad(format!("{p}: array '{name}': {e}")))?;
        Npy::parse(&bytes).map_err(|e| Error::bad(format!("{p}: array '{name}': {e}")))
    };
    let array = match &opts.array {
        Some(a) if has(a) => a.clone(),
        Some(a) => {
            return Err(Error::bad(format!(
                "{p}: no array '{a}' (terrain.array); {}",
                found()
            )))
        }
        None => ELEVATION_NAMES
            .iter()
            .find(|n| has(n))
            .map(|n| n.to_string())
            .ok_or_else(|| {
                Error::bad(format!(
                    "{p}: no elevation array (looked for {}); {}; name it with terrain.array",
                    ELEVATION_NAMES.join(", "),
                    found()
                ))
            })?,
    };
    let elev = read(&array)?;
    if elev.shape.len() != 2 {
        return Err(Error::bad(format!(
            "{p}: array '{array}' has shape {:?}, a 2-D grid expected",
            elev.shape
        )));
    }
    let (ny, nx) = (elev.shape[0], elev.shape[1]);
    check_grid_size(nx, ny, &format!("{p}: array '{array}'"))?;
    let scalar = |a: Npy, n: &str| -> Result<f64> {
        a.data
            .first()
            .copied()
            .ok_or_else(|| Error::bad(format!("{p}: array '{n}' is empty")))
    };
    // The geometry: cell sizes, the south-west corner, the order of rows and columns, and
    // whether the coordinates are degrees.
    let g = if ["dx", "dy", "xmin", "ymin"].iter().all(|n| has(n)) {
        let (dx, dy) = (scalar(read("dx")?, "dx")?, scalar(read("dy")?, "dy")?);
        // Where xmax/ymax are given too, the south-west corner is the smaller of each pair:
        // matplotlib's Jacksboro sample stores its northern edge as `ymin` (36.733) and its
        // southern as `ymax` (36.446).
        let mut low = |lo: &str, hi: &str| -> Result<f64> {
            let a = scalar(read(lo)?, lo)?;
            Ok(if has(hi) {
                a.min(scalar(read(hi)?, hi)?)
            } else {
                a
            })
        };
        let xmin = low("xmin", "xmax")?;
        let ymin = low("ymin", "ymax")?;
        Geometry {
            dx,
            dy,
            xmin,
            ymin,
            north_first: true,
            east_first: false,
            // The scalar layout does not say: a small step near the prime meridian is degrees.
            degrees: xmin.abs() <= 180.0 && dx < 0.1,
        }
    } else if let Some(&(xn, yn)) = COORDINATE_NAMES.iter().find(|(x, y)| has(x) && has(y)) {
        let (xs, ys) = (read(xn)?, read(yn)?);
        let (x0, dx) = uniform_axis(&xs, xn, nx, &format!("{p}"), "columns")?;
        let (y0, dy) = uniform_axis(&ys, yn, ny, &format!("{p}"), "rows")?;
        // Centres to the corner, whichever way each axis runs.
        let corner = |v0: f64, d: f64, n: usize| v0.min(v0 + d * (n as f64 - 1.0)) - 0.5 * d.abs();
        Geometry {
            dx: dx.abs(),
            dy: dy.abs(),
            xmin: corner(x0, dx, nx),
            ymin: corner(y0, dy, ny),
            north_first: dy < 0.0,
            east_first: dx < 0.0,
            degrees: xn != "x",
        }
    } else {
        return Err(Error::bad(format!(
            "{p}: no grid geometry for '{array}': give scalars dx, dy, xmin, ymin or coordinate vectors lon/lat (longitude/latitude, x/y); {}",
            found()
        )));
    };
    let Geometry {
        dx, dy, xmin, ymin, ..
    } = g;
    if !(dx > 0.0 && dy > 0.0 && dx.is_finite() && dy.is_finite()) {
        return Err(Error::bad(format!(
            "{p}: cell size {dx} × {dy}: must be positive"
        )));
    }
    let (mut dxm, mut dym, mut origin) = (dx, dy, DVec2::new(xmin, ymin));
    let mut georef = None;
    if g.degrees {
        let lat = (ymin + 0.5 * ny as f64 * dy).to_radians();
        dxm = dx * 111_320.0 * lat.cos();
        dym = dy * 110_574.0;
        origin = DVec2::ZERO;
        // Back to degrees for what the run writes: WGS 84 longitude and latitude.
        georef = Some(Georef {
            epsg: Some(4326),
            geographic: true,
            citation: Some("WGS 84 (longitude, latitude from the archive)".into()),
            offset: DVec2::new(xmin, ymin),
            scale: DVec2::new(dx / dxm, dy / dym),
            ..Georef::identity()
        });
    }
    let mut hf = Heightfield::from_fn(nx, ny, dxm, dym, |_, _| 0.0);
    hf.origin = origin;
    hf.georef = georef;
    for r in 0..ny {
        let row = if g.north_first { ny - 1 - r } else { r };
        for i in 0..nx {
            let k = if elev.fortran { i * ny + r } else { r * nx + i };
            let col = if g.east_first { nx - 1 - i } else { i };
            hf.z[row * nx + col] = elev.data[k];
        }
    }
    Ok(hf)
}

/// Where an `.npz` grid lies: cell sizes, the south-west corner, which way rows and columns
/// run in the array, and whether the coordinates are degrees (converted to metres).
struct Geometry {
    dx: f64,
    dy: f64,
    xmin: f64,
    ymin: f64,
    north_first: bool,
    east_first: bool,
    degrees: bool,
}

/// The elevation arrays an `.npz` is searched for, in order.
pub const ELEVATION_NAMES: [&str; 7] = ["elevation", "z", "elev", "dem", "height", "topo", "data"];

/// Coordinate-vector pairs (x, y) of an `.npz`'s cell centres, in order.
const COORDINATE_NAMES: [(&str, &str); 3] = [("lon", "lat"), ("longitude", "latitude"), ("x", "y")];

/// A 1-D coordinate vector of `n` evenly spaced cell centres: (first, step). The step may be
/// negative (north first).
fn uniform_axis(v: &Npy, name: &str, n: usize, p: &str, what: &str) -> Result<(f64, f64)> {
    if v.shape.len() != 1 || v.data.len() != n {
        return Err(Error::bad(format!(
            "{p}: coordinate vector '{name}' has shape {:?}; the elevations have {n} {what}",
            v.shape
        )));
    }
    if n < 2 {
        return Err(Error::bad(format!(
            "{p}: coordinate vector '{name}' has one value: the cell size cannot be read from it"
        )));
    }
    let step = (v.data[n - 1] - v.data[0]) / (n - 1) as f64;
    for (k, w) in v.data.windows(2).enumerate() {
        let d = w[1] - w[0];
        // A thousandth of the step: float32 coordinates carry about 1e-7 of their magnitude.
        if !(d.is_finite() && (d - step).abs() <= 1e-3 * step.abs()) || step == 0.0 {
            return Err(Error::bad(format!(
                "{p}: coordinate vector '{name}' is not evenly spaced: step {d} between entries {k} and {} against {step} on average",
                k + 1
            )));
        }
    }
    Ok((v.data[0], step))
}

/// A parsed `.npy` array of any numeric dtype, as f64 (read by npyz).
struct Npy {
    shape: Vec<usize>,
    fortran: bool,
    data: Vec<f64>,
}

impl Npy {
    fn parse(b: &[u8]) -> std::result::Result<Npy, String> {
        use npyz::{DType, TypeChar};
        let npy = npyz::NpyFile::new(b).map_err(|e| format!("not a readable .npy array: {e}"))?;
        let shape = npy
            .shape()
            .iter()
            .map(|&n| usize::try_from(n).map_err(|_| format!("dimension {n} is too large")))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        // The element count, checked: a header may claim any shape.
        let n = shape
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .ok_or_else(|| format!("shape {shape:?} is too large"))?;
        if n > b.len() {
            return Err(format!(
                "truncated: shape {shape:?} needs {n} values, the array has {} bytes",
                b.len()
            ));
        }
        let fortran = npy.order() == npyz::Order::Fortran;
        let DType::Plain(ts) = npy.dtype() else {
            return Err(format!(
                "dtype {} is not a plain number (structured or array dtypes are not elevations)",
                npy.dtype().descr()
            ));
        };
        let bad = |e: std::io::Error| format!("cannot read the values: {e}");
        let data: Vec<f64> = match (ts.type_char(), ts.size_field()) {
            (TypeChar::Float, 8) => npy.into_vec::<f64>().map_err(bad)?,
            (TypeChar::Float, 4) => conv(npy.into_vec::<f32>().map_err(bad)?),
            (TypeChar::Int, 1) => conv(npy.into_vec::<i8>().map_err(bad)?),
            (TypeChar::Int, 2) => conv(npy.into_vec::<i16>().map_err(bad)?),
            (TypeChar::Int, 4) => conv(npy.into_vec::<i32>().map_err(bad)?),
            (TypeChar::Int, 8) => npy
                .into_vec::<i64>()
                .map_err(bad)?
                .into_iter()
                .map(|v| v as f64)
                .collect(),
            (TypeChar::Uint, 1) => conv(npy.into_vec::<u8>().map_err(bad)?),
            (TypeChar::Uint, 2) => conv(npy.into_vec::<u16>().map_err(bad)?),
            (TypeChar::Uint, 4) => conv(npy.into_vec::<u32>().map_err(bad)?),
            _ => {
                return Err(format!(
                    "unsupported dtype '{ts}' (a numeric dtype expected)"
                ))
            }
        };
        Ok(Npy {
            shape,
            fortran,
            data,
        })
    }
}

fn conv<T: Into<f64>>(v: Vec<T>) -> Vec<f64> {
    v.into_iter().map(Into::into).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `.npy` file with `header` (padded as NumPy does) and `body`.
    fn npy(header: &str, body: &[u8]) -> Vec<u8> {
        let mut h = header.to_string();
        while (10 + h.len() + 1) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(h.len() as u16).to_le_bytes());
        b.extend_from_slice(h.as_bytes());
        b.extend_from_slice(body);
        b
    }

    #[test]
    fn npy_reads_numeric_dtypes_and_refuses_malformed_ones_without_panic() {
        let ok = npy(
            "{'descr': '<i2', 'fortran_order': False, 'shape': (2, 2), }",
            &[1, 0, 2, 0, 3, 0, 255, 255],
        );
        let a = Npy::parse(&ok).unwrap();
        assert_eq!(a.shape, vec![2, 2]);
        assert_eq!(a.data, vec![1.0, 2.0, 3.0, -1.0]);
        let be = npy(
            "{'descr': '>f8', 'fortran_order': True, 'shape': (1,), }",
            &1.5f64.to_be_bytes(),
        );
        let a = Npy::parse(&be).unwrap();
        assert!(a.fortran);
        assert_eq!(a.data, vec![1.5]);
        // Each of these once sliced `descr[1..]` or read past the end; now each is an error.
        for (what, header, body) in [
            (
                "empty dtype",
                "{'descr': '', 'fortran_order': False, 'shape': (1,), }",
                &[0u8; 8][..],
            ),
            (
                "non-ASCII dtype",
                "{'descr': 'ü', 'fortran_order': False, 'shape': (1,), }",
                &[0u8; 8][..],
            ),
            (
                "string dtype",
                "{'descr': '<U4', 'fortran_order': False, 'shape': (1,), }",
                &[0u8; 16][..],
            ),
            (
                "truncated body",
                "{'descr': '<f8', 'fortran_order': False, 'shape': (4,), }",
                &[0u8; 8][..],
            ),
            (
                "bad shape",
                "{'descr': '<f8', 'fortran_order': False, 'shape': (x,), }",
                &[0u8; 8][..],
            ),
            (
                "huge shape",
                "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296), }",
                &[0u8; 8][..],
            ),
        ] {
            let e = Npy::parse(&npy(header, body));
            assert!(e.is_err(), "{what}: accepted");
        }
        assert!(Npy::parse(b"\x93NUMPY").is_err());
        assert!(Npy::parse(b"").is_err());
    }
}
