//! The terrain pass (`shaders/render/terrain.wgsl`): the heightfield mesh and the obstacles
//! into the colour and depth targets.

use super::mesh::{Mesh, Vertex};
use super::passes::{self, Depth};
use super::targets::{Targets, COLOUR_FORMAT};
use crate::gpu::GpuContext;
use wgpu::util::DeviceExt;

pub struct TerrainPass {
    pipeline: wgpu::RenderPipeline,
    group: wgpu::BindGroup,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
}

impl TerrainPass {
    pub fn new(ctx: &GpuContext, uniform: &wgpu::Buffer, mesh: &Mesh) -> TerrainPass {
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4];
        let pipeline = passes::depth_tested(
            ctx,
            "render/terrain.wgsl",
            ("vs_terrain", "fs_terrain"),
            wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Vertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attributes,
            },
            wgpu::PrimitiveTopology::TriangleList,
            &[Some(COLOUR_FORMAT.into())],
            true,
        );
        let group = passes::uniform_group(ctx, &pipeline, uniform);
        let init = |label, contents: &[u8], usage| {
            ctx.device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents,
                    usage,
                })
        };
        TerrainPass {
            vertices: init(
                "terrain vertices",
                bytemuck::cast_slice(&mesh.vertices),
                wgpu::BufferUsages::VERTEX,
            ),
            indices: init(
                "terrain indices",
                bytemuck::cast_slice(&mesh.indices),
                wgpu::BufferUsages::INDEX,
            ),
            count: mesh.indices.len() as u32,
            pipeline,
            group,
        }
    }

    pub fn record(
        &self,
        enc: &mut wgpu::CommandEncoder,
        t: &Targets,
        timestamps: Option<wgpu::RenderPassTimestampWrites>,
    ) {
        let mut pass = passes::begin(
            enc,
            "terrain",
            &[&t.colour],
            Depth::Clear(&t.depth),
            timestamps,
        );
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.group, &[]);
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..self.count, 0, 0..1);
    }
}
