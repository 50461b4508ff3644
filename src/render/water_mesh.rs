//! The heightfield-mesh water pass (`shaders/render/water_mesh.wgsl`): the comparison mode to
//! the particle passes. The depth and speed fields on a grid become a mesh at the water's
//! surface, with a triangle wherever its three corners are wet.

use super::passes::{self, Depth};
use super::targets::{Targets, THICKNESS_FORMAT, WATER_DEPTH_FORMAT};
use crate::gpu::GpuContext;
use crate::scene::{GridSpec, Scene};
use bytemuck::{Pod, Zeroable};
use glam::DVec2;

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct WaterVertex {
    pub pos: [f32; 3],
    /// Column depth (m) and speed (m/s).
    pub field: [f32; 2],
}

/// The water surface as a mesh.
#[derive(Debug, Clone, Default)]
pub struct WaterMesh {
    pub vertices: Vec<WaterVertex>,
    pub indices: Vec<u32>,
}

impl WaterMesh {
    /// The grid the mesh mode samples the depth on: one node per particle spacing, at most
    /// 1024 a side.
    pub fn grid(scene: &Scene) -> GridSpec {
        let t = &scene.terrain;
        let cell = scene
            .spacing
            .max(t.width().max(t.height()) / super::mesh::MAX_SIDE as f64);
        GridSpec::covering(t.width(), t.height(), cell, t.origin)
    }

    /// The mesh of `depth` and `speed` on `grid` (row 0 south) over the scene's terrain.
    pub fn new(scene: &Scene, grid: &GridSpec, depth: &[f64], speed: &[f64]) -> WaterMesh {
        let ex = scene.spec.render.exaggeration;
        let wet = scene.spec.output.wet_depth;
        let (nx, ny) = (grid.nx, grid.ny);
        let vertices = (0..nx * ny)
            .map(|k| {
                let p: DVec2 = grid.center(k % nx, k / nx);
                let bed = scene.terrain.height_at(p);
                WaterVertex {
                    pos: [p.x as f32, p.y as f32, ((bed + depth[k]) * ex) as f32],
                    field: [depth[k] as f32, speed[k] as f32],
                }
            })
            .collect();
        let mut indices = Vec::new();
        for j in 0..ny.saturating_sub(1) {
            for i in 0..nx.saturating_sub(1) {
                let a = (j * nx + i) as u32;
                let (b, c, d) = (a + 1, a + nx as u32, a + nx as u32 + 1);
                for tri in [[a, b, d], [a, d, c]] {
                    if tri.iter().all(|&v| depth[v as usize] > wet) {
                        indices.extend_from_slice(&tri);
                    }
                }
            }
        }
        WaterMesh { vertices, indices }
    }
}

pub struct WaterMeshPass {
    pipeline: wgpu::RenderPipeline,
    group: wgpu::BindGroup,
    buffers: Option<(wgpu::Buffer, wgpu::Buffer, u32)>,
}

impl WaterMeshPass {
    pub fn new(ctx: &GpuContext, uniform: &wgpu::Buffer) -> WaterMeshPass {
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x2];
        let pipeline = passes::depth_tested(
            ctx,
            "render/water_mesh.wgsl",
            ("vs_water", "fs_water"),
            wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<WaterVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attributes,
            },
            wgpu::PrimitiveTopology::TriangleList,
            &[
                Some(WATER_DEPTH_FORMAT.into()),
                Some(THICKNESS_FORMAT.into()),
            ],
            true,
        );
        WaterMeshPass {
            group: passes::uniform_group(ctx, &pipeline, uniform),
            pipeline,
            buffers: None,
        }
    }

    /// Uploads `mesh`; false when it has no wet triangle (nothing to draw).
    pub fn upload(&mut self, ctx: &GpuContext, mesh: &WaterMesh) -> bool {
        use wgpu::util::DeviceExt;
        if mesh.indices.is_empty() {
            return false;
        }
        let make = |label, contents: &[u8], usage| {
            ctx.device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents,
                    usage,
                })
        };
        self.buffers = Some((
            make(
                "water mesh vertices",
                bytemuck::cast_slice(&mesh.vertices),
                wgpu::BufferUsages::VERTEX,
            ),
            make(
                "water mesh indices",
                bytemuck::cast_slice(&mesh.indices),
                wgpu::BufferUsages::INDEX,
            ),
            mesh.indices.len() as u32,
        ));
        true
    }

    pub fn record(
        &self,
        enc: &mut wgpu::CommandEncoder,
        t: &Targets,
        timestamps: Option<wgpu::RenderPassTimestampWrites>,
    ) {
        let Some((vertices, indices, count)) = &self.buffers else {
            return;
        };
        let mut pass = passes::begin(
            enc,
            "water mesh",
            &[&t.raw_view, &t.thickness],
            Depth::Load(&t.depth),
            timestamps,
        );
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.group, &[]);
        pass.set_vertex_buffer(0, vertices.slice(..));
        pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..*count, 0, 0..1);
    }
}
