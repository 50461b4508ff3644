//! Absorption of overrun particles (docs/architecture.md §4.13): the CPU twin of
//! `shaders/merge.wgsl`.
//!
//! Where a bore runs over water a hundred times shallower (a dam break onto a wet bed, a flood
//! over a puddle), the shallow water's particles carry a hundredth of the mass of those that
//! reach them. In the shallow water equations the bore swallows that water; in SPH the light
//! particles cannot get out of the way (their own wave speed is far below the approach speed)
//! and are pushed ahead, compressed into rows whose density solve collapses to h_min, and shot
//! off the front. Here such a particle is absorbed by the heavy one that overruns it, as
//! Vacondio et al. (2013) coalesce particles: mass, momentum and the centre of mass are kept.
//!
//! Particle i is absorbed by j when, at the start of a step:
//! - m_i ≤ `light` (the heaviest initial or inflow particle's mass over the ratio K), and
//!   m_j ≥ K m_i;
//! - i lies within half of j's support, r_ij < h_j / 2;
//! - they close faster than i's own wave speed at its rest depth: −(v_i − v_j)·x̂_ij > √(g d_i);
//! - j is not itself absorbed this step; of several such j, i goes to the nearest.
//!
//! A lake at rest has no approach speed and is never touched; a scene whose particles all have
//! masses within K of one another has no pass at all.

use super::Sheet;
pub use crate::model::merge::MergeRule;
use crate::state::Particles;
use glam::DVec2;

/// The sheet entry that absorbs entry `k` (a real sheet particle) by `rule`, if any. With `free`,
/// only entries for which it is true may absorb.
fn absorber(
    rule: &MergeRule,
    s: &Sheet,
    parts: &Particles,
    k: usize,
    free: Option<&[bool]>,
) -> Option<usize> {
    let mi = s.mass[k];
    if mi > rule.light {
        return None;
    }
    let i = s.src[k] as usize;
    let ci = (rule.gravity * mi / (rule.water_density * parts.area[i])).sqrt();
    let (pi, vi) = (s.pos[k], s.vel[k]);
    let mut best: Option<(f64, usize)> = None;
    s.grid.for_each_near(pi, |kk| {
        // Mirror ghosts are images of particles across a wall, not particles to merge with.
        if kk >= s.n_real || kk == k || s.mass[kk] < rule.ratio * mi {
            return;
        }
        let x = pi - s.pos[kk];
        let r = x.length();
        if r >= 0.5 * s.h[kk] || r <= 0.0 {
            return;
        }
        if (vi - s.vel[kk]).dot(x) / r > -ci {
            return;
        }
        if free.is_some_and(|f| !f[kk]) {
            return;
        }
        if best.is_none_or(|(rb, _)| r < rb) {
            best = Some((r, kk));
        }
    });
    best.map(|(_, kk)| kk)
}

/// Absorbs the overrun particles of the sheet into their absorbers by `rule` (`parts` must be
/// the state `s` was built from) and removes them; returns how many were absorbed.
pub fn absorb(rule: &MergeRule, s: &Sheet, parts: &mut Particles) -> u64 {
    let n = s.n_real;
    let overrun: Vec<bool> = (0..n)
        .map(|k| absorber(rule, s, parts, k, None).is_some())
        .collect();
    if !overrun.contains(&true) {
        return 0;
    }
    let free: Vec<bool> = overrun.iter().map(|o| !o).collect();
    // Sums per absorber, in sheet order: Σ m, Σ m (x − x_j), Σ m v.
    let mut gained: Vec<(f64, DVec2, DVec2)> = vec![(0.0, DVec2::ZERO, DVec2::ZERO); n];
    let mut gone = vec![false; parts.len()];
    let mut absorbed = 0;
    for k in 0..n {
        if !overrun[k] {
            continue;
        }
        if let Some(kk) = absorber(rule, s, parts, k, Some(&free)) {
            let g = &mut gained[kk];
            g.0 += s.mass[k];
            g.1 += s.mass[k] * (s.pos[k] - s.pos[kk]);
            g.2 += s.mass[k] * s.vel[k];
            gone[s.src[k] as usize] = true;
            absorbed += 1;
        }
    }
    for (kk, &(dm, dx, dp)) in gained.iter().enumerate() {
        if dm > 0.0 {
            let j = s.src[kk] as usize;
            let m = parts.mass[j] + dm;
            parts.pos[j] += dx / m;
            parts.vel[j] = (parts.mass[j] * parts.vel[j] + dp) / m;
            parts.mass[j] = m;
        }
    }
    let keep: Vec<bool> = gone.iter().map(|g| !g).collect();
    parts.retain(&keep);
    absorbed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::grid::NeighbourGrid;

    const RULE: MergeRule = MergeRule {
        ratio: 100.0,
        light: 10.0,
        gravity: 9.81,
        water_density: 1000.0,
    };

    /// Particles (position, velocity, mass) on a sheet without ghosts, h = 2 each, rest
    /// area 1 m².
    fn sheet(of: &[(DVec2, DVec2, f64)]) -> (Sheet, Particles) {
        let mut p = Particles::default();
        for (k, &(x, v, m)) in of.iter().enumerate() {
            p.id.push(k as u32);
            p.pos.push(x);
            p.prev.push(x);
            p.vel.push(v);
            p.acc.push(DVec2::ZERO);
            p.mass.push(m);
            p.rho.push(m);
            p.h.push(2.0);
            p.omega.push(1.0);
            p.z.push(f64::NAN);
            p.vz.push(0.0);
            p.restraint.push(0.0);
            p.area.push(1.0);
            p.rest_level.push(f64::NAN);
        }
        let n = of.len();
        let s = Sheet {
            pos: p.pos.clone(),
            vel: p.vel.clone(),
            mass: p.mass.clone(),
            rho: p.rho.clone(),
            h: p.h.clone(),
            omega: p.omega.clone(),
            fill: vec![1.0; n],
            bed: vec![],
            rest_level: vec![],
            src: (0..n as u32).collect(),
            flip: vec![DVec2::ONE; n],
            n_real: n,
            grid: NeighbourGrid::build(&p.pos, 2.0, DVec2::splat(-4.0), DVec2::splat(24.0)),
        };
        (s, p)
    }

    #[test]
    fn an_overrun_particle_gives_its_mass_momentum_and_centre_of_mass() {
        // A heavy particle at 5 m/s reaches a light one at rest 0.5 m ahead (within h/2; its
        // wave speed at 1 mm is 0.1 m/s).
        let (s, mut p) = sheet(&[
            (DVec2::new(10.0, 10.0), DVec2::new(5.0, 1.0), 1000.0),
            (DVec2::new(10.5, 10.0), DVec2::ZERO, 1.0),
        ]);
        let (m0, p0, x0) = (
            1001.0,
            DVec2::new(5000.0, 1000.0),
            DVec2::new(10010.5, 10010.0),
        );
        assert_eq!(absorb(&RULE, &s, &mut p), 1);
        assert_eq!(p.len(), 1);
        assert_eq!(p.id, vec![0]);
        assert_eq!(p.mass[0], m0);
        assert!(
            (p.mass[0] * p.vel[0] - p0).length() < 1e-9,
            "{:?}",
            p.vel[0]
        );
        assert!(
            (p.mass[0] * p.pos[0] - x0).length() < 1e-9,
            "{:?}",
            p.pos[0]
        );
    }

    #[test]
    fn still_water_separating_pairs_and_near_equal_masses_are_left_alone() {
        let x = DVec2::new(10.0, 10.0);
        let ahead = DVec2::new(10.5, 10.0);
        for (v, m_light, m_heavy) in [
            // at rest (a lake)
            (DVec2::ZERO, 1.0, 1000.0),
            // moving away from the light particle
            (DVec2::new(-5.0, 0.0), 1.0, 1000.0),
            // closing more slowly than the light particle's wave speed (0.1 m/s)
            (DVec2::new(0.05, 0.0), 1.0, 1000.0),
            // only 50 times heavier
            (DVec2::new(5.0, 0.0), 10.0, 500.0),
        ] {
            let (s, mut p) = sheet(&[(x, v, m_heavy), (ahead, DVec2::ZERO, m_light)]);
            assert_eq!(absorb(&RULE, &s, &mut p), 0, "{v:?} {m_light} {m_heavy}");
            assert_eq!(p.len(), 2);
        }
        // Outside half the heavy particle's support (h = 2).
        let (s, mut p) = sheet(&[
            (x, DVec2::new(5.0, 0.0), 1000.0),
            (DVec2::new(11.1, 10.0), DVec2::ZERO, 1.0),
        ]);
        assert_eq!(absorb(&RULE, &s, &mut p), 0);
    }

    #[test]
    fn a_particle_that_is_absorbed_absorbs_nothing() {
        // Light ← middle ← heavy, each 1000 × the last, each pair closing faster than the
        // lighter one's wave speed (the middle one's, 1 m deep, is 3.1 m/s): the middle one
        // goes to the heavy one, and a light one that only the middle one overruns stays, so
        // no mass is handed on twice.
        let rule = MergeRule { light: 1e3, ..RULE };
        let (s, mut p) = sheet(&[
            (DVec2::new(10.0, 10.0), DVec2::new(5.0, 0.0), 1e6),
            (DVec2::new(10.4, 10.0), DVec2::new(1.0, 0.0), 1e3),
            (DVec2::new(10.8, 10.0), DVec2::ZERO, 1.0),
        ]);
        // The light one is also within the heavy one's half support (0.8 < 1), and closing:
        // both go to the heavy one.
        assert_eq!(absorb(&rule, &s, &mut p), 2);
        assert_eq!(p.mass, vec![1e6 + 1e3 + 1.0]);
        let (s, mut p) = sheet(&[
            (DVec2::new(10.0, 10.0), DVec2::new(5.0, 0.0), 1e6),
            (DVec2::new(10.9, 10.0), DVec2::new(1.0, 0.0), 1e3),
            (DVec2::new(11.3, 10.0), DVec2::ZERO, 1.0),
        ]);
        // Now the light one is 1.3 m from the heavy one (beyond h/2): only the middle one,
        // which is itself overrun, overruns it, so it stays.
        assert_eq!(absorb(&rule, &s, &mut p), 1);
        assert_eq!(p.mass, vec![1e6 + 1e3, 1.0]);
    }

    #[test]
    fn a_scene_whose_masses_are_within_the_ratio_has_no_rule() {
        let rule = |m: &[f64]| MergeRule::for_masses(100.0, m.iter().copied(), 9.81, 1000.0);
        assert_eq!(rule(&[1.0, 50.0, 99.0]), None);
        assert_eq!(rule(&[1.0, 100.0]).map(|r| r.light), Some(1.0));
        assert_eq!(
            MergeRule::for_masses(0.0, [1.0, 1e6].into_iter(), 9.81, 1000.0),
            None
        );
    }
}
