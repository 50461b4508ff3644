//! The numerical model, independent of any backend.

pub mod analytic;
pub mod kernels;
pub mod merge;
pub mod params;
pub mod plan;
pub mod rng;
