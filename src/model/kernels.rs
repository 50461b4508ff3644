//! Two-dimensional SPH kernels. `h` is always the *support radius*: W(r, h) = 0 for r ≥ h.
//!
//! Two families are offered:
//! - [`KernelKind::Paper`]: the paper's eqs 5–7 (Müller et al. 2003): poly6 for density, the spiky
//!   gradient for pressure and the viscosity Laplacian. Mixing kernels is not variationally
//!   consistent, but it is what the paper ran.
//! - [`KernelKind::Wendland`]: Wendland C2 for density and its own gradient. It has no pairing
//!   instability and makes the SWE pressure term the exact gradient of the potential energy, which
//!   is what the analytic validations need.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Which kernel family the model uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    /// poly6 / spiky / viscosity, as in the paper.
    Paper,
    /// Wendland C2 throughout (default).
    #[default]
    Wendland,
}

impl KernelKind {
    /// Density kernel W(r, h).
    #[inline]
    pub fn w(self, r: f64, h: f64) -> f64 {
        if r >= h {
            return 0.0;
        }
        match self {
            KernelKind::Paper => {
                let d = h * h - r * r;
                4.0 / (PI * h.powi(8)) * d * d * d
            }
            KernelKind::Wendland => {
                let q = r / h;
                let a = 1.0 - q;
                7.0 / (PI * h * h) * a * a * a * a * (1.0 + 4.0 * q)
            }
        }
    }

    /// Magnitude factor of the gradient: ∇W(x_ij) = `grad_factor(r, h)` · x_ij, where
    /// x_ij = x_i − x_j. The factor is ≤ 0 (the kernel decreases outwards).
    #[inline]
    pub fn grad_factor(self, r: f64, h: f64) -> f64 {
        if r >= h || r <= 0.0 {
            return 0.0;
        }
        match self {
            KernelKind::Paper => {
                let a = h - r;
                -30.0 / (PI * h.powi(5)) * a * a / r
            }
            KernelKind::Wendland => {
                let q = r / h;
                let a = 1.0 - q;
                // dW/dr = 7/(π h²) · (−20 q (1−q)³) / h; divide by r for the vector form.
                -140.0 / (PI * h.powi(4)) * a * a * a
            }
        }
    }

    /// ∂W/∂h at fixed r, for Newton's solve of density and smoothing length together.
    #[inline]
    pub fn dw_dh(self, r: f64, h: f64) -> f64 {
        if r >= h {
            return 0.0;
        }
        match self {
            KernelKind::Paper => {
                let d = h * h - r * r;
                4.0 / PI * (6.0 * h * d * d / h.powi(8) - 8.0 * d * d * d / h.powi(9))
            }
            KernelKind::Wendland => {
                let q = r / h;
                let a = 1.0 - q;
                let f = a * a * a * a * (1.0 + 4.0 * q);
                let fq = -20.0 * q * a * a * a;
                -7.0 / (PI * h * h * h) * (2.0 * f + q * fq)
            }
        }
    }

    /// Laplacian of the viscosity kernel (paper eq 7), used by `viscosity = "paper"` only.
    #[inline]
    pub fn visc_laplacian(r: f64, h: f64) -> f64 {
        if r >= h {
            0.0
        } else {
            40.0 / (PI * h.powi(5)) * (h - r)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ W dA over the disc of radius h, by midpoint rule in polar coordinates.
    fn integral(k: KernelKind, h: f64) -> f64 {
        let n = 4000;
        let dr = h / n as f64;
        (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                k.w(r, h) * 2.0 * PI * r * dr
            })
            .sum()
    }

    #[test]
    fn kernels_are_normalised() {
        for k in [KernelKind::Paper, KernelKind::Wendland] {
            for h in [0.05, 1.0, 2.66] {
                let i = integral(k, h);
                assert!((i - 1.0).abs() < 1e-5, "{k:?} h={h}: ∫W = {i}");
            }
        }
    }

    #[test]
    fn gradient_points_inwards_and_matches_finite_difference() {
        let h = 1.3;
        for k in [KernelKind::Paper, KernelKind::Wendland] {
            for r in [0.1, 0.5, 0.9, 1.2] {
                assert!(k.grad_factor(r, h) < 0.0);
                if k == KernelKind::Wendland {
                    let e = 1e-6;
                    let fd = (k.w(r + e, h) - k.w(r - e, h)) / (2.0 * e);
                    let an = k.grad_factor(r, h) * r;
                    assert!(
                        (fd - an).abs() < 1e-6 * (1.0 + an.abs()),
                        "r={r} fd={fd} an={an}"
                    );
                }
            }
            assert_eq!(k.grad_factor(h, h), 0.0);
        }
    }

    #[test]
    fn dw_dh_matches_finite_difference() {
        for k in [KernelKind::Paper, KernelKind::Wendland] {
            for (r, h) in [(0.2, 1.0), (0.7, 1.1), (0.0, 0.5)] {
                let e = 1e-6;
                let fd = (k.w(r, h + e) - k.w(r, h - e)) / (2.0 * e);
                let an = k.dw_dh(r, h);
                assert!(
                    (fd - an).abs() < 1e-5 * (1.0 + an.abs()),
                    "{k:?}: fd={fd} an={an}"
                );
            }
        }
    }
}
