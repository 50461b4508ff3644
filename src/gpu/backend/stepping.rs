//! Stepping: uploads, capacity, the emission queues, and batches of steps recorded into one
//! command buffer with one readback at the end.

use super::*;

impl GpuBackend {
    /// Makes room for `n` particles, rebuilding the buffers (and keeping the state) if needed.
    pub(super) fn reserve(&mut self, n: usize) -> Result<()> {
        if n <= self.res.sizes.capacity as usize {
            return Ok(());
        }
        let parts = self.download()?;
        self.reallocate(n)?;
        self.upload(&parts)
    }

    /// New buffers with room for twice `n` particles (the state is not kept).
    pub(super) fn reallocate(&mut self, n: usize) -> Result<()> {
        let mut sizes = self.res.sizes;
        sizes.capacity = (n as u64 * 2).min(u32::MAX as u64 / 2) as u32;
        self.params.capacity = sizes.capacity;
        self.res = Resident::new(
            &self.ctx,
            &self.layouts,
            sizes,
            &self.params,
            &self.tables.data(&self.emission.table),
        )?;
        *self.probe.lock().expect("probe lock") = None;
        Ok(())
    }

    pub(super) fn write_particles(&self, set: usize, at: u32, parts: &Particles) {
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
            // pz.w: the vertical speed in the air, the rest level on the sheet (UNSET_LEVEL
            // until its first forces pass there).
            let w = if !parts.z[i].is_nan() {
                parts.vz[i] as f32
            } else if parts.rest_level[i].is_nan() {
                UNSET_LEVEL
            } else {
                parts.rest_level[i] as f32
            };
            pz.push([pr.x as f32, pr.y as f32, z, w]);
            ax.push(f32x4(a.x, a.y, parts.restraint[i], parts.area[i]));
        }
        let off = 16 * at as u64;
        q.write_buffer(&s.pv, off, bytemuck::cast_slice(&pv));
        q.write_buffer(&s.mr, off, bytemuck::cast_slice(&mr));
        q.write_buffer(&s.pz, off, bytemuck::cast_slice(&pz));
        q.write_buffer(&s.ax, off, bytemuck::cast_slice(&ax));
        q.write_buffer(&s.ids, 4 * at as u64, bytemuck::cast_slice(&parts.id));
    }

    /// Raises `Clock::peak_speed` to the device's fastest sheet particle since the upload.
    fn take_peak_speed(&mut self, c: &Control) {
        let device = f32::from_bits(c.peak_bits) as f64;
        self.clock.peak_speed = self.clock.peak_speed.max(device);
    }

    /// Replaces the device state with `parts` (any order) and sorts it once.
    pub(super) fn upload(&mut self, parts: &Particles) -> Result<()> {
        let n = parts.len();
        if n > self.res.sizes.capacity as usize {
            self.reallocate(n)?;
        }
        self.write_particles(0, 0, parts);
        let prm = &self.params.sim;
        let hmax = sheet_hmax(parts, prm.h0 as f64);
        let cell = grid_cell(hmax, prm) as f32 / GRID_REACH as f32;
        let hmax = hmax as f32;
        let nx = ((prm.width / cell).ceil() as u32).max(1);
        let ny = ((prm.height / cell).ceil() as u32).max(1);
        let mut h_hist = [0u32; GRID_H_BINS];
        for i in (0..n).filter(|&i| parts.on_sheet(i)) {
            h_hist[h_octaves(parts.h[i] as f32, prm.h_max)] += 1;
        }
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
            reach: GRID_REACH as i32,
            max_reach: self.max_reach,
            h_hist,
            next_id: self.clock.next_id,
            lo_x: EMPTY_BOUNDS.0,
            lo_y: EMPTY_BOUNDS.0,
            hi_x: EMPTY_BOUNDS.1,
            hi_y: EMPTY_BOUNDS.1,
            ..Default::default()
        };
        self.ctx
            .queue
            .write_buffer(&self.res.ctl, 0, bytemuck::bytes_of(&ctl));
        // Emission records: pending volume as the host has it; counters and queues restart.
        for (k, p) in self.emitter.pending.iter().enumerate() {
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
            self.passes.sort.record(
                &mut pass,
                self.res.bind(0),
                &self.res,
                n as u32,
                u32::MAX,
                MAX_DIM,
            );
            self.passes
                .integrate
                .record_end(&mut pass, self.res.bind(1), n as u32, MAX_DIM);
        }
        let (c, _) = self.read_control(enc, 0)?;
        self.take_peak_speed(&c);
        self.grid_cells = grid_cells_after(&c);
        self.parity = 1;
        self.n_alive = c.batch.n_alive;
        self.n_sheet = c.batch.n_sheet;
        self.emitted_seen.fill(0);
        self.removed_seen = 0;
        self.merged_seen = 0;
        self.removed_units_seen = 0;
        Ok(())
    }

    /// Tops up every emission queue on the device with points drawn on the host, and makes
    /// room for the particles they may become. Returns the number of queued points.
    pub(super) fn refill_queues(&mut self) -> Result<u32> {
        if self.emitter.inflows.is_empty() {
            return Ok(0);
        }
        let cap = self.emission.layout.queue_capacity;
        let e = &mut self.emitter;
        for f in 0..e.inflows.len() {
            while e.queued[f].len() < cap {
                match e.draw(f) {
                    Some(p) => e.queued[f].push_back(p),
                    None => break,
                }
            }
        }
        let total: usize = e.queued.iter().map(|q| q.len()).sum();
        self.reserve(self.n_alive as usize + total)?;
        for f in 0..self.emitter.inflows.len() {
            self.rebase_ring(f, cap as u32);
            let q = &self.emitter.queued[f];
            // Only the points past what the ring already holds go up, in at most two runs of
            // slots (the ring wraps once at most).
            let on_device = (self.written[f] - self.taken[f]) as usize;
            if q.len() == on_device {
                continue;
            }
            let first = self.emission.layout.queue_first[f] as u64;
            let start = (self.written[f] as usize) % cap;
            let new: Vec<f32> = q
                .iter()
                .skip(on_device)
                .flat_map(|p| [p.x as f32, p.y as f32])
                .collect();
            let before_wrap = (2 * (cap - start)).min(new.len());
            let queue = &self.ctx.queue;
            let at_slot = |slot: usize| 4 * (first + 2 * slot as u64);
            queue.write_buffer(
                &self.res.emit,
                at_slot(start),
                bytemuck::cast_slice(&new[..before_wrap]),
            );
            if before_wrap < new.len() {
                queue.write_buffer(
                    &self.res.emit,
                    at_slot(0),
                    bytemuck::cast_slice(&new[before_wrap..]),
                );
            }
            self.written[f] = self.taken[f] + q.len() as u32;
            let at = 4 * (emit::RECORD * f) as u64;
            queue.write_buffer(&self.res.emit, at + 4 * 9, &self.written[f].to_le_bytes());
        }
        Ok(total as u32)
    }

    /// Keeps a ring's counters small: once the device has taken a whole ring's worth, both
    /// counters move back by whole rings (same slots, since the slot is the count modulo the
    /// ring), and the emitted count restarts, so none of the u32 counters can wrap in a long
    /// run. Between batches, where the device is idle.
    fn rebase_ring(&mut self, f: usize, cap: u32) {
        if self.taken[f] < cap {
            return;
        }
        let shift = self.taken[f] / cap * cap;
        self.taken[f] -= shift;
        self.written[f] -= shift;
        self.emitted_seen[f] = 0;
        let at = 4 * (emit::RECORD * f) as u64 + 4 * 10;
        self.ctx.queue.write_buffer(
            &self.res.emit,
            at,
            bytemuck::cast_slice(&[self.taken[f], 0]),
        );
    }

    /// Takes the emission records read back after a batch: consumed points leave the queues;
    /// pending volume, counts and the ledger's inflow follow the device.
    pub(super) fn take_emission(&mut self, records: &[u32]) {
        let mut pending = Vec::new();
        for (f, q) in self.emitter.queued.iter_mut().enumerate() {
            let r = &records[emit::RECORD * f..emit::RECORD * (f + 1)];
            let taken = ((r[10] - self.taken[f]) as usize).min(q.len());
            q.drain(..taken);
            self.taken[f] = r[10];
            let new = r[11] - self.emitted_seen[f];
            self.emitted_seen[f] = r[11];
            self.clock.emitted += new as u64;
            self.clock.vol_in += new as f64 * self.emission.particle_volume[f];
            pending.push(f32::from_bits(r[0]) as f64);
        }
        self.emitter.pending = pending;
    }

    /// Arms the control block for a batch of at most `budget` steps over `remaining` seconds.
    pub(super) fn start_batch(&self, remaining: f64, budget: u32) {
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
    pub(super) fn record_step(
        &self,
        pass: &mut wgpu::ComputePass,
        parity: usize,
        n: u32,
        queued: u32,
    ) -> usize {
        let p = &self.passes;
        // The sort gathers set `parity` into the other set, which the rest of the step uses.
        let (this, next) = (self.res.bind(parity), self.res.bind(1 - parity));
        p.integrate.record_begin(pass, this);
        if let Some(merge) = &p.merge {
            merge.record(pass, this, n, MAX_DIM);
        }
        p.integrate.record_drift(pass, this, n, MAX_DIM);
        if !self.emitter.inflows.is_empty() {
            p.emit.record(pass, this);
        }
        let n = n + queued;
        p.sort
            .record(pass, this, &self.res, n, self.grid_cells, MAX_DIM);
        p.density.record(pass, next, n, MAX_DIM);
        p.forces
            .record(pass, next, &self.res, n, self.grid_cells, MAX_DIM);
        p.integrate.record_end(pass, next, n, MAX_DIM);
        1 - parity
    }

    /// Runs one batch of at most `budget` steps towards `target`; returns the steps taken.
    pub(super) fn batch(
        &mut self,
        target: f64,
        budget: u32,
    ) -> std::result::Result<u32, Instability> {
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
            let per_step = queued.min(self.emission.per_step);
            let mut bound = self.n_alive;
            for _ in 0..budget {
                parity = self.record_step(&mut pass, parity, bound, per_step);
                bound = (bound + per_step).min(self.n_alive + queued);
            }
        }
        let records = (emit::RECORD * self.emitter.inflows.len()) as u64;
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
        self.clock.next_id = c.next_id;
        self.grid_cells = grid_cells_after(&c);
        self.grid_seen = (c.ncells as u64, domain_cells(&self.params.sim, c.cell));
        self.reach_seen = c.reach;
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
        self.clock.merged += (c.merged_total - self.merged_seen) as u64;
        self.merged_seen = c.merged_total;
        self.take_peak_speed(&c);
        let units = ((c.removed_hi as u64) << 32) | c.removed_lo as u64;
        self.clock.vol_out += (units - self.removed_units_seen) as f64
            * self.params.mass_unit as f64
            / self.params.sim.water_density as f64;
        self.removed_units_seen = units;
        if c.err == 1 {
            return Err(Instability::fixed_dt_too_large(
                self.clock.step,
                self.clock.t,
                0,
                self.fixed_dt,
                c.stable as f64,
            ));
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
}

/// The cells to dispatch the next batch's per-cell passes for, from the grid the device used
/// last: twice it (the water spreads), at least 4096 (a few workgroups).
fn grid_cells_after(c: &Control) -> u32 {
    c.ncells.saturating_mul(2).max(4096)
}

/// Cells of the whole domain at grid cell `cell` (what the grid would hold without its window).
fn domain_cells(prm: &crate::model::params::SimParams, cell: f32) -> u64 {
    let n = |extent: f32| ((extent / cell).ceil() as u64).max(1);
    n(prm.width) * n(prm.height)
}
