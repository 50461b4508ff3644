//! The neighbour-grid pass (`shaders/sort.wgsl`): counting sort of particles into cells, the twin
//! of `cpu::grid::NeighbourGrid::build`. Six entry points share one bind-group layout.

use super::context::{Buf, GpuContext};
use crate::error::Result;
use bytemuck::{Pod, Zeroable};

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
            (layout, pl)
        })
        .and_then(|(layout, pl)| {
            let src = include_str!("../../shaders/sort.wgsl");
            let pipelines = STAGES
                .iter()
                .map(|e| ctx.pipeline(e, src, e, Some(&pl)))
                .collect::<Result<Vec<_>>>()?;
            Ok(SortPass { layout, pipelines })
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
        let groups = |items: u32| items.div_ceil(64);
        let dispatch = [
            groups(ncells),
            groups(n),
            nblocks,
            1,
            groups(ncells),
            groups(n),
        ];
        let stages: Vec<(&wgpu::ComputePipeline, u32)> =
            self.pipelines.iter().zip(dispatch).collect();
        let (c4, n4) = (4 * ncells as u64, 4 * n as u64);
        let out = ctx.run_oneshot(
            "sort",
            &self.layout,
            &stages,
            &[
                Buf::Uniform(bytemuck::bytes_of(&prm)),
                Buf::Input(bytemuck::cast_slice(pos)),
                Buf::Scratch(c4),
                Buf::Output(c4 + 4),
                Buf::Scratch(4 * nblocks as u64),
                Buf::Scratch(c4),
                Buf::Output(n4),
                Buf::Scratch(n4),
            ],
        )?;
        let u = |v: &[u8]| bytemuck::pod_collect_to_vec::<u8, u32>(v);
        Ok(GridOut {
            cell_start: u(&out[0]),
            cell_items: u(&out[1]),
        })
    }
}
