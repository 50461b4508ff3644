//! Resolving a parsed [`SceneSpec`] into a [`Scene`]: ranges checked, files read, regions
//! placed on the terrain, parameters assembled, and the budget checked. Every refusal names
//! the key (and so the file, line and column) it is about.

use super::sources::{self, Hydrograph};
use super::spec::*;
use super::terrain::{self, Heightfield};
use super::{Ctx, Depth, GridSpec, Inflow, Region, Scene, WaterBlock};
use crate::error::{Error, Result};
use crate::model::params::{Bed, SimParams, EAST, NORTH, SOUTH, WEST};
use glam::DVec2;
use std::path::{Path, PathBuf};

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
/// a name without `*`, `?` or `[` is the file itself. The directory part is taken literally
/// (a scene in `floods [2024]/` is not a pattern).
fn glob(p: &Path) -> std::result::Result<Vec<PathBuf>, String> {
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    if !name.contains(['*', '?', '[']) {
        return Ok(vec![p.to_path_buf()]);
    }
    let dir = p.parent().unwrap_or(Path::new("."));
    let pattern = format!("{}/{name}", glob::Pattern::escape(&dir.to_string_lossy()));
    let mut v = glob::glob(&pattern)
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
        let opts = super::dem::DemOptions {
            height_scale: t.height_scale,
            height_offset: t.height_offset,
            cell: t.cell,
            array: t.array.clone(),
        };
        let mut hf = super::dem::read_dem(&file, &opts)?;
        if let Some(code) = t.epsg {
            if !(1..32767).contains(&code) {
                return Err(ctx.at(
                    "terrain.epsg",
                    format!("terrain.epsg = {code}: an EPSG code is 1 … 32766"),
                ));
            }
            let g = hf
                .georef
                .get_or_insert_with(super::georef::Georef::identity);
            match g.epsg {
                Some(stated) if stated != code => {
                    return Err(ctx.at(
                        "terrain.epsg",
                        format!(
                            "terrain.epsg = {code}, but {} states EPSG:{stated}",
                            file.display()
                        ),
                    ))
                }
                _ => {
                    g.epsg = Some(code);
                    // EPSG's geographic 2-D systems are numbered 4001–4999.
                    g.geographic = (4001..5000).contains(&code);
                }
            }
        }
        // Cells in degrees used as metres would make a 3-arc-second DEM 8 cm wide. Only the
        // `.npz` reader converts them (its georef then maps metres back to degrees).
        if let Some(g) = hf
            .georef
            .as_ref()
            .filter(|g| g.geographic && g.scale == glam::DVec2::ONE)
        {
            let key = if t.epsg.is_some() {
                "terrain.epsg"
            } else {
                "terrain.path"
            };
            return Err(ctx.at(
                key,
                format!(
                    "{} is in geographic coordinates ({}): its cells are degrees, and freshet needs a projected DEM in metres (reproject it, e.g. gdalwarp -t_srs EPSG:<UTM zone>)",
                    file.display(),
                    g.describe()
                ),
            ));
        }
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
    if super::terrain::check_grid_size(nx, ny, "").is_err() {
        return Err(ctx.at(
            "terrain.cell",
            format!(
                "size {lx} × {ly} m at cell {cell} m is {nx} × {ny} cells, over the {} a terrain may have",
                super::terrain::MAX_CELLS
            ),
        ));
    }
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

/// A parsed scene specification, checked and resolved: every number in range, every file read,
/// every region in local coordinates (from the terrain's corner), and the budget checked.
pub(super) fn resolve(spec: SceneSpec, name: String, base: &Path, ctx: &Ctx) -> Result<Scene> {
    check_numbers(&spec, ctx)?;
    let terrain = seen_bed(load_terrain(&spec.terrain, base, ctx)?, &spec);
    let place = Placement::on(&terrain, base, ctx);
    let water = water_blocks(&spec, &place)?;
    let inflows = inflows(&spec, &place)?;
    let outflows = spec
        .outflow
        .iter()
        .enumerate()
        .map(|(k, o)| place.region(&o.region, &format!("outflow[{k}].region")))
        .collect::<Result<Vec<_>>>()?;
    let obstacles = obstacles(&spec, &place)?;
    let friction_zones = spec
        .friction
        .zone
        .iter()
        .enumerate()
        .map(|(k, z)| {
            nonneg(ctx, z.manning, &format!("friction.zone[{k}].manning"))?;
            let key = format!("friction.zone[{k}].region");
            Ok((place.region(&z.region, &key)?, z.manning))
        })
        .collect::<Result<Vec<_>>>()?;
    let gauges = gauges(&spec, &place)?;
    let field_grid = field_grid(&spec, &terrain, ctx)?;
    let friction_on = spec.friction.manning > 0.0 || friction_zones.iter().any(|z| z.1 > 0.0);
    let params = sim_params(&spec, terrain.width(), terrain.height(), friction_on);
    let scene = Scene {
        name,
        nodata_walls: spec.terrain.nodata == NoDataPolicy::Wall,
        spacing: spec.particles.spacing,
        seed: spec.terrain.seed.unwrap_or(1),
        spec,
        terrain,
        params,
        water,
        inflows,
        outflows,
        obstacles,
        friction_zones,
        gauges,
        field_grid,
    };
    check_budget(&scene, ctx)?;
    Ok(scene)
}

/// The terrain as the particles see it: smoothed over `model.bed_smoothing` × h0.
fn seen_bed(terrain: Heightfield, spec: &SceneSpec) -> Heightfield {
    let m = &spec.model;
    let factor = m.bed_smoothing.unwrap_or(match m.bed {
        Bed::Balanced | Bed::Pairwise => 1.0,
        Bed::Analytic => 0.0,
    });
    let radius = factor * spec.particles.h_factor * spec.particles.spacing;
    if radius > terrain.dx.min(terrain.dy) {
        terrain.smoothed(radius)
    } else {
        terrain
    }
}

fn positive(ctx: &Ctx, v: f64, k: &str) -> Result<()> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(ctx.at(k, format!("{v} must be a positive number")))
    }
}

fn nonneg(ctx: &Ctx, v: f64, k: &str) -> Result<()> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(ctx.at(k, format!("{v} must be zero or positive")))
    }
}

/// The scalar settings: each in its range.
fn check_numbers(spec: &SceneSpec, ctx: &Ctx) -> Result<()> {
    let (p, m, t) = (&spec.particles, &spec.model, &spec.time);
    positive(ctx, p.spacing, "particles.spacing")?;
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
    positive(ctx, t.end, "time.end")?;
    if let Some(dt) = t.dt {
        positive(ctx, dt, "time.dt")?;
    }
    if !(t.cfl > 0.0 && t.cfl <= 1.0) {
        return Err(ctx.at("time.cfl", format!("{} must be in (0, 1]", t.cfl)));
    }
    positive(ctx, t.output_every, "time.output_every")?;
    for (k, &f) in t.fields.iter().enumerate() {
        if !(0.0..=t.end).contains(&f) {
            return Err(ctx.at(
                &format!("time.fields[{k}]"),
                format!("field time {f} s is outside the run [0, {}] s", t.end),
            ));
        }
    }
    nonneg(ctx, m.alpha, "model.alpha")?;
    if let Some(b) = m.beta {
        nonneg(ctx, b, "model.beta")?;
    }
    if m.merge_ratio.is_nan() || (m.merge_ratio != 0.0 && m.merge_ratio < 2.0) {
        return Err(ctx.at(
            "model.merge_ratio",
            format!("{} must be 0 (off) or at least 2", m.merge_ratio),
        ));
    }
    if m.momentum_ratio.is_nan() || (m.momentum_ratio != 0.0 && m.momentum_ratio < 1.0) {
        return Err(ctx.at(
            "model.momentum_ratio",
            format!("{} must be 0 (off) or at least 1", m.momentum_ratio),
        ));
    }
    nonneg(ctx, m.rest_time, "model.rest_time")?;
    nonneg(ctx, m.mu, "model.mu")?;
    positive(ctx, m.gravity, "model.gravity")?;
    positive(ctx, m.water_density, "model.water_density")?;
    positive(ctx, m.gas_rho0, "model.gas_rho0")?;
    positive(ctx, m.newton_tol, "model.newton_tol")?;
    if let Some(f) = m.bed_smoothing {
        nonneg(ctx, f, "model.bed_smoothing")?;
        if f > 10.0 {
            return Err(ctx.at(
                "model.bed_smoothing",
                format!("{f} must be at most 10 (× h0)"),
            ));
        }
    }
    nonneg(ctx, m.restraint.strength, "model.restraint.strength")?;
    positive(ctx, m.restraint.alpha, "model.restraint.alpha")?;
    nonneg(ctx, spec.friction.manning, "friction.manning")?;
    positive(ctx, spec.output.wet_depth, "output.wet_depth")?;
    let r = &spec.render;
    if !(r.fov > 1.0 && r.fov < 170.0) {
        return Err(ctx.at(
            "render.fov",
            format!("{} must be between 1 and 170 degrees", r.fov),
        ));
    }
    positive(ctx, r.exaggeration, "render.exaggeration")?;
    positive(ctx, r.particle_radius, "render.particle_radius")?;
    nonneg(ctx, r.obstacle_height, "render.obstacle_height")?;
    positive(ctx, r.fps, "render.fps")?;
    if !r.orbit.is_finite() {
        return Err(ctx.at("render.orbit", format!("{} must be a number", r.orbit)));
    }
    for (k, v) in [("render.eye", r.eye), ("render.target", r.target)] {
        if v.is_some_and(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(ctx.at(k, "must be three finite numbers"));
        }
    }
    if r.eye.is_some() && r.eye == r.target {
        return Err(ctx.at("render.eye", "the eye and the target are the same point"));
    }
    if !r.keyframe.is_empty() && (r.eye.is_some() || r.target.is_some() || r.orbit != 0.0) {
        return Err(ctx.at(
            "render.keyframe",
            "a camera path replaces render.eye, render.target and render.orbit: give one or the other",
        ));
    }
    for (k, f) in r.keyframe.iter().enumerate() {
        let at = format!("render.keyframe.{k}");
        if !f.t.is_finite() || f.t < 0.0 {
            return Err(ctx.at(
                &format!("{at}.t"),
                format!("{} must be a time of zero or more seconds", f.t),
            ));
        }
        if k > 0 && f.t <= r.keyframe[k - 1].t {
            return Err(ctx.at(
                &format!("{at}.t"),
                format!(
                    "{} is not after the keyframe before it (t = {})",
                    f.t,
                    r.keyframe[k - 1].t
                ),
            ));
        }
        if f.eye.iter().chain(&f.target).any(|c| !c.is_finite()) {
            return Err(ctx.at(&at, "eye and target must be three finite numbers each"));
        }
        if f.eye == f.target {
            return Err(ctx.at(
                &format!("{at}.eye"),
                "the eye and the target are the same point",
            ));
        }
    }
    if r.filter_iterations > 50 {
        return Err(ctx.at(
            "render.filter_iterations",
            format!(
                "{} is more than the 50 iterations allowed",
                r.filter_iterations
            ),
        ));
    }
    Ok(())
}

/// Places the scene's shapes on the terrain: scene coordinates to local ones, and the
/// terrain's extent for messages.
struct Placement<'a> {
    origin: DVec2,
    size: DVec2,
    extent: String,
    base: &'a Path,
    ctx: &'a Ctx<'a>,
}

impl<'a> Placement<'a> {
    fn on(terrain: &Heightfield, base: &'a Path, ctx: &'a Ctx<'a>) -> Placement<'a> {
        let origin = terrain.origin;
        let (w, h) = (terrain.width(), terrain.height());
        Placement {
            origin,
            size: DVec2::new(w, h),
            extent: format!(
                "the terrain spans x {} … {}, y {} … {}",
                origin.x,
                origin.x + w,
                origin.y,
                origin.y + h
            ),
            base,
            ctx,
        }
    }

    fn inside(&self, q: DVec2) -> bool {
        q.x >= 0.0 && q.y >= 0.0 && q.x <= self.size.x && q.y <= self.size.y
    }

    fn region(&self, r: &RegionSpec, key: &str) -> Result<Region> {
        region(r, key, self.base, self.origin, self.ctx)
    }
}

fn water_blocks(spec: &SceneSpec, place: &Placement) -> Result<Vec<WaterBlock>> {
    let ctx = place.ctx;
    let mut water = Vec::new();
    for (k, ws) in spec.water.iter().enumerate() {
        let key = format!("water[{k}]");
        let reg = place.region(&ws.region, &format!("{key}.region"))?;
        let depth = match (ws.depth, ws.level) {
            (Some(d), None) => {
                positive(ctx, d, &format!("{key}.depth"))?;
                Depth::Uniform(d)
            }
            (None, Some(l)) => Depth::Surface {
                level: l,
                center: DVec2::from(ws.level_center) - place.origin,
                slope: DVec2::from(ws.level_slope),
                curvature: ws.level_curvature,
            },
            _ => return Err(ctx.at(&key, "give exactly one of depth and level")),
        };
        nonneg(ctx, ws.drop_height, &format!("{key}.drop_height"))?;
        let (lo, hi) = reg.bbox();
        if hi.x < 0.0 || hi.y < 0.0 || lo.x > place.size.x || lo.y > place.size.y {
            return Err(ctx.at(
                &format!("{key}.region"),
                format!("the region lies outside the terrain ({})", place.extent),
            ));
        }
        water.push(WaterBlock {
            region: reg,
            depth,
            velocity: DVec2::from(ws.velocity),
            drop_height: ws.drop_height,
            balance: ws.balance.unwrap_or(
                ws.level.is_some()
                    && ws.level_slope == [0.0, 0.0]
                    && ws.level_curvature == 0.0
                    && ws.velocity == [0.0, 0.0]
                    && ws.drop_height == 0.0,
            ),
        });
    }
    Ok(water)
}

fn inflows(spec: &SceneSpec, place: &Placement) -> Result<Vec<Inflow>> {
    let ctx = place.ctx;
    let mut inflows = Vec::new();
    for (k, fs) in spec.inflow.iter().enumerate() {
        let key = format!("inflow[{k}]");
        let reg = place.region(&fs.region, &format!("{key}.region"))?;
        let (lo, hi) = reg.bbox();
        if !place.inside(lo) || !place.inside(hi) {
            return Err(ctx.at(
                &format!("{key}.region"),
                format!(
                    "the inflow region must lie inside the terrain ({})",
                    place.extent
                ),
            ));
        }
        let hydrograph = match (fs.discharge, &fs.hydrograph) {
            (Some(q), None) => {
                nonneg(ctx, q, &format!("{key}.discharge"))?;
                Hydrograph::Constant(q)
            }
            (None, Some(f)) => {
                let path = resolve_path(place.base, f, ctx, &format!("{key}.hydrograph"))?;
                Hydrograph::read_csv(&path)?
            }
            _ => return Err(ctx.at(&key, "give exactly one of discharge and hydrograph")),
        };
        positive(ctx, fs.emit_depth, &format!("{key}.emit_depth"))?;
        inflows.push(Inflow {
            region: reg,
            hydrograph,
            emit_depth: fs.emit_depth,
            velocity: DVec2::from(fs.velocity),
        });
    }
    Ok(inflows)
}

fn obstacles(spec: &SceneSpec, place: &Placement) -> Result<Vec<Region>> {
    let ctx = place.ctx;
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
                positive(ctx, r, &format!("{key}.radius"))?;
                obstacles.push(Region::Circle {
                    center: DVec2::from(c) - place.origin,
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
                obstacles.push(place.region(&r, &key)?);
            }
            ObstacleKind::Polygon => match (&o.vertices, &o.files) {
                (Some(v), None) => {
                    let r = RegionSpec {
                        polygon: Some(v.clone()),
                        ..Default::default()
                    };
                    obstacles.push(place.region(&r, &key)?);
                }
                (None, Some(f)) => {
                    let pat = resolve_path(place.base, f, ctx, &format!("{key}.files"))?;
                    let files = glob(&pat).map_err(|e| ctx.at(&format!("{key}.files"), e))?;
                    if files.is_empty() || !files[0].exists() {
                        return Err(ctx.at(
                            &format!("{key}.files"),
                            format!("no file matches {}", pat.display()),
                        ));
                    }
                    for file in files {
                        let v = sources::read_polygon_csv(&file)?;
                        obstacles.push(Region::Polygon(
                            v.into_iter().map(|q| q - place.origin).collect(),
                        ));
                    }
                }
                _ => return Err(ctx.at(&key, "a polygon needs exactly one of vertices and files")),
            },
        }
    }
    Ok(obstacles)
}

fn gauges(spec: &SceneSpec, place: &Placement) -> Result<Vec<(String, DVec2)>> {
    let mut gauges = Vec::new();
    for (k, g) in spec.gauge.iter().enumerate() {
        let at = DVec2::from(g.at) - place.origin;
        if !place.inside(at) {
            return Err(place.ctx.at(
                &format!("gauge[{k}].at"),
                format!(
                    "gauge '{}' at {:?} is outside the terrain ({})",
                    g.name, g.at, place.extent
                ),
            ));
        }
        gauges.push((g.name.clone(), at));
    }
    Ok(gauges)
}

/// The grid depth fields and rasters are written on: the terrain's, or `output.field_cell`.
fn field_grid(spec: &SceneSpec, terrain: &Heightfield, ctx: &Ctx) -> Result<GridSpec> {
    Ok(match spec.output.field_cell {
        None => GridSpec {
            nx: terrain.nx,
            ny: terrain.ny,
            dx: terrain.dx,
            dy: terrain.dy,
            origin: terrain.origin,
        },
        Some(c) => {
            positive(ctx, c, "output.field_cell")?;
            GridSpec::covering(terrain.width(), terrain.height(), c, terrain.origin)
        }
    })
}

/// The parameter block both backends read.
fn sim_params(spec: &SceneSpec, w: f64, h: f64, friction_on: bool) -> SimParams {
    let (p, m, t) = (&spec.particles, &spec.model, &spec.time);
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
    SimParams {
        gravity: m.gravity as f32,
        water_density: m.water_density as f32,
        h0: h0 as f32,
        h_min: (p.h_min * h0) as f32,
        h_max: (p.h_max * h0) as f32,
        kappa: p.h_factor as f32,
        spacing: p.spacing as f32,
        alpha_visc: m.alpha as f32,
        beta_visc: m.beta.unwrap_or(2.0 * m.alpha) as f32,
        merge_ratio: m.merge_ratio as f32,
        momentum_ratio: m.momentum_ratio as f32,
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
    }
}

/// What the scene costs: it has water, fits in `max_particles`, and a fixed dt keeps to the
/// CFL bound of its initial state.
fn check_budget(scene: &Scene, ctx: &Ctx) -> Result<()> {
    let spec = &scene.spec;
    let (m, t) = (&spec.model, &spec.time);
    let h0 = scene.params.h0 as f64;
    if scene.water.is_empty() && scene.inflows.is_empty() {
        return Err(ctx.at(
            "terrain",
            "the scene has no water: add a [[water]] block or an [[inflow]]",
        ));
    }
    let n = scene.estimated_particles();
    if n > spec.particles.max_particles {
        return Err(ctx.at(
            "particles.spacing",
            format!(
                "spacing {} m needs about {n} particles, over particles.max_particles = {} (a spacing of {:.4} m would fit)",
                spec.particles.spacing,
                spec.particles.max_particles,
                spec.particles.spacing * (n as f64 / spec.particles.max_particles as f64).sqrt()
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
    Ok(())
}
