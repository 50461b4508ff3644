//! The forces pass (`shaders/forces.wgsl`): accelerations from pressure, bed slope,
//! dissipation and boundary particles, and the sheet depth under falling water. The twin of
//! `cpu::forces::acceleration` (`forces_cell_rows`, `forces_cells` and `forces_views`, which lay
//! out the cells' search reach and the neighbours' attributes for the pair loop, have none:
//! they move data only; but `forces_views` also moves the rest levels of the still-water form
//! toward the levels, the twin of `CpuBackend::relax_rest_levels`).

use super::resident::{kernels, Bind, Kernel, Layouts, Resident};
use super::GpuContext;
use crate::error::Result;

pub struct ForcesPass {
    /// The cell view: each cell's first slot and its block's largest h (along the rows, then
    /// down the columns).
    cell_rows: Kernel,
    cells: Kernel,
    /// The pair loop's neighbour views of the sheet (common.wgsl), after the density pass.
    views: Kernel,
    /// Pair sums (and the sheet depth under falling water).
    pairs: Kernel,
    /// Boundary particles and the bed slope, added to the pair sums.
    walls: Kernel,
}

impl ForcesPass {
    pub fn new(ctx: &GpuContext, layouts: &Layouts, constants: &[(&str, f64)]) -> Result<Self> {
        let mut k = kernels(
            ctx,
            "forces.wgsl",
            include_str!("../../shaders/forces.wgsl"),
            &[
                ("forces_cell_rows", 64),
                ("forces_cells", 64),
                ("forces_views", 64),
                ("forces", 64),
                ("forces_walls", 64),
            ],
            layouts,
            constants,
        )?
        .into_iter();
        let mut next = || k.next().expect("five forces kernels");
        Ok(ForcesPass {
            cell_rows: next(),
            cells: next(),
            views: next(),
            pairs: next(),
            walls: next(),
        })
    }

    /// Records the pass over at most `n` particles; `cells` sizes the per-cell dispatch as in
    /// `SortPass::record`.
    pub fn record(
        &self,
        pass: &mut wgpu::ComputePass,
        b: Bind,
        res: &Resident,
        n: u32,
        cells: u32,
        max_dim: u32,
    ) {
        for stage in 0..STAGES.len() {
            self.record_stage(stage, pass, b, res, n, cells, max_dim);
        }
    }

    /// Records stage `stage` of [`STAGES`] alone (`freshet bench` times each): the pass is
    /// the stages in order.
    #[allow(clippy::too_many_arguments)]
    pub fn record_stage(
        &self,
        stage: usize,
        pass: &mut wgpu::ComputePass,
        b: Bind,
        res: &Resident,
        n: u32,
        cells: u32,
        max_dim: u32,
    ) {
        let cells = cells.min(res.sizes.max_cells);
        match stage {
            0 => {
                self.cell_rows.dispatch(pass, b, cells, max_dim);
                self.cells.dispatch(pass, b, cells, max_dim);
            }
            1 => self.views.dispatch(pass, b, n, max_dim),
            2 => self.pairs.dispatch(pass, b, n, max_dim),
            3 => self.walls.dispatch(pass, b, n, max_dim),
            _ => panic!("the forces pass has {} stages, not {stage}", STAGES.len()),
        }
    }
}

/// The forces pass's stages, in order, as `freshet bench` labels their rows: the cells'
/// search reach (per cell), the neighbour views, the pair loop, and the boundary particles
/// with the bed slope.
pub const STAGES: [&str; 4] = [
    "forces: cell reach",
    "forces: views",
    "forces: pair loop",
    "forces: walls and bed",
];
