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
        BackendChoice::Auto => {
            // Each adapter in turn, best first; an adapter that cannot run this scene (a limit)
            // is passed over, and the CPU, which can, comes last. Why is said in the name.
            let mut passed_over = Vec::new();
            for ctx in GpuContext::each()? {
                // A device that cannot be opened (a limit it lacks, or a driver failure) is
                // passed over too.
                let built = match ctx {
                    Ok(ctx) => GpuBackend::with_context(ctx, scene),
                    Err(e) => {
                        passed_over.push(e.to_string());
                        continue;
                    }
                };
                match built {
                    Ok(g) => {
                        return Ok(match passed_over.is_empty() {
                            true => Box::new(g),
                            false => Box::new(g.with_note(format!(
                                "auto passed over: {}",
                                passed_over.join("; ")
                            ))),
                        });
                    }
                    Err(Error::BadInput(why)) => passed_over.push(why),
                    Err(e) => return Err(e),
                }
            }
            if passed_over.is_empty() {
                return Ok(Box::new(CpuBackend::new(scene)?));
            }
            Ok(Box::new(CpuBackend::with_note(
                scene,
                format!("auto fell back to the CPU: {}", passed_over.join("; ")),
            )?))
        }
    }
}
