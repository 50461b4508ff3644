//! The flood rasters a modeller opens in a GIS, on the scene's field grid, from the output
//! frames: the largest depth, the largest speed, the highest water level (stage) and the
//! arrival time (when the depth first passed `output.arrival_depth`, interpolated linearly
//! between the frame before and the frame after). Each is written as ESRI ASCII, as float32
//! GeoTIFF and as a PNG map over the hillshade, on every way out of the run (a failed run's
//! maxima so far are still useful). Cells the water never reached are NoData in all but the
//! depth (0 there); NoData terrain is NoData in all four.

use super::{Ending, Output, Sample};
use crate::error::{Error, Result};
use crate::report::map::{write_png, Hillshade, MapSpec};
use crate::report::raster::{self, Format};
use crate::scene::georef::Georef;
use crate::scene::{GridSpec, Scene};
use std::path::{Path, PathBuf};

pub struct Rasters {
    dir: PathBuf,
    grid: GridSpec,
    /// Ground height (the bed the model sees) and NoData at each cell centre.
    ground: Vec<f64>,
    nodata: Vec<bool>,
    /// A cell is wet above this depth (stage, speed), and has arrived above `arrival_depth`.
    wet_depth: f64,
    arrival_depth: f64,
    georef: Option<Georef>,
    /// The maps' grey beneath; `None` when `output.maps` is off.
    hillshade: Option<Hillshade>,
    state: State,
}

/// What a checkpoint keeps: the running maxima, the arrival times, and the last frame's depth
/// and time (for the arrival's interpolation).
#[derive(Clone, PartialEq, Debug)]
struct State {
    max_depth: Vec<f64>,
    max_speed: Vec<f64>,
    max_stage: Vec<f64>,
    arrival: Vec<f64>,
    last_depth: Vec<f64>,
    last_t: f64,
}

const FIELDS: usize = 5;

impl Rasters {
    pub fn new(dir: &Path, scene: &Scene) -> Rasters {
        let grid = scene.field_grid;
        let n = grid.nx * grid.ny;
        let t = &scene.terrain;
        let mut ground = Vec::with_capacity(n);
        let mut nodata = Vec::with_capacity(n);
        for j in 0..grid.ny {
            for i in 0..grid.nx {
                let p = grid.center(i, j);
                ground.push(t.height_at(p));
                nodata.push(t.nodata_at(p));
            }
        }
        let out = &scene.spec.output;
        Rasters {
            dir: dir.to_path_buf(),
            grid,
            ground,
            nodata,
            wet_depth: out.wet_depth,
            arrival_depth: out.arrival_depth,
            georef: t.georef.clone(),
            hillshade: out.maps.then(|| Hillshade::of(t, &grid)),
            state: State {
                max_depth: vec![0.0; n],
                max_speed: vec![f64::NAN; n],
                max_stage: vec![f64::NAN; n],
                arrival: vec![f64::NAN; n],
                last_depth: vec![0.0; n],
                last_t: f64::NAN,
            },
        }
    }

    /// The four rasters as written (NaN for NoData), with their file stems and map labels.
    fn layers(&self) -> [(&'static str, &'static str, &'static str, Vec<f64>); 4] {
        let s = &self.state;
        let mask = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .zip(&self.nodata)
                .map(|(&x, &nd)| if nd { f64::NAN } else { x })
                .collect()
        };
        [
            ("max_depth", "largest depth", "m", mask(&s.max_depth)),
            ("max_speed", "largest speed", "m/s", mask(&s.max_speed)),
            (
                "max_stage",
                "highest water level (stage)",
                "m",
                mask(&s.max_stage),
            ),
            (
                "arrival_time",
                "arrival time (depth first above the arrival depth)",
                "s",
                mask(&s.arrival),
            ),
        ]
    }
}

impl Output for Rasters {
    fn name(&self) -> &'static str {
        "rasters"
    }

    fn frame(&mut self, at: &Sample) -> Result<()> {
        if at.stats.is_none() {
            return Ok(());
        }
        // (A non-finite depth comes from non-finite particles, which the loop's health check
        // reports, with the step and the count, once every output has its frame.)
        let depth = at.depth()?;
        let speed = at.backend.speed_field(&self.grid)?;
        let (thr, wet) = (self.arrival_depth, self.wet_depth);
        let s = &mut self.state;
        for k in 0..depth.len() {
            let d = depth[k];
            s.max_depth[k] = s.max_depth[k].max(d);
            if d > wet {
                s.max_speed[k] = s.max_speed[k].max(speed[k]).max(0.0);
                let stage = d + self.ground[k];
                s.max_stage[k] = if s.max_stage[k].is_nan() {
                    stage
                } else {
                    s.max_stage[k].max(stage)
                };
            }
            if s.arrival[k].is_nan() && d > thr {
                let d0 = s.last_depth[k];
                s.arrival[k] = if s.last_t.is_nan() || d0 >= thr {
                    at.t
                } else {
                    s.last_t + (thr - d0) / (d - d0) * (at.t - s.last_t)
                };
            }
        }
        s.last_depth.copy_from_slice(depth);
        s.last_t = at.t;
        Ok(())
    }

    fn finish(&mut self, _end: &Ending) -> Result<()> {
        for (stem, title, unit, values) in self.layers() {
            let path = self.dir.join(stem);
            raster::write(
                &path,
                &self.grid,
                &values,
                self.georef.as_ref(),
                Format::Both,
            )?;
            if let Some(shade) = &self.hillshade {
                // Dry cells show the hillshade.
                let shown: Vec<f64> = values
                    .iter()
                    .map(|&v| {
                        if stem == "max_depth" && v <= self.wet_depth {
                            f64::NAN
                        } else {
                            v
                        }
                    })
                    .collect();
                let spec = MapSpec {
                    title,
                    unit,
                    range: None,
                };
                write_png(
                    &raster::with_ext(&path, "png"),
                    &self.grid,
                    &shown,
                    shade,
                    &spec,
                )?;
            }
        }
        Ok(())
    }

    fn save(&self) -> Vec<u8> {
        let s = &self.state;
        let mut out = Vec::with_capacity(8 * (FIELDS * s.max_depth.len() + 1));
        for v in [
            &s.max_depth,
            &s.max_speed,
            &s.max_stage,
            &s.arrival,
            &s.last_depth,
        ] {
            out.extend(v.iter().flat_map(|x| x.to_le_bytes()));
        }
        out.extend(s.last_t.to_le_bytes());
        out
    }

    fn needs_section(&self) -> bool {
        true
    }

    fn check(&self, bytes: &[u8]) -> Result<()> {
        let want = 8 * (FIELDS * self.state.max_depth.len() + 1);
        if bytes.len() != want {
            return Err(Error::bad(format!(
                "checkpoint: the flood rasters have {} bytes, the scene's field grid needs {want}",
                bytes.len()
            )));
        }
        Ok(())
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<()> {
        self.check(bytes)?;
        let n = self.state.max_depth.len();
        let mut vals = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")));
        let s = &mut self.state;
        for v in [
            &mut s.max_depth,
            &mut s.max_speed,
            &mut s.max_stage,
            &mut s.arrival,
            &mut s.last_depth,
        ] {
            for (x, y) in v.iter_mut().zip(vals.by_ref().take(n)) {
                *x = y;
            }
        }
        s.last_t = vals.next().expect("checked length");
        Ok(())
    }
}
