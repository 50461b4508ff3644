//! The integration pass (`shaders/integrate.wgsl`): dt on the device, the kick–drift with
//! friction, restraint, walls, obstacles, NoData and outflows, and the closing kick with the
//! next step's reductions and finiteness checks. The twin of `CpuBackend::step_once` and
//! `cpu::integrate`.

use super::resident::{kernels, Bind, Kernel, Layouts};
use super::GpuContext;
use crate::error::Result;

pub struct IntegratePass {
    step_begin: Kernel,
    kick_drift: Kernel,
    kick: Kernel,
}

impl IntegratePass {
    pub fn new(ctx: &GpuContext, layouts: &Layouts, constants: &[(&str, f64)]) -> Result<Self> {
        let mut k = kernels(
            ctx,
            "integrate.wgsl",
            include_str!("../../shaders/integrate.wgsl"),
            &[("step_begin", 1), ("kick_drift", 64), ("kick", 64)],
            layouts,
            constants,
        )?
        .into_iter();
        let mut next = || k.next().expect("three integrate kernels");
        Ok(IntegratePass {
            step_begin: next(),
            kick_drift: next(),
            kick: next(),
        })
    }

    /// dt and this step's grid (the first half kick and the drift follow, after any merge).
    pub fn record_begin(&self, pass: &mut wgpu::ComputePass, b: Bind) {
        self.step_begin.dispatch_groups(pass, b, 1);
    }

    /// The first half kick and the drift alone (also `freshet bench`'s profile, with dt = 0:
    /// positions and velocities stay, the restraint's previous positions become the current).
    pub fn record_drift(&self, pass: &mut wgpu::ComputePass, b: Bind, n: u32, max_dim: u32) {
        self.kick_drift.dispatch(pass, b, n, max_dim);
    }

    /// The second half kick and the reductions for the next dt.
    pub fn record_end(&self, pass: &mut wgpu::ComputePass, b: Bind, n: u32, max_dim: u32) {
        self.kick.dispatch(pass, b, n, max_dim);
    }
}
