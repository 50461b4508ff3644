//! What the terrain pass draws, built once per run on the host: the heightfield as a grid mesh
//! (decimated to at most [`MAX_SIDE`] vertices a side, so a 4000 × 4000 DEM still renders) with
//! hypsometric colour under a north-west hillshade baked into its vertices, and each obstacle
//! as what it is: a box, a cylinder or a building footprint extruded, flat-shaded.

use crate::scene::region::Region;
use crate::scene::terrain::Heightfield;
use crate::scene::Scene;
use bytemuck::{Pod, Zeroable};
use glam::{DVec2, DVec3};

/// Vertices a side of the terrain mesh at most.
pub const MAX_SIDE: usize = 1024;

/// One vertex: local position (z times the exaggeration) and its lit colour.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct Vertex {
    pub pos: [f32; 3],
    pub colour: [u8; 4],
}

#[derive(Debug, Clone, Default)]
pub struct Mesh {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
}

/// Direction the light comes from: the cartographers' north-west, 45° up.
pub fn sun() -> DVec3 {
    let (az, alt) = (315f64.to_radians(), 45f64.to_radians());
    DVec3::new(az.sin() * alt.cos(), az.cos() * alt.cos(), alt.sin())
}

/// Hypsometric tint of a height `f` (0 lowest … 1 highest of the terrain).
fn hypsometric(f: f64) -> DVec3 {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [0.33, 0.52, 0.30]),
        (0.3, [0.62, 0.68, 0.40]),
        (0.55, [0.80, 0.72, 0.50]),
        (0.8, [0.62, 0.50, 0.40]),
        (1.0, [0.93, 0.92, 0.90]),
    ];
    let f = f.clamp(0.0, 1.0);
    for w in STOPS.windows(2) {
        let ((a, ca), (b, cb)) = (w[0], w[1]);
        if f <= b {
            let s = (f - a) / (b - a);
            return DVec3::from(ca).lerp(DVec3::from(cb), s);
        }
    }
    DVec3::from(STOPS[4].1)
}

fn rgba(c: DVec3) -> [u8; 4] {
    let q = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [q(c.x), q(c.y), q(c.z), 255]
}

/// Lambert shading with an ambient floor, as the hillshade and the obstacles use.
fn lit(base: DVec3, normal: DVec3) -> DVec3 {
    base * (0.35 + 0.65 * normal.normalize().dot(sun()).max(0.0))
}

/// The terrain mesh and the obstacles of `scene`, heights times `exaggeration`.
pub fn scene_mesh(scene: &Scene, exaggeration: f64, obstacle_height: f64) -> Mesh {
    let mut m = terrain_mesh(&scene.terrain, exaggeration);
    for o in &scene.obstacles {
        add_obstacle(&mut m, o, &scene.terrain, exaggeration, obstacle_height);
    }
    m
}

pub fn terrain_mesh(t: &Heightfield, ex: f64) -> Mesh {
    let stride = t.nx.max(t.ny).div_ceil(MAX_SIDE).max(1);
    let (cols, rows) = (t.nx.div_ceil(stride).max(2), t.ny.div_ceil(stride).max(2));
    let (zmin, zmax) = t.min_max();
    let span = (zmax - zmin).max(1e-9);
    let cell = |i: usize, j: usize| (i.min(t.nx - 1), j.min(t.ny - 1));
    let mut vertices = Vec::with_capacity(cols * rows);
    for r in 0..rows {
        for c in 0..cols {
            // The last row and column reach the terrain's edge.
            let fx = c as f64 / (cols - 1) as f64;
            let fy = r as f64 / (rows - 1) as f64;
            let p = DVec2::new(fx * t.width(), fy * t.height());
            let (z, grad) = t.sample(p);
            let (i, j) = cell(
                (fx * (t.nx - 1) as f64).round() as usize,
                (fy * (t.ny - 1) as f64).round() as usize,
            );
            let colour = if t.nodata[j * t.nx + i] {
                DVec3::splat(0.32)
            } else {
                lit(
                    hypsometric((z - zmin) / span),
                    DVec3::new(-grad.x * ex, -grad.y * ex, 1.0),
                )
            };
            vertices.push(Vertex {
                pos: [p.x as f32, p.y as f32, (z * ex) as f32],
                colour: rgba(colour),
            });
        }
    }
    let mut indices = Vec::with_capacity((cols - 1) * (rows - 1) * 6);
    for r in 0..rows - 1 {
        for c in 0..cols - 1 {
            let a = (r * cols + c) as u32;
            let (b, d, e) = (a + 1, a + cols as u32, a + cols as u32 + 1);
            indices.extend_from_slice(&[a, b, e, a, e, d]);
        }
    }
    Mesh { vertices, indices }
}

/// The footprint of an obstacle, anticlockwise.
fn outline(o: &Region) -> Vec<DVec2> {
    let mut v = match o {
        Region::Rect { min, max } => vec![
            *min,
            DVec2::new(max.x, min.y),
            *max,
            DVec2::new(min.x, max.y),
        ],
        Region::Circle { center, radius } => (0..48)
            .map(|k| {
                let a = k as f64 / 48.0 * std::f64::consts::TAU;
                *center + *radius * DVec2::new(a.cos(), a.sin())
            })
            .collect(),
        Region::Polygon(v) => v.clone(),
    };
    let area: f64 = (0..v.len())
        .map(|i| v[i].perp_dot(v[(i + 1) % v.len()]))
        .sum();
    if area < 0.0 {
        v.reverse();
    }
    v
}

fn add_obstacle(m: &mut Mesh, o: &Region, t: &Heightfield, ex: f64, height: f64) {
    let ring = outline(o);
    if ring.len() < 3 {
        return;
    }
    let ground: Vec<f64> = ring.iter().map(|&p| t.height_at(p)).collect();
    let base = ground.iter().copied().fold(f64::INFINITY, f64::min) - 0.5;
    let top = ground.iter().copied().fold(f64::NEG_INFINITY, f64::max) + height;
    let colour = DVec3::new(0.80, 0.76, 0.70);
    let at = |p: DVec2, z: f64| [p.x as f32, p.y as f32, (z * ex) as f32];
    for k in 0..ring.len() {
        let (a, b) = (ring[k], ring[(k + 1) % ring.len()]);
        let e = b - a;
        let normal = DVec3::new(e.y, -e.x, 0.0);
        if normal.length_squared() == 0.0 {
            continue;
        }
        let c = rgba(lit(colour, normal));
        let first = m.vertices.len() as u32;
        for (p, z) in [(a, base), (b, base), (b, top), (a, top)] {
            m.vertices.push(Vertex {
                pos: at(p, z),
                colour: c,
            });
        }
        m.indices
            .extend_from_slice(&[first, first + 1, first + 2, first, first + 2, first + 3]);
    }
    let mut tris: Vec<u32> = Vec::new();
    earcut::Earcut::new().earcut(ring.iter().map(|p| [p.x, p.y]), &[] as &[u32], &mut tris);
    let first = m.vertices.len() as u32;
    let c = rgba(lit(colour, DVec3::Z));
    for &p in &ring {
        m.vertices.push(Vertex {
            pos: at(p, top),
            colour: c,
        });
    }
    m.indices.extend(tris.iter().map(|i| first + i));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_large_dem_is_decimated_and_reaches_its_edges() {
        let t = Heightfield::from_fn(3000, 2000, 1.0, 1.0, |x, y| 0.01 * (x + y));
        let m = terrain_mesh(&t, 1.0);
        assert!(
            m.vertices.len() <= MAX_SIDE * MAX_SIDE,
            "{}",
            m.vertices.len()
        );
        let xmax = m.vertices.iter().map(|v| v.pos[0]).fold(0.0, f32::max);
        let ymax = m.vertices.iter().map(|v| v.pos[1]).fold(0.0, f32::max);
        assert_eq!((xmax, ymax), (3000.0, 2000.0));
        assert!(m.indices.iter().all(|&i| (i as usize) < m.vertices.len()));
    }

    #[test]
    fn an_l_shaped_footprint_is_roofed_without_covering_its_notch() {
        let l = Region::Polygon(vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(2.0, 0.0),
            DVec2::new(2.0, 1.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(1.0, 2.0),
            DVec2::new(0.0, 2.0),
        ]);
        let t = Heightfield::from_fn(4, 4, 1.0, 1.0, |_, _| 0.0);
        let mut m = Mesh::default();
        add_obstacle(&mut m, &l, &t, 1.0, 3.0);
        // Six walls of two triangles, and a roof of four triangles (area 3).
        let roof = &m.indices[36..];
        assert_eq!(roof.len(), 12);
        let area: f32 = roof
            .chunks(3)
            .map(|k| {
                let p = |i: u32| glam::Vec2::from_slice(&m.vertices[i as usize].pos[..2]);
                0.5 * (p(k[1]) - p(k[0])).perp_dot(p(k[2]) - p(k[0])).abs()
            })
            .sum();
        assert!((area - 3.0).abs() < 1e-5, "{area}");
    }
}
