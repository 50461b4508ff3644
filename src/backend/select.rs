//! Which backend a run gets: `gpu` needs an adapter that can run the scene (a clear error, exit
//! 2, without one: no adapter, or the limit it lacks and the value needed); `auto` takes any
//! adapter that can (software ones included) and otherwise falls back to the CPU, saying why
//! in the backend's name (so in the log, the dashboard header and run.json).

use super::Backend;
use crate::cpu::CpuBackend;
use crate::error::{Error, Result};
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
        BackendChoice::Cpu => Ok(Box::new(CpuBackend::new(scene)?)),
        BackendChoice::Gpu => Ok(Box::new(GpuBackend::new(scene)?)),
        BackendChoice::Auto => match GpuContext::new()? {
            Some(ctx) => {
                match GpuBackend::with_context(ctx, scene) {
                    Ok(g) => Ok(Box::new(g)),
                    // The adapter cannot run this scene (a limit): the CPU can.
                    Err(Error::BadInput(why)) => Ok(Box::new(CpuBackend::with_note(
                        scene,
                        format!("auto fell back to the CPU: {why}"),
                    )?)),
                    Err(e) => Err(e),
                }
            }
            None => Ok(Box::new(CpuBackend::new(scene)?)),
        },
    }
}
