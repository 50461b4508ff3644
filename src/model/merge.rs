//! The rule by which an overrun particle is absorbed by a heavier one (docs/architecture.md
//! §4.13); the passes that apply it are `cpu::merge` and `shaders/merge.wgsl`.

/// The rule of a scene that can absorb particles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MergeRule {
    /// K: how much heavier the absorbing particle must be.
    pub ratio: f64,
    /// The heaviest mass a particle may have and still be absorbed (kg).
    pub light: f64,
    pub gravity: f64,
    pub water_density: f64,
}

impl MergeRule {
    /// The rule for a scene whose particles (initial and inflow) weigh `masses`, with ratio
    /// `ratio` (0: off); None when no particle can ever be absorbed.
    pub fn for_masses(
        ratio: f64,
        masses: impl Iterator<Item = f64> + Clone,
        gravity: f64,
        water_density: f64,
    ) -> Option<MergeRule> {
        if ratio <= 0.0 {
            return None;
        }
        let heaviest = masses.clone().fold(0.0, f64::max);
        let lightest = masses.fold(f64::INFINITY, f64::min);
        let light = heaviest / ratio;
        (lightest <= light).then_some(MergeRule {
            ratio,
            light,
            gravity,
            water_density,
        })
    }
}
