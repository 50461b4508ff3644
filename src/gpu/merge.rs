//! The absorption of overrun particles (`shaders/merge.wgsl`), built only for a scene whose
//! particles' masses span more than `model.merge_ratio`. The twin of `cpu::merge`.

use super::resident::{kernels, Bind, Kernel, Layouts};
use super::GpuContext;
use crate::error::Result;

pub struct MergePass {
    /// Each light particle's absorber, if it is overrun.
    pick: Kernel,
    /// Absorbers take what picked them; the absorbed become DEAD.
    absorb: Kernel,
}

impl MergePass {
    pub fn new(ctx: &GpuContext, layouts: &Layouts, constants: &[(&str, f64)]) -> Result<Self> {
        let mut k = kernels(
            ctx,
            "merge.wgsl",
            include_str!("../../shaders/merge.wgsl"),
            &[("merge_pick", 64), ("merge_absorb", 64)],
            layouts,
            constants,
        )?
        .into_iter();
        let mut next = || k.next().expect("two merge kernels");
        Ok(MergePass {
            pick: next(),
            absorb: next(),
        })
    }

    pub fn record(&self, pass: &mut wgpu::ComputePass, b: Bind, n: u32, max_dim: u32) {
        self.pick.dispatch(pass, b, n, max_dim);
        self.absorb.dispatch(pass, b, n, max_dim);
    }
}
