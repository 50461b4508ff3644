//! The forces pass (`shaders/forces.wgsl`): accelerations from pressure, bed slope and
//! dissipation; the twin of `cpu::forces::acceleration` without boundary particles.

use super::context::{Buf, GpuContext};
use crate::error::Result;
use bytemuck::{Pod, Zeroable};

/// The pass's uniform block; the layout matches `Params` in forces.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ForcesParams {
    pub n: u32,
    pub nx: u32,
    pub ny: u32,
    pub kernel: u32,
    pub origin: [f32; 2],
    pub cell: f32,
    pub gravity: f32,
    pub water_density: f32,
    pub alpha: f32,
    pub mu: f32,
    pub gas_k: f32,
    pub gas_rho0: f32,
    pub pressure: u32,
    pub bed: u32,
    pub viscosity: u32,
    pub tnx: u32,
    pub tny: u32,
    pub tdx: f32,
    pub tdy: f32,
}

/// Per sheet particle (real ones first): `pv` = (x, y, vx, vy), `mrho` = (m, ρ, h, Ω).
pub struct ForcesInput {
    pub params: ForcesParams,
    pub pv: Vec<[f32; 4]>,
    pub mrho: Vec<[f32; 4]>,
    pub cell_start: Vec<u32>,
    pub cell_items: Vec<u32>,
    /// Heightfield, row-major, row 0 south (as `Heightfield::z`).
    pub terrain: Vec<f32>,
}

pub struct ForcesPass {
    pipeline: wgpu::ComputePipeline,
}

impl ForcesPass {
    pub fn new(ctx: &GpuContext) -> Result<ForcesPass> {
        Ok(ForcesPass {
            pipeline: ctx.pipeline(
                "forces.wgsl",
                include_str!("../../shaders/forces.wgsl"),
                "main",
                None,
            )?,
        })
    }

    /// Accelerations of the first `params.n` particles.
    pub fn run_once(&self, ctx: &GpuContext, input: &ForcesInput) -> Result<Vec<[f32; 2]>> {
        let n = input.params.n as u64;
        let out = ctx.run_oneshot(
            "forces",
            &self.pipeline.get_bind_group_layout(0),
            &[(&self.pipeline, (n as u32).div_ceil(64))],
            &[
                Buf::Uniform(bytemuck::bytes_of(&input.params)),
                Buf::Input(bytemuck::cast_slice(&input.pv)),
                Buf::Input(bytemuck::cast_slice(&input.mrho)),
                Buf::Input(bytemuck::cast_slice(&input.cell_start)),
                Buf::Input(bytemuck::cast_slice(&input.cell_items)),
                Buf::Input(bytemuck::cast_slice(&input.terrain)),
                Buf::Output(8 * n),
            ],
        )?;
        Ok(bytemuck::pod_collect_to_vec(&out[0]))
    }
}
