//! The thickness pass (`shaders/render/thickness.wgsl`): additive splats of column depth and
//! speed, tested against the terrain's depth (run before the spheres write theirs).

use super::spheres::{record_sprites, sprite_pipeline, uniform_group};
use super::targets::{Targets, THICKNESS_FORMAT};
use crate::gpu::GpuContext;

pub struct ThicknessPass {
    pipeline: wgpu::RenderPipeline,
    group: wgpu::BindGroup,
}

impl ThicknessPass {
    pub fn new(ctx: &GpuContext, uniform: &wgpu::Buffer) -> ThicknessPass {
        let add = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        };
        let pipeline = sprite_pipeline(
            ctx,
            "render/thickness.wgsl",
            ("vs_thickness", "fs_thickness"),
            wgpu::ColorTargetState {
                format: THICKNESS_FORMAT,
                blend: Some(wgpu::BlendState {
                    color: add,
                    alpha: add,
                }),
                write_mask: wgpu::ColorWrites::ALL,
            },
            false,
        );
        let group = uniform_group(ctx, &pipeline, uniform);
        ThicknessPass { pipeline, group }
    }

    pub fn record(
        &self,
        enc: &mut wgpu::CommandEncoder,
        t: &Targets,
        water: &wgpu::Buffer,
        n: u32,
        timestamps: Option<wgpu::RenderPassTimestampWrites>,
    ) {
        record_sprites(
            enc,
            "thickness",
            &self.pipeline,
            &self.group,
            &t.thickness,
            t,
            water,
            n,
            timestamps,
        );
    }
}
