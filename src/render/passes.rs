//! What the render passes share: beginning a pass on cleared targets, the pipeline shapes
//! (a depth-tested mesh or sprite pipeline, a fullscreen one), and the uniform-only bind group.

use super::targets::DEPTH_FORMAT;
use crate::gpu::GpuContext;

/// How a pass treats the terrain's depth buffer.
#[derive(Clone, Copy)]
pub enum Depth<'a> {
    /// No depth attachment.
    None,
    /// Cleared to the far plane (the terrain pass).
    Clear(&'a wgpu::TextureView),
    /// Kept from the passes before (tested against, and written by a writing pipeline).
    Load(&'a wgpu::TextureView),
}

/// Begins a pass whose colour targets start cleared to zero.
pub fn begin<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    label: &str,
    colours: &[&wgpu::TextureView],
    depth: Depth,
    timestamps: Option<wgpu::RenderPassTimestampWrites>,
) -> wgpu::RenderPass<'e> {
    let colour_attachments: Vec<Option<wgpu::RenderPassColorAttachment>> = colours
        .iter()
        .map(|view| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            })
        })
        .collect();
    let depth_attachment = |view, load| wgpu::RenderPassDepthStencilAttachment {
        view,
        depth_ops: Some(wgpu::Operations {
            load,
            store: wgpu::StoreOp::Store,
        }),
        stencil_ops: None,
    };
    let depth_stencil_attachment = match depth {
        Depth::None => None,
        Depth::Clear(v) => Some(depth_attachment(v, wgpu::LoadOp::Clear(1.0))),
        Depth::Load(v) => Some(depth_attachment(v, wgpu::LoadOp::Load)),
    };
    enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &colour_attachments,
        depth_stencil_attachment,
        timestamp_writes: timestamps,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// A pipeline of `file`'s `entries` (vertex, fragment) drawing `vertices` into `targets`,
/// depth-tested (Less) against the terrain's depth buffer, written when `depth_write`.
pub fn depth_tested(
    ctx: &GpuContext,
    file: &str,
    entries: (&str, &str),
    vertices: wgpu::VertexBufferLayout,
    topology: wgpu::PrimitiveTopology,
    targets: &[Option<wgpu::ColorTargetState>],
    depth_write: bool,
) -> wgpu::RenderPipeline {
    let module = super::module(ctx, file);
    ctx.device
        .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(file),
            layout: None,
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some(entries.0),
                compilation_options: Default::default(),
                buffers: &[Some(vertices)],
            },
            primitive: wgpu::PrimitiveState {
                topology,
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
                targets,
            }),
            multiview_mask: None,
            cache: None,
        })
}

/// A pipeline that runs `fragment` of `file` once per pixel (a fullscreen triangle); with no
/// `layout`, the one its shader implies.
pub fn fullscreen(
    ctx: &GpuContext,
    file: &str,
    fragment: &str,
    format: wgpu::TextureFormat,
    layout: Option<&wgpu::PipelineLayout>,
) -> wgpu::RenderPipeline {
    let module = super::module(ctx, file);
    ctx.device
        .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(file),
            layout,
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_fullscreen"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some(fragment),
                compilation_options: Default::default(),
                targets: &[Some(format.into())],
            }),
            multiview_mask: None,
            cache: None,
        })
}

/// One fullscreen draw into `target`.
pub fn draw_fullscreen(
    enc: &mut wgpu::CommandEncoder,
    label: &str,
    pipeline: &wgpu::RenderPipeline,
    group: &wgpu::BindGroup,
    target: &wgpu::TextureView,
    timestamps: Option<wgpu::RenderPassTimestampWrites>,
) {
    let mut pass = begin(enc, label, &[target], Depth::None, timestamps);
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, group, &[]);
    pass.draw(0..3, 0..1);
}

/// The bind group of a pipeline that binds only the frame's uniform.
pub fn uniform_group(
    ctx: &GpuContext,
    pipeline: &wgpu::RenderPipeline,
    uniform: &wgpu::Buffer,
) -> wgpu::BindGroup {
    uniform_and_textures(ctx, &pipeline.get_bind_group_layout(0), uniform, &[])
}

/// A bind group of the frame's uniform (binding 0) and `textures` (bindings 1, 2, …).
pub fn uniform_and_textures(
    ctx: &GpuContext,
    layout: &wgpu::BindGroupLayout,
    uniform: &wgpu::Buffer,
    textures: &[&wgpu::TextureView],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = std::iter::once(uniform.as_entire_binding())
        .chain(
            textures
                .iter()
                .map(|v| wgpu::BindingResource::TextureView(v)),
        )
        .enumerate()
        .map(|(k, resource)| wgpu::BindGroupEntry {
            binding: k as u32,
            resource,
        })
        .collect();
    ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout,
        entries: &entries,
    })
}
