//! The forces pass (`shaders/forces.wgsl`): accelerations from pressure, bed slope,
//! dissipation and boundary particles, and the sheet depth under falling water. The twin of
//! `cpu::forces::acceleration`.

use super::resident::{kernels, Bind, Kernel, Layouts};
use super::GpuContext;
use crate::error::Result;

pub struct ForcesPass {
    /// Pair sums (and the sheet depth under falling water).
    pairs: Kernel,
    /// Boundary particles and the bed slope, added to the pair sums.
    walls: Kernel,
}

impl ForcesPass {
    pub fn new(ctx: &GpuContext, layouts: &Layouts, constants: &[(&str, f64)]) -> Result<Self> {
        let mut k = kernels(
            ctx,
            "forces.wgsl",
            include_str!("../../shaders/forces.wgsl"),
            &[("forces", 64), ("forces_walls", 64)],
            layouts,
            constants,
        )?;
        let walls = k.remove(1);
        Ok(ForcesPass {
            pairs: k.remove(0),
            walls,
        })
    }

    pub fn record(&self, pass: &mut wgpu::ComputePass, b: Bind, n: u32, max_dim: u32) {
        self.pairs.dispatch(pass, b, n, max_dim);
        self.walls.dispatch(pass, b, n, max_dim);
    }
}
