//! freshet: SPH shallow-water simulation (SPH-SWE) over real terrain.
//!
//! Layout: [`scene`] turns TOML into a validated [`scene::Scene`]; [`model`] holds the numerical
//! model independent of backends; [`cpu`] is the rayon reference backend behind the
//! [`backend::Backend`] seam; [`run`] owns time stepping, outputs and logs; [`report`] writes
//! files; [`validation`] compares runs with analytic solutions; [`stress`] runs the stiff and
//! extreme cases.

pub mod backend;
pub mod bench;
pub mod cli;
pub mod commands;
pub mod cpu;
pub mod dashboard;
pub mod error;
pub mod gpu;
pub mod model;
pub mod paper;
pub mod render;
pub mod report;
pub mod run;
pub mod scene;
pub mod state;
pub mod stress;
pub mod validation;
