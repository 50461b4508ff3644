//! Which backend a run gets: `gpu` needs an adapter (a clear error without one), `auto` takes
//! any adapter (software ones included) and falls back to the CPU without one.

use super::Backend;
use crate::cpu::CpuBackend;
use crate::error::Result;
use crate::gpu::{GpuBackend, GpuContext};
use crate::scene::Scene;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendChoice {
    /// A GPU adapter if any (software adapters included), else the CPU.
    Auto,
    Gpu,
    Cpu,
}

/// The backend `choice` resolves to, built for `scene`.
pub fn make_backend(scene: &Scene, choice: BackendChoice) -> Result<Box<dyn Backend>> {
    match choice {
        BackendChoice::Cpu => Ok(Box::new(CpuBackend::new(scene))),
        BackendChoice::Gpu => Ok(Box::new(GpuBackend::new(scene)?)),
        BackendChoice::Auto => match GpuContext::new()? {
            Some(ctx) => Ok(Box::new(GpuBackend::with_context(ctx, scene)?)),
            None => Ok(Box::new(CpuBackend::new(scene))),
        },
    }
}
