//! The density pass (`shaders/density.wgsl`): ρ and h for every particle, Wendland kernel, fixed
//! or Newton smoothing; the twin of `cpu::density::density` without boundary particles.

use super::context::{Buf, GpuContext};
use crate::error::Result;
use bytemuck::{Pod, Zeroable};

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
        Ok(DensityPass {
            pipeline: ctx.pipeline(
                "density.wgsl",
                include_str!("../../shaders/density.wgsl"),
                "main",
                None,
            )?,
        })
    }

    /// Uploads the inputs, runs the pass and reads back (ρ, h) of the first `params.n` particles.
    pub fn run_once(&self, ctx: &GpuContext, input: &DensityInput) -> Result<(Vec<f32>, Vec<f32>)> {
        let n = input.params.n as u64;
        let out = ctx.run_oneshot(
            "density",
            &self.pipeline.get_bind_group_layout(0),
            &[(&self.pipeline, (n as u32).div_ceil(64))],
            &[
                Buf::Uniform(bytemuck::bytes_of(&input.params)),
                Buf::Input(bytemuck::cast_slice(&input.pos)),
                Buf::Input(bytemuck::cast_slice(&input.mass)),
                Buf::Input(bytemuck::cast_slice(&input.cell_start)),
                Buf::Input(bytemuck::cast_slice(&input.cell_items)),
                Buf::Input(bytemuck::cast_slice(&input.h_prev)),
                Buf::Output(4 * n),
                Buf::Output(4 * n),
            ],
        )?;
        let f = |v: &[u8]| bytemuck::pod_collect_to_vec::<u8, f32>(v);
        Ok((f(&out[1]), f(&out[0])))
    }
}
