//! The resident state of the GPU backend: the parameter and control blocks (`Params` and
//! `Control` in `shaders/common.wgsl`), every buffer, the one bind-group layout all passes share,
//! and the helpers that build pass pipelines with the scene's feature constants.
//!
//! Particles live in two buffer sets; the sort's reorder gathers one into the other every step,
//! so `groups[k]` binds set k as current and set 1 − k as the gather target.

use super::bindings::Kind;
use super::context::GpuContext;
use crate::error::{Error, Result};
use crate::model::params::SimParams;
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

pub const COMMON_WGSL: &str = include_str!("../../shaders/common.wgsl");

/// A pass's WGSL with the shared header prepended.
pub fn assemble(pass_wgsl: &str) -> String {
    format!("{COMMON_WGSL}\n{pass_wgsl}")
}

/// The uniform block (`Params` in common.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct StepParams {
    pub sim: SimParams,
    pub tnx: u32,
    pub tny: u32,
    pub tdx: f32,
    pub tdy: f32,
    /// Half a terrain cell along x as hi + lo, hi exact times every odd node multiple
    /// ([`split_half_cell`]); y likewise.
    pub thx: f32,
    pub tlx: f32,
    pub thy: f32,
    pub tly: f32,
    pub bnx: u32,
    pub bny: u32,
    pub bcell: f32,
    pub borigin_x: f32,
    pub borigin_y: f32,
    pub obst_first: u32,
    pub obst_count: u32,
    pub out_first: u32,
    pub out_count: u32,
    pub zone_first: u32,
    pub zone_count: u32,
    /// The shape grid (`shapes_near` in common.wgsl): cell size, cells along x and y (0 without
    /// shapes) and its first texel in the geometry table.
    pub shape_cell: f32,
    pub shape_nx: u32,
    pub shape_ny: u32,
    pub shape_words: u32,
    pub fixed_dt: f32,
    pub substep: u32,
    pub rate_floor: f32,
    pub max_cells: u32,
    pub mass_unit: f32,
    pub spacing2: f32,
    pub n_items: u32,
    pub n_inflows: u32,
    pub capacity: u32,
    pub pad: u32,
}

/// Half of a terrain cell `d` split as hi + lo with hi of so few significant bits that
/// (2k + 1) hi is exact in f32 for every node k < n: the shaders' `node_offset` then places a
/// position in its cell to f32 precision of the cell, not of the position.
pub fn split_half_cell(d: f64, n: usize) -> (f32, f32) {
    let half = d / 2.0;
    let multiplier_bits = (2 * n as u64 + 1).ilog2() + 1;
    let bits = 24i32.saturating_sub(multiplier_bits as i32).max(1);
    let scale = 2f64.powi(half.log2().floor() as i32 - bits + 1);
    let hi = (half / scale).round() * scale;
    (hi as f32, (half - hi) as f32)
}

/// Byte offset of `n_items` in [`StepParams`] (the host rewrites it per probe/stats call).
pub const N_ITEMS_OFFSET: u64 = std::mem::offset_of!(StepParams, n_items) as u64;

/// Byte offset of `t_base` in [`Control`] (followed by `elapsed`), written before each batch.
pub const T_BASE_OFFSET: u64 = std::mem::offset_of!(Control, t_base) as u64;

/// The first eight words of [`Control`], which the host writes before every batch.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, Default)]
pub struct BatchHeader {
    pub remaining: f32,
    pub dt: f32,
    pub active: u32,
    pub budget: u32,
    pub taken: u32,
    pub landed: u32,
    pub n_alive: u32,
    pub n_sheet: u32,
}

/// The control block (`Control` in common.wgsl).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, Default)]
pub struct Control {
    pub batch: BatchHeader,
    pub n_prev: u32,
    pub cell: f32,
    pub nx: u32,
    pub ny: u32,
    pub ncells: u32,
    pub nblocks: u32,
    pub cfl_last: f32,
    pub err: u32,
    pub rate_bits: u32,
    pub accdt_bits: u32,
    pub hmax_bits: u32,
    pub removed: u32,
    pub removed_lo: u32,
    pub removed_hi: u32,
    pub bad_count: u32,
    pub bad_id: u32,
    pub bad_kind: u32,
    pub bad_x: f32,
    pub bad_y: f32,
    pub bad_step: u32,
    pub stable: f32,
    pub t_base: f32,
    pub elapsed: f32,
    pub next_id: u32,
    /// Neighbour census of a counting pass (`freshet bench`): density evaluations, density
    /// candidates examined and accepted, forces candidates visited and accepted, density
    /// candidates read from the neighbour view, boundary particles visited and accepted by
    /// the density evaluations and by the forces' walls.
    pub census: [u32; CENSUS_WORDS],
    /// This step's grid window: its first cell (from the domain's origin), and the sheet's
    /// cell bounds the sort reduces for it (reset to [`EMPTY_BOUNDS`] after use).
    pub gx0: i32,
    pub gy0: i32,
    pub lo_x: i32,
    pub lo_y: i32,
    pub hi_x: i32,
    pub hi_y: i32,
    pub merged: u32,
    pub merged_total: u32,
    pub peak_bits: u32,
    /// Grid cells per search radius this step (`grid_reach` in integrate.wgsl), and the most
    /// it may take.
    pub reach: i32,
    pub max_reach: i32,
    pub pad: [u32; 1],
    /// The sheet's smoothing lengths by quarter-octaves below h_max ([`h_octaves`]), which the
    /// density pass counts and the next step's grid reads.
    pub h_hist: [u32; GRID_H_BINS],
}

/// Bins of [`Control::h_hist`] (`GRID_H_BINS` in common.wgsl).
pub const GRID_H_BINS: usize = 16;

/// The quarter-octaves from `h` to `h_max`, at most `GRID_H_BINS` − 1: `h_octaves` in common.wgsl,
/// the same integer arithmetic on the f32 bits, so that an uploaded state's histogram is the
/// one the device's density pass would have counted.
pub fn h_octaves(h: f32, h_max: f32) -> usize {
    let d = (h_max.to_bits() >> 21) as i32 - (h.to_bits() >> 21) as i32;
    d.clamp(0, GRID_H_BINS as i32 - 1) as usize
}

/// The sheet's cell bounds before any particle is counted (lo, hi): empty.
pub const EMPTY_BOUNDS: (i32, i32) = (1 << 30, -(1 << 30));

/// Byte offset of [`Control::max_reach`].
pub const MAX_REACH_OFFSET: u64 = std::mem::offset_of!(Control, max_reach) as u64;

/// Words of [`Control::census`].
pub const CENSUS_WORDS: usize = 10;

/// Byte offset of [`Control::census`].
pub const CENSUS_OFFSET: u64 = std::mem::offset_of!(Control, census) as u64;

/// One resident buffer: its size, and its bytes per particle slot (0 if it does not grow with
/// the particles).
pub struct BufferSize {
    pub name: &'static str,
    pub bytes: u64,
    pub per_particle: u64,
}

/// Sizes of the resident buffers.
#[derive(Debug, Clone, Copy)]
pub struct Sizes {
    /// Particle slots.
    pub capacity: u32,
    /// Grid cells at the smallest cell size (h0).
    pub max_cells: u32,
    /// Most steps in one batch (the dt record).
    pub batch: u32,
    pub terrain_cells: u32,
    pub boundary: u32,
    pub boundary_cells: u32,
    pub geo: u32,
    /// Words of the emission table (emit.wgsl).
    pub emit_words: u32,
}

/// Workgroups per dispatch dimension (WebGPU's guaranteed minimum; larger dispatches use y).
pub const MAX_DIM: u32 = 65535;

/// Statistics: 16 numbers per record (stats.wgsl), a 4096-bin speed histogram.
pub const STAT_QUANTITIES: u32 = 16;
pub const HIST_BINS: u32 = 4096;
pub const HIST_LO: f64 = -20.0;
pub const HIST_PER_OCTAVE: f64 = 128.0;

/// Texels per row of the neighbour views (`NB_WIDTH` in common.wgsl): slot s is texel
/// (s % NB_WIDTH, s / NB_WIDTH), so a view has capacity / NB_WIDTH rows.
pub const NB_WIDTH: u32 = 2048;

/// The neighbour views' texel format: a particle's four attributes, exact f32.
pub const NB_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;

/// The neighbour views of common.wgsl, in binding order from `NB_FIRST_BINDING`: each is bound
/// twice, read (bindings 24–26) and written (27–29).
pub const NB_VIEWS: [&str; 3] = [
    "neighbour view: position, mass",
    "neighbour view: position, mass, h",
    "neighbour view: velocity, density, η or Ω",
];
pub const NB_FIRST_BINDING: u32 = 24;

/// The static views (terrain, boundary particles, their grid, geometry) are bindings 17–20.
pub const STATIC_FIRST_BINDING: u32 = 17;

/// The cell view (common.wgsl): per grid cell (first slot, largest h), read at binding
/// `CELL_VIEW_BINDING` and written at the next. rgba32uint, which GLES 3.1 images have (rg32uint
/// they lack).
pub const CELL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Uint;
pub const CELL_VIEW_BINDING: u32 = 30;

/// Bytes per particle slot of the resource at each `@group(0)` binding (0 for buffers sized by
/// cells or tables): `Sizes::buffers` in binding order, then the neighbour views, read (their
/// traffic is the gathers the census counts, so 0 here) and written (16).
pub fn per_particle_bytes() -> Vec<u64> {
    let one = Sizes {
        capacity: 1,
        max_cells: 1,
        batch: 1,
        terrain_cells: 1,
        boundary: 1,
        boundary_cells: 1,
        geo: 1,
        emit_words: 1,
    };
    let views = NB_VIEWS.len();
    one.buffers()
        .iter()
        .map(|b| b.per_particle)
        .chain(std::iter::repeat_n(0, views))
        .chain(std::iter::repeat_n(16, views))
        // The cell view grows with the cells, not the particles.
        .chain([0, 0])
        .collect()
}

impl Sizes {
    /// Partial statistics records (one per workgroup of a full dispatch) plus the final one.
    pub fn stat_records(&self) -> u32 {
        let groups = self.capacity.div_ceil(64).max(1);
        let records = if groups <= MAX_DIM {
            groups
        } else {
            MAX_DIM * groups.div_ceil(MAX_DIM)
        };
        records + 1
    }

    /// Every buffer, in binding order (`@group(0) @binding(k)` is the k-th), for the limits
    /// check, the memory figure and the bench's traffic model.
    pub fn buffers(&self) -> Vec<BufferSize> {
        let cap = self.capacity.max(1) as u64;
        let bins = self.max_cells as u64 + 2;
        let fixed = |name, bytes| BufferSize {
            name,
            bytes,
            per_particle: 0,
        };
        let particle = |name, per_particle: u64| BufferSize {
            name,
            bytes: per_particle * cap,
            per_particle,
        };
        let mut v = vec![
            fixed("params", std::mem::size_of::<StepParams>() as u64),
            fixed("control", std::mem::size_of::<Control>() as u64),
            fixed("dt record", 4 * self.batch as u64),
        ];
        for _ in 0..2 {
            v.extend([
                particle("positions and velocities", 16),
                particle("mass, density, h, Ω", 16),
                particle("previous position, height", 16),
                particle("acceleration, restraint", 16),
                particle("ids", 4),
            ]);
        }
        v.extend([
            particle("sort order", 4),
            fixed("cell counts", 8 * bins),
            fixed("cell starts", 4 * (bins + 1)),
            fixed("block sums", 4 * (bins.div_ceil(256) + cap.div_ceil(256))),
            fixed("terrain", 8 * self.terrain_cells.max(1) as u64),
            fixed("boundary particles", 16 * self.boundary.max(1) as u64),
            fixed("boundary grid", 4 * (self.boundary_cells as u64 + 1)),
            fixed("geometry", 16 * self.geo.max(1) as u64),
            fixed(
                "statistics",
                4 * STAT_QUANTITIES as u64 * (self.stat_records() as u64 + 1),
            ),
            fixed("speed histogram", 4 * HIST_BINS as u64),
            fixed("emission", 4 * self.emit_words.max(4) as u64),
        ]);
        v
    }

    /// Rows of each neighbour view.
    pub fn nb_rows(&self) -> u32 {
        self.capacity.max(1).div_ceil(NB_WIDTH)
    }

    /// Rows of the cell view: every bin's start and the end of the last (max_cells + 3).
    pub fn cell_rows(&self) -> u32 {
        (self.max_cells as u64 + 3).div_ceil(NB_WIDTH as u64) as u32
    }

    /// The view textures, for the memory figure.
    pub fn views(&self) -> Vec<BufferSize> {
        let texels = NB_WIDTH as u64 * self.nb_rows() as u64;
        let mut v: Vec<BufferSize> = NB_VIEWS
            .iter()
            .map(|&name| BufferSize {
                name,
                bytes: 16 * texels,
                per_particle: 16,
            })
            .collect();
        v.push(BufferSize {
            name: "cell view",
            bytes: 16 * NB_WIDTH as u64 * self.cell_rows() as u64,
            per_particle: 0,
        });
        v
    }

    pub fn total_bytes(&self) -> u64 {
        self.buffers()
            .iter()
            .chain(&self.views())
            .map(|b| b.bytes)
            .sum()
    }

    /// Refuses sizes the adapter cannot hold, naming the number that does not fit.
    pub fn check(&self, limits: &wgpu::Limits) -> Result<()> {
        let max_binding = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        // Bindings 17–20 are the static views (textures, checked by rows below).
        let statics = STATIC_FIRST_BINDING as usize..STATIC_FIRST_BINDING as usize + 4;
        for (k, b) in self.buffers().into_iter().enumerate() {
            if b.bytes > max_binding && !statics.contains(&k) {
                let hint = max_binding
                    .checked_div(b.per_particle)
                    .map(|n| format!("; this adapter holds at most {n} particles"))
                    .unwrap_or_default();
                return Err(Error::bad(format!(
                    "the scene does not fit the GPU: the {} buffer needs {} bytes, the adapter allows {max_binding} per storage buffer (max_storage_buffer_binding_size){hint}",
                    b.name, b.bytes
                )));
            }
        }
        if self.nb_rows() > limits.max_texture_dimension_2d {
            let most = NB_WIDTH as u64 * limits.max_texture_dimension_2d as u64;
            return Err(Error::bad(format!(
                "the scene does not fit the GPU: the neighbour views need {} rows of {NB_WIDTH} texels, the adapter allows {} (max_texture_dimension_2d); this adapter holds at most {most} particles",
                self.nb_rows(),
                limits.max_texture_dimension_2d
            )));
        }
        for (name, entries) in [
            ("terrain", self.terrain_cells as u64),
            ("boundary particle", self.boundary as u64),
            ("boundary grid", self.boundary_cells as u64 + 1),
            ("geometry", self.geo as u64),
        ] {
            let rows = entries.div_ceil(NB_WIDTH as u64);
            if rows > limits.max_texture_dimension_2d as u64 {
                return Err(Error::bad(format!(
                    "the scene does not fit the GPU: its {name} table has {entries} entries, more than this adapter's textures hold ({} rows of {NB_WIDTH}, max_texture_dimension_2d)",
                    limits.max_texture_dimension_2d
                )));
            }
        }
        if self.cell_rows() > limits.max_texture_dimension_2d {
            return Err(Error::bad(format!(
                "the neighbour grid has {} cells, more than this adapter's cell view holds ({} rows of {NB_WIDTH}, max_texture_dimension_2d); use a larger particle spacing or a smaller domain",
                self.max_cells, limits.max_texture_dimension_2d
            )));
        }
        let plan = super::bindings::plan();
        let per_stage = limits.max_storage_buffers_per_shader_stage;
        if per_stage < plan.storage_per_stage {
            return Err(Error::bad(format!(
                "the GPU backend binds up to {} storage buffers per pass ({} in {}); this adapter allows {per_stage} (max_storage_buffers_per_shader_stage)",
                plan.storage_per_stage, plan.widest.1, plan.widest.0
            )));
        }
        if limits.max_compute_workgroups_per_dimension < MAX_DIM {
            return Err(Error::bad(format!(
                "this adapter dispatches at most {} workgroups per dimension; the GPU backend needs {MAX_DIM}",
                limits.max_compute_workgroups_per_dimension
            )));
        }
        let blocks = (self.max_cells as u64 + 2).div_ceil(256);
        if blocks > MAX_DIM as u64 {
            return Err(Error::bad(format!(
                "the neighbour grid has {} cells, more than this adapter's scan can dispatch ({} × 256); use a larger particle spacing or a smaller domain",
                self.max_cells, MAX_DIM
            )));
        }
        Ok(())
    }
}

/// One set of per-particle buffers.
pub struct ParticleSet {
    pub pv: wgpu::Buffer,
    pub mr: wgpu::Buffer,
    pub pz: wgpu::Buffer,
    pub ax: wgpu::Buffer,
    pub ids: wgpu::Buffer,
}

/// Static inputs uploaded once.
pub struct StaticData<'a> {
    pub terrain: &'a [[f32; 2]],
    pub boundary: &'a [[f32; 4]],
    pub boundary_cells: &'a [[u32; 4]],
    pub geo: &'a [[f32; 4]],
    pub emit: &'a [u32],
}

/// The layouts of the binding plan (`bindings::plan`): per slot, a group-0 layout of only the
/// buffers its entry points use and the pipeline layout over it (with the probe's group 1
/// where the slot uses it). Built once per device.
pub struct Layouts {
    pub groups: Vec<wgpu::BindGroupLayout>,
    pub pipelines: Vec<wgpu::PipelineLayout>,
    pub probe: wgpu::BindGroupLayout,
}

/// Layout entry of `@group(0) @binding(b)` in common.wgsl, of the kind its WGSL type says.
fn layout_entry(binding: u32, kind: Kind) -> wgpu::BindGroupLayoutEntry {
    let buffer = |ty| wgpu::BindingType::Buffer {
        ty,
        has_dynamic_offset: false,
        min_binding_size: None,
    };
    let ty = match kind {
        Kind::Uniform => buffer(wgpu::BufferBindingType::Uniform),
        Kind::Storage => buffer(wgpu::BufferBindingType::Storage { read_only: false }),
        Kind::Texture { uint } => wgpu::BindingType::Texture {
            sample_type: if uint {
                wgpu::TextureSampleType::Uint
            } else {
                wgpu::TextureSampleType::Float { filterable: false }
            },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        Kind::StorageTexture { uint } => wgpu::BindingType::StorageTexture {
            access: wgpu::StorageTextureAccess::WriteOnly,
            format: if uint { CELL_FORMAT } else { NB_FORMAT },
            view_dimension: wgpu::TextureViewDimension::D2,
        },
    };
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty,
        count: None,
    }
}

/// The kind of group-0 binding `b` (the binding plan's reflection of common.wgsl).
fn kind_of(b: u32) -> Kind {
    *super::bindings::plan()
        .kinds
        .get(&b)
        .unwrap_or_else(|| panic!("common.wgsl has no @group(0) @binding({b})"))
}

/// The set bits of `mask`, lowest first.
fn bits(mask: u32) -> impl Iterator<Item = u32> {
    (0..32).filter(move |b| mask & (1 << b) != 0)
}

impl Layouts {
    pub fn new(ctx: &GpuContext) -> Result<Layouts> {
        let dev = &ctx.device;
        let plan = super::bindings::plan();
        ctx.checked("the bind-group layouts", || {
            let probe = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("freshet probe"),
                entries: &[layout_entry(0, Kind::Storage)],
            });
            let groups: Vec<wgpu::BindGroupLayout> = plan
                .slots
                .iter()
                .map(|u| {
                    let entries: Vec<_> = bits(u.group0)
                        .map(|b| layout_entry(b, kind_of(b)))
                        .collect();
                    dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                        label: Some("freshet pass"),
                        entries: &entries,
                    })
                })
                .collect();
            let pipelines = plan
                .slots
                .iter()
                .zip(&groups)
                .map(|(u, g)| {
                    let with_probe = [Some(g), Some(&probe)];
                    dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                        label: Some("freshet pass"),
                        bind_group_layouts: if u.group1 != 0 {
                            &with_probe
                        } else {
                            &with_probe[..1]
                        },
                        immediate_size: 0,
                    })
                })
                .collect();
            Layouts {
                groups,
                pipelines,
                probe,
            }
        })
    }
}

/// The bind groups of one buffer set: what a [`Kernel`] binds before it dispatches.
#[derive(Clone, Copy)]
pub struct Bind<'a> {
    groups: &'a [[wgpu::BindGroup; 2]],
    set: usize,
}

pub struct Resident {
    pub sizes: Sizes,
    pub params: wgpu::Buffer,
    pub ctl: wgpu::Buffer,
    pub dts: wgpu::Buffer,
    pub sets: [ParticleSet; 2],
    pub order: wgpu::Buffer,
    pub cells: wgpu::Buffer,
    pub cell_start: wgpu::Buffer,
    pub block_sums: wgpu::Buffer,
    /// The static views (common.wgsl, bindings 17–20): terrain, boundary particles and their
    /// grid, geometry, uploaded once.
    pub terrain: wgpu::Texture,
    pub bnd: wgpu::Texture,
    pub bstart: wgpu::Texture,
    pub geo: wgpu::Texture,
    pub partials: wgpu::Buffer,
    pub hist: wgpu::Buffer,
    pub emit: wgpu::Buffer,
    /// The neighbour views (`NB_VIEWS`), rebuilt from the sorted set every step, and the cell
    /// view.
    pub views: Vec<wgpu::Texture>,
    pub cell_view: wgpu::Texture,
    /// Per layout slot, the bind groups with set 0 and set 1 as the current one.
    pub groups: Vec<[wgpu::BindGroup; 2]>,
}

impl Resident {
    /// Binding with buffer set `set` as the current particles (and 1 − set as the gather
    /// target).
    pub fn bind(&self, set: usize) -> Bind<'_> {
        Bind {
            groups: &self.groups,
            set,
        }
    }
}

pub const STORAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_DST)
    .union(wgpu::BufferUsages::COPY_SRC);

impl Resident {
    pub fn new(
        ctx: &GpuContext,
        layouts: &Layouts,
        sizes: Sizes,
        params: &StepParams,
        data: &StaticData,
    ) -> Result<Resident> {
        sizes.check(&ctx.limits)?;
        let dev = &ctx.device;
        ctx.checked("the GPU buffers", || {
            let buf = |label: &str, bytes: u64| {
                dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: bytes.max(16).next_multiple_of(16),
                    usage: STORAGE,
                    mapped_at_creation: false,
                })
            };
            let init = |label: &str, data: &[u8]| {
                let mut v = data.to_vec();
                v.resize(v.len().max(16).next_multiple_of(16), 0);
                dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents: &v,
                    usage: STORAGE,
                })
            };
            let cap = sizes.capacity.max(1) as u64;
            let bins = sizes.max_cells as u64 + 2;
            let set = |k: usize| ParticleSet {
                pv: buf(&format!("pv{k}"), 16 * cap),
                mr: buf(&format!("mr{k}"), 16 * cap),
                pz: buf(&format!("pz{k}"), 16 * cap),
                ax: buf(&format!("ax{k}"), 16 * cap),
                ids: buf(&format!("ids{k}"), 4 * cap),
            };
            let mut pbytes = bytemuck::bytes_of(params).to_vec();
            pbytes.resize(pbytes.len().next_multiple_of(16), 0);
            let params_buf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("params"),
                contents: &pbytes,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            });
            let sets = [set(0), set(1)];
            let ctl = buf("control", std::mem::size_of::<Control>() as u64);
            let dts = buf("dt record", 4 * sizes.batch as u64);
            let order = buf("order", 4 * cap);
            let cells = buf("cells", 8 * bins);
            let cell_start = buf("cell starts", 4 * (bins + 1));
            // The bins' block totals, then the slots' (the falling-water bin's stable
            // partition, sort.wgsl).
            let block_sums = buf("block sums", 4 * (bins.div_ceil(256) + cap.div_ceil(256)));
            // A static table as a texture of NB_WIDTH texels per row, zero-padded.
            let table = |label: &str, format: wgpu::TextureFormat, texel: usize, data: &[u8]| {
                let rows = (data.len() / texel).div_ceil(NB_WIDTH as usize).max(1);
                let mut bytes = data.to_vec();
                bytes.resize(rows * NB_WIDTH as usize * texel, 0);
                dev.create_texture_with_data(
                    &ctx.queue,
                    &wgpu::TextureDescriptor {
                        label: Some(label),
                        size: wgpu::Extent3d {
                            width: NB_WIDTH,
                            height: rows as u32,
                            depth_or_array_layers: 1,
                        },
                        mip_level_count: 1,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format,
                        usage: wgpu::TextureUsages::TEXTURE_BINDING,
                        view_formats: &[],
                    },
                    wgpu::util::TextureDataOrder::LayerMajor,
                    &bytes,
                )
            };
            use wgpu::TextureFormat::{Rg32Float, Rgba32Float, Rgba32Uint};
            let terrain = table("terrain", Rg32Float, 8, bytemuck::cast_slice(data.terrain));
            let bnd = table(
                "boundary",
                Rgba32Float,
                16,
                bytemuck::cast_slice(data.boundary),
            );
            let bstart = table(
                "boundary grid",
                Rgba32Uint,
                16,
                bytemuck::cast_slice(data.boundary_cells),
            );
            let geo = table("geometry", Rgba32Float, 16, bytemuck::cast_slice(data.geo));
            let static_of: Vec<wgpu::TextureView> = [&terrain, &bnd, &bstart, &geo]
                .iter()
                .map(|t| t.create_view(&Default::default()))
                .collect();
            let partials = buf(
                "statistics",
                4 * STAT_QUANTITIES as u64 * (sizes.stat_records() as u64 + 1),
            );
            let hist = buf("histogram", 4 * HIST_BINS as u64);
            let emit = init("emission", bytemuck::cast_slice(data.emit));
            let views: Vec<wgpu::Texture> = NB_VIEWS
                .iter()
                .map(|&name| {
                    dev.create_texture(&wgpu::TextureDescriptor {
                        label: Some(name),
                        size: wgpu::Extent3d {
                            width: NB_WIDTH,
                            height: sizes.nb_rows(),
                            depth_or_array_layers: 1,
                        },
                        mip_level_count: 1,
                        sample_count: 1,
                        dimension: wgpu::TextureDimension::D2,
                        format: NB_FORMAT,
                        usage: wgpu::TextureUsages::TEXTURE_BINDING
                            | wgpu::TextureUsages::STORAGE_BINDING,
                        view_formats: &[],
                    })
                })
                .collect();
            let cell_view = dev.create_texture(&wgpu::TextureDescriptor {
                label: Some("cell view"),
                size: wgpu::Extent3d {
                    width: NB_WIDTH,
                    height: sizes.cell_rows(),
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: CELL_FORMAT,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::STORAGE_BINDING,
                view_formats: &[],
            });
            let view_of: Vec<wgpu::TextureView> = views
                .iter()
                .map(|t| t.create_view(&Default::default()))
                .collect();
            let cell_view_of = cell_view.create_view(&Default::default());
            let group = |k: usize| {
                let (cur, other) = (&sets[k], &sets[1 - k]);
                // Bindings 17–20 are the static views.
                let bufs: [Option<&wgpu::Buffer>; 24] = [
                    Some(&params_buf),
                    Some(&ctl),
                    Some(&dts),
                    Some(&cur.pv),
                    Some(&cur.mr),
                    Some(&cur.pz),
                    Some(&cur.ax),
                    Some(&cur.ids),
                    Some(&other.pv),
                    Some(&other.mr),
                    Some(&other.pz),
                    Some(&other.ax),
                    Some(&other.ids),
                    Some(&order),
                    Some(&cells),
                    Some(&cell_start),
                    Some(&block_sums),
                    None,
                    None,
                    None,
                    None,
                    Some(&partials),
                    Some(&hist),
                    Some(&emit),
                ];
                layouts
                    .groups
                    .iter()
                    .zip(&super::bindings::plan().slots)
                    .map(|(layout, usage)| {
                        let entries: Vec<wgpu::BindGroupEntry> = bits(usage.group0)
                            .map(|b| wgpu::BindGroupEntry {
                                binding: b,
                                resource: match bufs.get(b as usize) {
                                    Some(Some(buf)) => buf.as_entire_binding(),
                                    Some(None) => wgpu::BindingResource::TextureView(
                                        &static_of[(b - STATIC_FIRST_BINDING) as usize],
                                    ),
                                    None if b >= CELL_VIEW_BINDING => {
                                        wgpu::BindingResource::TextureView(&cell_view_of)
                                    }
                                    None => {
                                        let v = (b - NB_FIRST_BINDING) as usize % NB_VIEWS.len();
                                        wgpu::BindingResource::TextureView(&view_of[v])
                                    }
                                },
                            })
                            .collect();
                        dev.create_bind_group(&wgpu::BindGroupDescriptor {
                            label: Some("freshet pass"),
                            layout,
                            entries: &entries,
                        })
                    })
                    .collect::<Vec<_>>()
            };
            let [g0, g1] = [group(0), group(1)];
            let groups = g0.into_iter().zip(g1).map(|(a, b)| [a, b]).collect();
            Resident {
                sizes,
                params: params_buf,
                ctl,
                dts,
                sets,
                order,
                cells,
                cell_start,
                block_sums,
                terrain,
                bnd,
                bstart,
                geo,
                partials,
                hist,
                emit,
                views,
                cell_view,
                groups,
            }
        })
    }
}

/// Feature constants of the scene (the `override`s of common.wgsl).
pub fn feature_constants(f: &Features) -> Vec<(&'static str, f64)> {
    let b = |x: bool| if x { 1.0 } else { 0.0 };
    vec![
        ("KERNEL", f.kernel as f64),
        ("SMOOTHING", f.smoothing as f64),
        ("PRESSURE", f.pressure as f64),
        ("BED", f.bed as f64),
        ("VISCOSITY", f.viscosity as f64),
        ("BOUNDARY", b(f.boundary)),
        ("RESTRAINT", b(f.restraint)),
        ("FRICTION", b(f.friction)),
        ("GEOMETRY", b(f.geometry)),
        ("ZONES", b(f.zones)),
        ("AIRBORNE", b(f.airborne)),
        ("NODATA", b(f.nodata)),
        ("EDGES", b(f.closed_edges)),
        ("MERGE", b(f.merge_light.is_some())),
        ("MERGE_LIGHT", f.merge_light.unwrap_or(0.0) as f64),
        ("MOMENTUM", b(f.momentum)),
        ("STILL", b(f.rest_rate > 0.0)),
        ("REST_RATE", f.rest_rate as f64),
    ]
}

/// What a scene uses; decides which terms the pipelines contain.
#[derive(Debug, Clone, Copy)]
pub struct Features {
    pub kernel: u32,
    pub smoothing: u32,
    pub pressure: u32,
    pub bed: u32,
    pub viscosity: u32,
    pub boundary: bool,
    pub restraint: bool,
    pub friction: bool,
    pub geometry: bool,
    pub zones: bool,
    pub airborne: bool,
    pub nodata: bool,
    pub closed_edges: bool,
    /// The heaviest particle that may be absorbed (`cpu::merge`), where any can be.
    pub merge_light: Option<f32>,
    /// Some pair's masses may differ by more than `momentum_ratio`
    /// (`cpu::forces::momentum_weight`).
    pub momentum: bool,
    /// 1/τ of the still-water form (`model.rest_time`); 0 where it is off.
    pub rest_rate: f32,
}

/// One entry point of a pass, with its workgroup width.
pub struct Kernel {
    pub pipeline: wgpu::ComputePipeline,
    pub width: u32,
    /// Its layout slot in the binding plan.
    slot: usize,
}

impl Kernel {
    /// Dispatches enough workgroups for `items` invocations, spread over two dimensions when
    /// one is not enough (the shaders index with `linear`).
    pub fn dispatch(&self, pass: &mut wgpu::ComputePass, b: Bind, items: u32, max_dim: u32) {
        self.bind(pass, b);
        let groups = items.div_ceil(self.width).max(1);
        let (x, y) = if groups <= max_dim {
            (groups, 1)
        } else {
            (max_dim, groups.div_ceil(max_dim))
        };
        pass.dispatch_workgroups(x, y, 1);
    }

    fn bind(&self, pass: &mut wgpu::ComputePass, b: Bind) {
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &b.groups[self.slot][b.set], &[]);
    }

    /// Dispatches exactly `groups` workgroups in x.
    pub fn dispatch_groups(&self, pass: &mut wgpu::ComputePass, b: Bind, groups: u32) {
        self.bind(pass, b);
        pass.dispatch_workgroups(groups.max(1), 1, 1);
    }
}

/// The runtime checks to compile the solver's shaders with, where they may be left out: on
/// Vulkan, whose robustBufferAccess every device has and wgpu enables, so out-of-range buffer
/// accesses are the driver's to contain. naga's own checks (clamped indices, a counter in every
/// loop, guarded integer division) cost 10–18 % of the density and forces passes on lavapipe.
/// `FRESHET_SHADER_CHECKS=1` keeps them (for debugging a shader); other backends always do.
fn runtime_checks(ctx: &GpuContext) -> Option<wgpu::ShaderRuntimeChecks> {
    let keep = std::env::var_os("FRESHET_SHADER_CHECKS").is_some_and(|v| v != "0");
    (ctx.info.backend == wgpu::Backend::Vulkan && !keep).then(wgpu::ShaderRuntimeChecks::unchecked)
}

/// Compiles one pass file (with the shared header) and its entry points.
pub fn kernels(
    ctx: &GpuContext,
    file: &str,
    wgsl: &str,
    entries: &[(&str, u32)],
    layouts: &Layouts,
    constants: &[(&str, f64)],
) -> Result<Vec<Kernel>> {
    let src = assemble(wgsl);
    let plan = super::bindings::plan();
    ctx.checked(file, || {
        let desc = wgpu::ShaderModuleDescriptor {
            label: Some(file),
            source: wgpu::ShaderSource::Wgsl(src.as_str().into()),
        };
        let module = match runtime_checks(ctx) {
            Some(checks) => unsafe {
                // SAFETY: naga still validates the module. Without its runtime checks, buffer
                // accesses stay in bounds by the device's robust buffer access (above); texel
                // indices are in range by construction (slots below the capacity, bins below
                // max_cells + 3, terrain cells clamped to the grid, table entries from the
                // tables' own counts), which robust buffer access does not cover; and every
                // loop of these shaders is bounded by a particle, cell or vertex count.
                ctx.device.create_shader_module_trusted(desc, checks)
            },
            None => ctx.device.create_shader_module(desc),
        };
        entries
            .iter()
            .map(|&(entry, width)| {
                let slot = plan.slot(file, entry);
                Kernel {
                    pipeline: ctx.device.create_compute_pipeline(
                        &wgpu::ComputePipelineDescriptor {
                            label: Some(entry),
                            layout: Some(&layouts.pipelines[slot]),
                            module: &module,
                            entry_point: Some(entry),
                            compilation_options: wgpu::PipelineCompilationOptions {
                                constants,
                                zero_initialize_workgroup_memory: false,
                            },
                            cache: None,
                        },
                    ),
                    width,
                    slot,
                }
            })
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::{h_octaves, split_half_cell, GRID_H_BINS};

    /// Quarter-octaves below h_max: 0 at h_max, four per halving, the last bin for all below.
    #[test]
    fn smoothing_lengths_fall_into_quarter_octaves_below_h_max() {
        let h_max = 7.98f32;
        assert_eq!(h_octaves(h_max, h_max), 0);
        assert_eq!(h_octaves(h_max * 1.5, h_max), 0);
        assert_eq!(h_octaves(h_max / 2.0, h_max), 4);
        assert_eq!(h_octaves(h_max / 4.0, h_max), 8);
        assert_eq!(h_octaves(h_max * 0.8, h_max), 1);
        assert_eq!(h_octaves(1e-6, h_max), GRID_H_BINS - 1);
        let mut last = 0;
        for k in 0..2000 {
            let d = h_octaves(h_max * 0.999f32.powi(k), h_max);
            assert!(d >= last && d <= last + 1, "{k}: {d} after {last}");
            last = d;
        }
    }

    /// Every odd multiple of hi up to the grid's last node is exact in f32, and hi + lo is
    /// half the cell to f32 precision of the sum.
    #[test]
    fn the_half_cell_split_is_exact_at_every_node() {
        for (d, n) in [
            (74.48475548871765, 403),
            (92.145, 344),
            (0.05, 16384),
            (25.0, 399),
        ] {
            let (hi, lo) = split_half_cell(d, n);
            assert!(((hi as f64 + lo as f64) - d / 2.0).abs() <= d * 1e-9, "{d}");
            for k in 0..n as u64 {
                let m = (2 * k + 1) as f64;
                assert_eq!((m as f32 * hi) as f64, m * hi as f64, "{d}, node {k}");
            }
        }
    }
}
