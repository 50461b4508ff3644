//! The composite pass (`shaders/render/composite.wgsl`): paper eq 18 over the water, terrain
//! or sky elsewhere, into the frame that is read back.

use super::passes;
use super::targets::{DepthImage, Targets, COLOUR_FORMAT};
use crate::gpu::GpuContext;

pub struct CompositePass {
    pipeline: wgpu::RenderPipeline,
    /// Bind groups reading the water depth from Raw, Ping and Pong.
    reading: [wgpu::BindGroup; 3],
    target: wgpu::TextureView,
}

impl CompositePass {
    pub fn new(ctx: &GpuContext, uniform: &wgpu::Buffer, t: &Targets) -> CompositePass {
        let pipeline = passes::fullscreen(
            ctx,
            "render/composite.wgsl",
            "fs_composite",
            COLOUR_FORMAT,
            None,
        );
        let layout = pipeline.get_bind_group_layout(0);
        let reading = [DepthImage::Raw, DepthImage::Ping, DepthImage::Pong].map(|src| {
            let views = [&t.colour, t.depth_view(src), &t.thickness];
            passes::uniform_and_textures(ctx, &layout, uniform, &views)
        });
        CompositePass {
            pipeline,
            reading,
            target: t.colour_out_view.clone(),
        }
    }

    pub fn record(
        &self,
        enc: &mut wgpu::CommandEncoder,
        depth: DepthImage,
        timestamps: Option<wgpu::RenderPassTimestampWrites>,
    ) {
        passes::draw_fullscreen(
            enc,
            "composite",
            &self.pipeline,
            &self.reading[depth as usize],
            &self.target,
            timestamps,
        );
    }
}
