//! `depth.bin`: the latest coarse map of a run (depth, speed, terrain), rewritten atomically each
//! output frame. It is what `freshet watch` and the dashboard draw.
//!
//! Layout (little-endian): b"FRDEPTH1", nx u32, ny u32, t f64, step u64, then nx·ny f32 each of
//! depth (m), speed (m/s) and terrain height (m), row 0 south.

use crate::backend::Backend;
use crate::scene::{GridSpec, Scene};

#[derive(Debug, Clone, PartialEq)]
pub struct MapLayers {
    pub nx: usize,
    pub ny: usize,
    pub t: f64,
    pub step: u64,
    pub depth: Vec<f32>,
    pub speed: Vec<f32>,
    pub terrain: Vec<f32>,
}

const MAGIC: &[u8; 8] = b"FRDEPTH1";

/// A grid of at most `max_cells` cells along the longer side over the terrain.
pub fn coarse_grid(scene: &Scene, max_cells: usize) -> GridSpec {
    let (w, h) = (scene.terrain.width(), scene.terrain.height());
    let cell = (w.max(h) / max_cells as f64).max(scene.terrain.dx.min(scene.terrain.dy));
    GridSpec::covering(w, h, cell, scene.terrain.origin)
}

/// The terrain height at the centres of `grid` (it does not change during a run: sample once).
pub fn terrain_layer(scene: &Scene, grid: &GridSpec) -> Vec<f32> {
    let mut terrain = Vec::with_capacity(grid.nx * grid.ny);
    for j in 0..grid.ny {
        for i in 0..grid.nx {
            terrain.push(scene.terrain.height_at(grid.center(i, j)) as f32);
        }
    }
    terrain
}

impl MapLayers {
    /// The depth and speed maps now, with the run's terrain layer from [`terrain_layer`].
    pub fn sample(
        backend: &dyn Backend,
        grid: &GridSpec,
        terrain: &[f32],
    ) -> crate::error::Result<MapLayers> {
        let depth = backend
            .depth_field(grid)?
            .into_iter()
            .map(|v| v as f32)
            .collect();
        let speed = backend
            .speed_field(grid)?
            .into_iter()
            .map(|v| v as f32)
            .collect();
        Ok(MapLayers {
            nx: grid.nx,
            ny: grid.ny,
            t: backend.time(),
            step: backend.steps(),
            depth,
            speed,
            terrain: terrain.to_vec(),
        })
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(32 + 12 * self.depth.len());
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&(self.nx as u32).to_le_bytes());
        b.extend_from_slice(&(self.ny as u32).to_le_bytes());
        b.extend_from_slice(&self.t.to_le_bytes());
        b.extend_from_slice(&self.step.to_le_bytes());
        for layer in [&self.depth, &self.speed, &self.terrain] {
            for v in layer.iter() {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
        b
    }

    pub fn from_bytes(b: &[u8]) -> Option<MapLayers> {
        if b.len() < 32 || &b[..8] != MAGIC {
            return None;
        }
        let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap()) as usize;
        let (nx, ny) = (u32_at(8), u32_at(12));
        let t = f64::from_le_bytes(b[16..24].try_into().unwrap());
        let step = u64::from_le_bytes(b[24..32].try_into().unwrap());
        // Sizes come from the file: checked, so a damaged file is refused, never a panic.
        let n = nx.checked_mul(ny)?;
        if Some(b.len()) != n.checked_mul(12).and_then(|x| x.checked_add(32)) {
            return None;
        }
        let layer = |k: usize| -> Vec<f32> {
            b[32 + 4 * n * k..32 + 4 * n * (k + 1)]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect()
        };
        Some(MapLayers {
            nx,
            ny,
            t,
            step,
            depth: layer(0),
            speed: layer(1),
            terrain: layer(2),
        })
    }
}
