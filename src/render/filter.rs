//! The bilateral filter pass (`shaders/render/filter.wgsl`), iterated between a ping-pong pair
//! so that the spheres' raw depth is kept.

use super::passes;
use super::targets::{DepthImage, Targets, WATER_DEPTH_FORMAT};
use crate::gpu::GpuContext;

/// The filter step `k` (0-based) reads `from` and writes `to`.
fn step(k: u32) -> (DepthImage, DepthImage) {
    match k {
        0 => (DepthImage::Raw, DepthImage::Ping),
        k if k % 2 == 1 => (DepthImage::Ping, DepthImage::Pong),
        _ => (DepthImage::Pong, DepthImage::Ping),
    }
}

pub struct FilterPass {
    /// The row and the column halves.
    pipelines: [wgpu::RenderPipeline; 2],
    /// Bind groups reading Raw, Ping and Pong.
    reading: [wgpu::BindGroup; 3],
    ping: wgpu::TextureView,
    pong: wgpu::TextureView,
}

impl FilterPass {
    pub fn new(ctx: &GpuContext, uniform: &wgpu::Buffer, t: &Targets) -> FilterPass {
        // Both halves bind the same resources through one explicit layout.
        let layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("filter"),
                entries: &[
                    wgpu::BindGroupLayoutEntry {
                        binding: 0,
                        visibility: wgpu::ShaderStages::FRAGMENT,
                        ty: wgpu::BindingType::Buffer {
                            ty: wgpu::BufferBindingType::Uniform,
                            has_dynamic_offset: false,
                            min_binding_size: None,
                        },
                        count: None,
                    },
                    wgpu::BindGroupLayoutEntry {
                        binding: 1,
                        visibility: wgpu::ShaderStages::FRAGMENT,
                        ty: wgpu::BindingType::Texture {
                            sample_type: wgpu::TextureSampleType::Uint,
                            view_dimension: wgpu::TextureViewDimension::D2,
                            multisampled: false,
                        },
                        count: None,
                    },
                ],
            });
        let pipeline_layout = ctx
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("filter"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
        let pipelines = ["fs_filter_x", "fs_filter_y"].map(|e| {
            let l = Some(&pipeline_layout);
            passes::fullscreen(ctx, "render/filter.wgsl", e, WATER_DEPTH_FORMAT, l)
        });
        let reading = [DepthImage::Raw, DepthImage::Ping, DepthImage::Pong]
            .map(|src| passes::uniform_and_textures(ctx, &layout, uniform, &[t.depth_view(src)]));
        FilterPass {
            pipelines,
            reading,
            ping: t.ping_view.clone(),
            pong: t.pong_view.clone(),
        }
    }

    /// Records `iterations` filter iterations (a row pass and a column pass each); returns the
    /// image holding the result (the raw depth itself for none). With `stamps`, the device time
    /// of all of them goes to the filter's pair of timestamps.
    pub fn record(
        &self,
        enc: &mut wgpu::CommandEncoder,
        iterations: u32,
        stamps: Option<&wgpu::QuerySet>,
    ) -> DepthImage {
        let mut result = DepthImage::Raw;
        let k_filter = super::PASSES.iter().position(|p| *p == "filter").unwrap() as u32;
        for k in 0..2 * iterations {
            let (from, to) = step(k);
            let (first, last) = (k == 0, k + 1 == 2 * iterations);
            let timestamps =
                stamps
                    .filter(|_| first || last)
                    .map(|q| wgpu::RenderPassTimestampWrites {
                        query_set: q,
                        beginning_of_pass_write_index: first.then_some(2 * k_filter),
                        end_of_pass_write_index: last.then_some(2 * k_filter + 1),
                    });
            let group = &self.reading[from as usize];
            let target = match to {
                DepthImage::Ping => &self.ping,
                _ => &self.pong,
            };
            let pipeline = &self.pipelines[k as usize % 2];
            passes::draw_fullscreen(enc, "filter", pipeline, group, target, timestamps);
            result = to;
        }
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_filter_never_writes_the_image_it_reads_and_keeps_the_raw_depth() {
        for k in 0..10 {
            let (from, to) = step(k);
            assert_ne!(from, to);
            assert_ne!(to, DepthImage::Raw);
            if k > 0 {
                assert_eq!(from, step(k - 1).1);
            }
        }
    }
}
