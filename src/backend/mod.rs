//! The seam between the run loop and a solver backend. The CPU reference backend and the wgpu
//! backend implement it, so the run loop, outputs and dashboard do not know which one runs.
//!
//! Every output method is fallible: a GPU readback can fail (device lost, out of memory), and a
//! backend must never invent a value in its place; the run loop records the real error.

mod select;

pub use select::{make_backend, BackendChoice};

use crate::error::Result;
use crate::scene::GridSpec;
use glam::DVec2;
use serde::{Deserialize, Serialize};

/// Figures of one output frame (docs/architecture.md §8). Reduced by the backend (on the GPU for the GPU
/// backend) so that only this small struct crosses to the host.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct FrameStats {
    pub t: f64,
    pub step: u64,
    pub dt: f64,
    /// Particles on the water sheet, falling, ever emitted, ever removed.
    pub active: u64,
    pub airborne: u64,
    pub emitted: u64,
    pub removed: u64,
    /// Particles absorbed by heavier ones that overran them (docs/architecture.md §4.13).
    pub merged: u64,
    pub neighbours_min: u32,
    pub neighbours_mean: f64,
    pub neighbours_max: u32,
    /// std(ρ)/mean(ρ) over wet particles, and min/max of ρ_i/ρ0_i (ρ0_i = m_i/Δx²).
    pub density_spread: f64,
    pub rho_ratio_min: f64,
    pub rho_ratio_max: f64,
    /// Restraint acceleration magnitude (m/s²), mean over wet particles and max.
    pub restraint_mean: f64,
    pub restraint_max: f64,
    pub max_speed: f64,
    /// The fastest sheet particle in the initial state and at the end of every step so far
    /// (`Clock::peak_speed`): `max_speed` without the gaps between frames.
    pub peak_speed: f64,
    /// 99th-percentile speed over wet particles.
    pub p99_speed: f64,
    /// Water volume now (m³), and the ledger's initial, inflow and outflow volumes.
    pub volume: f64,
    pub volume_initial: f64,
    pub volume_in: f64,
    pub volume_out: f64,
    /// |current − (initial + in − out)| / (initial + in).
    pub ledger_error: f64,
    /// Kinetic + potential energy (J).
    pub energy: f64,
    pub nan_count: u64,
    /// CFL number of the last step: dt · max (c + |v|)/h.
    pub cfl: f64,
}

/// Device→host readbacks of a GPU backend.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct Readbacks {
    /// While stepping: one per batch of steps, plus the download and re-upload when the
    /// particle capacity grows.
    pub stepping: u64,
    /// Statistics, probes (fields, gauges, the dashboard map) and downloads.
    pub outputs: u64,
}

/// A run that went unstable: which step, which particle, which quantity.
#[derive(Debug, Clone, thiserror::Error)]
#[error("unstable at step {step} (t = {t:.6} s): particle #{particle} has {quantity} = {value}")]
pub struct Instability {
    pub step: u64,
    pub t: f64,
    pub particle: u32,
    pub quantity: String,
    pub value: String,
}

impl Instability {
    /// A fixed `time.dt` above the stable step, without sub-stepping: the one message both
    /// backends give.
    pub fn fixed_dt_too_large(step: u64, t: f64, particle: u32, dt: f64, stable: f64) -> Self {
        Instability {
            step,
            t,
            particle,
            quantity: "CFL bound (fixed dt too large)".into(),
            value: format!(
                "dt = {dt} s > stable {stable:.4e} s; set time.substep = true or lower time.dt"
            ),
        }
    }
}

impl From<Instability> for crate::error::Error {
    fn from(e: Instability) -> Self {
        crate::error::Error::run(e.to_string())
    }
}

/// The particles of the water sheet, for tests and checkpoints.
#[derive(Debug, Clone, Default)]
pub struct Snapshot {
    pub id: Vec<u32>,
    pub pos: Vec<DVec2>,
    pub vel: Vec<DVec2>,
    pub mass: Vec<f64>,
    pub rho: Vec<f64>,
    pub h: Vec<f64>,
    pub airborne: Vec<bool>,
}

/// A GPU backend's particle buffers, for a renderer on the same device (no round trip through
/// the host): (x, y, vx, vy) and (m, ρ, h, Ω) of `count` live particles, in the backend's own
/// order. Valid until the backend steps again.
#[derive(Clone)]
pub struct DeviceParticles {
    pub ctx: crate::gpu::GpuContext,
    pub pv: wgpu::Buffer,
    pub mr: wgpu::Buffer,
    pub count: u32,
}

/// A backend's kind, "cpu" or "gpu", from its full name ("gpu (llvmpipe …)").
pub fn short_name(name: &str) -> &str {
    name.split(' ').next().unwrap_or(name)
}

pub trait Backend: Send {
    /// e.g. "cpu (rayon, 2 threads)".
    fn name(&self) -> String;
    /// What building the initial state did that a user must be told (mass balancing: the
    /// volume arrived at against the one asked for), one line each.
    fn notes(&self) -> Vec<String> {
        Vec::new()
    }
    fn time(&self) -> f64;
    fn steps(&self) -> u64;
    /// Steps until the simulated time is exactly `t` (the last step is shortened to land on it),
    /// or until `max_steps` steps are taken. Returns whether `t` was reached. The steps taken do
    /// not depend on `max_steps`, so a run that is paused or stopped between calls follows the
    /// same path as one that is not.
    fn advance(&mut self, t: f64, max_steps: u64) -> std::result::Result<bool, Instability>;

    /// Steps until the simulated time is exactly `t`.
    fn advance_to(&mut self, t: f64) -> std::result::Result<(), Instability> {
        while !self.advance(t, u64::MAX)? {}
        Ok(())
    }
    fn stats(&self) -> Result<FrameStats>;
    /// Depth d(x) = Σ_j (m_j/ρw) W(x − x_j, h_j) at the centres of `grid`, row 0 south.
    fn depth_field(&self, grid: &GridSpec) -> Result<Vec<f64>>;
    /// Depth-weighted speed |v| at the centres of `grid` (0 where dry), for the dashboard map.
    fn speed_field(&self, grid: &GridSpec) -> Result<Vec<f64>>;
    /// Depth at arbitrary local points (gauges).
    fn depth_at(&self, points: &[DVec2]) -> Result<Vec<f64>>;
    fn snapshot(&self) -> Result<Snapshot>;
    /// The complete solver state, for checkpoints. Restoring it with [`Backend::load_state`] on a
    /// backend built from the same scene continues the run exactly (bit for bit on both
    /// backends, inflows included).
    fn save_state(&self) -> Result<Vec<u8>>;
    fn load_state(&mut self, bytes: &[u8]) -> std::result::Result<(), String>;
    /// Blocking device→host readbacks so far: while stepping (a GPU backend's proof that it does
    /// not copy particles every step) and for outputs (statistics, fields, gauges,
    /// checkpoints). None for a backend without a device.
    fn device_readbacks(&self) -> Option<Readbacks> {
        None
    }
    /// The particles where they live on a device the renderer can draw on; None for a
    /// backend without one.
    fn device_particles(&self) -> Option<DeviceParticles> {
        None
    }
}
