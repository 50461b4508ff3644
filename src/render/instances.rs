//! The sprite-building pass (`shaders/render/instances.wgsl`): a GPU backend's particles
//! turned into [`Instance`]s on its own device, so that the renderer draws them with no round
//! trip through the host. Its twin is [`super::instances`].

use super::Instance;
use crate::backend::DeviceParticles;
use crate::gpu::GpuContext;
use crate::scene::Scene;
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct InstanceParams {
    dims: [u32; 4],
    grid: [f32; 4],
    water: [f32; 4],
}

pub struct InstancePass {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    params: wgpu::Buffer,
    heights: wgpu::Buffer,
    base: InstanceParams,
}

fn entry(binding: u32, ty: wgpu::BindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty,
        count: None,
    }
}

fn storage(read_only: bool) -> wgpu::BindingType {
    wgpu::BindingType::Buffer {
        ty: wgpu::BufferBindingType::Storage { read_only },
        has_dynamic_offset: false,
        min_binding_size: None,
    }
}

impl InstancePass {
    pub fn new(ctx: &GpuContext, scene: &Scene) -> InstancePass {
        let t = &scene.terrain;
        let r = &scene.spec.render;
        let heights: Vec<f32> = t.z.iter().map(|&z| z as f32).collect();
        let heights = ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("render terrain heights"),
                contents: bytemuck::cast_slice(&heights),
                usage: wgpu::BufferUsages::STORAGE,
            });
        let base = InstanceParams {
            dims: [t.nx as u32, t.ny as u32, 0, 0],
            grid: [
                t.dx as f32,
                t.dy as f32,
                r.exaggeration as f32,
                (scene.spacing * r.particle_radius / scene.params.h0 as f64) as f32,
            ],
            water: [
                1.0 / scene.params.water_density,
                super::MIN_SQUASH as f32,
                0.0,
                0.0,
            ],
        };
        let params = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("render sprite params"),
            size: std::mem::size_of::<InstanceParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform = wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("render sprites"),
                entries: &[
                    entry(1, uniform),
                    entry(2, storage(true)),
                    entry(3, storage(true)),
                    entry(4, storage(true)),
                    entry(5, storage(false)),
                ],
            });
        let pipeline_layout = ctx
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("render sprites"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
        let module = super::module(ctx, "render/instances.wgsl");
        let pipeline = ctx
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("render sprites"),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some("build_sprites"),
                compilation_options: Default::default(),
                cache: None,
            });
        InstancePass {
            pipeline,
            layout,
            params,
            heights,
            base,
        }
    }

    /// Records the sprites of `dp` into `out` (room for `dp.count` instances).
    pub fn record(
        &self,
        ctx: &GpuContext,
        enc: &mut wgpu::CommandEncoder,
        dp: &DeviceParticles,
        out: &wgpu::Buffer,
    ) {
        let mut p = self.base;
        p.dims[2] = dp.count;
        ctx.queue
            .write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
        fn bind(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: buffer.as_entire_binding(),
            }
        }
        let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("render sprites"),
            layout: &self.layout,
            entries: &[
                bind(1, &self.params),
                bind(2, &dp.pv),
                bind(3, &dp.mr),
                bind(4, &self.heights),
                bind(5, out),
            ],
        });
        let groups = dp.count.div_ceil(64);
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("render sprites"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(groups.min(65535), groups.div_ceil(65535), 1);
    }
}

/// Bytes of `n` sprites.
pub fn bytes(n: u32) -> u64 {
    n as u64 * std::mem::size_of::<Instance>() as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pass_writes_one_sprite_per_particle() {
        let Some(ctx) = GpuContext::for_rendering().unwrap() else {
            return;
        };
        let text = "[terrain]\nkind = \"flat\"\nsize = [4.0, 4.0]\ncell = 1.0\n[particles]\nspacing = 1.0\n[[water]]\nregion = { rect = [0.0, 0.0, 2.0, 2.0] }\ndepth = 1.0\n";
        let scene = Scene::from_text(text, "t", "t", std::path::Path::new("."), &[]).unwrap();
        let pass = InstancePass::new(&ctx, &scene);
        let mk = |data: &[[f32; 4]]| {
            ctx.device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: None,
                    contents: bytemuck::cast_slice(data),
                    usage: wgpu::BufferUsages::STORAGE,
                })
        };
        let dp = DeviceParticles {
            ctx: ctx.clone(),
            pv: mk(&[[1.0, 2.0, 3.0, 4.0], [1.5, 1.5, 0.0, 0.0]]),
            mr: mk(&[[1.0, 1000.0, 1.0, 1.0], [1.0, 500.0, 1.0, 1.0]]),
            count: 2,
        };
        let out = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: 64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: 64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        pass.record(&ctx, &mut enc, &dp, &out);
        enc.copy_buffer_to_buffer(&out, 0, &staging, 0, 64);
        ctx.queue.submit([enc.finish()]);
        ctx.map_read(&staging).unwrap();
        let got: Vec<Instance> =
            bytemuck::pod_collect_to_vec(&staging.slice(..).get_mapped_range().unwrap());
        // Depth ρ/ρw; radius h · spacing · particle_radius / h0; the first moves at |(3, 4)|.
        assert_eq!(got[0].centre[..2], [1.0, 2.0]);
        assert_eq!((got[0].centre[3], got[1].centre[3]), (1.0, 0.5));
        assert_eq!(got[0].extra[0], 5.0);
        let radius =
            (scene.spacing * scene.spec.render.particle_radius / scene.params.h0 as f64) as f32;
        assert!((got[0].extra[2] - radius).abs() < 1e-6);
        drop(staging);
        let settings = super::super::RenderSettings::for_scene(&scene, 64, 48);
        let mut r = super::super::Renderer::new(ctx.clone(), &scene, settings).unwrap();
        r.draw_device_particles(&scene).unwrap();
        r.submit(0, super::super::Water::Device(&dp), 0.0).unwrap();
        r.poll(true).unwrap();
        // The renderer's own particle buffer holds the same sprites.
        let drawn = r.sprites().unwrap();
        assert_eq!(drawn, got);
    }
}
