//! Scenes: a TOML file → a validated [`Scene`] in local coordinates, with every error naming the
//! file, line and column (or the `--set` override) at fault.

pub mod obstacles;
pub mod region;
pub mod sources;
pub mod spec;
pub mod terrain;

use crate::error::{located, Error, Result};
use crate::model::params::{SimParams, EAST, NORTH, SOUTH, WEST};
use glam::DVec2;
use region::Region;
use serde::Deserialize;
use sources::Hydrograph;
use spec::*;
use std::path::{Path, PathBuf};
use terrain::Heightfield;

/// The built-in default scene (noisy terrain, water released), usable with no files on disk.
pub const DEFAULT_SCENE: &str = include_str!("../../scenes/default.toml");

/// A segment of a key path: `water[1].depth` is [Key("water"), Index(1), Key("depth")].
#[derive(Debug, Clone, PartialEq)]
pub enum Seg {
    Key(String),
    Index(usize),
}

fn path(s: &str) -> Vec<Seg> {
    s.split('.')
        .flat_map(|part| {
            let mut out = Vec::new();
            let (name, rest) = part.split_once('[').unwrap_or((part, ""));
            if !name.is_empty() {
                out.push(Seg::Key(name.to_string()));
            }
            for idx in rest.split('[') {
                if let Ok(i) = idx.trim_end_matches(']').parse() {
                    out.push(Seg::Index(i));
                }
            }
            out
        })
        .collect()
}

/// A `--set key.path=value` override. Indices are written `water.0.depth` or `water[0].depth`.
#[derive(Debug, Clone)]
pub struct Override {
    pub raw: String,
    pub path: Vec<Seg>,
    pub value: toml::Value,
}

impl Override {
    pub fn parse(raw: &str) -> Result<Override> {
        let (k, v) = raw
            .split_once('=')
            .ok_or_else(|| Error::bad(format!("--set '{raw}': expected key.path=value")))?;
        let k = k.trim();
        if k.is_empty() {
            return Err(Error::bad(format!("--set '{raw}': empty key")));
        }
        let segs: Vec<Seg> = k
            .split('.')
            .flat_map(|s| match s.parse::<usize>() {
                Ok(i) => vec![Seg::Index(i)],
                Err(_) => path(s),
            })
            .collect();
        // A TOML literal if it parses as one, else a bare string.
        let value = toml::from_str::<toml::Table>(&format!("v = {}", v.trim()))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(v.trim().to_string()));
        Ok(Override {
            raw: raw.to_string(),
            path: segs,
            value,
        })
    }

    fn apply(&self, root: &mut toml::Table) -> Result<()> {
        let mut doc = toml::Value::Table(std::mem::take(root));
        let r = self.set(&mut doc, &self.path);
        if let toml::Value::Table(t) = doc {
            *root = t;
        }
        r
    }

    fn set(&self, node: &mut toml::Value, rest: &[Seg]) -> Result<()> {
        let bad = |why: String| Error::bad(format!("--set {}: {why}", self.raw));
        let Some((seg, tail)) = rest.split_first() else {
            *node = self.value.clone();
            return Ok(());
        };
        match seg {
            Seg::Key(k) => {
                let t = node
                    .as_table_mut()
                    .ok_or_else(|| bad(format!("'{k}' is not inside a table")))?;
                let child = t
                    .entry(k.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                self.set(child, tail)
            }
            Seg::Index(i) => {
                let arr = node
                    .as_array_mut()
                    .ok_or_else(|| bad(format!("[{i}] indexes something that is not an array")))?;
                let len = arr.len();
                let child = arr
                    .get_mut(*i)
                    .ok_or_else(|| bad(format!("index {i} is past the end ({len} entries)")))?;
                self.set(child, tail)
            }
        }
    }
}

/// Where scene errors are reported: the file's text for line:column, and the overrides.
struct Ctx<'a> {
    file: String,
    text: &'a str,
    overrides: &'a [Override],
}

impl Ctx<'_> {
    /// An error at key path `p` (e.g. "particles.spacing").
    fn at(&self, p: &str, msg: impl AsRef<str>) -> Error {
        let segs = path(p);
        let msg = msg.as_ref();
        if let Some(o) = self
            .overrides
            .iter()
            .find(|o| segs.starts_with(&o.path) || o.path.starts_with(&segs))
        {
            return Error::bad(format!("--set {}: {p}: {msg}", o.raw));
        }
        match span_of(self.text, &segs) {
            Some(off) => Error::bad(located(&self.file, self.text, off, &format!("{p}: {msg}"))),
            None => Error::bad(format!("{}: {p}: {msg}", self.file)),
        }
    }
}

/// Byte offset of the value at key path `p` in TOML `text`.
fn span_of(text: &str, p: &[Seg]) -> Option<usize> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut table: &DeTable = root.get_ref();
    let mut value: Option<&toml::Spanned<DeValue>> = None;
    let mut best: Option<usize> = None;
    for seg in p {
        match seg {
            Seg::Key(k) => {
                if let Some(v) = value {
                    match v.get_ref() {
                        DeValue::Table(t) => table = t,
                        _ => return best,
                    }
                }
                let (key, v) = table.get_key_value(k.as_str())?;
                best = Some(key.span().start);
                value = Some(v);
            }
            Seg::Index(i) => {
                let v = value?;
                let DeValue::Array(a) = v.get_ref() else {
                    return best;
                };
                let item = a.get(*i)?;
                best = Some(item.span().start);
                value = Some(item);
            }
        }
    }
    value.map(|v| v.span().start).or(best)
}

/// A validated scene, in local coordinates (world minus the terrain's lower-left corner).
#[derive(Debug, Clone)]
pub struct Scene {
    pub name: String,
    /// The resolved scene (after overrides, defaults filled), written to `scene.toml`.
    pub spec: SceneSpec,
    pub terrain: Heightfield,
    pub params: SimParams,
    pub spacing: f64,
    pub water: Vec<WaterBlock>,
    pub inflows: Vec<Inflow>,
    pub outflows: Vec<Region>,
    pub obstacles: Vec<Region>,
    pub nodata_walls: bool,
    pub friction_zones: Vec<(Region, f64)>,
    pub gauges: Vec<(String, DVec2)>,
    /// Grid of depth fields and the max-depth raster.
    pub field_grid: GridSpec,
    pub seed: u64,
}

#[derive(Debug, Clone)]
pub struct WaterBlock {
    pub region: Region,
    pub depth: Depth,
    pub velocity: DVec2,
    pub drop_height: f64,
    pub balance: bool,
}

#[derive(Debug, Clone, Copy)]
pub enum Depth {
    Uniform(f64),
    /// Surface η(x) = level + slope · (x − center) − curvature |x − center|² (local coordinates).
    Surface {
        level: f64,
        center: DVec2,
        slope: DVec2,
        curvature: f64,
    },
}

impl Depth {
    /// Depth over a bed of height `bed` at local point `p` (may be negative: dry).
    pub fn at(&self, p: DVec2, bed: f64) -> f64 {
        match *self {
            Depth::Uniform(d) => d,
            Depth::Surface {
                level,
                center,
                slope,
                curvature,
            } => {
                let r = p - center;
                level + slope.dot(r) - curvature * r.length_squared() - bed
            }
        }
    }
}

#[derive(Debug, Clone)]
pub struct Inflow {
    pub region: Region,
    pub hydrograph: Hydrograph,
    pub emit_depth: f64,
    pub velocity: DVec2,
}

/// A raster in local coordinates: `nx × ny` cells of `cell` metres from (0, 0); `origin` is the
/// world position of its lower-left corner, for the ESRI ASCII header.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridSpec {
    pub nx: usize,
    pub ny: usize,
    pub dx: f64,
    pub dy: f64,
    pub origin: DVec2,
}

impl GridSpec {
    /// Square-ish cells of about `cell` metres covering a `w × h` extent exactly.
    pub fn covering(w: f64, h: f64, cell: f64, origin: DVec2) -> GridSpec {
        let (nx, ny) = (
            ((w / cell).round() as usize).max(1),
            ((h / cell).round() as usize).max(1),
        );
        GridSpec {
            nx,
            ny,
            dx: w / nx as f64,
            dy: h / ny as f64,
            origin,
        }
    }

    pub fn center(&self, i: usize, j: usize) -> DVec2 {
        DVec2::new((i as f64 + 0.5) * self.dx, (j as f64 + 0.5) * self.dy)
    }
}

impl Scene {
    /// Loads a scene file; `overrides` are `--set` values applied on top.
    pub fn load(file: &Path, overrides: &[Override]) -> Result<Scene> {
        let text = std::fs::read_to_string(file).map_err(|e| Error::input_io(file, e))?;
        let stem = file
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("scene")
            .to_string();
        let base = file.parent().map(Path::to_path_buf).unwrap_or_default();
        Scene::from_text(&text, &file.display().to_string(), &stem, &base, overrides)
    }

    /// The built-in default scene.
    pub fn builtin_default(overrides: &[Override]) -> Result<Scene> {
        Scene::from_text(
            DEFAULT_SCENE,
            "<built-in default scene>",
            "default",
            Path::new("."),
            overrides,
        )
    }

    pub fn from_text(
        text: &str,
        file: &str,
        stem: &str,
        base: &Path,
        overrides: &[Override],
    ) -> Result<Scene> {
        let ctx = Ctx {
            file: file.to_string(),
            text,
            overrides,
        };
        let serde_err = |e: toml::de::Error, f: &str, t: &str| {
            let msg = e.message().trim().to_string();
            match e.span() {
                Some(s) => Error::bad(located(f, t, s.start, &msg)),
                None => Error::bad(format!("{f}: {msg}")),
            }
        };
        // Structural errors (syntax, unknown keys, wrong types) come from the file as written.
        let mut spec: SceneSpec = toml::from_str(text).map_err(|e| serde_err(e, file, text))?;
        if !overrides.is_empty() {
            let mut table: toml::Table =
                toml::from_str(text).map_err(|e| serde_err(e, file, text))?;
            for o in overrides {
                o.apply(&mut table)?;
            }
            spec = SceneSpec::deserialize(toml::Value::Table(table)).map_err(|e| {
                let list: Vec<&str> = overrides.iter().map(|o| o.raw.as_str()).collect();
                Error::bad(format!(
                    "--set {}: {}",
                    list.join(" --set "),
                    e.message().trim()
                ))
            })?;
        }
        let name = spec.name.clone().unwrap_or_else(|| stem.to_string());
        spec.name = Some(name.clone());
        resolve(spec, name, base, &ctx)
    }

    /// Rough particle count: initial water plus all emitted over the run.
    pub fn estimated_particles(&self) -> u64 {
        let a = self.spacing * self.spacing;
        let water: f64 = self.water.iter().map(|w| w.region.area() / a).sum();
        (water + self.inflow_particles()).ceil() as u64
    }

    /// Particles the inflows emit by the scene's end (the volume of their hydrographs over
    /// each one's particle volume).
    pub fn inflow_particles(&self) -> f64 {
        let a = self.spacing * self.spacing;
        self.inflows
            .iter()
            .map(|f| f.hydrograph.volume(0.0, self.spec.time.end) / (f.emit_depth * a))
            .sum()
    }
}

fn resolve_path(base: &Path, raw: &str, ctx: &Ctx, key: &str) -> Result<PathBuf> {
    if let Some(rel) = raw.strip_prefix("data:") {
        let dir = std::env::var_os("FRESHET_DATA").ok_or_else(|| {
            ctx.at(
                key,
                format!(
                    "'{raw}' needs the environment variable FRESHET_DATA set to the data directory"
                ),
            )
        })?;
        return Ok(PathBuf::from(dir).join(rel));
    }
    let p = PathBuf::from(raw);
    Ok(if p.is_absolute() { p } else { base.join(p) })
}

/// Files matching a path whose last component may be a shell pattern (`houses/*.csv`), sorted;
/// a path without one is itself.
fn glob(p: &Path) -> std::result::Result<Vec<PathBuf>, String> {
    let text = p.to_string_lossy();
    if !text.contains(['*', '?', '[']) {
        return Ok(vec![p.to_path_buf()]);
    }
    let mut v = glob::glob(&text)
        .map_err(|e| format!("bad file pattern: {e}"))?
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| format!("cannot list {}: {e}", e.path().display()))?;
    v.sort();
    Ok(v)
}

fn region(r: &RegionSpec, key: &str, base: &Path, origin: DVec2, ctx: &Ctx) -> Result<Region> {
    let n = r.rect.is_some() as u8
        + r.circle.is_some() as u8
        + r.polygon.is_some() as u8
        + r.file.is_some() as u8;
    if n != 1 {
        return Err(ctx.at(
            key,
            format!("give exactly one of rect, circle, polygon, file (found {n})"),
        ));
    }
    let reg = if let Some([x0, y0, x1, y1]) = r.rect {
        if x1 <= x0 || y1 <= y0 {
            return Err(ctx.at(
                &format!("{key}.rect"),
                format!("[{x0}, {y0}, {x1}, {y1}] is empty: need xmin < xmax and ymin < ymax"),
            ));
        }
        Region::Rect {
            min: DVec2::new(x0, y0),
            max: DVec2::new(x1, y1),
        }
    } else if let Some([cx, cy, rad]) = r.circle {
        if rad <= 0.0 {
            return Err(ctx.at(
                &format!("{key}.circle"),
                format!("radius {rad} must be positive"),
            ));
        }
        Region::Circle {
            center: DVec2::new(cx, cy),
            radius: rad,
        }
    } else if let Some(v) = &r.polygon {
        if v.len() < 3 {
            return Err(ctx.at(
                &format!("{key}.polygon"),
                format!("a polygon needs at least 3 vertices, found {}", v.len()),
            ));
        }
        Region::Polygon(v.iter().map(|p| DVec2::new(p[0], p[1])).collect())
    } else {
        let f = resolve_path(
            base,
            r.file.as_deref().unwrap(),
            ctx,
            &format!("{key}.file"),
        )?;
        Region::Polygon(sources::read_polygon_csv(&f)?)
    };
    Ok(reg.translated(-origin))
}

fn load_terrain(t: &TerrainSpec, base: &Path, ctx: &Ctx) -> Result<Heightfield> {
    let need = |v: Option<f64>, k: &str| -> Result<f64> {
        v.ok_or_else(|| {
            ctx.at(
                "terrain.kind",
                format!("terrain kind {:?} needs terrain.{k}", t.kind),
            )
        })
    };
    let positive = |v: f64, k: &str| -> Result<f64> {
        if v > 0.0 && v.is_finite() {
            Ok(v)
        } else {
            Err(ctx.at(&format!("terrain.{k}"), format!("{v} must be positive")))
        }
    };
    if t.kind == TerrainKind::File {
        let raw = t
            .path
            .as_deref()
            .ok_or_else(|| ctx.at("terrain.kind", "terrain kind \"file\" needs terrain.path"))?;
        let file = resolve_path(base, raw, ctx, "terrain.path")?;
        if !file.exists() {
            return Err(ctx.at(
                "terrain.path",
                format!("DEM file {} does not exist", file.display()),
            ));
        }
        let opts = terrain::DemOptions {
            height_scale: t.height_scale,
            height_offset: t.height_offset,
            cell: t.cell,
            array: t.array.clone(),
        };
        let mut hf = terrain::read_dem(&file, &opts)?;
        if t.nodata == NoDataPolicy::Refuse {
            if let Some(k) = hf.nodata.iter().position(|&b| b) {
                return Err(Error::bad(format!(
                    "{}: cell (column {}, row {} from the south) is NoData and terrain.nodata = \"refuse\"",
                    file.display(),
                    k % hf.nx,
                    k / hf.nx
                )));
            }
        }
        if let Some(c) = t.crop {
            hf = hf.crop(c).ok_or_else(|| {
                ctx.at(
                    "terrain.crop",
                    format!("{c:?} leaves fewer than 2 × 2 cells of the DEM"),
                )
            })?;
        }
        return Ok(hf);
    }
    let [lx, ly] = t.size.ok_or_else(|| {
        ctx.at(
            "terrain.kind",
            "procedural terrain needs terrain.size = [Lx, Ly]",
        )
    })?;
    positive(lx, "size")?;
    positive(ly, "size")?;
    let cell = positive(t.cell.unwrap_or((lx.max(ly) / 512.0).max(1e-3)), "cell")?;
    let (nx, ny) = (
        ((lx / cell).round() as usize).max(2),
        ((ly / cell).round() as usize).max(2),
    );
    let (dx, dy) = (lx / nx as f64, ly / ny as f64);
    let base_h = t.base;
    let bumps = t.bumps.clone();
    for (k, b) in bumps.iter().enumerate() {
        positive(b.radius, &format!("bumps[{k}].radius"))?;
    }
    let add_bumps = move |x: f64, y: f64| -> f64 {
        bumps
            .iter()
            .map(|b| {
                let r2 = (x - b.center[0]).powi(2) + (y - b.center[1]).powi(2);
                b.height * (-r2 / (b.radius * b.radius)).exp()
            })
            .sum::<f64>()
    };
    Ok(match t.kind {
        TerrainKind::Flat => Heightfield::from_fn(nx, ny, dx, dy, |x, y| base_h + add_bumps(x, y)),
        TerrainKind::Slope => {
            let [sx, sy] = t.slope.ok_or_else(|| {
                ctx.at(
                    "terrain.kind",
                    "terrain kind \"slope\" needs terrain.slope = [sx, sy]",
                )
            })?;
            Heightfield::from_fn(nx, ny, dx, dy, |x, y| {
                base_h + sx * x + sy * y + add_bumps(x, y)
            })
        }
        TerrainKind::Bowl => {
            let d = need(t.bowl_depth, "bowl_depth")?;
            let a = positive(need(t.bowl_radius, "bowl_radius")?, "bowl_radius")?;
            let c = t.center.unwrap_or([0.5 * lx, 0.5 * ly]);
            Heightfield::from_fn(nx, ny, dx, dy, |x, y| {
                let r2 = (x - c[0]).powi(2) + (y - c[1]).powi(2);
                base_h + d * (r2 / (a * a) - 1.0) + add_bumps(x, y)
            })
        }
        TerrainKind::Ridge => {
            let x0 = need(t.ridge_x, "ridge_x")?;
            let hh = need(t.ridge_height, "ridge_height")?;
            let k = need(t.ridge_curvature, "ridge_curvature")?;
            Heightfield::from_fn(nx, ny, dx, dy, |x, y| {
                base_h + (hh - k * (x - x0).powi(2)).max(0.0) + add_bumps(x, y)
            })
        }
        TerrainKind::Noise => {
            let amp = need(t.amplitude, "amplitude")?;
            let feat = positive(need(t.feature, "feature")?, "feature")?;
            let oct = t.octaves.unwrap_or(4);
            let seed = t.seed.unwrap_or(1);
            let slope = t.slope.unwrap_or([0.0, 0.0]);
            Heightfield::from_fn(nx, ny, dx, dy, |x, y| {
                base_h
                    + slope[0] * x
                    + slope[1] * y
                    + amp * terrain::fbm_noise(x, y, feat, oct, seed)
                    + add_bumps(x, y)
            })
        }
        TerrainKind::File => unreachable!(),
    })
}

fn resolve(spec: SceneSpec, name: String, base: &Path, ctx: &Ctx) -> Result<Scene> {
    let p = &spec.particles;
    let m = &spec.model;
    let t = &spec.time;
    let pos = |v: f64, k: &str| -> Result<()> {
        if v > 0.0 && v.is_finite() {
            Ok(())
        } else {
            Err(ctx.at(k, format!("{v} must be a positive number")))
        }
    };
    let nonneg = |v: f64, k: &str| -> Result<()> {
        if v >= 0.0 && v.is_finite() {
            Ok(())
        } else {
            Err(ctx.at(k, format!("{v} must be zero or positive")))
        }
    };
    pos(p.spacing, "particles.spacing")?;
    if !(1.2..=6.0).contains(&p.h_factor) {
        return Err(ctx.at(
            "particles.h_factor",
            format!(
                "{} is outside [1.2, 6] (support radius / spacing)",
                p.h_factor
            ),
        ));
    }
    if !(p.h_min > 0.0 && p.h_min <= 1.0) {
        return Err(ctx.at(
            "particles.h_min",
            format!("{} must be in (0, 1] (a multiple of h0)", p.h_min),
        ));
    }
    if !(p.h_max >= 1.0 && p.h_max <= 10.0) {
        return Err(ctx.at(
            "particles.h_max",
            format!("{} must be in [1, 10] (a multiple of h0)", p.h_max),
        ));
    }
    pos(t.end, "time.end")?;
    if let Some(dt) = t.dt {
        pos(dt, "time.dt")?;
    }
    if !(t.cfl > 0.0 && t.cfl <= 1.0) {
        return Err(ctx.at("time.cfl", format!("{} must be in (0, 1]", t.cfl)));
    }
    pos(t.output_every, "time.output_every")?;
    for (k, &f) in t.fields.iter().enumerate() {
        if !(0.0..=t.end).contains(&f) {
            return Err(ctx.at(
                &format!("time.fields[{k}]"),
                format!("field time {f} s is outside the run [0, {}] s", t.end),
            ));
        }
    }
    nonneg(m.alpha, "model.alpha")?;
    nonneg(m.mu, "model.mu")?;
    pos(m.gravity, "model.gravity")?;
    pos(m.water_density, "model.water_density")?;
    pos(m.gas_rho0, "model.gas_rho0")?;
    pos(m.newton_tol, "model.newton_tol")?;
    nonneg(m.restraint.strength, "model.restraint.strength")?;
    pos(m.restraint.alpha, "model.restraint.alpha")?;
    nonneg(spec.friction.manning, "friction.manning")?;
    pos(spec.output.wet_depth, "output.wet_depth")?;

    let terrain = load_terrain(&spec.terrain, base, ctx)?;
    let origin = terrain.origin;
    let (w, h) = (terrain.width(), terrain.height());
    let inside = |q: DVec2| q.x >= 0.0 && q.y >= 0.0 && q.x <= w && q.y <= h;
    let extent = format!(
        "the terrain spans x {} … {}, y {} … {}",
        origin.x,
        origin.x + w,
        origin.y,
        origin.y + h
    );

    let mut water = Vec::new();
    for (k, ws) in spec.water.iter().enumerate() {
        let key = format!("water[{k}]");
        let reg = region(&ws.region, &format!("{key}.region"), base, origin, ctx)?;
        let depth = match (ws.depth, ws.level) {
            (Some(d), None) => {
                pos(d, &format!("{key}.depth"))?;
                Depth::Uniform(d)
            }
            (None, Some(l)) => Depth::Surface {
                level: l,
                center: DVec2::from(ws.level_center) - origin,
                slope: DVec2::from(ws.level_slope),
                curvature: ws.level_curvature,
            },
            _ => return Err(ctx.at(&key, "give exactly one of depth and level")),
        };
        nonneg(ws.drop_height, &format!("{key}.drop_height"))?;
        let (lo, hi) = reg.bbox();
        if hi.x < 0.0 || hi.y < 0.0 || lo.x > w || lo.y > h {
            return Err(ctx.at(
                &format!("{key}.region"),
                format!("the region lies outside the terrain ({extent})"),
            ));
        }
        water.push(WaterBlock {
            region: reg,
            depth,
            velocity: DVec2::from(ws.velocity),
            drop_height: ws.drop_height,
            balance: ws.balance,
        });
    }
    let mut inflows = Vec::new();
    for (k, fs) in spec.inflow.iter().enumerate() {
        let key = format!("inflow[{k}]");
        let reg = region(&fs.region, &format!("{key}.region"), base, origin, ctx)?;
        let (lo, hi) = reg.bbox();
        if !inside(lo) || !inside(hi) {
            return Err(ctx.at(
                &format!("{key}.region"),
                format!("the inflow region must lie inside the terrain ({extent})"),
            ));
        }
        let hydrograph = match (fs.discharge, &fs.hydrograph) {
            (Some(q), None) => {
                nonneg(q, &format!("{key}.discharge"))?;
                Hydrograph::Constant(q)
            }
            (None, Some(f)) => {
                Hydrograph::read_csv(&resolve_path(base, f, ctx, &format!("{key}.hydrograph"))?)?
            }
            _ => return Err(ctx.at(&key, "give exactly one of discharge and hydrograph")),
        };
        pos(fs.emit_depth, &format!("{key}.emit_depth"))?;
        inflows.push(Inflow {
            region: reg,
            hydrograph,
            emit_depth: fs.emit_depth,
            velocity: DVec2::from(fs.velocity),
        });
    }
    let mut outflows = Vec::new();
    for (k, o) in spec.outflow.iter().enumerate() {
        outflows.push(region(
            &o.region,
            &format!("outflow[{k}].region"),
            base,
            origin,
            ctx,
        )?);
    }
    let mut obstacles = Vec::new();
    for (k, o) in spec.obstacle.iter().enumerate() {
        let key = format!("obstacle[{k}]");
        match o.kind {
            ObstacleKind::Cylinder => {
                let c = o
                    .center
                    .ok_or_else(|| ctx.at(&key, "a cylinder needs center = [x, y]"))?;
                let r = o
                    .radius
                    .ok_or_else(|| ctx.at(&key, "a cylinder needs radius"))?;
                pos(r, &format!("{key}.radius"))?;
                obstacles.push(Region::Circle {
                    center: DVec2::from(c) - origin,
                    radius: r,
                });
            }
            ObstacleKind::Box => {
                let r = RegionSpec {
                    rect: o.rect,
                    ..Default::default()
                };
                if o.rect.is_none() {
                    return Err(ctx.at(&key, "a box needs rect = [xmin, ymin, xmax, ymax]"));
                }
                obstacles.push(region(&r, &key, base, origin, ctx)?);
            }
            ObstacleKind::Polygon => match (&o.vertices, &o.files) {
                (Some(v), None) => {
                    let r = RegionSpec {
                        polygon: Some(v.clone()),
                        ..Default::default()
                    };
                    obstacles.push(region(&r, &key, base, origin, ctx)?);
                }
                (None, Some(f)) => {
                    let pat = resolve_path(base, f, ctx, &format!("{key}.files"))?;
                    let files = glob(&pat).map_err(|e| ctx.at(&format!("{key}.files"), e))?;
                    if files.is_empty() || !files[0].exists() {
                        return Err(ctx.at(
                            &format!("{key}.files"),
                            format!("no file matches {}", pat.display()),
                        ));
                    }
                    for file in files {
                        let v = sources::read_polygon_csv(&file)?;
                        obstacles
                            .push(Region::Polygon(v.into_iter().map(|q| q - origin).collect()));
                    }
                }
                _ => return Err(ctx.at(&key, "a polygon needs exactly one of vertices and files")),
            },
        }
    }
    let mut friction_zones = Vec::new();
    for (k, z) in spec.friction.zone.iter().enumerate() {
        nonneg(z.manning, &format!("friction.zone[{k}].manning"))?;
        friction_zones.push((
            region(
                &z.region,
                &format!("friction.zone[{k}].region"),
                base,
                origin,
                ctx,
            )?,
            z.manning,
        ));
    }
    let mut gauges = Vec::new();
    for (k, g) in spec.gauge.iter().enumerate() {
        let at = DVec2::from(g.at) - origin;
        if !inside(at) {
            return Err(ctx.at(
                &format!("gauge[{k}].at"),
                format!(
                    "gauge '{}' at {:?} is outside the terrain ({extent})",
                    g.name, g.at
                ),
            ));
        }
        gauges.push((g.name.clone(), at));
    }
    let field_grid = match spec.output.field_cell {
        None => GridSpec {
            nx: terrain.nx,
            ny: terrain.ny,
            dx: terrain.dx,
            dy: terrain.dy,
            origin,
        },
        Some(c) => {
            pos(c, "output.field_cell")?;
            GridSpec::covering(w, h, c, origin)
        }
    };

    let h0 = p.h_factor * p.spacing;
    let b = &spec.boundary;
    let open_edges = [
        (b.west, WEST),
        (b.east, EAST),
        (b.south, SOUTH),
        (b.north, NORTH),
    ]
    .iter()
    .filter(|(e, _)| *e == Edge::Open)
    .fold(0, |a, (_, bit)| a | bit);
    let friction_on = spec.friction.manning > 0.0 || friction_zones.iter().any(|z| z.1 > 0.0);
    let params = SimParams {
        gravity: m.gravity as f32,
        water_density: m.water_density as f32,
        h0: h0 as f32,
        h_min: (p.h_min * h0) as f32,
        h_max: (p.h_max * h0) as f32,
        kappa: p.h_factor as f32,
        spacing: p.spacing as f32,
        alpha_visc: m.alpha as f32,
        mu: m.mu as f32,
        gas_k: m.gas_k as f32,
        gas_rho0: m.gas_rho0 as f32,
        newton_tol: m.newton_tol as f32,
        newton_iters: m.newton_iters,
        kernel: match m.kernel {
            crate::model::kernels::KernelKind::Paper => 0,
            crate::model::kernels::KernelKind::Wendland => 1,
        },
        smoothing: m.smoothing.code(),
        pressure: m.pressure as u32,
        bed: m.bed as u32,
        viscosity: m.viscosity as u32,
        restraint_on: m.restraint.enabled as u32,
        restraint_strength: m.restraint.strength as f32,
        restraint_alpha: m.restraint.alpha as f32,
        manning: spec.friction.manning as f32,
        friction_on: friction_on as u32,
        cfl: t.cfl as f32,
        width: w as f32,
        height: h as f32,
        open_edges,
        wet_depth: spec.output.wet_depth as f32,
    };
    let scene = Scene {
        name,
        nodata_walls: spec.terrain.nodata == NoDataPolicy::Wall,
        spec: spec.clone(),
        terrain,
        params,
        spacing: p.spacing,
        water,
        inflows,
        outflows,
        obstacles,
        friction_zones,
        gauges,
        field_grid,
        seed: spec.terrain.seed.unwrap_or(1),
    };
    if scene.water.is_empty() && scene.inflows.is_empty() {
        return Err(ctx.at(
            "terrain",
            "the scene has no water: add a [[water]] block or an [[inflow]]",
        ));
    }
    let n = scene.estimated_particles();
    if n > p.max_particles {
        return Err(ctx.at(
            "particles.spacing",
            format!(
                "spacing {} m needs about {n} particles, over particles.max_particles = {} (a spacing of {:.4} m would fit)",
                p.spacing,
                p.max_particles,
                p.spacing * (n as f64 / p.max_particles as f64).sqrt()
            ),
        ));
    }
    if let Some(dt) = t.dt {
        // Initial CFL bound from the deepest water and the initial speeds.
        let g = m.gravity;
        let mut cmax: f64 = 0.0;
        for wb in &scene.water {
            let (lo, hi) = wb.region.bbox();
            let mut d: f64 = 0.0;
            for j in 0..=16 {
                for i in 0..=16 {
                    let q = lo + (hi - lo) * DVec2::new(i as f64 / 16.0, j as f64 / 16.0);
                    d = d.max(wb.depth.at(q, scene.terrain.height_at(q)));
                }
            }
            cmax = cmax.max(
                (g * d.max(0.0)).sqrt() + wb.velocity.length() + (2.0 * g * wb.drop_height).sqrt(),
            );
        }
        for f in &scene.inflows {
            cmax = cmax.max((g * f.emit_depth).sqrt() + f.velocity.length());
        }
        let bound = t.cfl * h0 / cmax.max(1e-12);
        if dt > bound && !t.substep {
            return Err(ctx.at(
                "time.dt",
                format!(
                    "fixed dt = {dt} s breaks the CFL bound {bound:.4e} s (C = {} · h0 = {h0:.4} m / (c + |v|) = {cmax:.3} m/s); lower it, remove it for adaptive stepping, or set time.substep = true",
                    t.cfl
                ),
            ));
        }
    }
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = "[terrain]\nkind = \"flat\"\nsize = [1.0, 1.0]\n[[water]]\nregion = { rect = [0.0, 0.0, 0.5, 1.0] }\ndepth = 0.1\n";

    #[test]
    fn a_minimal_scene_loads() {
        let s = Scene::from_text(OK, "t.toml", "t", Path::new("."), &[]).unwrap();
        assert_eq!(s.name, "t");
        assert_eq!(s.water.len(), 1);
    }

    #[test]
    fn semantic_errors_point_at_the_key() {
        let text = OK.replace("depth = 0.1", "depth = -0.1");
        let e = Scene::from_text(&text, "t.toml", "t", Path::new("."), &[])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.toml:6:9: water[0].depth"), "{e}");
    }

    #[test]
    fn overrides_replace_values_and_are_named_in_errors() {
        let o = Override::parse("water.0.depth=0.2").unwrap();
        let s = Scene::from_text(OK, "t.toml", "t", Path::new("."), &[o]).unwrap();
        assert!(matches!(s.water[0].depth, Depth::Uniform(d) if d == 0.2));
        let o = Override::parse("particles.spacing=-1").unwrap();
        let e = Scene::from_text(OK, "t.toml", "t", Path::new("."), &[o])
            .unwrap_err()
            .to_string();
        assert!(e.contains("--set particles.spacing=-1"), "{e}");
    }
}
