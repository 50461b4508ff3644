//! The neighbour-grid pass (`shaders/sort.wgsl`): counting sort of particles into cells, the twin
//! of `cpu::grid::NeighbourGrid::build`. Six entry points share one bind-group layout.

use super::context::GpuContext;
use crate::error::{Error, Result};
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct SortParams {
    pub n: u32,
    pub nx: u32,
    pub ny: u32,
    pub ncells: u32,
    pub origin: [f32; 2],
    pub cell: f32,
    pub nblocks: u32,
}

const STAGES: [&str; 6] = [
    "clear",
    "count",
    "scan_blocks",
    "scan_totals",
    "add_offsets",
    "scatter",
];

pub struct SortPass {
    layout: wgpu::BindGroupLayout,
    pipelines: Vec<wgpu::ComputePipeline>,
}

/// The grid a run of the pass produced, read back.
pub struct GridOut {
    pub cell_start: Vec<u32>,
    pub cell_items: Vec<u32>,
}

impl SortPass {
    pub fn new(ctx: &GpuContext) -> Result<SortPass> {
        let dev = &ctx.device;
        ctx.checked("the sort pipelines", || {
            let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            };
            let mut entries = vec![wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }];
            entries.push(storage(1, true));
            entries.extend((2..8).map(|b| storage(b, false)));
            let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("sort"),
                entries: &entries,
            });
            let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("sort"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("sort.wgsl"),
                source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/sort.wgsl").into()),
            });
            let pipelines = STAGES
                .iter()
                .map(|e| {
                    dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                        label: Some(e),
                        layout: Some(&pl),
                        module: &module,
                        entry_point: Some(e),
                        compilation_options: Default::default(),
                        cache: None,
                    })
                })
                .collect();
            SortPass { layout, pipelines }
        })
    }

    /// Sorts `pos` into an `nx × ny` grid of `cell` metres from `origin`; reads the grid back.
    pub fn run_once(
        &self,
        ctx: &GpuContext,
        pos: &[[f32; 2]],
        origin: [f32; 2],
        cell: f32,
        nx: u32,
        ny: u32,
    ) -> Result<GridOut> {
        let dev = &ctx.device;
        let n = pos.len() as u32;
        let ncells = nx * ny;
        let nblocks = ncells.div_ceil(256);
        let prm = SortParams {
            n,
            nx,
            ny,
            ncells,
            origin,
            cell,
            nblocks,
        };
        let buf = |label: &str, bytes: u64, usage: wgpu::BufferUsages| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes.max(4),
                usage: wgpu::BufferUsages::STORAGE | usage,
                mapped_at_creation: false,
            })
        };
        let none = wgpu::BufferUsages::empty();
        let src = wgpu::BufferUsages::COPY_SRC;
        let staging_size = 4 * (ncells as u64 + 1) + 4 * n as u64;
        let staging = ctx.checked("the sort pass", || {
            let uniform = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("sort params"),
                contents: bytemuck::bytes_of(&prm),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let mut pos_bytes = bytemuck::cast_slice(pos).to_vec();
            pos_bytes.resize(pos_bytes.len().max(8), 0);
            let pos_buf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("pos"),
                contents: &pos_bytes,
                usage: wgpu::BufferUsages::STORAGE,
            });
            let count = buf("cell_count", 4 * ncells as u64, none);
            let start = buf("cell_start", 4 * (ncells as u64 + 1), src);
            let blocks = buf("block_sums", 4 * nblocks as u64, none);
            let cursor = buf("cursor", 4 * ncells as u64, none);
            let items = buf("cell_items", 4 * n as u64, src);
            let keys = buf("keys", 4 * n as u64, none);
            let entries: Vec<wgpu::BindGroupEntry> = [
                &uniform, &pos_buf, &count, &start, &blocks, &cursor, &items, &keys,
            ]
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
            let group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("sort"),
                layout: &self.layout,
                entries: &entries,
            });
            let staging = dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sort readback"),
                size: staging_size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("sort"),
            });
            let groups = |items: u32| items.div_ceil(64).max(1);
            let dispatch = [
                groups(ncells),
                groups(n),
                nblocks.max(1),
                1,
                groups(ncells),
                groups(n),
            ];
            for (p, d) in self.pipelines.iter().zip(dispatch) {
                // One pass per stage: the boundaries order the stages' storage accesses.
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("sort"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(p);
                pass.set_bind_group(0, &group, &[]);
                pass.dispatch_workgroups(d, 1, 1);
            }
            enc.copy_buffer_to_buffer(&start, 0, &staging, 0, 4 * (ncells as u64 + 1));
            if n > 0 {
                enc.copy_buffer_to_buffer(
                    &items,
                    0,
                    &staging,
                    4 * (ncells as u64 + 1),
                    4 * n as u64,
                );
            }
            ctx.queue.submit([enc.finish()]);
            staging
        })?;
        let slice = staging.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        dev.poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: None,
        })
        .map_err(|e| Error::run(format!("GPU device lost or timed out: {e}")))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| Error::run(format!("cannot read back the sort pass: {e}")))?;
        let all: &[u32] = bytemuck::cast_slice(&data);
        let out = GridOut {
            cell_start: all[..ncells as usize + 1].to_vec(),
            cell_items: all[ncells as usize + 1..].to_vec(),
        };
        drop(data);
        staging.unmap();
        Ok(out)
    }
}
