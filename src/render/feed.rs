//! What the renderer draws from a running backend, shared by `freshet render` (one frame per
//! output frame) and the paper's Table 3 (one frame per step): the device it renders on, and the
//! water of one moment: a GPU backend's particles straight from its buffers once the colours are
//! calibrated (the first frame with water comes through the host to fix them), a snapshot's
//! particles otherwise, or the depth field as a mesh.

use super::{instances, RenderSettings, Renderer, Water, WaterKind, WaterMesh};
use crate::backend::{Backend, DeviceParticles};
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use crate::scene::Scene;

/// The render device, or the reason there is none (bad input: exit 2).
pub fn render_context() -> Result<GpuContext> {
    GpuContext::for_rendering()?.ok_or_else(|| {
        Error::bad(
            "rendering needs a GPU adapter and none was found (a software one will do: install \
             mesa-vulkan-drivers for lavapipe); the solver alone runs without one: freshet run",
        )
    })
}

/// A renderer on the solver's own device where it has one (the particles then never cross the
/// host), else on a render device of its own. Also says which it is.
pub fn renderer_for(
    scene: &Scene,
    settings: RenderSettings,
    device: Option<DeviceParticles>,
) -> Result<(Renderer, bool)> {
    let shared = device.filter(|_| settings.water == WaterKind::Particles);
    let on_device = shared.is_some();
    let ctx = match shared {
        Some(d) => d.ctx,
        None => render_context()?,
    };
    let mut renderer = Renderer::new(ctx, scene, settings)?;
    if on_device {
        renderer.draw_device_particles(scene)?;
    }
    Ok((renderer, on_device))
}

/// Where one frame's particles came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fed {
    /// The solver's buffers, on its device.
    Device,
    /// A snapshot or a depth field, through the host.
    Host,
}

/// Submits frame `index` of the backend's water now, with the camera at fraction `f` of the run.
/// `on_device`: the renderer shares the backend's device ([`renderer_for`]).
pub fn submit_state(
    renderer: &mut Renderer,
    backend: &dyn Backend,
    scene: &Scene,
    index: u64,
    f: f64,
    on_device: bool,
) -> Result<Fed> {
    let device = backend
        .device_particles()
        .filter(|_| on_device && renderer.calibrated());
    match (renderer.settings().water, device) {
        (WaterKind::Particles, Some(dp)) => {
            renderer.submit(index, Water::Device(&dp), f)?;
            Ok(Fed::Device)
        }
        (WaterKind::Particles, None) => {
            let water = instances(scene, &backend.snapshot()?);
            renderer.submit(index, Water::Particles(&water), f)?;
            Ok(Fed::Host)
        }
        (WaterKind::Mesh, _) => {
            let grid = WaterMesh::grid(scene);
            let depth = backend.depth_field(&grid)?;
            let speed = backend.speed_field(&grid)?;
            let mesh = WaterMesh::new(scene, &grid, &depth, &speed);
            renderer.submit(index, Water::Mesh(&mesh), f)?;
            Ok(Fed::Host)
        }
    }
}
