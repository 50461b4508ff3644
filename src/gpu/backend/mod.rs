//! The GPU backend: the whole model resident on the device (docs/architecture.md §5).
//!
//! The host records batches of steps into one command buffer (at most 64 steps and 8 Mi
//! particle-steps, so stops and pauses are answered within bounded work); each step is
//! `step_begin → kick_drift → emit → sort (count, scan, scatter, reorder) → density → forces →
//! kick`, with dt, the grid size, emission, removal and the finiteness checks decided on the
//! device. After a batch the host reads back the control block, the batch's dt record and the
//! emission records (a few hundred bytes): that is the only traffic while stepping, counted by
//! [`Backend::device_readbacks`]. Statistics, probes and downloads happen per output frame.
//!
//! The state (particles, clock, emission) is the backend-free [`crate::state`]: the initial
//! one comes from the reference, which places the water; emission points are drawn on the host
//! from the shared [`Emitter`] and queued on the device; checkpoints use the shared codec, so a
//! checkpoint of one backend resumes on the other.
//!
//! Files: `build` (tables, sizes, pipelines), `stepping` (uploads, queues, batches),
//! `readback` (every device→host copy), `profile` (per-pass timing).

mod boundary_grid;
mod build;
mod profile;
mod shape_grid;
pub use profile::{Census, PassTime};
mod readback;
mod stepping;

use super::context::GpuContext;
use super::density::DensityPass;
use super::emit::{self, EmitPass};
use super::forces::ForcesPass;
use super::integrate::IntegratePass;
use super::merge::MergePass;
use super::probe::ProbePass;
use super::resident::{
    h_octaves, BatchHeader, Control, Layouts, Resident, StepParams, CENSUS_OFFSET, CENSUS_WORDS,
    EMPTY_BOUNDS, GRID_H_BINS, HIST_BINS, HIST_LO, HIST_PER_OCTAVE, MAX_DIM, MAX_REACH_OFFSET,
    N_ITEMS_OFFSET, STAT_QUANTITIES, STORAGE, T_BASE_OFFSET,
};
use super::sort::SortPass;
use super::stats::StatsPass;
use crate::backend::{Backend, FrameStats, Instability, Readbacks, Snapshot};
use crate::error::{Error, Result};
use crate::model::params::{grid_cell, sheet_hmax};
use crate::scene::{GridSpec, Scene};
use crate::state::{codec, Clock, Emitter, Particles, SolverState};
use glam::DVec2;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;

const SHEET: f32 = -3.0e38;
/// pz.w of a sheet particle whose rest level is not yet set (common.wgsl UNSET_LEVEL).
const UNSET_LEVEL: f32 = -3.0e38;
/// Most particle-steps in one batch (1M particles: 8 steps per batch).
const BATCH_WORK: f64 = 8.0 * 1024.0 * 1024.0;
/// Grid cells per search radius at an upload, and the finest cells (h0 / GRID_REACH) the cell
/// arrays are sized for: each step's device picks its own reach (`grid_reach` in
/// integrate.wgsl), never with finer cells.
const GRID_REACH: u32 = 2;
/// The most cells per search radius a step may take (`grid_reach` in integrate.wgsl): finer
/// cells cost the sort and the cells' block maxima more than they spare (docs/architecture.md
/// §5.3).
const MAX_GRID_REACH: i32 = 4;

struct Passes {
    sort: SortPass,
    density: DensityPass,
    forces: ForcesPass,
    integrate: IntegratePass,
    stats: StatsPass,
    probe: ProbePass,
    emit: EmitPass,
    /// Only for a scene that can absorb overrun particles.
    merge: Option<MergePass>,
}

struct ProbeBuffer {
    buf: wgpu::Buffer,
    group: wgpu::BindGroup,
    points: usize,
}

pub struct GpuBackend {
    ctx: GpuContext,
    layouts: Layouts,
    res: Resident,
    passes: Passes,
    /// The inflows' emission state; its `queued` points are the ones drawn ahead for the
    /// device (the device takes them in order).
    emitter: Emitter,
    params: StepParams,
    /// The scene's fixed dt (0: adaptive), for messages (`params` holds it in f32).
    fixed_dt: f64,
    /// Kept to rebuild the buffers when the particle capacity grows.
    tables: build::Tables,
    emission: build::EmissionPlan,
    /// The reference's notes on the initial state it built (`Backend::notes`).
    notes: Vec<String>,
    /// Why `auto` chose this adapter over better-ranked ones, if it did (shown in the name).
    choice: Option<String>,
    /// The scene's feature constants, kept to build the bench's counting passes.
    constants: Vec<(&'static str, f64)>,
    /// Per queue: points written to its device ring and points the device has taken, both
    /// counted since the last upload. The host queue holds the `written − taken` untaken
    /// points and any drawn since; only those past `written` are uploaded.
    written: Vec<u32>,
    taken: Vec<u32>,
    /// The device's emission and removal counters restart at every upload; these are their
    /// values at the last batch, so the clock adds only each batch's increment (the same sums
    /// in the same order whether or not the run was resumed in between, so a resumed ledger is
    /// bit-identical too).
    emitted_seen: Vec<u32>,
    removed_seen: u32,
    merged_seen: u32,
    removed_units_seen: u64,
    /// Which buffer set holds the current state.
    parity: usize,
    /// Cells the per-cell sort passes are dispatched for: twice the last grid read back (the
    /// grid is a window over the sheet; the passes stride over a larger one).
    grid_cells: u32,
    /// The last grid read back: cells stored, cells of the domain at that cell size, and its
    /// cells per search radius.
    grid_seen: (u64, u64),
    reach_seen: i32,
    /// The most cells per search radius a step may take (MAX_GRID_REACH unless a test holds it).
    max_reach: i32,
    /// Live particles after the last batch (an upper bound while a batch runs).
    n_alive: u32,
    n_sheet: u32,
    clock: Clock,
    batch_max: u32,
    readbacks: AtomicU64,
    /// Of those, the ones made while stepping: the end of each batch, and the download and
    /// re-upload when the particle capacity grows.
    batch_readbacks: AtomicU64,
    stepping: AtomicBool,
    /// Tests: readbacks from this count on fail (`u64::MAX`: never).
    fail_readbacks_from: AtomicU64,
    probe: Mutex<Option<ProbeBuffer>>,
    /// A device error met outside `advance`, reported by the next `advance`.
    fault: Mutex<Option<String>>,
}

/// The centres of a grid's cells, row 0 south.
fn cell_centres(grid: &GridSpec) -> Vec<DVec2> {
    (0..grid.ny)
        .flat_map(|j| (0..grid.nx).map(move |i| grid.center(i, j)))
        .collect()
}

fn f32x4(a: f64, b: f64, c: f64, d: f64) -> [f32; 4] {
    [a as f32, b as f32, c as f32, d as f32]
}

impl GpuBackend {
    /// The backend on the chosen adapter; a clear error when there is none.
    pub fn new(scene: &Scene) -> Result<GpuBackend> {
        let ctx = GpuContext::new()?.ok_or_else(|| {
            Error::bad(
                "--backend gpu: no GPU adapter found (install a Vulkan driver, e.g. mesa-vulkan-drivers for lavapipe, or use --backend cpu)",
            )
        })?;
        GpuBackend::with_context(ctx, scene)
    }

    /// The backend, its name carrying `why` (what `auto` passed over to choose it).
    pub fn with_note(mut self, why: String) -> GpuBackend {
        self.choice = Some(why);
        self
    }

    /// Adapter name, backend and type.
    pub fn adapter(&self) -> String {
        self.ctx.describe()
    }

    /// Blocking readbacks so far (one per batch of steps, plus statistics, probes, downloads).
    pub fn readbacks(&self) -> u64 {
        self.readbacks.load(Ordering::Relaxed)
    }

    /// Makes every device→host readback after the next `after` fail, as a lost device would:
    /// the tests' way to prove that a failed readback reaches the user and is never replaced
    /// by an invented value.
    #[doc(hidden)]
    pub fn inject_readback_failure(&self, after: u64) {
        self.fail_readbacks_from
            .store(self.readbacks() + after, Ordering::SeqCst);
    }

    /// The neighbour grid the device used last, as read back after the last batch: cells
    /// stored (a window over the sheet) and cells of the whole domain at the same cell size.
    pub fn grid_cells(&self) -> (u64, u64) {
        self.grid_seen
    }

    /// Cells per search radius of the last grid read back (docs/architecture.md §5.3).
    pub fn grid_reach(&self) -> i32 {
        self.reach_seen
    }

    /// Holds the grid at most `reach` cells per search radius from the next step on (at
    /// least 2): the tests' way to compare finer cells with the coarsest.
    #[doc(hidden)]
    pub fn set_max_reach(&mut self, reach: i32) {
        self.max_reach = reach.max(GRID_REACH as i32);
        self.ctx.queue.write_buffer(
            &self.res.ctl,
            MAX_REACH_OFFSET,
            &self.max_reach.to_le_bytes(),
        );
    }

    /// Ids of the falling particles in the device's slot order (the sort's falling-water bin,
    /// after the sheet): the tests' way to see that the sort keeps their order.
    #[doc(hidden)]
    pub fn falling_ids(&self) -> Result<Vec<u32>> {
        let (a, b) = (self.n_sheet as u64, self.n_alive as u64);
        if b <= a {
            return Ok(Vec::new());
        }
        let ids = &self.res.sets[self.parity].ids;
        let out = self.finish_and_read(self.encoder(), &[(ids, 4 * a, 4 * (b - a))])?;
        Ok(bytemuck::pod_collect_to_vec(&out[0]))
    }

    /// Bytes of GPU memory the resident buffers take, and per particle slot.
    pub fn memory(&self) -> (u64, f64) {
        let total = self.res.sizes.total_bytes();
        (total, total as f64 / self.res.sizes.capacity.max(1) as f64)
    }
}

impl Backend for GpuBackend {
    fn name(&self) -> String {
        match &self.choice {
            Some(why) => format!("gpu ({}); {why}", self.ctx.describe()),
            None => format!("gpu ({})", self.ctx.describe()),
        }
    }

    fn notes(&self) -> Vec<String> {
        self.notes.clone()
    }

    fn time(&self) -> f64 {
        self.clock.t
    }

    fn steps(&self) -> u64 {
        self.clock.step
    }

    fn advance(&mut self, target: f64, max_steps: u64) -> std::result::Result<bool, Instability> {
        let eps = 1e-12 * target.max(1.0);
        let mut taken = 0u64;
        while self.clock.t < target - eps {
            // A device error outside the batch's scope, or a lost device, stops the run here.
            let fault = self
                .fault
                .lock()
                .expect("fault lock")
                .take()
                .or_else(|| self.ctx.take_fault());
            if let Some(msg) = fault {
                return Err(Instability {
                    step: self.clock.step,
                    t: self.clock.t,
                    particle: 0,
                    quantity: "GPU device".into(),
                    value: msg,
                });
            }
            if taken >= max_steps {
                return Ok(false);
            }
            let est = if self.clock.dt_last > 0.0 {
                ((target - self.clock.t) / self.clock.dt_last).ceil() + 1.0
            } else {
                self.batch_max as f64
            };
            // Batches of at most BATCH_WORK particle-steps, so that a stop or a pause is answered
            // within a bounded amount of work. (A bound by wall time would make batch
            // boundaries, and with them the rounding of the landing step, depend on timing.)
            let by_work = (BATCH_WORK / self.n_alive.max(1) as f64).floor().max(1.0);
            let budget = (self.batch_max as f64)
                .min(est)
                .min(by_work)
                .min((max_steps - taken) as f64)
                .max(1.0) as u32;
            self.stepping.store(true, Ordering::Relaxed);
            let k = self.batch(target, budget);
            self.stepping.store(false, Ordering::Relaxed);
            let k = k?;
            taken += k as u64;
            if k == 0 && self.clock.t < target - eps {
                return Err(Instability {
                    step: self.clock.step,
                    t: self.clock.t,
                    particle: 0,
                    quantity: "time step".into(),
                    value: "the device took no step (dt underflow in f32?)".into(),
                });
            }
        }
        Ok(true)
    }

    fn stats(&self) -> Result<FrameStats> {
        self.gpu_stats()
    }

    fn depth_field(&self, grid: &GridSpec) -> Result<Vec<f64>> {
        let probed = self.probe_points(&cell_centres(grid))?;
        Ok(probed.iter().map(|r| r[0] as f64).collect())
    }

    fn speed_field(&self, grid: &GridSpec) -> Result<Vec<f64>> {
        let probed = self.probe_points(&cell_centres(grid))?;
        Ok(probed.iter().map(|r| r[1] as f64).collect())
    }

    fn depth_at(&self, points: &[DVec2]) -> Result<Vec<f64>> {
        let probed = self.probe_points(points)?;
        Ok(probed.iter().map(|r| r[0] as f64).collect())
    }

    fn snapshot(&self) -> Result<Snapshot> {
        let p = self.download()?;
        Ok(Snapshot {
            airborne: p.z.iter().map(|z| !z.is_nan()).collect(),
            id: p.id,
            pos: p.pos,
            vel: p.vel,
            mass: p.mass,
            rho: p.rho,
            h: p.h,
        })
    }

    fn save_state(&self) -> Result<Vec<u8>> {
        let particles = self.download()?;
        let prm = &self.params.sim;
        let hmax = sheet_hmax(&particles, prm.h0 as f64);
        // The points drawn ahead for the device are part of the state: a resumed run must
        // emit exactly these before it draws new ones.
        let state =
            SolverState::capture(self.clock, grid_cell(hmax, prm), &self.emitter, particles);
        Ok(codec::encode(&state))
    }

    fn device_particles(&self) -> Option<crate::backend::DeviceParticles> {
        if self.ctx.render_unfit.is_some() {
            return None;
        }
        let s = &self.res.sets[self.parity];
        Some(crate::backend::DeviceParticles {
            ctx: self.ctx.clone(),
            pv: s.pv.clone(),
            mr: s.mr.clone(),
            count: self.n_alive,
        })
    }

    fn device_readbacks(&self) -> Option<Readbacks> {
        let stepping = self.batch_readbacks.load(Ordering::Relaxed);
        Some(Readbacks {
            stepping,
            outputs: self.readbacks() - stepping,
        })
    }

    fn load_state(&mut self, bytes: &[u8]) -> std::result::Result<(), String> {
        let s = codec::decode(bytes, self.emitter.inflows.len())?;
        let (clock, _, particles) = s.release(&mut self.emitter);
        self.clock = clock;
        self.upload(&particles).map_err(|e| e.to_string())
    }
}
