//! The forces pass (`shaders/forces.wgsl`): accelerations from pressure, bed slope,
//! dissipation and boundary particles, and the sheet depth under falling water. The twin of
//! `cpu::forces::acceleration`.

use super::resident::{kernels, Bind, Kernel, Layouts};
use super::GpuContext;
use crate::error::Result;

pub struct ForcesPass {
    forces: Kernel,
}

impl ForcesPass {
    pub fn new(ctx: &GpuContext, layouts: &Layouts, constants: &[(&str, f64)]) -> Result<Self> {
        let mut k = kernels(
            ctx,
            "forces.wgsl",
            include_str!("../../shaders/forces.wgsl"),
            &[("forces", 64)],
            layouts,
            constants,
        )?;
        Ok(ForcesPass {
            forces: k.remove(0),
        })
    }

    pub fn record(&self, pass: &mut wgpu::ComputePass, b: Bind, n: u32, max_dim: u32) {
        self.forces.dispatch(pass, b, n, max_dim);
    }
}
