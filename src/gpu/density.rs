//! The density pass (`shaders/density.wgsl`): ρ and h for every particle, Wendland kernel, fixed
//! or Newton smoothing; the twin of `cpu::density::density` without boundary particles.

use super::context::GpuContext;
use crate::error::Result;
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

/// The pass's uniform block; the layout matches `Params` in density.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct DensityParams {
    pub n: u32,
    pub nx: u32,
    pub ny: u32,
    /// 0 fixed, 2 newton (as `Smoothing::code`).
    pub smoothing: u32,
    pub origin: [f32; 2],
    pub cell: f32,
    pub kappa: f32,
    pub h_min: f32,
    pub h_max: f32,
    pub tol: f32,
    pub iters: u32,
}

/// Inputs in the order the shader binds them. `pos`/`mass` hold the real particles first
/// (`params.n` of them), then any mirror ghosts; `cell_start`/`cell_items` are the counting-sort
/// grid over all of them.
pub struct DensityInput {
    pub params: DensityParams,
    pub pos: Vec<[f32; 2]>,
    pub mass: Vec<f32>,
    pub cell_start: Vec<u32>,
    pub cell_items: Vec<u32>,
    pub h_prev: Vec<f32>,
}

pub struct DensityPass {
    pipeline: wgpu::ComputePipeline,
}

impl DensityPass {
    pub fn new(ctx: &GpuContext) -> Result<DensityPass> {
        ctx.checked("the density pipeline", || {
            let module = ctx
                .device
                .create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("density.wgsl"),
                    source: wgpu::ShaderSource::Wgsl(
                        include_str!("../../shaders/density.wgsl").into(),
                    ),
                });
            let pipeline = ctx
                .device
                .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some("density"),
                    layout: None,
                    module: &module,
                    entry_point: Some("main"),
                    compilation_options: Default::default(),
                    cache: None,
                });
            DensityPass { pipeline }
        })
    }

    /// Uploads the inputs, runs the pass and reads back (ρ, h) of the first `params.n` particles.
    /// (The resident backend keeps these buffers on the GPU between steps; this one-shot form is
    /// for parity tests.)
    pub fn run_once(&self, ctx: &GpuContext, input: &DensityInput) -> Result<(Vec<f32>, Vec<f32>)> {
        let dev = &ctx.device;
        let n = input.params.n as usize;
        // Storage bindings must not be empty.
        fn bytes<T: Pod>(v: &[T]) -> Vec<u8> {
            let mut b = bytemuck::cast_slice(v).to_vec();
            b.resize(b.len().max(4), 0);
            b
        }
        let storage = |label: &str, data: Vec<u8>, extra: wgpu::BufferUsages| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: &data,
                usage: wgpu::BufferUsages::STORAGE | extra,
            })
        };
        let out_size = (4 * n).max(4) as u64;
        ctx.checked("the density pass", || {
            let uniform = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("density params"),
                contents: bytemuck::bytes_of(&input.params),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let none = wgpu::BufferUsages::empty();
            let pos = storage("pos", bytes(&input.pos), none);
            let mass = storage("mass", bytes(&input.mass), none);
            let start = storage("cell_start", bytes(&input.cell_start), none);
            let items = storage("cell_items", bytes(&input.cell_items), none);
            let h_prev = storage("h_prev", bytes(&input.h_prev), none);
            let h_out = storage(
                "h_out",
                vec![0; out_size as usize],
                wgpu::BufferUsages::COPY_SRC,
            );
            let rho_out = storage(
                "rho_out",
                vec![0; out_size as usize],
                wgpu::BufferUsages::COPY_SRC,
            );
            let layout = self.pipeline.get_bind_group_layout(0);
            let entries: Vec<wgpu::BindGroupEntry> = [
                &uniform, &pos, &mass, &start, &items, &h_prev, &h_out, &rho_out,
            ]
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
            let group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("density"),
                layout: &layout,
                entries: &entries,
            });
            let staging = dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("density readback"),
                size: 2 * out_size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("density"),
            });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("density"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &group, &[]);
                pass.dispatch_workgroups((n as u32).div_ceil(64).max(1), 1, 1);
            }
            enc.copy_buffer_to_buffer(&rho_out, 0, &staging, 0, out_size);
            enc.copy_buffer_to_buffer(&h_out, 0, &staging, out_size, out_size);
            ctx.queue.submit([enc.finish()]);
            staging
        })
        .and_then(|staging| {
            let slice = staging.slice(..);
            slice.map_async(wgpu::MapMode::Read, |_| {});
            dev.poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(|e| crate::error::Error::run(format!("GPU device lost or timed out: {e}")))?;
            let data = slice.get_mapped_range().map_err(|e| {
                crate::error::Error::run(format!("cannot read back the density pass: {e}"))
            })?;
            let all: &[f32] = bytemuck::cast_slice(&data);
            let half = out_size as usize / 4;
            let rho = all[..n].to_vec();
            let h = all[half..half + n].to_vec();
            drop(data);
            staging.unmap();
            Ok((rho, h))
        })
    }
}
