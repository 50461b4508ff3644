//! The thickness pass (`shaders/render/thickness.wgsl`): additive splats of column depth and
//! speed, tested against the terrain's depth (run before the spheres write theirs).

use super::spheres::SpritePass;
use super::targets::THICKNESS_FORMAT;
use crate::gpu::GpuContext;

pub fn thickness_pass(ctx: &GpuContext, uniform: &wgpu::Buffer) -> SpritePass {
    let add = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    };
    SpritePass::new(
        ctx,
        uniform,
        ("thickness", "render/thickness.wgsl", "fs_thickness"),
        wgpu::ColorTargetState {
            format: THICKNESS_FORMAT,
            blend: Some(wgpu::BlendState {
                color: add,
                alpha: add,
            }),
            write_mask: wgpu::ColorWrites::ALL,
        },
        false,
    )
}
