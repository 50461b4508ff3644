//! Density and smoothing length (paper eqs 4, 10, 16; docs/architecture.md §4). CPU twin of the GPU density
//! pass.
//!
//! h_i = κ (m_i/ρ_i)^½ is eq 10 with ρ0 = m_i/Δx² (for equal masses it is the paper's
//! h0 (ρ0/ρ_i)^½). Boundary particles mirror the fluid's own density: they contribute
//! ρ_i V_k W(x_ik, h_i), so ρ_i = Σ_j m_j W_ij / (1 − Σ_k V_k W_ik): a wall looks like more
//! water at the same depth, at any depth. (The paper's ρ0 V_k of eq 16 is right at one depth
//! only; with `pressure = "gas"` it is used as written.)

use super::{Boundary, Sheet};
use crate::model::kernels::KernelKind;
use crate::model::params::{Pressure, SimParams, Smoothing};
use glam::DVec2;

pub struct DensityOut {
    pub rho: f64,
    pub h: f64,
    /// Grad-h factor Ω = 1 + (h / 2ρ) ∂ρ/∂h (1 when h does not follow ρ).
    pub omega: f64,
    /// The part of the kernel that is water, 1 − Σ_k V_k W(x_ik, h_i) (floored as the density
    /// is): the balanced surface gradient weighs each neighbour by its inverse.
    pub fill: f64,
}

/// The least fill 1 − Σ_k V_k W a kernel is given (deep in a wall's layers the sum would
/// otherwise blow the density up); where it applies, ρ no longer follows the wall.
pub const FILL_FLOOR: f64 = 0.25;

/// Sums Σ m_j W, Σ m_j ∂W/∂h over the sheet and Σ V_k W, Σ V_k ∂W/∂h over boundaries.
#[inline]
fn sums(p: DVec2, h: f64, k: KernelKind, sheet: &Sheet, bnd: &Boundary) -> (f64, f64, f64, f64) {
    let (mut rf, mut drf, mut sb, mut dsb) = (0.0, 0.0, 0.0, 0.0);
    sheet.grid.for_each_near(p, |j| {
        let r = p.distance(sheet.pos[j]);
        if r < h {
            let m = sheet.mass[j];
            rf += m * k.w(r, h);
            drf += m * k.dw_dh(r, h);
        }
    });
    if let Some(g) = &bnd.grid {
        g.for_each_near(p, |b| {
            let r = p.distance(bnd.pos[b]);
            if r < h {
                sb += bnd.volume[b] * k.w(r, h);
                dsb += bnd.volume[b] * k.dw_dh(r, h);
            }
        });
    }
    (rf, drf, sb, dsb)
}

/// ρ(h), ∂ρ/∂h and the fill 1 − Σ V_k W, boundaries included.
#[inline]
fn rho_of_h(p: DVec2, h: f64, prm: &SimParams, sheet: &Sheet, bnd: &Boundary) -> (f64, f64, f64) {
    let (rf, drf, sb, dsb) = sums(p, h, prm.kernel_kind(), sheet, bnd);
    if prm.pressure() == Pressure::Gas {
        let r0 = prm.gas_rho0 as f64;
        return (rf + r0 * sb, drf + r0 * dsb, 1.0);
    }
    let den = (1.0 - sb).max(FILL_FLOOR);
    let rho = rf / den;
    let drho = if 1.0 - sb > FILL_FLOOR {
        (drf * den + rf * dsb) / (den * den)
    } else {
        drf / den
    };
    (rho, drho, den)
}

/// What the density pass knows of particle i before it runs.
#[derive(Clone, Copy)]
pub struct Query {
    pub pos: DVec2,
    pub mass: f64,
    /// Last step's smoothing length and density (the Newton start and eq 10's ρ).
    pub h_prev: f64,
    pub rho_prev: f64,
    /// Rest area A_i (`Particles::area`): eq 10's ρ0 = m/A.
    pub area: f64,
    /// Largest h the neighbour grid supports this step.
    pub h_cap: f64,
}

pub fn density(q: &Query, prm: &SimParams, sheet: &Sheet, bnd: &Boundary) -> DensityOut {
    let Query {
        pos: p,
        mass,
        h_prev,
        rho_prev,
        area,
        h_cap,
    } = *q;
    let h0 = prm.h0 as f64;
    // h = h0 (ρ0/ρ)^½ with ρ0 = m/A: for A = Δx² this is κ (m/ρ)^½ (κ = h0/Δx).
    let h0_rho0 = h0 * h0 * mass / area;
    let (h_min, h_max) = (prm.h_min as f64, (prm.h_max as f64).min(h_cap));
    match prm.smoothing() {
        Smoothing::Fixed => {
            let h = (prm.h0 as f64).min(h_cap);
            let (rho, _, fill) = rho_of_h(p, h, prm, sheet, bnd);
            DensityOut {
                rho,
                h,
                omega: 1.0,
                fill,
            }
        }
        Smoothing::Paper => {
            let h = (h0_rho0 / rho_prev.max(1e-12)).sqrt().clamp(h_min, h_max);
            let (rho, _, fill) = rho_of_h(p, h, prm, sheet, bnd);
            DensityOut {
                rho,
                h,
                omega: 1.0,
                fill,
            }
        }
        Smoothing::Newton => {
            // Solve f(h) = ρ(h) − ρ0 h0²/h² = 0.
            let target = |h: f64| h0_rho0 / (h * h);
            let mut h = h_prev.clamp(h_min, h_max);
            let tol = prm.newton_tol as f64;
            let (mut rho, mut drho, mut fill) = rho_of_h(p, h, prm, sheet, bnd);
            for _ in 0..prm.newton_iters.max(1) {
                let f = rho - target(h);
                let df = drho + 2.0 * target(h) / h;
                let mut hn = if df.abs() > 0.0 { h - f / df } else { h };
                // Damp wild steps; stay in bounds.
                hn = hn.clamp(0.5 * h, 1.5 * h).clamp(h_min, h_max);
                let done = ((hn - h) / h).abs() < tol;
                h = hn;
                (rho, drho, fill) = rho_of_h(p, h, prm, sheet, bnd);
                if done {
                    break;
                }
            }
            let clamped = h <= h_min * (1.0 + 1e-9) || h >= h_max * (1.0 - 1e-9);
            let omega = if clamped {
                1.0
            } else {
                (1.0 + h / (2.0 * rho) * drho).max(0.1)
            };
            DensityOut {
                rho,
                h,
                omega,
                fill,
            }
        }
    }
}

/// Number of sheet neighbours within h (self excluded), for statistics.
pub fn neighbour_count(p: DVec2, h: f64, sheet: &Sheet) -> u32 {
    let mut n = 0u32;
    sheet.grid.for_each_near(p, |j| {
        let r = p.distance(sheet.pos[j]);
        if r < h && r > 0.0 {
            n += 1;
        }
    });
    n
}
