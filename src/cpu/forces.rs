//! Accelerations (docs/architecture.md §4): pressure, bed slope, dissipation and boundary particles. CPU twin
//! of the GPU forces pass. Friction and the restraint act in the integrator (they are
//! semi-implicit velocity corrections).

use super::{Boundary, Sheet};
use crate::model::kernels::KernelKind;
use crate::model::params::{Bed, Pressure, SimParams, Viscosity};
use crate::scene::terrain::Heightfield;
use glam::DVec2;

/// What the forces pass needs of particle i.
pub struct Me {
    pub sheet_index: usize,
    pub pos: DVec2,
    pub vel: DVec2,
    pub rho: f64,
    pub h: f64,
    pub omega: f64,
}

pub fn acceleration(
    me: &Me,
    prm: &SimParams,
    sheet: &Sheet,
    bnd: &Boundary,
    terrain: &Heightfield,
) -> DVec2 {
    let k = prm.kernel_kind();
    // The paper's force kernels: spiky gradient for pressure.
    let grad = |r: f64, h: f64| -> f64 {
        match k {
            KernelKind::Paper => KernelKind::Paper.grad_factor(r, h),
            KernelKind::Wendland => KernelKind::Wendland.grad_factor(r, h),
        }
    };
    let g = prm.gravity as f64;
    let rw = prm.water_density as f64;
    let (pi, ri, hi, oi) = (me.pos, me.rho, me.h, me.omega);
    let ci = wave_speed(g, ri / rw);
    let pressure = prm.pressure();
    let bed = prm.bed();
    let visc = prm.viscosity();
    let alpha = prm.alpha_visc as f64;
    let (bed_h, bed_grad) = terrain.sample(pi);
    let eta_i = bed_h + ri / rw;
    let gas_p = |rho: f64| prm.gas_k as f64 * (rho - prm.gas_rho0 as f64);
    let mut a = DVec2::ZERO;
    sheet.grid.for_each_near(pi, |kk| {
        if kk == me.sheet_index {
            return;
        }
        let pj = sheet.pos[kk];
        let x = pi - pj;
        let r = x.length();
        let hj = sheet.h[kk];
        if r >= hi.max(hj) || r <= 0.0 {
            return;
        }
        let mj = sheet.mass[kk];
        let rj = sheet.rho[kk];
        let oj = sheet.omega[kk];
        let gi = grad(r, hi) * x;
        let gj = grad(r, hj) * x;
        match (pressure, bed) {
            (Pressure::Swe, Bed::Analytic) => {
                a -= g / (2.0 * rw) * mj * (gi / oi + gj / oj);
            }
            (Pressure::Swe, Bed::Balanced) => {
                // A mirror ghost carries its source's bed: the image of the whole state.
                let eta_j = sheet.bed[kk] + rj / rw;
                a -= g * (mj / rj) * (eta_j - eta_i) * gi;
            }
            (Pressure::Gas, _) => {
                a -= mj * (gas_p(ri) + gas_p(rj)) / (2.0 * rj * ri) * gi;
            }
        }
        let vij = me.vel - sheet.vel[kk];
        let vx = vij.dot(x);
        match visc {
            Viscosity::None => {}
            Viscosity::Paper => {
                a -= prm.mu as f64 / ri * mj / rj * vij * KernelKind::visc_laplacian(r, hi);
            }
            Viscosity::Artificial | Viscosity::LaxFriedrichs if vx < 0.0 => {
                let hb = 0.5 * (hi + hj);
                let cb = 0.5 * (ci + wave_speed(g, rj / rw));
                let rb = 0.5 * (ri + rj);
                let pi_ij = if visc == Viscosity::Artificial {
                    let mu = hb * vx / (r * r + 0.01 * hb * hb);
                    -alpha * cb * mu / rb
                } else {
                    -alpha * cb * vx / r / rb
                };
                a -= mj * pi_ij * 0.5 * (gi + gj);
            }
            _ => {}
        }
    });
    if let Some(bg) = &bnd.grid {
        bg.for_each_near(pi, |b| {
            let x = pi - bnd.pos[b];
            let r = x.length();
            if r >= hi || r <= 0.0 {
                return;
            }
            let gi = grad(r, hi) * x;
            let v = bnd.volume[b];
            match (pressure, bed) {
                // Mirror of particle i itself: mass ρ_i V_k, density ρ_i (see density.rs). In
                // the surface-gradient form the mirror's η is η_i: its term is zero, and the wall
                // acts through the density it adds.
                (Pressure::Swe, Bed::Balanced) => {}
                (Pressure::Swe, Bed::Analytic) => a -= g / rw * ri * v * gi / oi,
                // Paper eq 17 with Ψ_k = ρ0 V_k.
                (Pressure::Gas, _) => a -= prm.gas_rho0 as f64 * v * gas_p(ri) / (ri * ri) * gi,
            }
            // Monaghan viscosity against the resting wall.
            let vx = me.vel.dot(x);
            if matches!(visc, Viscosity::Artificial | Viscosity::LaxFriedrichs) && vx < 0.0 {
                let mu = hi * vx / (r * r + 0.01 * hi * hi);
                let pi_ib = -alpha * ci * mu / ri;
                a -= ri * v * pi_ib * gi;
            }
        });
    }
    if bed == Bed::Analytic || pressure == Pressure::Gas {
        a -= g * bed_grad;
    }
    a
}

#[inline]
pub fn wave_speed(g: f64, depth: f64) -> f64 {
    (g * depth.max(0.0)).sqrt()
}
