//! The density pass (`shaders/density.wgsl`): ρ and h of every sheet particle (fixed, paper or
//! Newton smoothing; boundary particles; mirror images across closed edges). The twin of
//! `cpu::density::density`.

use super::resident::{kernels, Bind, Kernel, Layouts};
use super::GpuContext;
use crate::error::Result;

pub struct DensityPass {
    density: Kernel,
}

impl DensityPass {
    pub fn new(ctx: &GpuContext, layouts: &Layouts, constants: &[(&str, f64)]) -> Result<Self> {
        let mut k = kernels(
            ctx,
            "density.wgsl",
            include_str!("../../shaders/density.wgsl"),
            &[("density", 64)],
            layouts,
            constants,
        )?;
        Ok(DensityPass {
            density: k.remove(0),
        })
    }

    pub fn record(&self, pass: &mut wgpu::ComputePass, b: Bind, n: u32, max_dim: u32) {
        self.density.dispatch(pass, b, n, max_dim);
    }
}
