//! The statistics pass (`shaders/stats.wgsl`): per-workgroup records and one final record,
//! plus the wet-speed histogram, reduced on the device (the twin of `CpuBackend::stats`).

use super::resident::{kernels, Bind, Kernel, Layouts};
use super::GpuContext;
use crate::error::Result;

pub struct StatsPass {
    partial: Kernel,
    histogram: Kernel,
    fold: Kernel,
}

impl StatsPass {
    pub fn new(ctx: &GpuContext, layouts: &Layouts, constants: &[(&str, f64)]) -> Result<Self> {
        let mut k = kernels(
            ctx,
            "stats.wgsl",
            include_str!("../../shaders/stats.wgsl"),
            &[
                ("stats_partial", 64),
                ("stats_histogram", 64),
                ("stats_final", 64),
            ],
            layouts,
            constants,
        )?
        .into_iter();
        let mut next = || k.next().expect("three stats kernels");
        Ok(StatsPass {
            partial: next(),
            histogram: next(),
            fold: next(),
        })
    }

    /// Number of partial records for `n` particles (the host writes it to `n_items` first).
    pub fn records(n: u32, max_dim: u32) -> u32 {
        let groups = n.div_ceil(64).max(1);
        if groups <= max_dim {
            groups
        } else {
            max_dim * groups.div_ceil(max_dim)
        }
    }

    pub fn record(&self, pass: &mut wgpu::ComputePass, b: Bind, n: u32, max_dim: u32) {
        self.partial.dispatch(pass, b, n.max(1), max_dim);
        self.histogram.dispatch(pass, b, n.max(1), max_dim);
        self.fold.dispatch_groups(pass, b, 1);
    }
}
