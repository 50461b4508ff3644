//! The forces pass (`shaders/forces.wgsl`): accelerations from pressure, bed slope,
//! dissipation and boundary particles, and the sheet depth under falling water. The twin of
//! `cpu::forces::acceleration` (`forces_views`, which lays out the neighbours' attributes for
//! the pair loop, has none: it moves data only).

use super::resident::{kernels, Bind, Kernel, Layouts};
use super::GpuContext;
use crate::error::Result;

pub struct ForcesPass {
    /// The pair loop's neighbour views of the sheet (common.wgsl), after the density pass.
    views: Kernel,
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
            &[("forces_views", 64), ("forces", 64), ("forces_walls", 64)],
            layouts,
            constants,
        )?
        .into_iter();
        let mut next = || k.next().expect("three forces kernels");
        Ok(ForcesPass {
            views: next(),
            pairs: next(),
            walls: next(),
        })
    }

    pub fn record(&self, pass: &mut wgpu::ComputePass, b: Bind, n: u32, max_dim: u32) {
        self.views.dispatch(pass, b, n, max_dim);
        self.pairs.dispatch(pass, b, n, max_dim);
        self.walls.dispatch(pass, b, n, max_dim);
    }
}
