//! The GPU backend: the whole model resident on the device (DESIGN §5).
//!
//! The host records batches of steps into one command buffer (at most 64 steps and 8 Mi
//! particle-steps, so stops and pauses are answered within bounded work); each step is
//! `step_begin → kick_drift → emit → sort (count, scan, scatter, reorder) → density → forces →
//! kick`, with dt, the grid size, emission, removal and the finiteness checks decided on the
//! device. After a batch the host reads back the control block, the batch's dt record and the
//! emission records (a few hundred bytes): that is the only traffic while stepping, counted by
//! [`Backend::device_readbacks`]. Statistics, probes and downloads happen per output frame.
//!
//! The initial state, the emission sampler (points drawn ahead on the host with the CPU
//! backend's random stream, queued on the device) and the checkpoint format are the CPU
//! backend's own, so a checkpoint of one backend resumes on the other.

use super::context::GpuContext;
use super::density::DensityPass;
use super::emit::{self, EmitLayout, EmitPass};
use super::forces::ForcesPass;
use super::integrate::IntegratePass;
use super::probe::ProbePass;
use super::resident::{
    feature_constants, BatchHeader, Control, Features, Layouts, Resident, Sizes, StaticData,
    StepParams, HIST_BINS, HIST_LO, HIST_PER_OCTAVE, MAX_DIM, N_ITEMS_OFFSET, STAT_QUANTITIES,
    STORAGE, T_BASE_OFFSET,
};
use super::sort::SortPass;
use super::stats::StatsPass;
use crate::backend::{Backend, FrameStats, Instability, Readbacks, Snapshot};
use crate::cpu::grid::NeighbourGrid;
use crate::cpu::{Clock, CpuBackend, Particles};
use crate::error::{Error, Result};
use crate::scene::region::Region;
use crate::scene::{GridSpec, Scene};
use glam::DVec2;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;

const SHEET: f32 = -3.0e38;
/// Most particle-steps in one batch (1M particles: 8 steps per batch).
const BATCH_WORK: f64 = 8.0 * 1024.0 * 1024.0;
/// Grid cells per search radius (`REACH` in common.wgsl).
const GRID_REACH: u32 = 2;

struct Passes {
    sort: SortPass,
    density: DensityPass,
    forces: ForcesPass,
    integrate: IntegratePass,
    stats: StatsPass,
    probe: ProbePass,
    emit: EmitPass,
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
    /// Initial state, emission and the checkpoint codec (holds no particles between calls).
    host: Mutex<CpuBackend>,
    params: StepParams,
    terrain: Vec<[f32; 2]>,
    boundary: Vec<[f32; 4]>,
    boundary_start: Vec<u32>,
    geo: Vec<[f32; 4]>,
    emit_table: Vec<u32>,
    emit_layout: EmitLayout,
    /// Emission points drawn ahead on the host, per inflow (the device takes them in order).
    queues: Vec<VecDeque<DVec2>>,
    /// Per queue: points written to its device ring and points the device has taken, both
    /// counted since the last upload. The host queue holds the `written − taken` untaken
    /// points and any drawn since; only those past `written` are uploaded.
    written: Vec<u32>,
    taken: Vec<u32>,
    /// Particle volume of each inflow.
    inflow_vp: Vec<f64>,
    /// Most particles one step can emit.
    emission_per_step: u32,
    /// The device's emission and removal counters restart at every upload; these are their
    /// values at the last batch, so the clock adds only each batch's increment (the same sums
    /// in the same order whether or not the run was resumed in between, so a resumed ledger is
    /// bit-identical too).
    emitted_seen: Vec<u32>,
    removed_seen: u32,
    removed_units_seen: u64,
    /// Which buffer set holds the current state.
    parity: usize,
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

/// Shapes in the layout of common.wgsl's `geo` table: headers, then vertices.
fn geometry(groups: &[Vec<(&Region, f64)>]) -> (Vec<[f32; 4]>, Vec<(u32, u32)>) {
    let shapes: Vec<(&Region, f64)> = groups.iter().flatten().copied().collect();
    let mut head = Vec::new();
    let mut verts: Vec<[f32; 4]> = Vec::new();
    let base = 3 * shapes.len();
    for (r, value) in &shapes {
        let (lo, hi) = r.bbox();
        let (kind, first, count, q) = match r {
            Region::Rect { min, max } => (0.0, 0, 0, f32x4(min.x, min.y, max.x, max.y)),
            Region::Circle { center, radius } => {
                (1.0, 0, 0, f32x4(center.x, center.y, *radius, 0.0))
            }
            Region::Polygon(v) => {
                let first = base + verts.len();
                verts.extend(v.iter().map(|p| f32x4(p.x, p.y, 0.0, 0.0)));
                (2.0, first, v.len(), [0.0; 4])
            }
        };
        head.push([kind, first as f32, count as f32, *value as f32]);
        head.push(f32x4(lo.x, lo.y, hi.x, hi.y));
        head.push(q);
    }
    head.extend(verts);
    let mut ranges = Vec::new();
    let mut at = 0u32;
    for g in groups {
        ranges.push((at, g.len() as u32));
        at += g.len() as u32;
    }
    (head, ranges)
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

    pub fn with_context(ctx: GpuContext, scene: &Scene) -> Result<GpuBackend> {
        let mut host = CpuBackend::new(scene);
        let parts = host.take_particles();
        let prm = *host.params();
        let tf = host.terrain();
        let terrain: Vec<[f32; 2]> =
            tf.z.iter()
                .zip(&tf.nodata)
                .map(|(z, nd)| [*z as f32, if *nd { 1.0 } else { 0.0 }])
                .collect();
        let (tnx, tny, tdx, tdy, has_nodata) =
            (tf.nx as u32, tf.ny as u32, tf.dx, tf.dy, tf.has_nodata());
        let hmax = prm.h_max as f64;
        let (bpos, bvol) = host.boundary();
        let (lo, hi) = (
            DVec2::splat(-hmax),
            DVec2::new(prm.width as f64 + hmax, prm.height as f64 + hmax),
        );
        let bgrid = NeighbourGrid::build(bpos, hmax, lo, hi);
        let (_, _, bnx, bny, bstart, bitems) = bgrid.raw();
        let boundary: Vec<[f32; 4]> = bitems
            .iter()
            .map(|&k| {
                let p = bpos[k as usize];
                f32x4(p.x, p.y, bvol[k as usize], 0.0)
            })
            .collect();
        let boundary_start = bstart.to_vec();
        let (obstacles, outflows, zones) = host.regions();
        let (geo, ranges) = geometry(&[
            obstacles.iter().map(|r| (r, 0.0)).collect(),
            outflows.iter().map(|r| (r, 0.0)).collect(),
            zones.iter().map(|(r, n)| (r, *n)).collect(),
        ]);
        let features = Features {
            kernel: prm.kernel,
            smoothing: prm.smoothing,
            pressure: prm.pressure,
            bed: prm.bed,
            viscosity: prm.viscosity,
            boundary: !boundary.is_empty(),
            restraint: prm.restraint_on != 0,
            friction: prm.friction_on != 0,
            geometry: !obstacles.is_empty() || !outflows.is_empty(),
            zones: !zones.is_empty(),
            airborne: parts.z.iter().any(|z| !z.is_nan()),
            nodata: has_nodata,
            closed_edges: prm.open_edges != 15,
        };
        let dx = host.spacing();
        let rw = prm.water_density as f64;
        // Room for the water the inflows will add by the scene's end.
        let end = scene.spec.time.end;
        let mut expected = parts.len() as f64;
        let mut max_mass = parts.mass.iter().copied().fold(0.0, f64::max);
        for f in &scene.inflows {
            let vp = f.emit_depth * dx * dx;
            expected += 1.1 * f.hydrograph.volume(0.0, end) / vp;
            max_mass = max_mass.max(rw * vp);
        }
        let capacity = (expected.ceil() as u64 + 256).min(u32::MAX as u64 / 2) as u32;
        let (fixed_dt, substep) = host.dt_rule();
        let h0 = prm.h0 as f64 / GRID_REACH as f64;
        let max_cells = ((prm.width as f64 / h0).ceil().max(1.0)
            * (prm.height as f64 / h0).ceil().max(1.0)) as u64;
        if max_cells > u32::MAX as u64 / 4 {
            return Err(Error::bad(format!(
                "the neighbour grid would have {max_cells} cells (domain / h0); the GPU backend supports {}",
                u32::MAX / 4
            )));
        }
        let batch_max = 64;
        // Room in each emission queue for several batches of the largest inflow.
        let rate = host.emission_rate().max(1e-12);
        let dt_guess = prm.cfl as f64 / rate;
        let queue_capacity = scene
            .inflows
            .iter()
            .map(|f| {
                let per_step = f.hydrograph.max() * dt_guess / (f.emit_depth * dx * dx);
                (8.0 * batch_max as f64 * per_step).ceil() as usize
            })
            .fold(1024, usize::max)
            .min(1 << 20);
        let (emit_table, emit_layout) =
            emit::table(&scene.inflows, &host.inflow_pending(), dx, queue_capacity);
        let inflow_vp: Vec<f64> = scene
            .inflows
            .iter()
            .map(|f| f.emit_depth * dx * dx)
            .collect();
        let emission_per_step = scene
            .inflows
            .iter()
            .zip(&inflow_vp)
            .map(|(f, vp)| (f.hydrograph.max() * dt_guess / vp).ceil() as u64 + 2)
            .sum::<u64>()
            .min(u32::MAX as u64 / 4) as u32;
        let params = StepParams {
            sim: prm,
            tnx,
            tny,
            tdx: tdx as f32,
            tdy: tdy as f32,
            bnx: bnx as u32,
            bny: bny as u32,
            bcell: hmax as f32,
            borigin_x: lo.x as f32,
            borigin_y: lo.y as f32,
            obst_first: ranges[0].0,
            obst_count: ranges[0].1,
            out_first: ranges[1].0,
            out_count: ranges[1].1,
            zone_first: ranges[2].0,
            zone_count: ranges[2].1,
            fixed_dt: fixed_dt.unwrap_or(0.0) as f32,
            substep: substep as u32,
            rate_floor: host.emission_rate() as f32,
            max_cells: max_cells as u32,
            mass_unit: (max_mass.max(1e-30) / (1u64 << 24) as f64) as f32,
            spacing2: (dx * dx) as f32,
            n_items: 0,
            n_inflows: scene.inflows.len() as u32,
            capacity,
            pad: 0,
        };
        let sizes = Sizes {
            capacity,
            max_cells: max_cells as u32,
            batch: batch_max,
            terrain_cells: terrain.len() as u32,
            boundary: boundary.len() as u32,
            boundary_cells: (bnx * bny) as u32,
            geo: geo.len() as u32,
            emit_words: emit_layout.words as u32,
        };
        let layouts = Layouts::new(&ctx)?;
        let res = Resident::new(
            &ctx,
            &layouts,
            sizes,
            &params,
            &StaticData {
                terrain: &terrain,
                boundary: &boundary,
                boundary_start: &boundary_start,
                geo: &geo,
                emit: &emit_table,
            },
        )?;
        let c = feature_constants(&features);
        let passes = Passes {
            sort: SortPass::new(&ctx, &layouts, &c)?,
            density: DensityPass::new(&ctx, &layouts, &c)?,
            forces: ForcesPass::new(&ctx, &layouts, &c)?,
            integrate: IntegratePass::new(&ctx, &layouts, &c)?,
            stats: StatsPass::new(&ctx, &layouts, &c)?,
            probe: ProbePass::new(&ctx, &layouts, &c)?,
            emit: EmitPass::new(&ctx, &layouts, &c)?,
        };
        let mut clock = host.clock();
        // The ledger starts from the masses the device holds (f32).
        // (+ 0.0: an empty sum is −0.0, which would read oddly in run.json.)
        clock.vol_initial = parts.mass.iter().map(|&m| m as f32 as f64).sum::<f64>() / rw + 0.0;
        let mut b = GpuBackend {
            ctx,
            layouts,
            res,
            passes,
            host: Mutex::new(host),
            params,
            terrain,
            boundary,
            boundary_start,
            geo,
            queues: vec![VecDeque::new(); scene.inflows.len()],
            written: vec![0; scene.inflows.len()],
            taken: vec![0; scene.inflows.len()],
            emit_table,
            emit_layout,
            inflow_vp,
            emission_per_step,
            emitted_seen: vec![0; scene.inflows.len()],
            removed_seen: 0,
            removed_units_seen: 0,
            parity: 0,
            n_alive: 0,
            n_sheet: 0,
            clock,
            batch_max,
            readbacks: AtomicU64::new(0),
            batch_readbacks: AtomicU64::new(0),
            stepping: AtomicBool::new(false),
            fail_readbacks_from: AtomicU64::new(u64::MAX),
            probe: Mutex::new(None),
            fault: Mutex::new(None),
        };
        b.upload(&parts)?;
        Ok(b)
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

    /// Bytes of GPU memory the resident buffers take, and per particle slot.
    pub fn memory(&self) -> (u64, f64) {
        let total = self.res.sizes.total_bytes();
        (total, total as f64 / self.res.sizes.capacity.max(1) as f64)
    }

    /// Submits `enc` with copies of `(buffer, offset, bytes)` appended and returns their bytes.
    fn finish_and_read(
        &self,
        mut enc: wgpu::CommandEncoder,
        copies: &[(&wgpu::Buffer, u64, u64)],
    ) -> Result<Vec<Vec<u8>>> {
        if self.readbacks() >= self.fail_readbacks_from.load(Ordering::SeqCst) {
            return Err(Error::run(
                "cannot read the GPU back: injected readback failure (test)",
            ));
        }
        let total: u64 = copies.iter().map(|c| c.2.next_multiple_of(4)).sum();
        let staging = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: total.max(16),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut at = 0;
        let mut spans = Vec::new();
        for &(buf, off, n) in copies {
            let n4 = n.next_multiple_of(4);
            if n4 > 0 {
                enc.copy_buffer_to_buffer(buf, off, &staging, at, n4);
            }
            spans.push((at, n));
            at += n4;
        }
        let scope = self
            .ctx
            .device
            .push_error_scope(wgpu::ErrorFilter::Validation);
        self.ctx.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::run(format!("GPU validation error: {e}")));
        }
        let slice = staging.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        self.ctx
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(|e| Error::run(format!("GPU device lost or timed out: {e}")))?;
        self.readbacks.fetch_add(1, Ordering::Relaxed);
        if self.stepping.load(Ordering::Relaxed) {
            self.batch_readbacks.fetch_add(1, Ordering::Relaxed);
        }
        let data = slice
            .get_mapped_range()
            .map_err(|e| Error::run(format!("cannot read the GPU back: {e}")))?;
        let out = spans
            .iter()
            .map(|&(a, n)| data[a as usize..(a + n) as usize].to_vec())
            .collect();
        drop(data);
        staging.unmap();
        Ok(out)
    }

    fn encoder(&self) -> wgpu::CommandEncoder {
        self.ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("freshet"),
            })
    }

    fn read_control(&self, enc: wgpu::CommandEncoder, dts: u32) -> Result<(Control, Vec<f32>)> {
        let out = self.finish_and_read(
            enc,
            &[
                (&self.res.ctl, 0, std::mem::size_of::<Control>() as u64),
                (&self.res.dts, 0, 4 * dts as u64),
            ],
        )?;
        Ok((
            bytemuck::pod_read_unaligned(&out[0]),
            bytemuck::pod_collect_to_vec(&out[1]),
        ))
    }

    /// Makes room for `n` particles, rebuilding the buffers (and keeping the state) if needed.
    fn reserve(&mut self, n: usize) -> Result<()> {
        if n <= self.res.sizes.capacity as usize {
            return Ok(());
        }
        let parts = self.download()?;
        self.reallocate(n)?;
        self.upload(&parts)
    }

    /// New buffers with room for twice `n` particles (the state is not kept).
    fn reallocate(&mut self, n: usize) -> Result<()> {
        let mut sizes = self.res.sizes;
        sizes.capacity = (n as u64 * 2).min(u32::MAX as u64 / 2) as u32;
        self.params.capacity = sizes.capacity;
        self.res = Resident::new(
            &self.ctx,
            &self.layouts,
            sizes,
            &self.params,
            &StaticData {
                terrain: &self.terrain,
                boundary: &self.boundary,
                boundary_start: &self.boundary_start,
                geo: &self.geo,
                emit: &self.emit_table,
            },
        )?;
        *self.probe.lock().expect("probe lock") = None;
        Ok(())
    }

    fn write_particles(&self, set: usize, at: u32, parts: &Particles) {
        let q = &self.ctx.queue;
        let s = &self.res.sets[set];
        let n = parts.len();
        let mut pv = Vec::with_capacity(n);
        let mut mr = Vec::with_capacity(n);
        let mut pz = Vec::with_capacity(n);
        let mut ax = Vec::with_capacity(n);
        for i in 0..n {
            let (p, v, pr, a) = (parts.pos[i], parts.vel[i], parts.prev[i], parts.acc[i]);
            pv.push(f32x4(p.x, p.y, v.x, v.y));
            mr.push(f32x4(
                parts.mass[i],
                parts.rho[i],
                parts.h[i],
                parts.omega[i],
            ));
            let z = if parts.z[i].is_nan() {
                SHEET
            } else {
                parts.z[i] as f32
            };
            pz.push([pr.x as f32, pr.y as f32, z, parts.vz[i] as f32]);
            ax.push(f32x4(a.x, a.y, parts.restraint[i], 0.0));
        }
        let off = 16 * at as u64;
        q.write_buffer(&s.pv, off, bytemuck::cast_slice(&pv));
        q.write_buffer(&s.mr, off, bytemuck::cast_slice(&mr));
        q.write_buffer(&s.pz, off, bytemuck::cast_slice(&pz));
        q.write_buffer(&s.ax, off, bytemuck::cast_slice(&ax));
        q.write_buffer(&s.ids, 4 * at as u64, bytemuck::cast_slice(&parts.id));
    }

    /// Replaces the device state with `parts` (any order) and sorts it once.
    fn upload(&mut self, parts: &Particles) -> Result<()> {
        let n = parts.len();
        if n > self.res.sizes.capacity as usize {
            self.reallocate(n)?;
        }
        self.write_particles(0, 0, parts);
        let prm = &self.params.sim;
        let hmax = (0..n)
            .filter(|&i| parts.z[i].is_nan())
            .map(|i| parts.h[i])
            .fold(prm.h0 as f64, f64::max) as f32;
        let cell = (1.25 * hmax).clamp(prm.h0, prm.h_max) / GRID_REACH as f32;
        let nx = ((prm.width / cell).ceil() as u32).max(1);
        let ny = ((prm.height / cell).ceil() as u32).max(1);
        let ctl = Control {
            batch: BatchHeader {
                active: 1,
                n_alive: n as u32,
                ..Default::default()
            },
            n_prev: n as u32,
            cell,
            nx,
            ny,
            ncells: nx * ny,
            nblocks: (nx * ny + 2).div_ceil(256),
            accdt_bits: f32::MAX.to_bits(),
            hmax_bits: hmax.to_bits(),
            next_id: self.host.get_mut().expect("host lock").next_id(),
            ..Default::default()
        };
        self.ctx
            .queue
            .write_buffer(&self.res.ctl, 0, bytemuck::bytes_of(&ctl));
        // Emission records: pending volume as the host has it; counters and queues restart.
        let pending = self.host.get_mut().expect("host lock").inflow_pending();
        for (k, p) in pending.iter().enumerate() {
            let at = 4 * (emit::RECORD * k) as u64;
            self.ctx
                .queue
                .write_buffer(&self.res.emit, at, &(*p as f32).to_bits().to_le_bytes());
            self.ctx.queue.write_buffer(
                &self.res.emit,
                at + 4 * 9,
                bytemuck::cast_slice(&[0u32; 3]),
            );
            self.written[k] = 0;
            self.taken[k] = 0;
        }
        // Sort once (set 0 → set 1) and prime the dt reductions with a kick of length 0.
        let mut enc = self.encoder();
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("upload"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &self.res.groups[0], &[]);
            self.passes
                .sort
                .record(&mut pass, &self.res, n as u32, MAX_DIM);
            pass.set_bind_group(0, &self.res.groups[1], &[]);
            self.passes
                .integrate
                .record_end(&mut pass, n as u32, MAX_DIM);
        }
        let (c, _) = self.read_control(enc, 0)?;
        self.parity = 1;
        self.n_alive = c.batch.n_alive;
        self.n_sheet = c.batch.n_sheet;
        self.emitted_seen.fill(0);
        self.removed_seen = 0;
        self.removed_units_seen = 0;
        Ok(())
    }

    /// Tops up every emission queue on the device with points drawn on the host, and makes
    /// room for the particles they may become. Returns the number of queued points.
    fn refill_queues(&mut self) -> Result<u32> {
        if self.queues.is_empty() {
            return Ok(0);
        }
        let cap = self.emit_layout.queue_capacity;
        {
            let host = self.host.get_mut().expect("host lock");
            for (f, q) in self.queues.iter_mut().enumerate() {
                while q.len() < cap {
                    match host.sample_emission_point(f) {
                        Some(p) => q.push_back(p),
                        None => break,
                    }
                }
            }
        }
        let total: usize = self.queues.iter().map(|q| q.len()).sum();
        self.reserve(self.n_alive as usize + total)?;
        for (f, q) in self.queues.iter().enumerate() {
            // Only the points past what the ring already holds go up, each in its ring slot.
            let on_device = (self.written[f] - self.taken[f]) as usize;
            if q.len() == on_device {
                continue;
            }
            let first = self.emit_layout.queue_first[f] as u64;
            let queue = &self.ctx.queue;
            for (k, p) in q.iter().enumerate().skip(on_device) {
                let slot = (self.taken[f] as u64 + k as u64) % cap as u64;
                let xy = [p.x as f32, p.y as f32];
                queue.write_buffer(
                    &self.res.emit,
                    4 * (first + 2 * slot),
                    bytemuck::cast_slice(&xy),
                );
            }
            self.written[f] = self.taken[f] + q.len() as u32;
            let at = 4 * (emit::RECORD * f) as u64;
            queue.write_buffer(&self.res.emit, at + 4 * 9, &self.written[f].to_le_bytes());
        }
        Ok(total as u32)
    }

    /// Takes the emission records read back after a batch: consumed points leave the queues;
    /// pending volume, counts and the ledger's inflow follow the device.
    fn take_emission(&mut self, records: &[u32]) {
        let mut pending = Vec::new();
        for (f, q) in self.queues.iter_mut().enumerate() {
            let r = &records[emit::RECORD * f..emit::RECORD * (f + 1)];
            let taken = ((r[10] - self.taken[f]) as usize).min(q.len());
            q.drain(..taken);
            self.taken[f] = r[10];
            let new = r[11] - self.emitted_seen[f];
            self.emitted_seen[f] = r[11];
            self.clock.emitted += new as u64;
            self.clock.vol_in += new as f64 * self.inflow_vp[f];
            pending.push(f32::from_bits(r[0]) as f64);
        }
        self.host
            .get_mut()
            .expect("host lock")
            .set_inflow_pending(&pending);
    }

    /// Arms the control block for a batch of at most `budget` steps over `remaining` seconds.
    fn start_batch(&self, remaining: f64, budget: u32) {
        let header = BatchHeader {
            remaining: remaining as f32,
            dt: 0.0,
            active: 1,
            budget,
            taken: 0,
            landed: 0,
            n_alive: self.n_alive,
            n_sheet: self.n_sheet,
        };
        self.ctx
            .queue
            .write_buffer(&self.res.ctl, 0, bytemuck::bytes_of(&header));
    }

    /// Records one step; returns the parity after it.
    /// `n` bounds the live particles, `queued` the emission queues.
    fn record_step(
        &self,
        pass: &mut wgpu::ComputePass,
        parity: usize,
        n: u32,
        queued: u32,
    ) -> usize {
        let p = &self.passes;
        pass.set_bind_group(0, &self.res.groups[parity], &[]);
        p.integrate.record_begin(pass, n, MAX_DIM);
        if !self.queues.is_empty() {
            p.emit.record(pass);
        }
        let n = n + queued;
        p.sort.record(pass, &self.res, n, MAX_DIM);
        pass.set_bind_group(0, &self.res.groups[1 - parity], &[]);
        p.density.record(pass, n, MAX_DIM);
        p.forces.record(pass, n, MAX_DIM);
        p.integrate.record_end(pass, n, MAX_DIM);
        1 - parity
    }

    /// Runs one batch of at most `budget` steps towards `target`; returns the steps taken.
    fn batch(&mut self, target: f64, budget: u32) -> std::result::Result<u32, Instability> {
        let fail = |b: &Self, e: Error| Instability {
            step: b.clock.step,
            t: b.clock.t,
            particle: 0,
            quantity: "GPU device".into(),
            value: e.to_string(),
        };
        let queued = match self.refill_queues() {
            Ok(q) => q,
            Err(e) => return Err(fail(self, e)),
        };
        self.start_batch(target - self.clock.t, budget);
        self.ctx.queue.write_buffer(
            &self.res.ctl,
            T_BASE_OFFSET,
            bytemuck::cast_slice(&[self.clock.t as f32, 0.0]),
        );
        let mut enc = self.encoder();
        let mut parity = self.parity;
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("steps"),
                timestamp_writes: None,
            });
            // The dispatches cover what each step may emit: dt never exceeds C·h0/c_emit
            // (the emission-rate floor), so a step emits at most `per_step` particles.
            let per_step = queued.min(self.emission_per_step);
            let mut bound = self.n_alive;
            for _ in 0..budget {
                parity = self.record_step(&mut pass, parity, bound, per_step);
                bound = (bound + per_step).min(self.n_alive + queued);
            }
        }
        let records = (emit::RECORD * self.queues.len()) as u64;
        let out = self.finish_and_read(
            enc,
            &[
                (&self.res.ctl, 0, std::mem::size_of::<Control>() as u64),
                (&self.res.dts, 0, 4 * budget as u64),
                (&self.res.emit, 0, 4 * records),
            ],
        );
        let out = match out {
            Ok(x) => x,
            Err(e) => return Err(fail(self, e)),
        };
        let c: Control = bytemuck::pod_read_unaligned(&out[0]);
        let dts: Vec<f32> = bytemuck::pod_collect_to_vec(&out[1]);
        if records > 0 {
            let r: Vec<u32> = bytemuck::pod_collect_to_vec(&out[2]);
            self.take_emission(&r);
        }
        self.host
            .get_mut()
            .expect("host lock")
            .set_next_id(c.next_id);
        self.parity = parity;
        let step0 = self.clock.step;
        let t0 = self.clock.t;
        let taken = c.batch.taken.min(budget);
        for &dt in &dts[..taken as usize] {
            self.clock.t += dt as f64;
        }
        if c.batch.landed != 0 {
            self.clock.t = target;
        }
        self.clock.step += taken as u64;
        if taken > 0 {
            self.clock.dt_last = dts[taken as usize - 1] as f64;
            self.clock.cfl_last = c.cfl_last as f64;
        }
        self.n_alive = c.batch.n_alive;
        self.n_sheet = c.batch.n_sheet;
        self.clock.removed += (c.removed - self.removed_seen) as u64;
        self.removed_seen = c.removed;
        let units = ((c.removed_hi as u64) << 32) | c.removed_lo as u64;
        self.clock.vol_out += (units - self.removed_units_seen) as f64
            * self.params.mass_unit as f64
            / self.params.sim.water_density as f64;
        self.removed_units_seen = units;
        if c.err == 1 {
            return Err(Instability {
                step: self.clock.step,
                t: self.clock.t,
                particle: 0,
                quantity: "CFL bound (fixed dt too large)".into(),
                value: format!(
                    "dt = {} s > stable {:.4e} s; set time.substep = true or lower time.dt",
                    self.params.fixed_dt, c.stable
                ),
            });
        }
        if c.bad_count > 0 {
            let k = c.bad_step.clamp(1, taken.max(1)) as usize;
            let t_bad = t0
                + dts[..k.min(dts.len())]
                    .iter()
                    .map(|&d| d as f64)
                    .sum::<f64>();
            let (quantity, value) = match c.bad_kind {
                1 => ("position", format!("DVec2({}, {})", c.bad_x, c.bad_y)),
                2 => ("velocity", format!("DVec2({}, {}) m/s", c.bad_x, c.bad_y)),
                3 => ("density", format!("{} kg/m²", c.bad_x)),
                _ => ("smoothing length", format!("{}", c.bad_x)),
            };
            return Err(Instability {
                step: step0 + k as u64,
                t: t_bad,
                particle: c.bad_id,
                quantity: quantity.into(),
                value,
            });
        }
        Ok(taken)
    }

    /// Particles in id order (the CPU backend's order).
    fn download(&self) -> Result<Particles> {
        let n = self.n_alive as u64;
        let s = &self.res.sets[self.parity];
        let out = self.finish_and_read(
            self.encoder(),
            &[
                (&s.pv, 0, 16 * n),
                (&s.mr, 0, 16 * n),
                (&s.pz, 0, 16 * n),
                (&s.ax, 0, 16 * n),
                (&s.ids, 0, 4 * n),
            ],
        )?;
        let v4 = |b: &[u8]| bytemuck::pod_collect_to_vec::<u8, [f32; 4]>(b);
        let (pv, mr, pz, ax) = (v4(&out[0]), v4(&out[1]), v4(&out[2]), v4(&out[3]));
        let ids: Vec<u32> = bytemuck::pod_collect_to_vec(&out[4]);
        let mut idx: Vec<usize> = (0..n as usize).collect();
        idx.sort_by_key(|&i| ids[i]);
        let d2 = |a: f32, b: f32| DVec2::new(a as f64, b as f64);
        let mut p = Particles::default();
        for i in idx {
            p.id.push(ids[i]);
            p.pos.push(d2(pv[i][0], pv[i][1]));
            p.vel.push(d2(pv[i][2], pv[i][3]));
            p.prev.push(d2(pz[i][0], pz[i][1]));
            p.acc.push(d2(ax[i][0], ax[i][1]));
            p.mass.push(mr[i][0] as f64);
            p.rho.push(mr[i][1] as f64);
            p.h.push(mr[i][2] as f64);
            p.omega.push(mr[i][3] as f64);
            let z = pz[i][2];
            p.z.push(if z.abs() < 1e38 { z as f64 } else { f64::NAN });
            p.vz.push(pz[i][3] as f64);
            p.restraint.push(ax[i][2] as f64);
        }
        Ok(p)
    }

    /// (depth, speed) at points.
    fn probe_points(&self, pts: &[DVec2]) -> Result<Vec<[f32; 2]>> {
        if pts.is_empty() {
            return Ok(vec![]);
        }
        let mut guard = self.probe.lock().expect("probe lock");
        if guard.as_ref().is_none_or(|p| p.points < pts.len()) {
            let points = pts.len().next_power_of_two();
            let buf = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("probe"),
                size: 16 * points as u64,
                usage: STORAGE,
                mapped_at_creation: false,
            });
            let group = self
                .ctx
                .device
                .create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("probe"),
                    layout: &self.layouts.probe,
                    entries: &[wgpu::BindGroupEntry {
                        binding: 0,
                        resource: buf.as_entire_binding(),
                    }],
                });
            *guard = Some(ProbeBuffer { buf, group, points });
        }
        let pb = guard.as_ref().expect("probe buffer");
        let data: Vec<[f32; 4]> = pts.iter().map(|p| f32x4(p.x, p.y, 0.0, 0.0)).collect();
        let q = &self.ctx.queue;
        q.write_buffer(&pb.buf, 0, bytemuck::cast_slice(&data));
        q.write_buffer(
            &self.res.params,
            N_ITEMS_OFFSET,
            &(pts.len() as u32).to_le_bytes(),
        );
        let mut enc = self.encoder();
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("probe"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &self.res.groups[self.parity], &[]);
            pass.set_bind_group(1, &pb.group, &[]);
            self.passes
                .probe
                .record(&mut pass, pts.len() as u32, MAX_DIM);
        }
        let out = self.finish_and_read(enc, &[(&pb.buf, 0, 16 * pts.len() as u64)])?;
        let v: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&out[0]);
        Ok(v.iter().map(|r| [r[2], r[3]]).collect())
    }

    fn gpu_stats(&self) -> Result<FrameStats> {
        let n = self.n_alive;
        let records = StatsPass::records(n, MAX_DIM);
        self.ctx
            .queue
            .write_buffer(&self.res.params, N_ITEMS_OFFSET, &records.to_le_bytes());
        let mut enc = self.encoder();
        enc.clear_buffer(&self.res.hist, 0, None);
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("stats"),
                timestamp_writes: None,
            });
            pass.set_bind_group(0, &self.res.groups[self.parity], &[]);
            self.passes.stats.record(&mut pass, n, MAX_DIM);
        }
        let nq = STAT_QUANTITIES as u64;
        let out = self.finish_and_read(
            enc,
            &[
                (&self.res.partials, 4 * nq * records as u64, 4 * nq),
                (&self.res.hist, 0, 4 * HIST_BINS as u64),
                (&self.res.sets[self.parity].mr, 0, 16),
            ],
        )?;
        let q: Vec<f32> = bytemuck::pod_collect_to_vec(&out[0]);
        let hist: Vec<u32> = bytemuck::pod_collect_to_vec(&out[1]);
        let rho_ref = bytemuck::pod_collect_to_vec::<u8, f32>(&out[2])[1] as f64;
        let q: Vec<f64> = q.iter().map(|&x| x as f64).collect();
        let c = &self.clock;
        let rw = self.params.sim.water_density as f64;
        let mut st = FrameStats {
            t: c.t,
            step: c.step,
            dt: c.dt_last,
            cfl: c.cfl_last,
            emitted: c.emitted,
            removed: c.removed,
            volume_initial: c.vol_initial,
            volume_in: c.vol_in,
            volume_out: c.vol_out,
            nan_count: q[0] as u64,
            active: q[1] as u64,
            airborne: q[2] as u64,
            energy: q[3],
            max_speed: q[4],
            ..Default::default()
        };
        let nwet = q[5];
        if nwet > 0.0 {
            let d = q[6] / nwet;
            let mean = rho_ref + d;
            st.density_spread = (q[7] / nwet - d * d).max(0.0).sqrt() / mean;
            st.restraint_mean = q[8] / nwet;
            st.restraint_max = q[9];
            st.rho_ratio_min = q[10];
            st.rho_ratio_max = q[11];
            let rank = ((nwet - 1.0) * 0.99).round() as u64;
            let mut seen = 0u64;
            for (b, &count) in hist.iter().enumerate() {
                seen += count as u64;
                if seen > rank {
                    st.p99_speed = if b == 0 {
                        0.0
                    } else {
                        2f64.powf((b as f64 - 0.5) / HIST_PER_OCTAVE + HIST_LO)
                    };
                    break;
                }
            }
        }
        if st.active > 0 {
            st.neighbours_min = q[12] as u32;
            st.neighbours_max = q[13] as u32;
            st.neighbours_mean = q[14] / st.active as f64;
        }
        st.volume = q[15] / rw;
        let expected = c.vol_initial + c.vol_in - c.vol_out;
        st.ledger_error = (st.volume - expected).abs() / (c.vol_initial + c.vol_in).max(1e-300);
        Ok(st)
    }

    /// Wall-clock milliseconds per step of each pass group, each repeated `reps` times alone
    /// (with a device sync around each group). The state is left as it was.
    pub fn profile(&mut self, reps: u32) -> Result<Vec<(&'static str, f64)>> {
        let n = self.n_alive;
        self.start_batch(0.0, 0);
        let p = self.parity;
        let mut out = Vec::new();
        type Rec<'a> = Box<dyn Fn(&mut wgpu::ComputePass) + 'a>;
        let groups: Vec<(&'static str, u32, Rec)> = vec![
            (
                "sort + reorder",
                2,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    // Twice, so the state returns to its buffer set.
                    for k in [p, 1 - p] {
                        pass.set_bind_group(0, &self.res.groups[k], &[]);
                        self.passes.sort.record(pass, &self.res, n, MAX_DIM);
                    }
                }),
            ),
            (
                "density",
                1,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    pass.set_bind_group(0, &self.res.groups[p], &[]);
                    self.passes.density.record(pass, n, MAX_DIM);
                }),
            ),
            (
                "forces",
                1,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    pass.set_bind_group(0, &self.res.groups[p], &[]);
                    self.passes.forces.record(pass, n, MAX_DIM);
                }),
            ),
            (
                "integrate (kicks, drift)",
                1,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    pass.set_bind_group(0, &self.res.groups[p], &[]);
                    self.passes.integrate.record_end(pass, n, MAX_DIM);
                }),
            ),
        ];
        for (name, per, rec) in &groups {
            // Warm up, then time.
            for timed in [false, true] {
                let t0 = std::time::Instant::now();
                let mut enc = self.encoder();
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some(name),
                        timestamp_writes: None,
                    });
                    for _ in 0..(if timed { reps } else { 1 }) {
                        rec(&mut pass);
                    }
                }
                self.finish_and_read(enc, &[(&self.res.ctl, 0, 16)])?;
                if timed {
                    let ms = t0.elapsed().as_secs_f64() * 1e3 / (reps * per) as f64;
                    out.push((*name, ms * *per as f64));
                }
            }
        }
        drop(groups);
        self.ctx
            .queue
            .write_buffer(&self.res.ctl, 8, &0u32.to_le_bytes());
        Ok(out)
    }
}

impl Backend for GpuBackend {
    fn name(&self) -> String {
        format!("gpu ({})", self.ctx.describe())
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
        let parts = self.download()?;
        let mut host = self.host.lock().expect("host lock");
        host.set_particles(parts);
        host.set_clock(self.clock);
        // The points drawn ahead for the device are part of the state: a resumed run must
        // emit exactly these before it draws new ones.
        host.set_emission_queues(&self.queues);
        let bytes = host.save_state();
        host.take_particles();
        host.set_emission_queues(&vec![VecDeque::new(); self.queues.len()]);
        bytes
    }

    fn device_readbacks(&self) -> Option<Readbacks> {
        let stepping = self.batch_readbacks.load(Ordering::Relaxed);
        Some(Readbacks {
            stepping,
            outputs: self.readbacks() - stepping,
        })
    }

    fn load_state(&mut self, bytes: &[u8]) -> std::result::Result<(), String> {
        let parts = {
            let host = self.host.get_mut().expect("host lock");
            host.load_state(bytes)?;
            self.clock = host.clock();
            host.take_particles()
        };
        // The points the checkpointed run had drawn ahead come back first (the host's random
        // stream continues after them).
        self.queues = self
            .host
            .get_mut()
            .expect("host lock")
            .take_emission_queues();
        self.upload(&parts).map_err(|e| e.to_string())
    }
}
