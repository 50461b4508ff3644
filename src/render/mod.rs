//! Offscreen screen-space fluid rendering (DESIGN §6, the paper's §3.1): per frame a terrain
//! pass, a thickness pass and a sphere-impostor depth pass over the particles, an iterated
//! bilateral filter of the depth, and a composite (paper eq 18), read back through a ring of
//! staging buffers. Each pass is one WGSL file under `shaders/render/` with its owner here; the
//! passes a frame does not need (no water yet: no particle passes) are left out.
//!
//! The renderer takes the particles from the host ([`instances`] of a [`Snapshot`]), so it draws
//! the output of either backend on any adapter, software ones included.

pub mod camera;
mod composite;
pub mod feed;
mod filter;
pub mod frames;
pub mod instances;
pub mod label;
pub mod mesh;
mod passes;
mod readback;
mod spheres;
mod targets;
mod terrain;
mod thickness;
pub mod video;
pub mod water_mesh;

use crate::backend::Snapshot;
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::scene::Scene;
use bytemuck::{Pod, Zeroable};
use camera::{Camera, CameraRig};
use readback::Readback;
pub use readback::RenderedFrame;
use serde::Serialize;
use targets::Targets;
pub use water_mesh::WaterMesh;

/// The render passes' WGSL files; each is compiled after `common.wgsl`.
const SHADERS: [(&str, &str); 7] = [
    (
        "render/terrain.wgsl",
        include_str!("../../shaders/render/terrain.wgsl"),
    ),
    (
        "render/spheres.wgsl",
        include_str!("../../shaders/render/spheres.wgsl"),
    ),
    (
        "render/thickness.wgsl",
        include_str!("../../shaders/render/thickness.wgsl"),
    ),
    (
        "render/filter.wgsl",
        include_str!("../../shaders/render/filter.wgsl"),
    ),
    (
        "render/composite.wgsl",
        include_str!("../../shaders/render/composite.wgsl"),
    ),
    (
        "render/water_mesh.wgsl",
        include_str!("../../shaders/render/water_mesh.wgsl"),
    ),
    (
        "render/instances.wgsl",
        include_str!("../../shaders/render/instances.wgsl"),
    ),
];
const COMMON: &str = include_str!("../../shaders/render/common.wgsl");

/// Each render pass's source as compiled (for validation without an adapter).
pub fn shader_sources() -> Vec<(String, String)> {
    SHADERS
        .iter()
        .map(|(name, src)| (name.to_string(), format!("{COMMON}\n{src}")))
        .collect()
}

fn module(ctx: &GpuContext, file: &str) -> wgpu::ShaderModule {
    let src = SHADERS
        .iter()
        .find(|(n, _)| *n == file)
        .map(|(_, s)| format!("{COMMON}\n{s}"))
        .unwrap_or_else(|| panic!("no render shader {file}"));
    ctx.device
        .create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(file),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        })
}

/// How the particle depth is smoothed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum FilterKind {
    /// The paper's bilateral filter: Gaussian in space and in depth.
    Bilateral,
    /// Truong & Yuksel's narrow-range filter: Gaussian in space over samples within a depth
    /// range (nearer ones left out, farther ones clamped to it).
    NarrowRange,
}

/// What colours the water.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ColourBy {
    /// Refraction, reflection and specular (paper eq 18).
    Water,
    /// The column depth through a colour map, with a colour bar.
    Depth,
    /// The speed through a colour map, with a colour bar.
    Speed,
}

/// How frames are drawn; the scene's `[render]` keys give the camera and the defaults.
#[derive(Debug, Clone, Serialize)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    pub filter_iterations: u32,
    pub filter: FilterKind,
    pub water: WaterKind,
    pub colour_by: ColourBy,
    /// The colour map's range; None: from the first frame with water (then fixed, so that
    /// frames compare).
    pub range: Option<[f64; 2]>,
}

impl RenderSettings {
    pub fn for_scene(scene: &Scene, width: u32, height: u32) -> RenderSettings {
        RenderSettings {
            width,
            height,
            filter_iterations: scene.spec.render.filter_iterations,
            filter: FilterKind::Bilateral,
            water: WaterKind::Particles,
            colour_by: ColourBy::Water,
            range: None,
        }
    }

    /// Even sizes (video encoders need them) within the adapter's texture limit.
    /// Also: the frame's staging buffer within the adapter's largest buffer, and at most 50
    /// filter iterations.
    pub fn check(&self, limits: &wgpu::Limits) -> Result<()> {
        let max_texture = limits.max_texture_dimension_2d;
        let (w, h) = (self.width, self.height);
        if w < 2 || h < 2 || w % 2 == 1 || h % 2 == 1 {
            return Err(Error::bad(format!(
                "--width {w} --height {h}: frame sizes must be even and at least 2 (video encoders need even sizes)"
            )));
        }
        if w > max_texture || h > max_texture {
            return Err(Error::bad(format!(
                "--width {w} --height {h}: this adapter's largest texture is {max_texture} pixels a side"
            )));
        }
        let staging = targets::padded_row(w, 4) as u64 * h as u64 + readback::STAMP_BYTES;
        if staging > limits.max_buffer_size {
            return Err(Error::bad(format!(
                "--width {w} --height {h}: a frame needs a {staging}-byte readback buffer; this adapter's largest is {}",
                limits.max_buffer_size
            )));
        }
        if self.filter_iterations > 50 {
            return Err(Error::bad(format!(
                "--filter-iterations {}: at most 50",
                self.filter_iterations
            )));
        }
        Ok(())
    }
}

/// The frame's uniform, as `common.wgsl`'s `View`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct ViewUniform {
    view: [[f32; 4]; 4],
    proj: [[f32; 4]; 4],
    inv_view: [[f32; 4]; 4],
    eye: [f32; 4],
    viewport: [f32; 4],
    water: [f32; 4],
    colour: [f32; 4],
    sun: [f32; 4],
    domain: [f32; 4],
}

/// One particle as the sprite passes read it: local position of its centre, its column depth,
/// its speed, how flat it is drawn (half-height over radius) and its radius.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct Instance {
    pub centre: [f32; 4],
    pub extra: [f32; 4],
}

/// Thinnest a particle is drawn, as a fraction of its radius.
const MIN_SQUASH: f64 = 0.05;

/// The particles of `snap` as sprites over the terrain of `scene`. A particle's radius follows
/// its smoothing length (`render.particle_radius` spacings at h = h0), so that water that has
/// spread thin, its particles further apart, is still covered. A particle of depth d over
/// the bed b is drawn with its top half a half-height above the surface b + d: a sphere of the
/// render radius where the water is deep, a disc lying on the ground where it is thin (half
/// height d/1.5, but never below [`MIN_SQUASH`] of the radius), so that a sheet thinner than
/// the spheres still covers the ground between its particles.
pub fn instances(scene: &Scene, snap: &Snapshot) -> Vec<Instance> {
    let ex = scene.spec.render.exaggeration;
    let rw = scene.params.water_density as f64;
    let per_h = scene.spacing * scene.spec.render.particle_radius / scene.params.h0 as f64;
    (0..snap.pos.len())
        .map(|k| {
            let p = snap.pos[k];
            let radius = per_h * snap.h[k];
            let depth = snap.rho[k] / rw;
            let bed = scene.terrain.height_at(p);
            // Half-height in drawn (exaggerated) metres.
            // max/min, not clamp: a NaN h must reach the run's health check, not panic here.
            let half = (depth * ex / 1.5).max(MIN_SQUASH * radius).min(radius);
            let z = bed * ex + (depth * ex - 0.5 * half).max(0.5 * half);
            Instance {
                centre: [p.x as f32, p.y as f32, z as f32, depth as f32],
                extra: [
                    snap.vel[k].length() as f32,
                    (half / radius) as f32,
                    radius as f32,
                    0.0,
                ],
            }
        })
        .collect()
}

/// A query set for two timestamps a pass and the buffer it resolves into, where the device
/// has timestamp queries.
fn timestamps(ctx: &GpuContext) -> Option<(wgpu::QuerySet, wgpu::Buffer)> {
    if !ctx
        .device
        .features()
        .contains(wgpu::Features::TIMESTAMP_QUERY)
    {
        return None;
    }
    Some((
        ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("render passes"),
            ty: wgpu::QueryType::Timestamp,
            count: 2 * PASSES.len() as u32,
        }),
        ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("render timestamps"),
            size: 16 * PASSES.len() as u64,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        }),
    ))
}

/// The depth filter's spatial radius in particle radii; its depth scale (the bilateral range
/// sigma, the narrow-range half-width) is one radius: wider, and water seen edge-on in front
/// of water further back is pulled into streaks.
const FILTER_RADIUS: f64 = 3.0;

/// Names of the passes, in the order they run, as `render.json` reports them.
pub const PASSES: [&str; 6] = [
    "terrain",
    "thickness",
    "spheres",
    "water_mesh",
    "filter",
    "composite",
];

fn pass_index(name: &str) -> u32 {
    PASSES
        .iter()
        .position(|p| *p == name)
        .unwrap_or_else(|| panic!("no render pass {name}")) as u32
}

/// What a frame draws as water.
#[derive(Clone, Copy)]
pub enum Water<'a> {
    /// Particles as impostors (the paper's SSFR).
    Particles(&'a [Instance]),
    /// The same, built on the device from a GPU backend's buffers (the renderer must be on
    /// that device, with [`Renderer::draw_device_particles`] called once).
    Device(&'a crate::backend::DeviceParticles),
    /// The depth field as a mesh (the comparison mode).
    Mesh(&'a WaterMesh),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Drawn {
    Particles,
    Mesh,
}

/// How water is drawn (`--water`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum WaterKind {
    /// Screen-space fluid rendering of the particles.
    Particles,
    /// A heightfield mesh of the depth field (one node per particle spacing).
    Mesh,
}

/// The passes and their targets for frames of one size of one scene.
pub struct Renderer {
    ctx: GpuContext,
    settings: RenderSettings,
    rig: CameraRig,
    radius: f64,
    sun: glam::DVec3,
    uniform: wgpu::Buffer,
    targets: Targets,
    terrain: terrain::TerrainPass,
    spheres: spheres::SpritePass,
    thickness: spheres::SpritePass,
    filter: filter::FilterPass,
    composite: composite::CompositePass,
    water_mesh: water_mesh::WaterMeshPass,
    /// Builds the sprites from a GPU backend's buffers, when the renderer shares its device.
    sprites: Option<instances::InstancePass>,
    water: Option<(wgpu::Buffer, u32)>,
    readback: Readback,
    stamps: Option<(wgpu::QuerySet, wgpu::Buffer)>,
    range: Option<[f64; 2]>,
    /// Light attenuation in the water (1/m): fixed from the first frame with water so that
    /// water of its median depth lets a third of the terrain's light through.
    attenuation: Option<f64>,
    /// The terrain's extent (m).
    domain: [f64; 2],
}

impl Renderer {
    pub fn new(ctx: GpuContext, scene: &Scene, settings: RenderSettings) -> Result<Renderer> {
        settings.check(&ctx.limits)?;
        let r = &scene.spec.render;
        let mesh = mesh::scene_mesh(scene, r.exaggeration, r.obstacle_height);
        let rig = CameraRig::for_scene(scene, settings.width as f64 / settings.height as f64);
        let radius = scene.spacing * r.particle_radius;
        let (
            uniform,
            targets,
            [terrain],
            (spheres, thickness, water_mesh),
            filter,
            composite,
            stamps,
            readback,
        ) = ctx.checked("building the render passes", || {
            let uniform = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("render view"),
                size: std::mem::size_of::<ViewUniform>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let targets = Targets::new(&ctx, settings.width, settings.height);
            let terrain = terrain::TerrainPass::new(&ctx, &uniform, &mesh);
            let spheres = spheres::sphere_pass(&ctx, &uniform);
            let thickness = thickness::thickness_pass(&ctx, &uniform);
            let filter = filter::FilterPass::new(&ctx, &uniform, &targets);
            let composite = composite::CompositePass::new(&ctx, &uniform, &targets);
            let water_mesh = water_mesh::WaterMeshPass::new(&ctx, &uniform);
            let stamps = timestamps(&ctx);
            let readback = Readback::new(&ctx, settings.width, settings.height);
            (
                uniform,
                targets,
                [terrain],
                (spheres, thickness, water_mesh),
                filter,
                composite,
                stamps,
                readback,
            )
        })?;
        Ok(Renderer {
            rig,
            radius,
            sun: mesh::sun(),
            uniform,
            targets,
            terrain,
            spheres,
            thickness,
            filter,
            composite,
            water_mesh,
            sprites: None,
            water: None,
            readback,
            stamps,
            range: settings.range,
            attenuation: None,
            domain: [scene.terrain.width(), scene.terrain.height()],
            settings,
            ctx,
        })
    }

    /// Prepares drawing a GPU backend's particles straight from its buffers
    /// ([`Water::Device`]); this renderer must be on the backend's device.
    pub fn draw_device_particles(&mut self, scene: &Scene) -> Result<()> {
        let ctx = &self.ctx;
        self.sprites = Some(ctx.checked("building the sprite pass", || {
            instances::InstancePass::new(ctx, scene)
        })?);
        Ok(())
    }

    /// The colour range and the attenuation fixed so far (a checkpoint keeps them, so that a
    /// resumed render keeps its colours).
    pub fn calibration(&self) -> (Option<[f64; 2]>, Option<f64>) {
        (self.range, self.attenuation)
    }

    pub fn set_calibration(&mut self, range: Option<[f64; 2]>, attenuation: Option<f64>) {
        self.range = self.range.or(range);
        self.attenuation = self.attenuation.or(attenuation);
    }

    /// Whether the colour range and the attenuation are fixed (after the first frame with
    /// water): device frames cannot set them, having no particle on the host.
    pub fn calibrated(&self) -> bool {
        self.attenuation.is_some()
            && (self.range.is_some() || self.settings.colour_by == ColourBy::Water)
    }

    /// The particle buffer, grown to hold `bytes` (doubling, within the device's limits).
    fn water_buffer(&mut self, bytes: u64) -> Result<&wgpu::Buffer> {
        let limit = self
            .ctx
            .limits
            .max_buffer_size
            .min(self.ctx.limits.max_storage_buffer_binding_size);
        if bytes > limit {
            return Err(Error::run(format!(
                "{bytes} bytes of particle sprites are more than this adapter's largest buffer ({limit} bytes)"
            )));
        }
        let fits = matches!(&self.water, Some((b, _)) if b.size() >= bytes);
        if !fits {
            let buf = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("render particles"),
                size: bytes.next_power_of_two().clamp(256, limit.max(256)),
                usage: wgpu::BufferUsages::VERTEX
                    | wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_DST
                    | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            self.water = Some((buf, 0));
        }
        Ok(&self.water.as_ref().expect("a particle buffer").0)
    }

    /// The sprites of the last frame, read back (tests of the device-built ones).
    pub fn sprites(&self) -> Result<Vec<Instance>> {
        let Some((buf, n)) = &self.water else {
            return Ok(vec![]);
        };
        let bytes = instances::bytes(*n);
        let staging = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("sprites readback"),
            size: bytes.max(4),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = self
            .ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        enc.copy_buffer_to_buffer(buf, 0, &staging, 0, bytes);
        self.ctx.queue.submit([enc.finish()]);
        self.ctx.map_read(&staging)?;
        let data = staging
            .slice(..)
            .get_mapped_range()
            .map_err(|e| Error::run(format!("cannot read the sprites back: {e}")))?;
        Ok(bytemuck::pod_collect_to_vec(&data[..bytes as usize]))
    }

    /// Replaces the camera (a still from a chosen view, tests).
    pub fn set_camera(&mut self, camera: Camera) {
        self.rig = CameraRig::fixed(camera);
    }

    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    pub fn adapter(&self) -> String {
        self.ctx.describe()
    }

    /// The colour map's range in use (after the first frame with water, when automatic).
    pub fn range(&self) -> Option<[f64; 2]> {
        self.range
    }

    /// Whether the device times each pass (timestamp queries).
    pub fn timed(&self) -> bool {
        self.stamps.is_some()
    }

    /// Sphere radius of a particle (m).
    pub fn radius(&self) -> f64 {
        self.radius
    }

    fn write_uniform(&self, camera: &Camera) {
        let s = &self.settings;
        let view = camera.view();
        let proj = camera.proj(s.width as f64 / s.height as f64);
        let range = self.range.unwrap_or([0.0, 1.0]);
        let mode = match s.colour_by {
            ColourBy::Water => 0.0,
            ColourBy::Depth => 1.0,
            ColourBy::Speed => 2.0,
        };
        let u = ViewUniform {
            view: view.to_cols_array_2d(),
            proj: proj.to_cols_array_2d(),
            inv_view: view.inverse().to_cols_array_2d(),
            eye: camera.eye.as_vec3().extend(1.0).to_array(),
            viewport: [
                s.width as f32,
                s.height as f32,
                1.0 / s.width as f32,
                1.0 / s.height as f32,
            ],
            water: [
                self.radius as f32,
                (FILTER_RADIUS * self.radius) as f32,
                self.radius as f32,
                camera.focal_px(s.height) as f32,
            ],
            colour: [
                mode,
                range[0] as f32,
                range[1] as f32,
                self.attenuation.unwrap_or(1.0) as f32,
            ],
            sun: self.sun.as_vec3().extend(0.0).to_array(),
            domain: [
                self.domain[0] as f32,
                self.domain[1] as f32,
                match s.filter {
                    FilterKind::Bilateral => 0.0,
                    FilterKind::NarrowRange => 1.0,
                },
                0.0,
            ],
        };
        self.ctx
            .queue
            .write_buffer(&self.uniform, 0, bytemuck::bytes_of(&u));
    }

    fn upload_water(&mut self, water: &[Instance]) -> Result<()> {
        let bytes: &[u8] = bytemuck::cast_slice(water);
        if !water.is_empty() {
            let buf = self.water_buffer(bytes.len() as u64)?.clone();
            self.ctx.queue.write_buffer(&buf, 0, bytes);
        }
        if let Some((_, count)) = &mut self.water {
            *count = water.len() as u32;
        }
        Ok(())
    }

    /// Fixes the colour range and the attenuation from the first frame with water, from its
    /// (depth, speed) values.
    fn calibrate(&mut self, values: impl Iterator<Item = (f32, f32)>) {
        if self.calibrated() {
            return;
        }
        let (mut depths, mut hi) = (Vec::new(), 0.0f64);
        for (d, v) in values {
            depths.push(d);
            hi = hi.max(match self.settings.colour_by {
                ColourBy::Speed => v as f64,
                _ => d as f64,
            });
        }
        if depths.is_empty() {
            return;
        }
        if self.range.is_none() && self.settings.colour_by != ColourBy::Water {
            self.range = Some([0.0, if hi > 0.0 { hi } else { 1.0 }]);
        }
        if self.attenuation.is_none() {
            let mid = depths.len() / 2;
            let median = *depths.select_nth_unstable_by(mid, f32::total_cmp).1 as f64;
            self.attenuation = Some(1.1 / median.max(1e-6));
        }
    }

    /// Records and submits frame `index` of `water` with the camera of fraction `f` of the
    /// run; the image arrives later from [`Renderer::poll`]. Blocks only while every staging
    /// buffer of the ring is still in flight. Only the passes the frame needs run: none for
    /// the water when there is none.
    pub fn submit(&mut self, index: u64, water: Water, f: f64) -> Result<()> {
        let drawn = match water {
            Water::Particles(p) => {
                self.calibrate(p.iter().map(|i| (i.centre[3], i.extra[0])));
                self.upload_water(p)?;
                (!p.is_empty()).then_some(Drawn::Particles)
            }
            Water::Device(dp) => {
                if self.sprites.is_none() {
                    return Err(Error::run(
                        "device particles given to a renderer not prepared for them",
                    ));
                }
                self.water_buffer(instances::bytes(dp.count))?;
                if let Some((_, count)) = &mut self.water {
                    *count = dp.count;
                }
                (dp.count > 0).then_some(Drawn::Particles)
            }
            Water::Mesh(m) => {
                let wet = m.indices.iter().map(|&k| m.vertices[k as usize].field);
                self.calibrate(wet.map(|f| (f[0], f[1])));
                self.water_mesh.upload(&self.ctx, m).then_some(Drawn::Mesh)
            }
        };
        let camera = self.rig.at(f);
        self.write_uniform(&camera);
        let slot = self.readback.free_slot(&self.ctx)?;
        let ctx = &self.ctx;
        let stamps = self.stamps.as_ref().map(|(q, _)| q);
        let particles = self.water.as_ref();
        let iterations = self.settings.filter_iterations;
        let mut ran = vec!["terrain", "composite"];
        let filtered = ctx.checked("recording a frame", || {
            let mut enc = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("frame"),
                });
            let times = |name: &str| {
                let k = pass_index(name);
                stamps.map(|q| wgpu::RenderPassTimestampWrites {
                    query_set: q,
                    beginning_of_pass_write_index: Some(2 * k),
                    end_of_pass_write_index: Some(2 * k + 1),
                })
            };
            if let (Water::Device(dp), Some(sprites), Some((buf, _))) =
                (water, &self.sprites, particles)
            {
                sprites.record(ctx, &mut enc, dp, buf);
            }
            self.terrain
                .record(&mut enc, &self.targets, times("terrain"));
            match (drawn, particles) {
                (Some(Drawn::Particles), Some((buf, n))) => {
                    let t = &self.targets;
                    let ts = times("thickness");
                    self.thickness
                        .record(&mut enc, &t.thickness, t, (buf, *n), ts);
                    let ts = times("spheres");
                    self.spheres.record(&mut enc, &t.raw_view, t, (buf, *n), ts);
                    ran.extend(["thickness", "spheres"]);
                }
                (Some(Drawn::Mesh), _) => {
                    self.water_mesh
                        .record(&mut enc, &self.targets, times("water_mesh"));
                    ran.push("water_mesh");
                }
                _ => self.targets.clear_water(&mut enc),
            }
            let filtered = if drawn.is_some() && iterations > 0 {
                ran.push("filter");
                self.filter.record(&mut enc, iterations, stamps)
            } else {
                targets::DepthImage::Raw
            };
            self.composite
                .record(&mut enc, filtered, times("composite"));
            if let Some((q, resolved)) = &self.stamps {
                enc.resolve_query_set(q, 0..2 * PASSES.len() as u32, resolved, 0);
            }
            self.readback.record(
                &mut enc,
                slot,
                &self.targets.colour_out,
                self.stamps.as_ref().map(|(_, b)| b),
            );
            let submission = ctx.queue.submit([enc.finish()]);
            (filtered, submission)
        })?;
        let (filtered, submission) = filtered;
        let mask = ran.iter().fold(0u32, |m, p| m | 1 << pass_index(p));
        self.readback
            .sent(slot, (index, submission), mask, filtered);
        Ok(())
    }

    /// Frames whose readback has completed; with `wait`, every frame submitted.
    pub fn poll(&mut self, wait: bool) -> Result<Vec<RenderedFrame>> {
        self.readback.poll(&self.ctx, wait)
    }

    /// Renders one frame of particles and waits for it (tests, benches).
    pub fn render(&mut self, water: &[Instance], f: f64) -> Result<RenderedFrame> {
        let mut earlier = self.poll(true)?;
        self.submit(u64::MAX, Water::Particles(water), f)?;
        let mut done = self.poll(true)?;
        earlier.append(&mut done);
        earlier
            .into_iter()
            .find(|r| r.index == u64::MAX)
            .ok_or_else(|| Error::run("the rendered frame did not come back"))
    }

    /// The particle depth of the last frame (linear view depth in metres, 0 where there is
    /// no water), before or after the filter, row 0 at the top.
    pub fn depth_image(&self, filtered: bool) -> Result<Vec<f32>> {
        let which = if filtered {
            self.readback.last_filtered()
        } else {
            targets::DepthImage::Raw
        };
        self.targets.read_depth(&self.ctx, which)
    }

    /// Runs the filter alone on `depth` (row 0 at the top) with the camera of the last frame
    /// (tests of the filter's invariants).
    pub fn filter_only(&mut self, depth: &[f32], iterations: u32) -> Result<Vec<f32>> {
        let camera = self.rig.at(0.0);
        self.write_uniform(&camera);
        self.targets.write_raw_depth(&self.ctx, depth);
        let ctx = &self.ctx;
        let which = ctx.checked("filtering", || {
            let mut enc = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("filter only"),
                });
            let which = self.filter.record(&mut enc, iterations, None);
            ctx.queue.submit([enc.finish()]);
            which
        })?;
        self.targets.read_depth(&self.ctx, which)
    }

    /// Milliseconds per pass of a frame from its resolved timestamps (None for a pass that
    /// did not run, or without timestamps).
    pub fn pass_ms(&self, frame: &RenderedFrame) -> Vec<Option<f64>> {
        if !self.timed() {
            return vec![None; PASSES.len()];
        }
        let period = self.ctx.queue.get_timestamp_period() as f64;
        let ticks = &frame.ticks;
        (0..PASSES.len())
            .map(|k| match (ticks.get(2 * k), ticks.get(2 * k + 1)) {
                (Some(&a), Some(&b)) if frame.ran & (1 << k) != 0 && b >= a => {
                    Some((b - a) as f64 * period * 1e-6)
                }
                _ => None,
            })
            .collect()
    }
}
