//! Terrain: a regular heightfield in *local* coordinates (metres from the grid's lower-left
//! corner; real DEMs have coordinates like 382250 m that f32 cannot hold to a millimetre), with
//! bilinear height and gradient, built procedurally or read from a DEM file.
//!
//! Grid values sit at cell centres: node (i, j) is at ((i + ½) dx, (j + ½) dy); row 0 is the
//! southern row. Outside the nodes the height is clamped to the nearest edge node.

use crate::error::{Error, Result};
use glam::DVec2;
use std::io::Read;
use std::path::Path;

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
    pub fn height_at(&self, p: DVec2) -> f64 {
        self.sample(p).0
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
    fn fill_nodata(&mut self, what: &str) -> Result<()> {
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
    if data.len() < nx * ny {
        return Err(Error::bad(format!(
            "{p}: image holds {} samples, {nx} × {ny} expected (one band)",
            data.len()
        )));
    }
    let (dx, dy) = (scale[0], scale[1]);
    // Tiepoint: raster (i, j) ↦ world (x, y), the top-left corner of that pixel.
    let x0 = tie[3] - tie[0] * dx;
    let ytop = tie[4] + tie[1] * dy;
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
    let mut hf = Heightfield::from_fn(nx, ny, cell, cell, |_, _| 0.0);
    for r in 0..ny {
        for i in 0..nx {
            hf.z[(ny - 1 - r) * nx + i] = offset + scale * grey(r, i);
        }
    }
    Ok(hf)
}

/// NumPy `.npz` (the matplotlib Jacksboro sample): an elevation array (row 0 = north) and scalar
/// `dx`, `dy`, `xmin`, `ymin`. Geographic grids (|xmin| ≤ 180 and dx < 0.1) are converted to
/// metres at the grid's mean latitude (111 320 m · cos φ per degree east, 110 574 m north).
pub fn read_npz(path: &Path, opts: &DemOptions) -> Result<Heightfield> {
    let p = path.display();
    let file = std::fs::File::open(path).map_err(|e| Error::input_io(path, e))?;
    let mut zip = zip::ZipArchive::new(file)
        .map_err(|e| Error::bad(format!("{p}: not a readable .npz (zip) archive: {e}")))?;
    let mut read = |name: &str| -> Result<Npy> {
        let mut f = zip
            .by_name(&format!("{name}.npy"))
            .map_err(|_| Error::bad(format!("{p}: no array '{name}' in the archive")))?;
        let mut bytes = Vec::new();
        f.read_to_end(&mut bytes)
            .map_err(|e| Error::bad(format!("{p}: array '{name}': {e}")))?;
        Npy::parse(&bytes).map_err(|e| Error::bad(format!("{p}: array '{name}': {e}")))
    };
    let array = opts.array.clone().unwrap_or_else(|| "elevation".into());
    let elev = read(&array)?;
    if elev.shape.len() != 2 {
        return Err(Error::bad(format!(
            "{p}: array '{array}' has shape {:?}, a 2-D grid expected",
            elev.shape
        )));
    }
    let scalar = |a: Npy, n: &str| -> Result<f64> {
        a.data
            .first()
            .copied()
            .ok_or_else(|| Error::bad(format!("{p}: array '{n}' is empty")))
    };
    let dx = scalar(read("dx")?, "dx")?;
    let dy = scalar(read("dy")?, "dy")?;
    let xmin = scalar(read("xmin")?, "xmin")?;
    let ymin = scalar(read("ymin")?, "ymin")?;
    let (ny, nx) = (elev.shape[0], elev.shape[1]);
    let (mut dxm, mut dym, mut origin) = (dx, dy, DVec2::new(xmin, ymin));
    if xmin.abs() <= 180.0 && dx < 0.1 {
        let lat = (ymin + 0.5 * ny as f64 * dy).to_radians();
        dxm = dx * 111_320.0 * lat.cos();
        dym = dy * 110_574.0;
        origin = DVec2::ZERO;
    }
    let mut hf = Heightfield::from_fn(nx, ny, dxm, dym, |_, _| 0.0);
    hf.origin = origin;
    for r in 0..ny {
        for i in 0..nx {
            let k = if elev.fortran { i * ny + r } else { r * nx + i };
            hf.z[(ny - 1 - r) * nx + i] = elev.data[k];
        }
    }
    Ok(hf)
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
        ] {
            let e = Npy::parse(&npy(header, body));
            assert!(e.is_err(), "{what}: accepted");
        }
        assert!(Npy::parse(b"\x93NUMPY").is_err());
        assert!(Npy::parse(b"").is_err());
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
