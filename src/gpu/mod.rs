//! The wgpu backend, being built pass by pass (issue 3). What exists: adapter selection and the
//! device ([`context`]), the neighbour-grid sort ([`sort`], `shaders/sort.wgsl`), the density
//! pass ([`density`], `shaders/density.wgsl`) and the forces pass ([`forces`], `shaders/forces.wgsl`), tested for parity with their CPU twins. Each pass is one WGSL file and one small Rust type that owns its
//! pipeline and bind-group layout.

pub mod context;
pub mod density;
pub mod forces;
pub mod sort;

/// Every WGSL module of the backend, by file name, for validation without an adapter.
pub const SHADERS: &[(&str, &str)] =
    &[("density.wgsl", include_str!("../../shaders/density.wgsl"))];
