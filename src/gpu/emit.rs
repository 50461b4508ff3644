//! The emission pass (`shaders/emit.wgsl`): inflows append particles on the device, one step at
//! a time, from points the host samples ahead with the CPU backend's sampler. The twin of
//! `CpuBackend::emit`. Also the layout of the emission table the pass reads.

use super::resident::{kernels, Bind, Kernel, Layouts};
use super::GpuContext;
use crate::error::Result;
use crate::scene::sources::Hydrograph;
use crate::scene::Inflow;

/// Words per inflow record.
pub const RECORD: usize = 16;

pub struct EmitPass {
    emit: Kernel,
}

impl EmitPass {
    pub fn new(ctx: &GpuContext, layouts: &Layouts, constants: &[(&str, f64)]) -> Result<Self> {
        let mut k = kernels(
            ctx,
            "emit.wgsl",
            include_str!("../../shaders/emit.wgsl"),
            &[("emit_particles", 1)],
            layouts,
            constants,
        )?;
        Ok(EmitPass { emit: k.remove(0) })
    }

    pub fn record(&self, pass: &mut wgpu::ComputePass, b: Bind) {
        self.emit.dispatch_groups(pass, b, 1);
    }
}

/// Where each inflow's record and queued points are in the table.
#[derive(Debug, Clone)]
pub struct EmitLayout {
    /// Word index of each inflow's first queued point, and the queue's capacity in points.
    pub queue_first: Vec<usize>,
    pub queue_capacity: usize,
    pub words: usize,
}

/// The initial table: records (pending from `pending`), hydrograph rows, empty queues.
pub fn table(
    inflows: &[Inflow],
    pending: &[f64],
    spacing: f64,
    queue_capacity: usize,
) -> (Vec<u32>, EmitLayout) {
    let f = |x: f64| (x as f32).to_bits();
    let mut words = vec![0u32; RECORD * inflows.len()];
    let mut rows_at = Vec::new();
    for inflow in inflows {
        rows_at.push(words.len());
        if let Hydrograph::Table(rows) = &inflow.hydrograph {
            for (t, q) in rows {
                words.push(f(*t));
                words.push(f(*q));
            }
        }
    }
    let mut queue_first = Vec::new();
    for _ in inflows {
        queue_first.push(words.len());
        words.resize(words.len() + 2 * queue_capacity, 0);
    }
    for (k, inflow) in inflows.iter().enumerate() {
        let r = &mut words[RECORD * k..RECORD * (k + 1)];
        r[0] = f(pending.get(k).copied().unwrap_or(0.0));
        r[1] = f(inflow.emit_depth * spacing * spacing);
        r[2] = f(inflow.emit_depth);
        r[3] = f(inflow.velocity.x);
        r[4] = f(inflow.velocity.y);
        match &inflow.hydrograph {
            Hydrograph::Constant(q) => r[5] = f(*q),
            Hydrograph::Table(rows) => {
                r[6] = rows_at[k] as u32;
                r[7] = rows.len() as u32;
            }
        }
        r[8] = queue_first[k] as u32;
        r[12] = queue_capacity as u32;
    }
    let n = words.len();
    (
        words,
        EmitLayout {
            queue_first,
            queue_capacity,
            words: n,
        },
    )
}
