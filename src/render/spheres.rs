//! The particle depth pass (`shaders/render/spheres.wgsl`): sphere impostors into the raw
//! water depth, depth-tested against the terrain and each other. Also the sprite pipeline the
//! thickness pass shares (same vertex layout and billboard).

use super::targets::{Targets, DEPTH_FORMAT, WATER_DEPTH_FORMAT};
use super::Instance;
use crate::gpu::GpuContext;

/// A pipeline drawing one camera-facing quad (a 4-vertex strip) per [`Instance`].
pub(super) fn sprite_pipeline(
    ctx: &GpuContext,
    file: &str,
    entries: (&str, &str),
    target: wgpu::ColorTargetState,
    depth_write: bool,
) -> wgpu::RenderPipeline {
    let module = super::module(ctx, file);
    let attributes = wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4];
    ctx.device
        .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(file),
            layout: None,
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some(entries.0),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Instance>() as u64,
                    step_mode: wgpu::VertexStepMode::Instance,
                    attributes: &attributes,
                })],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleStrip,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(depth_write),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some(entries.1),
                compilation_options: Default::default(),
                targets: &[Some(target)],
            }),
            multiview_mask: None,
            cache: None,
        })
}

/// Records one sprite pass: clears `target`, tests (and with a writing pipeline, writes) the
/// terrain's depth, draws every instance.
#[allow(clippy::too_many_arguments)]
pub(super) fn record_sprites(
    enc: &mut wgpu::CommandEncoder,
    label: &str,
    pipeline: &wgpu::RenderPipeline,
    group: &wgpu::BindGroup,
    target: &wgpu::TextureView,
    t: &Targets,
    water: &wgpu::Buffer,
    n: u32,
    timestamps: Option<wgpu::RenderPassTimestampWrites>,
) {
    let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: target,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: &t.depth,
            depth_ops: Some(wgpu::Operations {
                load: wgpu::LoadOp::Load,
                store: wgpu::StoreOp::Store,
            }),
            stencil_ops: None,
        }),
        timestamp_writes: timestamps,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, group, &[]);
    pass.set_vertex_buffer(0, water.slice(..));
    pass.draw(0..4, 0..n);
}

pub(super) fn uniform_group(
    ctx: &GpuContext,
    pipeline: &wgpu::RenderPipeline,
    uniform: &wgpu::Buffer,
) -> wgpu::BindGroup {
    ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: uniform.as_entire_binding(),
        }],
    })
}

pub struct SpherePass {
    pipeline: wgpu::RenderPipeline,
    group: wgpu::BindGroup,
}

impl SpherePass {
    pub fn new(ctx: &GpuContext, uniform: &wgpu::Buffer) -> SpherePass {
        let pipeline = sprite_pipeline(
            ctx,
            "render/spheres.wgsl",
            ("vs_sphere", "fs_sphere"),
            WATER_DEPTH_FORMAT.into(),
            true,
        );
        let group = uniform_group(ctx, &pipeline, uniform);
        SpherePass { pipeline, group }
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
            "spheres",
            &self.pipeline,
            &self.group,
            &t.raw_view,
            t,
            water,
            n,
            timestamps,
        );
    }
}
