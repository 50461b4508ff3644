//! Accelerations (docs/architecture.md §4): pressure, bed slope (with the balanced bed's wall
//! term and still-water form), dissipation and boundary particles. CPU twin of the GPU forces
//! pass. Friction and the restraint act in the integrator (they are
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
    let beta = prm.beta_visc as f64;
    let (bed_h, bed_grad) = terrain.sample(pi);
    let eta_i = bed_h + ri / rw;
    let gas_p = |rho: f64| prm.gas_k as f64 * (rho - prm.gas_rho0 as f64);
    let mut a = DVec2::ZERO;
    // Only a particle whose kernel reaches a boundary particle takes the wall term; the others
    // take the still-water form where rest levels are kept.
    let fill_i = sheet.fill[me.sheet_index];
    let balanced = (pressure, bed) == (Pressure::Swe, Bed::Balanced);
    let walled = balanced && fill_i < 1.0;
    let still = balanced && !walled && !sheet.rest_level.is_empty();
    let mut wall = WallTerm::default();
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
            (Pressure::Swe, Bed::Balanced | Bed::Pairwise) => {
                // A mirror ghost carries its source's bed (and fill): the image of the whole
                // state. Away from walls f_j = 1 and the term is the pairwise form's, bit for bit.
                let eta_j = sheet.bed[kk] + rj / rw;
                let fill_j = if bed == Bed::Balanced {
                    sheet.fill[kk]
                } else {
                    1.0
                };
                a -= g * (mj / rj) / fill_j * (eta_j - eta_i) * gi;
                // Between particles of very unequal mass the depth part of that difference
                // has no reaction: blend in the momentum-conserving pressure pair.
                let lam = momentum_weight(
                    prm,
                    sheet.mass[me.sheet_index],
                    mj,
                    eta_j - eta_i,
                    eta_j - eta_i - (rj - ri) / rw,
                );
                if lam > 0.0 {
                    let depth_part = -g * (mj / rj) / fill_j * (rj - ri) / rw * gi;
                    let conserving = -g / (2.0 * rw) * mj * (gi + gj);
                    a += lam * (conserving - depth_part);
                }
                if still {
                    let lag_j = eta_j - sheet.rest_level[kk];
                    wall.exact += (mj / rj) / fill_j * lag_j / oj * gj;
                    wall.pressure += (mj / rj) / fill_j * (eta_j - eta_i) * gi;
                    if r < hi {
                        wall.lag += (mj / rj) * k.w(r, hi) * lag_j * lag_j;
                        wall.count += 1.0;
                    }
                }
                if (walled || still) && r < hi {
                    wall.add_pair(
                        x,
                        mj / rj,
                        mj,
                        rj / rw,
                        fill_j,
                        eta_j - eta_i,
                        k.w(r, hi),
                        gi,
                    );
                }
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
                    (beta * mu - alpha * cb) * mu / rb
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
                // acts through the density it adds (and, balanced, through i's own term).
                (Pressure::Swe, Bed::Balanced | Bed::Pairwise) => {
                    if walled {
                        wall.walls += v * gi;
                    }
                }
                (Pressure::Swe, Bed::Analytic) => a -= g / rw * ri * v * gi / oi,
                // Paper eq 17 with Ψ_k = ρ0 V_k.
                (Pressure::Gas, _) => a -= prm.gas_rho0 as f64 * v * gas_p(ri) / (ri * ri) * gi,
            }
            // Monaghan viscosity against the resting wall.
            let vx = me.vel.dot(x);
            if matches!(visc, Viscosity::Artificial | Viscosity::LaxFriedrichs) && vx < 0.0 {
                let mu = hi * vx / (r * r + 0.01 * hi * hi);
                let mut pi_ib = -alpha * ci * mu / ri;
                if visc == Viscosity::Artificial {
                    pi_ib += beta * mu * mu / ri;
                }
                a -= ri * v * pi_ib * gi;
            }
        });
    }
    if bed == Bed::Analytic || pressure == Pressure::Gas {
        a -= g * bed_grad;
    }
    if walled {
        a += wall.acceleration(me, prm, fill_i, bed_grad);
    } else if still {
        a += wall.still_water(me, prm, bed_grad, eta_i - sheet.rest_level[me.sheet_index]);
    }
    a
}

/// The balanced bed's sums beyond the pair sum: i's own term next to walls (docs/architecture.md
/// §4.5, `acceleration`) and the still-water form elsewhere (§4.6, `still_water`).
///
/// Next to walls: the pair sum −g Σ_l V_l (η_l − η_i) ∇W_il / f_l (f_l = 1 − B_l) equals the
/// adjoint of the density map, −g Σ_l V_l (η_l − η̄_i) ∇W_il / f_l − g (η_i − η̄_i)/d_w
/// ∂η_i/∂x_i, except for i's own term: this adds g δ (Σ_l V_l ∇W_il / f_l + ∂η_i/∂x_i / d_w),
/// δ = η̄_i − η_i. With it the linearisation at rest is symmetric next to boundary particles,
/// where the pairwise form's is not. η̄_i is the Shepard mean of the neighbours' levels taken back to x_i along the SPH
/// surface gradient (the plain mean is biased wherever the surface slopes), and every level is
/// taken relative to η_i, so all of it is exactly zero on a flat surface.
#[derive(Default)]
struct WallTerm {
    /// Σ_l V_l W_il (η_l − η_i), Σ V W d_l, Σ V W and Σ V W (x_l − x_i): the Shepard means.
    level: f64,
    depth: f64,
    weight: f64,
    offset: DVec2,
    /// Σ_l V_l (η_l − η_i) ∇W_il and Σ_l V_l |∇W_il| r_il: the surface gradient and twice the
    /// part of the kernel the water fills (2 inside the water), which normalises it and below
    /// ½ turns the term off.
    gradient: DVec2,
    spread: f64,
    /// Σ_l V_l ∇W_il / f_l.
    volumes: DVec2,
    /// Σ_l m_l ∇W_il and Σ_k V_k ∇W_ik: ∂ρ_i/∂x_i's water and wall parts.
    mass: DVec2,
    walls: DVec2,
    /// The still-water form's (away from walls), with ℓ_l = η_l − η̂_l each level's lag behind its
    /// rest level: the exact gradient's Σ_l V_l ℓ_l ∇W(h_l) / (f_l Ω_l), the pair sum's pressure
    /// Σ_l V_l (η_l − η_i) ∇W_il / f_l, and Σ_l V_l W_il ℓ_l².
    exact: DVec2,
    pressure: DVec2,
    lag: f64,
    /// Neighbours within h_i.
    count: f64,
}

/// Surface slope (dimensionless) above which the still-water form gives way to the pair sum.
/// Where the form acts, a slope the rest levels have followed is held rather than restored, so
/// the form must leave real slopes to the pair sum: 1e-5 (1 cm per km) is thirty times a lake's
/// f32 level noise over a kernel, and a river of slope 1e-4 keeps 99 % of its gradient.
pub const STILL_SLOPE: f64 = 1e-5;
/// Lag (m) of the levels behind their rest levels above which the still-water form gives way to
/// the pair sum: water that rose or fell by more than this over τ is not still (f32's level
/// noise at 1000 m is 6e-5 m), and at a shoreline the form's own term would take such a lag as a
/// level difference.
pub const STILL_LAG: f64 = 1e-3;
/// Neighbours within h_i at and below which the form is off, rising to full weight at twice as
/// many: a pond of a few particles is not resolved water.
pub const STILL_FEW: f64 = 3.0;

impl WallTerm {
    /// Neighbour l at x_i − x_l = `x` (closer than h_i), of volume V_l = m_l/ρ_l, mass, depth
    /// and fill, level relative to η_i, W_il and ∇W_il.
    #[allow(clippy::too_many_arguments)]
    fn add_pair(&mut self, x: DVec2, v: f64, m: f64, d: f64, f: f64, deta: f64, w: f64, gw: DVec2) {
        let vw = v * w;
        self.level += vw * deta;
        self.depth += vw * d;
        self.weight += vw;
        self.offset -= vw * x;
        self.gradient += v * deta * gw;
        self.spread += v * gw.dot(x).abs();
        self.volumes += v / f * gw;
        self.mass += m * gw;
    }

    /// g δ (Σ_l V_l ∇W_il / f_l + ∂η_i/∂x_i / d_w) with ∂η_i/∂x_i = (Σ m_l ∇W_il + ρ_i Σ V_k
    /// ∇W_ik)/(ρw Ω_i f_i) + ∇H, the weight floored at d_w = max(d_i, d̄_i, h_i |∇H|) (1/d_i
    /// alone is stiff in thin water on slopes).
    fn acceleration(&self, me: &Me, prm: &SimParams, fill_i: f64, bed_grad: DVec2) -> DVec2 {
        // Less than a quarter of a kernel of water: its surface gradient would be noise (and a
        // lone particle's density solve is degenerate, ρh² the same at every h, so f32 and f64
        // may settle it at different h). No wall term.
        if self.weight <= 0.0 || self.spread < 0.5 {
            return DVec2::ZERO;
        }
        let g = prm.gravity as f64;
        let rw = prm.water_density as f64;
        // The surface gradient, normalised by the part of the kernel that holds water (by no
        // less than half).
        let slope = self.gradient / (0.5 * self.spread).max(0.5);
        let delta = (self.level - slope.dot(self.offset)) / self.weight;
        let depth_bar = self.depth / self.weight;
        let d_w = (me.rho / rw).max(depth_bar).max(me.h * bed_grad.length());
        // Where the fill is floored, ρ_i no longer follows the wall.
        let walls = if fill_i > super::density::FILL_FLOOR {
            self.walls
        } else {
            DVec2::ZERO
        };
        let own = (self.mass + me.rho * walls) / (rw * me.omega * fill_i) + bed_grad;
        g * delta * (self.volumes + own / d_w)
    }

    /// The still-water form (docs/architecture.md §4.6): where the surface is still against the
    /// bed, the pair sum's pressure −g Σ V (η_l − η_i) ∇W_il / f_l is replaced by the exact
    /// gradient of the water's energy about the rest levels, E = ½ g ρw Σ_k V_k (η_k − η̂_k)²:
    /// a = pair sum + w (−∇E/m_i + g Σ V (η_l − η_i) ∇W_il / f_l), `lag_i` = η_i − η̂_i. E is a
    /// sum of squares and the rest levels change over τ, so at rest the linearisation is E's
    /// Hessian, positive: a lake at rest stays there on any bed. The weight w is s(spread) s(n) /
    /// ((1 + q⁴)(1 + (G/G_c)²)(1 + Λ²/ε²)), s smoothsteps of the kernel's water part and of the
    /// neighbour count n, q = 10 |G| / |∇H|, G the SPH surface slope, Λ² the lags' mean square
    /// about i: 1 in a still lake, 0 on a flat bed, in flows, in thin films on slopes, in water
    /// that rises or falls and in ponds of a few particles.
    fn still_water(&self, me: &Me, prm: &SimParams, bed_grad: DVec2, lag_i: f64) -> DVec2 {
        if self.weight <= 0.0 || self.spread < 0.5 {
            return DVec2::ZERO;
        }
        let b = bed_grad.length();
        if b == 0.0 {
            return DVec2::ZERO;
        }
        let g = prm.gravity as f64;
        let rw = prm.water_density as f64;
        let slope = (self.gradient / (0.5 * self.spread).max(0.5)).length();
        let q2 = (10.0 * slope / b).powi(2);
        let t = ((self.spread - 0.5) / 0.5).clamp(0.0, 1.0);
        let n = ((self.count - STILL_FEW) / STILL_FEW).clamp(0.0, 1.0);
        let lag2 = lag_i * lag_i + self.lag / self.weight;
        let weight = t * t * (3.0 - 2.0 * t) * n * n * (3.0 - 2.0 * n)
            / ((1.0 + q2 * q2)
                * (1.0 + (slope / STILL_SLOPE).powi(2))
                * (1.0 + lag2 / (STILL_LAG * STILL_LAG)));
        let own = self.mass / (rw * me.omega) + bed_grad;
        let exact = -g * self.exact - g * lag_i * own / (me.rho / rw);
        weight * (exact + g * self.pressure)
    }
}

#[inline]
pub fn wave_speed(g: f64, depth: f64) -> f64 {
    (g * depth.max(0.0)).sqrt()
}

/// How much of pair (i, j)'s depth gradient is taken in the momentum-conserving form
/// (docs/architecture.md §4.6): s(m_i/m_j) · Δη²/(Δη² + Δb²), with s rising from 0 at a mass
/// ratio of R = `model.momentum_ratio` to 1 at 10 R (log-linear) and Δη, Δb the pair's level and
/// bed differences. 0 for a lake at rest (Δη = 0), 1 on a flat bed for masses 10 R apart.
#[inline]
pub fn momentum_weight(prm: &SimParams, mi: f64, mj: f64, deta: f64, dbed: f64) -> f64 {
    let r = prm.momentum_ratio as f64;
    if r <= 0.0 || (mi <= r * mj && mj <= r * mi) {
        return 0.0;
    }
    let s = ((mi / mj).max(mj / mi) / r).log10().min(1.0);
    let e2 = deta * deta;
    if e2 == 0.0 {
        return 0.0;
    }
    s * e2 / (e2 + dbed * dbed)
}

#[cfg(test)]
mod tests {
    use super::momentum_weight;
    use crate::model::params::SimParams;
    use bytemuck::Zeroable;

    #[test]
    fn the_momentum_weight_is_zero_at_rest_and_within_the_ratio_and_one_on_a_flat_bed() {
        let mut prm = SimParams::zeroed();
        prm.momentum_ratio = 10.0;
        let w = |mi, mj, deta, dbed| momentum_weight(&prm, mi, mj, deta, dbed);
        // Masses within R, or a level difference the bed balances: the balanced form alone.
        assert_eq!(w(1.0, 10.0, 1.0, 0.0), 0.0);
        assert_eq!(w(1e4, 1.0, 0.0, -50.0), 0.0);
        // 10 R apart on a flat bed: the conserving pair alone; symmetric in i and j.
        assert_eq!(w(1e4, 1.0, -3.0, 0.0), 1.0);
        assert_eq!(w(1.0, 1e4, 3.0, 0.0), 1.0);
        // Log-linear between R and 10 R.
        assert!((w(10.0 * 10f64.sqrt(), 1.0, 1.0, 0.0) - 0.5).abs() < 1e-12);
        // Near rest it is second order in the level's departure: 1e-3 of the bed step gives 1e-6.
        assert!((w(1e4, 1.0, 1e-3, 1.0) - 1e-6).abs() < 1e-11);
        prm.momentum_ratio = 0.0;
        assert_eq!(momentum_weight(&prm, 1e4, 1.0, -3.0, 0.0), 0.0);
    }
}
