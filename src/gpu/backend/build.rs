//! Building a [`GpuBackend`] for a scene: the static tables (terrain, boundary particles,
//! geometry), the scene's features, the sizes and limits, the emission queues, then the device
//! buffers and pipelines; the initial state is uploaded last.

use super::boundary_grid;
use super::shape_grid::ShapeGrid;
use super::{f32x4, GpuBackend, Passes, GRID_REACH};
use crate::cpu::grid::NeighbourGrid;
use crate::cpu::CpuBackend;
use crate::error::{Error, Result};
use crate::gpu::context::GpuContext;
use crate::gpu::density::DensityPass;
use crate::gpu::emit::{self, EmitLayout, EmitPass};
use crate::gpu::forces::ForcesPass;
use crate::gpu::integrate::IntegratePass;
use crate::gpu::merge::MergePass;
use crate::gpu::probe::ProbePass;
use crate::gpu::resident::{
    feature_constants, split_half_cell, Features, Layouts, Resident, Sizes, StaticData, StepParams,
    NB_WIDTH,
};
use crate::gpu::sort::SortPass;
use crate::gpu::stats::StatsPass;
use crate::model::params::SimParams;
use crate::scene::region::Region;
use crate::scene::Scene;
use crate::state::{Emitter, Particles};
use glam::DVec2;
use std::sync::atomic::{AtomicBool, AtomicU64};
use std::sync::Mutex;

/// Most steps recorded into one command buffer.
const BATCH_MAX: u32 = 64;

/// What never changes during a run: terrain, boundary particles in their cell order, and the
/// regions (obstacles, outflows, friction zones) as one geometry table.
pub(super) struct Tables {
    pub terrain: Vec<[f32; 2]>,
    pub boundary: Vec<[f32; 4]>,
    /// The boundary grid's table: per cell its first particle and its particles' box, then the
    /// boxes of the chunks (`boundary_grid::cell_table`).
    pub boundary_cells: Vec<[u32; 4]>,
    /// The boundary grid: cells along x and y, cell size, lower corner.
    bnx: usize,
    bny: usize,
    bcell: f64,
    borigin: DVec2,
    pub geo: Vec<[f32; 4]>,
    /// (first row, rows) of obstacles, outflows and zones in `geo`.
    ranges: Vec<(u32, u32)>,
    /// The shapes near each cell (none without shapes), and its first texel in `geo`.
    shape_grid: Option<(ShapeGrid, u32)>,
    has_nodata: bool,
    has_obstacles_or_outflows: bool,
    has_zones: bool,
}

impl Tables {
    fn build(host: &CpuBackend) -> Tables {
        let prm = host.params();
        let tf = host.terrain();
        let terrain =
            tf.z.iter()
                .zip(&tf.nodata)
                .map(|(z, nd)| [*z as f32, if *nd { 1.0 } else { 0.0 }])
                .collect();
        // Boundary particles in a static grid of cell h_max over the domain and a margin.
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
        let boundary_cells = boundary_grid::cell_table(
            bstart,
            &boundary,
            bnx,
            [lo.x as f32, lo.y as f32],
            hmax as f32,
        );
        let (obstacles, outflows, zones) = host.regions();
        let groups = [
            obstacles.iter().map(|r| (r, 0.0)).collect(),
            outflows.iter().map(|r| (r, 0.0)).collect(),
            zones.iter().map(|(r, n)| (r, *n)).collect::<Vec<_>>(),
        ];
        let (mut geo, ranges) = geometry(&groups);
        let shapes: Vec<&Region> = groups.iter().flatten().map(|(r, _)| *r).collect();
        let shape_grid = (!shapes.is_empty()).then(|| {
            let dx = prm.spacing as f64;
            let clearance = crate::cpu::integrate::GUARD_CLEARANCE * dx;
            let g = ShapeGrid::build(&shapes, prm.width as f64, prm.height as f64, dx, clearance);
            // A polygon's third texel, unused by its test until now, locates its band table.
            for &(s, band) in &g.bands {
                geo[3 * s + 2] = band;
            }
            let first = geo.len() as u32;
            geo.extend(g.texels());
            (g, first)
        });
        Tables {
            terrain,
            boundary,
            boundary_cells,
            bnx,
            bny,
            bcell: hmax,
            borigin: lo,
            geo,
            ranges,
            shape_grid,
            has_nodata: tf.has_nodata(),
            has_obstacles_or_outflows: !obstacles.is_empty() || !outflows.is_empty(),
            has_zones: !zones.is_empty(),
        }
    }

    pub(super) fn data<'a>(&'a self, emit: &'a [u32]) -> StaticData<'a> {
        StaticData {
            terrain: &self.terrain,
            boundary: &self.boundary,
            boundary_cells: &self.boundary_cells,
            geo: &self.geo,
            emit,
        }
    }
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

/// The device side of the inflows: queue sizes, the emission table and the dispatch bound.
pub(super) struct EmissionPlan {
    pub table: Vec<u32>,
    pub layout: EmitLayout,
    /// Particle volume of each inflow.
    pub particle_volume: Vec<f64>,
    /// Most particles one step can emit.
    pub per_step: u32,
    /// The emission-rate floor of dt: C · h0 / (c + |v|) of fresh water.
    pub rate: f64,
}

impl EmissionPlan {
    fn new(scene: &Scene, emitter: &Emitter, prm: &SimParams, dx: f64) -> EmissionPlan {
        let rate = emitter.rate(prm.gravity as f64, prm.h0 as f64);
        let dt_guess = prm.cfl as f64 / rate.max(1e-12);
        let particle_volume: Vec<f64> = (0..scene.inflows.len())
            .map(|f| emitter.particle_volume(f, dx))
            .collect();
        let per_step_of =
            |f: usize| scene.inflows[f].hydrograph.max() * dt_guess / particle_volume[f];
        // Room in each queue for several batches of the largest inflow.
        let queue_capacity = (0..scene.inflows.len())
            .map(|f| (8.0 * BATCH_MAX as f64 * per_step_of(f)).ceil() as usize)
            .fold(1024, usize::max)
            .min(1 << 20);
        let (table, layout) = emit::table(&scene.inflows, &emitter.pending, dx, queue_capacity);
        let per_step = (0..scene.inflows.len())
            .map(|f| per_step_of(f).ceil() as u64 + 2)
            .sum::<u64>()
            .min(u32::MAX as u64 / 4) as u32;
        EmissionPlan {
            table,
            layout,
            particle_volume,
            per_step,
            rate,
        }
    }
}

fn features(
    prm: &SimParams,
    tables: &Tables,
    parts: &Particles,
    merge_light: Option<f64>,
    mass_span: f64,
    rest_time: f64,
) -> Features {
    Features {
        kernel: prm.kernel,
        smoothing: prm.smoothing,
        pressure: prm.pressure,
        bed: prm.bed,
        viscosity: prm.viscosity,
        boundary: !tables.boundary.is_empty(),
        restraint: prm.restraint_on != 0,
        friction: prm.friction_on != 0,
        geometry: tables.has_obstacles_or_outflows,
        zones: tables.has_zones,
        airborne: parts.z.iter().any(|z| !z.is_nan()),
        nodata: tables.has_nodata,
        closed_edges: prm.open_edges != 15,
        merge_light: merge_light.map(|m| m as f32),
        // Absorption makes particles heavier, so a scene that absorbs may come to span R.
        momentum: prm.momentum_ratio > 0.0
            && (mass_span > prm.momentum_ratio as f64 || merge_light.is_some()),
        rest_rate: if rest_time > 0.0 {
            (1.0 / rest_time) as f32
        } else {
            0.0
        },
    }
}

/// The most cells per search radius the scene's steps may take: the paper's gas law keeps two.
/// Its stiff stress case throws one particle out of a block in tension at a speed that depends
/// on the round-off (README, Stress), and finer cells reorder the sums: at four its peak went
/// from 26.4 to 51.8 m/s, over the case's bound of 49.2. Until the gas law has a tensile
/// correction, its scenes keep the grid they were measured on.
fn max_grid_reach(prm: &SimParams) -> i32 {
    if prm.pressure == 1 {
        GRID_REACH as i32
    } else {
        super::MAX_GRID_REACH
    }
}

/// Cells of the finest neighbour grid (cell h0 / GRID_REACH) over the domain, refused when the
/// grid's scan cannot address them.
fn max_cells(prm: &SimParams) -> Result<u32> {
    let cell = prm.h0 as f64 / GRID_REACH as f64;
    let cells = ((prm.width as f64 / cell).ceil().max(1.0)
        * (prm.height as f64 / cell).ceil().max(1.0)) as u64;
    if cells > u32::MAX as u64 / 4 {
        return Err(Error::bad(format!(
            "the neighbour grid would have {cells} cells (domain / h0); the GPU backend supports {}",
            u32::MAX / 4
        )));
    }
    Ok(cells as u32)
}

impl GpuBackend {
    pub fn with_context(ctx: GpuContext, scene: &Scene) -> Result<GpuBackend> {
        // A scene larger than the device's storage buffers hold is refused before the
        // reference places a particle (placing a billion would exhaust the host first).
        let max_binding = ctx
            .limits
            .max_storage_buffer_binding_size
            .min(ctx.limits.max_buffer_size);
        // Slots are u32 indices (capacity at most u32::MAX / 2); the neighbour views hold
        // NB_WIDTH slots per texture row.
        let rows = ctx.limits.max_texture_dimension_2d as u64;
        let most = (max_binding / 16)
            .min(u32::MAX as u64 / 2)
            .min(NB_WIDTH as u64 * rows);
        let needed = scene.estimated_particles() as f64 + scene.inflow_particles();
        if needed > most as f64 {
            return Err(Error::bad(format!(
                "the scene needs about {needed:.0} particles; this adapter holds at most {most} (the smallest of {max_binding} bytes per storage buffer, max_storage_buffer_binding_size, at 16 bytes per particle; {rows} texture rows of {NB_WIDTH}, max_texture_dimension_2d; and the u32 slot range / 2) (adapter {})",
                ctx.describe()
            )));
        }
        // The reference places the water and balances its masses, so both backends start from
        // one initial state; from here on the GPU backend owns its state.
        let host = CpuBackend::new(scene)?;
        let notes = crate::backend::Backend::notes(&host);
        let prm = *host.params();
        let dx = host.spacing();
        let tables = Tables::build(&host);
        let emitter = host.emitter().clone();
        let plan = EmissionPlan::new(scene, &emitter, &prm, dx);
        let (fixed_dt, substep) = host.dt_rule();
        let merge = host.merge_rule();
        let state = host.into_state();
        let mut parts = state.particles;
        // Each rest level is taken from the GPU's own f32 level at its first forces pass, so a
        // lake starts exactly at its rest levels on this backend too.
        parts.rest_level.fill(f64::NAN);
        // Room for the water the inflows will add by the scene's end.
        let capacity = (parts.len() as f64 + 1.1 * scene.inflow_particles()).ceil() as u64 + 256;
        let capacity = capacity.min(u32::MAX as u64 / 2) as u32;
        let rw = prm.water_density as f64;
        let masses = (0..scene.inflows.len())
            .map(|f| rw * plan.particle_volume[f])
            .chain(parts.mass.iter().copied());
        let max_mass = masses.clone().fold(0.0, f64::max);
        let mass_span = max_mass / masses.fold(f64::INFINITY, f64::min);
        let max_cells = max_cells(&prm)?;
        let tf = scene.terrain.clone();
        let r = &tables.ranges;
        let (thx, tlx) = split_half_cell(tf.dx, tf.nx);
        let (thy, tly) = split_half_cell(tf.dy, tf.ny);
        let params = StepParams {
            sim: prm,
            tnx: tf.nx as u32,
            tny: tf.ny as u32,
            tdx: tf.dx as f32,
            tdy: tf.dy as f32,
            thx,
            tlx,
            thy,
            tly,
            bnx: tables.bnx as u32,
            bny: tables.bny as u32,
            bcell: tables.bcell as f32,
            borigin_x: tables.borigin.x as f32,
            borigin_y: tables.borigin.y as f32,
            obst_first: r[0].0,
            obst_count: r[0].1,
            out_first: r[1].0,
            out_count: r[1].1,
            zone_first: r[2].0,
            zone_count: r[2].1,
            shape_cell: tables
                .shape_grid
                .as_ref()
                .map_or(1.0, |(g, _)| g.cell as f32),
            shape_nx: tables.shape_grid.as_ref().map_or(0, |(g, _)| g.nx as u32),
            shape_ny: tables.shape_grid.as_ref().map_or(0, |(g, _)| g.ny as u32),
            shape_words: tables.shape_grid.as_ref().map_or(0, |(_, first)| *first),
            fixed_dt: fixed_dt.unwrap_or(0.0) as f32,
            substep: substep as u32,
            rate_floor: plan.rate as f32,
            max_cells,
            // Removed mass is counted in integer units of this size (exact sums on the device).
            mass_unit: (max_mass.max(1e-30) / (1u64 << 24) as f64) as f32,
            spacing2: (dx * dx) as f32,
            n_items: 0,
            n_inflows: scene.inflows.len() as u32,
            capacity,
            pad: 0,
        };
        let sizes = Sizes {
            capacity,
            max_cells,
            batch: BATCH_MAX,
            terrain_cells: tables.terrain.len() as u32,
            boundary: tables.boundary.len() as u32,
            boundary_cells: (tables.bnx * tables.bny) as u32,
            geo: tables.geo.len() as u32,
            emit_words: plan.layout.words as u32,
        };
        // The adapter's limits first, so an adapter that cannot run the scene is refused with
        // the limit and the value needed, before any pipeline is made.
        sizes
            .check(&ctx.limits)
            .map_err(|e| Error::bad(format!("{e} (adapter {})", ctx.describe())))?;
        let layouts = Layouts::new(&ctx)?;
        let res = Resident::new(&ctx, &layouts, sizes, &params, &tables.data(&plan.table))?;
        let c = feature_constants(&features(
            &prm,
            &tables,
            &parts,
            merge.map(|m| m.light),
            mass_span,
            scene.rest_time(),
        ));
        let passes = Passes {
            sort: SortPass::new(&ctx, &layouts, &c)?,
            density: DensityPass::new(&ctx, &layouts, &c)?,
            forces: ForcesPass::new(&ctx, &layouts, &c)?,
            integrate: IntegratePass::new(&ctx, &layouts, &c)?,
            stats: StatsPass::new(&ctx, &layouts, &c)?,
            probe: ProbePass::new(&ctx, &layouts, &c)?,
            emit: EmitPass::new(&ctx, &layouts, &c)?,
            merge: merge
                .is_some()
                .then(|| MergePass::new(&ctx, &layouts, &c))
                .transpose()?,
        };
        let mut clock = state.clock;
        // The ledger starts from the masses the device holds (f32); + 0.0 because an empty
        // sum is −0.0, which would read oddly in run.json.
        clock.vol_initial = parts.mass.iter().map(|&m| m as f32 as f64).sum::<f64>() / rw + 0.0;
        let inflows = scene.inflows.len();
        let mut b = GpuBackend {
            ctx,
            layouts,
            res,
            passes,
            emitter,
            params,
            fixed_dt: fixed_dt.unwrap_or(0.0),
            tables,
            notes,
            choice: None,
            constants: c,
            written: vec![0; inflows],
            taken: vec![0; inflows],
            emission: plan,
            emitted_seen: vec![0; inflows],
            removed_seen: 0,
            merged_seen: 0,
            removed_units_seen: 0,
            parity: 0,
            grid_cells: u32::MAX,
            grid_seen: (0, 0),
            reach_seen: GRID_REACH as i32,
            max_reach: max_grid_reach(&prm),
            n_alive: 0,
            n_sheet: 0,
            clock,
            batch_max: BATCH_MAX,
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
}
