//! The probe pass (`shaders/probe.wgsl`): depth and speed at field cells, gauges and the
//! dashboard map, gathered over the sorted grid (the twin of `CpuBackend::depth_point`).

use super::resident::{kernels, Bind, Kernel, Layouts};
use super::GpuContext;
use crate::error::Result;

pub struct ProbePass {
    probe: Kernel,
}

impl ProbePass {
    pub fn new(ctx: &GpuContext, layouts: &Layouts, constants: &[(&str, f64)]) -> Result<Self> {
        let mut k = kernels(
            ctx,
            "probe.wgsl",
            include_str!("../../shaders/probe.wgsl"),
            &[("probe_points", 64)],
            layouts,
            constants,
        )?;
        Ok(ProbePass { probe: k.remove(0) })
    }

    pub fn record(&self, pass: &mut wgpu::ComputePass, b: Bind, points: u32, max_dim: u32) {
        self.probe.dispatch(pass, b, points, max_dim);
    }
}
