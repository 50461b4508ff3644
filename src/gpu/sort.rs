//! The neighbour-grid pass (`shaders/sort.wgsl`): counting sort of the particles into cells
//! with bins for falling and removed water, then the reorder of every attribute into cell
//! order (cells in particle-id order and falling water in its order before the sort, so runs
//! are reproducible). The twin of
//! `cpu::grid::NeighbourGrid::build` (and of the CPU's in-order removal).

use super::resident::{kernels, Bind, Kernel, Layouts, Resident};
use super::GpuContext;
use crate::error::Result;

/// Particles per invocation of `bounds`, which reduces its share in registers: a few atomics
/// per invocation instead of four per particle on the same words.
const BOUNDS_SHARE: u32 = 16;

pub struct SortPass {
    bounds: Kernel,
    grid: Kernel,
    clear: Kernel,
    count: Kernel,
    scan_blocks: Kernel,
    scan_totals: Kernel,
    add_offsets: Kernel,
    scatter: Kernel,
    order_cells: Kernel,
    reorder_motion: Kernel,
    reorder_rest: Kernel,
    counts: Kernel,
    /// The falling-water bin's stable partition (`air_blocks`, `air_totals`, `air_scatter`),
    /// where water may fall.
    air: Option<[Kernel; 3]>,
}

impl SortPass {
    pub fn new(ctx: &GpuContext, layouts: &Layouts, constants: &[(&str, f64)]) -> Result<SortPass> {
        let airborne = constants.contains(&("AIRBORNE", 1.0));
        let mut entries = vec![
            ("bounds", 64),
            ("grid", 1),
            ("clear", 64),
            ("count", 64),
            ("scan_blocks", 64),
            ("scan_totals", 256),
            ("add_offsets", 64),
            ("scatter", 64),
            ("order_cells", 64),
            ("reorder_motion", 64),
            ("reorder_rest", 64),
            ("counts", 1),
        ];
        if airborne {
            entries.extend([("air_blocks", 64), ("air_totals", 256), ("air_scatter", 64)]);
        }
        let mut k = kernels(
            ctx,
            "sort.wgsl",
            include_str!("../../shaders/sort.wgsl"),
            &entries,
            layouts,
            constants,
        )?
        .into_iter();
        let mut next = || k.next().expect("a kernel per sort entry point");
        Ok(SortPass {
            bounds: next(),
            grid: next(),
            clear: next(),
            count: next(),
            scan_blocks: next(),
            scan_totals: next(),
            add_offsets: next(),
            scatter: next(),
            order_cells: next(),
            reorder_motion: next(),
            reorder_rest: next(),
            counts: next(),
            air: airborne.then(|| [next(), next(), next()]),
        })
    }

    /// Records the sort of at most `n` particles; the reorder writes the other buffer set.
    /// `cells` sizes the per-cell dispatches (the grid is a window over the sheet whose size
    /// only the device knows this step; the passes stride over whatever it is, so this only
    /// sets how many threads share the cells).
    pub fn record(
        &self,
        pass: &mut wgpu::ComputePass,
        b: Bind,
        res: &Resident,
        n: u32,
        cells: u32,
        max_dim: u32,
    ) {
        let bins = cells.min(res.sizes.max_cells) + 2;
        self.bounds
            .dispatch(pass, b, n.div_ceil(BOUNDS_SHARE), max_dim);
        self.grid.dispatch_groups(pass, b, 1);
        self.clear.dispatch(pass, b, bins, max_dim);
        self.count.dispatch(pass, b, n, max_dim);
        self.scan_blocks
            .dispatch_groups(pass, b, bins.div_ceil(256).min(max_dim));
        self.scan_totals.dispatch_groups(pass, b, 1);
        self.add_offsets.dispatch(pass, b, bins, max_dim);
        self.scatter.dispatch(pass, b, n, max_dim);
        if let Some([blocks, totals, scatter]) = &self.air {
            let groups = n.div_ceil(256).min(max_dim);
            blocks.dispatch_groups(pass, b, groups);
            totals.dispatch_groups(pass, b, 1);
            scatter.dispatch_groups(pass, b, groups);
        }
        self.order_cells.dispatch(pass, b, bins, max_dim);
        self.reorder_motion.dispatch(pass, b, n, max_dim);
        self.reorder_rest.dispatch(pass, b, n, max_dim);
        self.counts.dispatch_groups(pass, b, 1);
    }
}
