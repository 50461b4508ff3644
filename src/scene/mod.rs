//! Scenes: a TOML file → a validated [`Scene`] in local coordinates, with every error naming the
//! file, line and column (or the `--set` override) at fault.

pub mod dem;
pub mod georef;
pub mod obstacles;
pub mod region;
mod resolve;
pub mod sources;
pub mod spec;
pub mod terrain;

use crate::error::{located, Error, Result};
use crate::model::params::{Bed, Pressure, SimParams};
use glam::DVec2;
use region::Region;
use serde::Deserialize;
use sources::Hydrograph;
use spec::*;
use std::path::Path;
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
        resolve::resolve(spec, name, base, &ctx)
    }

    /// τ of the still-water form as the backends run it: `model.rest_time` with the swe pressure
    /// and the balanced bed over terrain that is not flat (on a flat bed the form's weight is 0
    /// and the pair sum is balanced already), else 0 (off).
    pub fn rest_time(&self) -> f64 {
        let prm = &self.params;
        let (lo, hi) = self.terrain.min_max();
        if prm.pressure() == Pressure::Swe && prm.bed() == Bed::Balanced && hi > lo {
            self.spec.model.rest_time
        } else {
            0.0
        }
    }

    /// Rough particle count: initial water plus all emitted over the run.
    pub fn estimated_particles(&self) -> u64 {
        let a = self.spacing * self.spacing;
        // A region that reaches beyond the terrain only places particles on it.
        let (w, h) = (self.terrain.width(), self.terrain.height());
        let water: f64 = self
            .water
            .iter()
            .map(|b| {
                let (lo, hi) = b.region.bbox();
                let clipped =
                    (hi.x.min(w) - lo.x.max(0.0)).max(0.0) * (hi.y.min(h) - lo.y.max(0.0)).max(0.0);
                b.region.area().min(clipped) / a
            })
            .sum();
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
