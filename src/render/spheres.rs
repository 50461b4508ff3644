//! The particle depth pass (`shaders/render/spheres.wgsl`): sphere impostors into the raw
//! water depth, depth-tested against the terrain and each other. Also the [`SpritePass`] it
//! shares with the thickness pass (one camera-facing quad per [`Instance`]).

use super::passes::{self, Depth};
use super::targets::{Targets, WATER_DEPTH_FORMAT};
use super::Instance;
use crate::gpu::GpuContext;

/// A pass drawing one quad (a 4-vertex strip) per particle into one cleared target, tested
/// against the terrain's depth (and writing it, for the spheres).
pub struct SpritePass {
    label: &'static str,
    pipeline: wgpu::RenderPipeline,
    group: wgpu::BindGroup,
}

impl SpritePass {
    pub fn new(
        ctx: &GpuContext,
        uniform: &wgpu::Buffer,
        (label, file, fragment): (&'static str, &str, &str),
        target: wgpu::ColorTargetState,
        depth_write: bool,
    ) -> SpritePass {
        let attributes = wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4];
        let pipeline = passes::depth_tested(
            ctx,
            file,
            ("vs_sprite", fragment),
            wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<Instance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &attributes,
            },
            wgpu::PrimitiveTopology::TriangleStrip,
            &[Some(target)],
            depth_write,
        );
        SpritePass {
            label,
            group: passes::uniform_group(ctx, &pipeline, uniform),
            pipeline,
        }
    }

    pub fn record(
        &self,
        enc: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        t: &Targets,
        (water, n): (&wgpu::Buffer, u32),
        timestamps: Option<wgpu::RenderPassTimestampWrites>,
    ) {
        let mut pass = passes::begin(
            enc,
            self.label,
            &[target],
            Depth::Load(&t.depth),
            timestamps,
        );
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.group, &[]);
        pass.set_vertex_buffer(0, water.slice(..));
        pass.draw(0..4, 0..n);
    }
}

/// The sphere pass: nearest hit wins, written into the raw water depth.
pub fn sphere_pass(ctx: &GpuContext, uniform: &wgpu::Buffer) -> SpritePass {
    SpritePass::new(
        ctx,
        uniform,
        ("spheres", "render/spheres.wgsl", "fs_sphere"),
        WATER_DEPTH_FORMAT.into(),
        true,
    )
}
