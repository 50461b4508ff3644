//! `freshet bench`'s look inside a step: each pass group recorded alone between device syncs
//! (wall clock, and the device's own timestamps where the adapter has them), and a neighbour
//! census from counting variants of the density and forces pipelines (`COUNT`).

use super::*;
use crate::gpu::forces::STAGES;

/// One pass group's time per step.
#[derive(Debug, Clone)]
pub struct PassTime {
    pub name: &'static str,
    /// The group this is a stage of (timed alone as well), if it is one.
    pub stage_of: Option<&'static str>,
    /// Wall clock around the repeated group, device sync included.
    pub wall_ms: f64,
    /// Between the compute pass's begin and end timestamps (None without TIMESTAMP_QUERY).
    pub device_ms: Option<f64>,
}

/// Neighbour candidates of one density and one forces pass on the current state, per sheet
/// particle: what the grid search visits and what passes the support test.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Census {
    pub particles: u32,
    /// Evaluations of ρ(h) per particle (the Newton solve's).
    pub density_evaluations: f64,
    /// Candidates examined and accepted per evaluation (from the particle's neighbour list
    /// where it has one, else from the search).
    pub density_visited: f64,
    pub density_accepted: f64,
    /// Candidates read from the neighbour view per particle: the searches that build the
    /// list, or every evaluation's search where there is none.
    pub density_read: f64,
    /// Candidates visited and accepted by the pair loop, per particle.
    pub forces_visited: f64,
    pub forces_accepted: f64,
    /// Neighbour-view texels the pair loop reads per accepted candidate beyond the one every
    /// candidate costs: (vx, vy, ρ, η), and with the balanced bed's wall term 1/f_l as well.
    pub forces_texels_accepted: f64,
    /// Boundary particles visited and accepted per particle: over the density's evaluations,
    /// and by the forces' walls.
    pub density_boundary_visited: f64,
    pub density_boundary_accepted: f64,
    pub walls_boundary_visited: f64,
    pub walls_boundary_accepted: f64,
    /// The step's neighbour grid: cells per search radius, the cell's side (m) and the cells
    /// of its window.
    pub grid_reach: i32,
    pub grid_cell: f64,
    pub grid_cells: u32,
}

type Rec<'a> = Box<dyn Fn(&mut wgpu::ComputePass) + 'a>;

impl GpuBackend {
    /// Milliseconds per step of each pass group, each recorded alone once and then 1 + `reps`
    /// times (with a device sync around each recording). Positions and velocities are left as they were (dt is 0
    /// and the sort runs twice); density and forces recompute what they hold from the same
    /// positions (h and ρ move within the Newton tolerance), and `kick_drift` sets the
    /// restraint's previous positions to the current ones. A bench, not a run, comes after it.
    pub fn profile(&mut self, reps: u32) -> Result<Vec<PassTime>> {
        let n = self.n_alive;
        self.start_batch(0.0, 0);
        let p = self.parity;
        let timed = self
            .ctx
            .device
            .features()
            .contains(wgpu::Features::TIMESTAMP_QUERY);
        let stamps = timed.then(|| {
            let set = self.ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("profile"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            });
            let resolved = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("profile timestamps"),
                size: 16,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            (set, resolved)
        });
        let period_ns = self.ctx.queue.get_timestamp_period() as f64;
        let mut out = Vec::new();
        let mut groups: Vec<(&'static str, u32, Rec)> = vec![
            (
                "kick + drift",
                1,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    self.passes
                        .integrate
                        .record_drift(pass, self.res.bind(p), n, MAX_DIM);
                }),
            ),
            (
                "sort + reorder",
                2,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    // Twice, so the state returns to its buffer set.
                    for k in [p, 1 - p] {
                        let b = self.res.bind(k);
                        self.passes
                            .sort
                            .record(pass, b, &self.res, n, self.grid_cells, MAX_DIM);
                    }
                }),
            ),
            (
                "density",
                1,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    self.passes
                        .density
                        .record(pass, self.res.bind(p), n, MAX_DIM);
                }),
            ),
            (
                "forces",
                1,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    self.passes.forces.record(
                        pass,
                        self.res.bind(p),
                        &self.res,
                        n,
                        self.grid_cells,
                        MAX_DIM,
                    );
                }),
            ),
            (
                "kick",
                1,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    self.passes
                        .integrate
                        .record_end(pass, self.res.bind(p), n, MAX_DIM);
                }),
            ),
        ];
        // The forces pass's stages, each alone, after the pass.
        let at = groups
            .iter()
            .position(|g| g.0 == "forces")
            .expect("a forces group")
            + 1;
        let this = &*self;
        for (k, &name) in STAGES.iter().enumerate().rev() {
            let rec: Rec =
                Box::new(move |pass: &mut wgpu::ComputePass| this.forces_stage(k, pass, p, n));
            groups.insert(at, (name, 1, rec));
        }
        // One recording of `count` runs of a group in a pass of its own, device sync included:
        // (wall seconds, device nanoseconds between the pass's timestamps where timed).
        let run = |name: &str, rec: &Rec, count: u32, timed: bool| -> Result<(f64, Option<f64>)> {
            let t0 = std::time::Instant::now();
            let mut enc = self.encoder();
            {
                let writes = stamps.as_ref().filter(|_| timed).map(|(set, _)| {
                    wgpu::ComputePassTimestampWrites {
                        query_set: set,
                        beginning_of_pass_write_index: Some(0),
                        end_of_pass_write_index: Some(1),
                    }
                });
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some(name),
                    timestamp_writes: writes,
                });
                for _ in 0..count {
                    rec(&mut pass);
                }
            }
            let mut copies = vec![(&self.res.ctl, 0, 16)];
            if let (true, Some((set, resolved))) = (timed, &stamps) {
                enc.resolve_query_set(set, 0..2, resolved, 0);
                copies.push((resolved, 0, 16));
            }
            let read = self.finish_and_read(enc, &copies)?;
            let device = read.get(1).map(|b| {
                let t: Vec<u64> = bytemuck::pod_collect_to_vec(b);
                t[1].saturating_sub(t[0]) as f64 * period_ns
            });
            Ok((t0.elapsed().as_secs_f64(), device))
        };
        for (name, per, rec) in &groups {
            // Warm up; then one run and 1 + reps runs, timed. The device figure is their
            // difference: lavapipe's first timestamp of a pass can land after the pass's first
            // dispatch (density, one dispatch a run, read 20 % under its wall clock at 5 runs),
            // and the difference leaves out whatever a pass's start and end add.
            run(name, rec, 1, false)?;
            let (_, one) = run(name, rec, 1, true)?;
            let (wall, all) = run(name, rec, 1 + reps, true)?;
            // Per step: a group that records `per` steps' worth counts one of them.
            let runs = ((1 + reps) * per) as f64;
            out.push(PassTime {
                name,
                stage_of: STAGES.contains(name).then_some("forces"),
                wall_ms: wall * 1e3 / runs,
                device_ms: one
                    .zip(all)
                    .map(|(a, b)| (b - a).max(0.0) * 1e-6 / (reps * per) as f64),
            });
        }
        drop(groups);
        self.ctx
            .queue
            .write_buffer(&self.res.ctl, 8, &0u32.to_le_bytes());
        Ok(out)
    }

    /// Takes one step with counting variants of the density and forces passes (the same sums)
    /// and reads their census: the neighbour work of a real step, Newton iterations included.
    pub fn census(&mut self) -> Result<Census> {
        let mut constants = self.constants.clone();
        constants.push(("COUNT", 1.0));
        let density = DensityPass::new(&self.ctx, &self.layouts, &constants)?;
        let forces = ForcesPass::new(&self.ctx, &self.layouts, &constants)?;
        let density = std::mem::replace(&mut self.passes.density, density);
        let forces = std::mem::replace(&mut self.passes.forces, forces);
        self.ctx
            .queue
            .write_buffer(&self.res.ctl, CENSUS_OFFSET, &[0u8; 4 * CENSUS_WORDS]);
        let stepped = self.advance(f64::MAX, 1);
        self.passes.density = density;
        self.passes.forces = forces;
        stepped.map_err(|e| Error::run(format!("census step: {e}")))?;
        let (ctl, _) = self.read_control(self.encoder(), 0)?;
        let w = ctl.census;
        let (sheet, evals) = (self.n_sheet.max(1) as f64, (w[0] as f64).max(1.0));
        Ok(Census {
            particles: self.n_sheet,
            density_evaluations: w[0] as f64 / sheet,
            density_visited: w[1] as f64 / evals,
            density_accepted: w[2] as f64 / evals,
            density_read: w[5] as f64 / sheet,
            forces_visited: w[3] as f64 / sheet,
            forces_accepted: w[4] as f64 / sheet,
            forces_texels_accepted: if self.wall_term() { 2.0 } else { 1.0 },
            density_boundary_visited: w[6] as f64 / sheet,
            density_boundary_accepted: w[7] as f64 / sheet,
            walls_boundary_visited: w[8] as f64 / sheet,
            walls_boundary_accepted: w[9] as f64 / sheet,
            grid_reach: ctl.reach,
            grid_cell: ctl.cell as f64,
            grid_cells: ctl.ncells,
        })
    }

    /// Records stage `stage` of the forces pass (forces::STAGES) alone.
    fn forces_stage(&self, stage: usize, pass: &mut wgpu::ComputePass, parity: usize, n: u32) {
        self.passes.forces.record_stage(
            stage,
            pass,
            self.res.bind(parity),
            &self.res,
            n,
            self.grid_cells,
            MAX_DIM,
        );
    }

    /// Whether the scene's pipelines hold the balanced bed's wall term (`WALLED` in
    /// forces.wgsl).
    fn wall_term(&self) -> bool {
        let c = |name: &str| {
            self.constants
                .iter()
                .find(|(n, _)| *n == name)
                .map(|&(_, v)| v)
        };
        c("PRESSURE") == Some(0.0) && c("BED") == Some(1.0) && c("BOUNDARY") == Some(1.0)
    }
}
