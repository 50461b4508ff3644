//! The wgpu backend (docs/architecture.md §5): the whole model resident on the device.
//!
//! - [`context`]: adapter selection and the device;
//! - [`resident`]: the parameter/control blocks, the buffers and the one shared binding table;
//! - [`bindings`]: which of those bindings each entry point uses (naga reflection), so every
//!   pipeline layout holds only its own (at most 8 storage buffers);
//! - one pass per WGSL file, each with its Rust owner: [`sort`] (`shaders/sort.wgsl`),
//!   [`density`], [`forces`], [`integrate`], [`emit`], [`stats`], [`probe`], [`merge`];
//!   `shaders/common.wgsl` is the
//!   header every pass is compiled with;
//! - [`backend`]: [`GpuBackend`], which records batches of steps and implements
//!   [`crate::backend::Backend`].

pub mod backend;
pub mod bindings;
pub mod context;
pub mod density;
pub mod emit;
pub mod forces;
pub mod integrate;
pub mod merge;
pub mod probe;
pub mod resident;
pub mod sort;
pub mod stats;

pub use backend::{Census, GpuBackend, PassTime};
pub use context::GpuContext;

/// Every pass's WGSL as compiled (shared header included), by file name, for validation
/// without an adapter.
pub fn shader_sources() -> Vec<(&'static str, String)> {
    [
        ("sort.wgsl", include_str!("../../shaders/sort.wgsl")),
        ("density.wgsl", include_str!("../../shaders/density.wgsl")),
        ("emit.wgsl", include_str!("../../shaders/emit.wgsl")),
        ("forces.wgsl", include_str!("../../shaders/forces.wgsl")),
        (
            "integrate.wgsl",
            include_str!("../../shaders/integrate.wgsl"),
        ),
        ("stats.wgsl", include_str!("../../shaders/stats.wgsl")),
        ("probe.wgsl", include_str!("../../shaders/probe.wgsl")),
        ("merge.wgsl", include_str!("../../shaders/merge.wgsl")),
    ]
    .into_iter()
    .map(|(name, src)| (name, resident::assemble(src)))
    .collect()
}
