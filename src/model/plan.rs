//! The features a scene uses decide which passes and buffers exist (docs/architecture.md §3): a scene pays only
//! for what it uses. Both backends follow this plan; `freshet check` prints it.

use crate::model::merge::MergeRule;
use crate::model::params::{Bed, Pressure, Viscosity};
use crate::scene::Scene;
use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub struct Pass {
    pub name: &'static str,
    /// What the pass does for this scene (the options it runs with).
    pub detail: String,
}

#[derive(Debug, Clone)]
pub struct Plan {
    pub passes: Vec<Pass>,
    pub particles: u64,
    pub boundary_particles: usize,
    /// Bytes of per-particle state in the GPU layout (f32): pos, prev, vel, acc (4 × 8),
    /// mass, rho, h, omega, z, vz, restraint (7 × 4), id and cell key (2 × 4), and the sorted
    /// copy of the attributes the ping-pong reorder needs (≈ the same again).
    pub bytes_per_particle: usize,
}

impl Plan {
    pub fn names(&self) -> Vec<&'static str> {
        self.passes.iter().map(|p| p.name).collect()
    }

    /// The plan of `scene`, whose reference backend has `boundary_particles` and absorbs
    /// overrun particles by `merge` (`CpuBackend::merge_rule`).
    pub fn for_scene(scene: &Scene, boundary_particles: usize, merge: Option<&MergeRule>) -> Plan {
        let prm = &scene.params;
        let mut passes = Vec::new();
        let mut add = |name: &'static str, detail: String| passes.push(Pass { name, detail });
        let flat = {
            let (lo, hi) = scene.terrain.min_max();
            hi - lo == 0.0
        };
        let airborne = scene.water.iter().any(|w| w.drop_height > 0.0);
        if airborne {
            add(
                "airborne",
                "ballistic fall; join the sheet at the surface".into(),
            );
        }
        if let Some(m) = merge {
            add(
                "merge",
                format!(
                    "absorb particles of at most {:.4e} kg overrun by ones {} × heavier",
                    m.light, m.ratio
                ),
            );
        }
        add(
            "kick",
            format!(
                "half kick{}",
                if prm.friction_on != 0 {
                    " + Manning friction"
                } else {
                    ""
                }
            ),
        );
        if prm.restraint_on != 0 {
            add(
                "restraint",
                format!(
                    "terrain-difference restraint, β = {}, α = {}",
                    prm.restraint_strength, prm.restraint_alpha
                ),
            );
        }
        let mut constraints = vec!["domain edges"];
        if !scene.obstacles.is_empty() {
            constraints.push("obstacles");
        }
        if scene.nodata_walls && scene.terrain.has_nodata() {
            constraints.push("NoData cells");
        }
        add("drift", constraints.join(", "));
        if prm.open_edges != 0 || !scene.outflows.is_empty() {
            add(
                "removal",
                format!(
                    "{} open edge(s), {} outflow region(s)",
                    prm.open_edges.count_ones(),
                    scene.outflows.len()
                ),
            );
        }
        if !scene.inflows.is_empty() {
            add("emission", format!("{} inflow(s)", scene.inflows.len()));
        }
        if prm.open_edges != 0b1111 {
            add(
                "ghosts",
                format!(
                    "mirror particles across {} closed edge(s)",
                    4 - prm.open_edges.count_ones()
                ),
            );
        }
        add("sort", "cell count, prefix sum, scatter".into());
        add(
            "density",
            format!(
                "{:?} kernel, {:?} smoothing{}",
                prm.kernel_kind(),
                prm.smoothing(),
                if boundary_particles > 0 {
                    " + boundary"
                } else {
                    ""
                }
            ),
        );
        let mut terms = vec![format!("{:?} pressure", prm.pressure())];
        if !flat {
            terms.push(format!("{:?} bed", prm.bed()));
        }
        let rest_time = scene.rest_time();
        if rest_time > 0.0 {
            terms.push(format!(
                "still-water form (rest levels over τ = {rest_time} s)"
            ));
        }
        if prm.pressure() == Pressure::Swe && prm.bed() != Bed::Analytic && prm.momentum_ratio > 0.0
        {
            terms.push(format!(
                "momentum-conserving depth pair beyond a mass ratio of {}",
                prm.momentum_ratio
            ));
        }
        terms.push(match prm.viscosity() {
            Viscosity::Artificial => format!(
                "Artificial viscosity (α {}, β {})",
                prm.alpha_visc, prm.beta_visc
            ),
            v => format!("{v:?} viscosity"),
        });
        if boundary_particles > 0 {
            terms.push(format!("{boundary_particles} boundary particles"));
        }
        add("forces", terms.join(", "));
        add("stats", "frame statistics reduction".into());
        add("depth", "depth splat for fields, max depth".into());
        if !scene.gauges.is_empty() {
            add("gauges", format!("{} gauge(s)", scene.gauges.len()));
        }
        Plan {
            passes,
            particles: scene.estimated_particles(),
            boundary_particles,
            bytes_per_particle: 2 * (4 * 8 + 7 * 4 + 2 * 4),
        }
    }
}

impl fmt::Display for Plan {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        writeln!(f, "passes (per step, in order):")?;
        for (k, p) in self.passes.iter().enumerate() {
            writeln!(f, "  {:>2}. {:<10} {}", k + 1, p.name, p.detail)?;
        }
        Ok(())
    }
}
