//! Analytic solutions for validation (SWASHES, Delestre et al. 2013): Ritter and Stoker dam
//! breaks, Thacker's radial and planar oscillations in a paraboloid bowl. Depths in metres,
//! velocities in m/s; `x0` is the dam position.

/// Ritter: dam break over a dry bed. Returns (depth, velocity) at x, time t > 0.
pub fn ritter(x: f64, t: f64, x0: f64, hl: f64, g: f64) -> (f64, f64) {
    let c = (g * hl).sqrt();
    let (xa, xb) = (x0 - t * c, x0 + 2.0 * t * c);
    if x <= xa {
        (hl, 0.0)
    } else if x <= xb {
        let s = c - (x - x0) / (2.0 * t);
        (4.0 / (9.0 * g) * s * s, 2.0 / 3.0 * ((x - x0) / t + c))
    } else {
        (0.0, 0.0)
    }
}

/// Stoker: dam break over a wet bed. The middle state c_m solves
/// −8 g hr c_m² (√(g hl) − c_m)² + (c_m² − g hr)² (c_m² + g hr) = 0.
pub struct Stoker {
    pub x0: f64,
    pub hl: f64,
    pub hr: f64,
    pub g: f64,
    pub cm: f64,
}

impl Stoker {
    pub fn new(x0: f64, hl: f64, hr: f64, g: f64) -> Stoker {
        let f = |c: f64| {
            let c2 = c * c;
            -8.0 * g * hr * c2 * ((g * hl).sqrt() - c).powi(2)
                + (c2 - g * hr).powi(2) * (c2 + g * hr)
        };
        let (mut a, mut b) = ((g * hr).sqrt(), (g * hl).sqrt());
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if f(a) * f(m) <= 0.0 {
                b = m;
            } else {
                a = m;
            }
        }
        Stoker {
            x0,
            hl,
            hr,
            g,
            cm: 0.5 * (a + b),
        }
    }

    pub fn middle_depth(&self) -> f64 {
        self.cm * self.cm / self.g
    }
    pub fn middle_speed(&self) -> f64 {
        2.0 * ((self.g * self.hl).sqrt() - self.cm)
    }
    pub fn shock(&self, t: f64) -> f64 {
        let c2 = self.cm * self.cm;
        self.x0 + t * 2.0 * c2 * ((self.g * self.hl).sqrt() - self.cm) / (c2 - self.g * self.hr)
    }

    pub fn at(&self, x: f64, t: f64) -> (f64, f64) {
        let (g, x0) = (self.g, self.x0);
        let c = (g * self.hl).sqrt();
        let xa = x0 - t * c;
        let xb = x0 + t * (2.0 * c - 3.0 * self.cm);
        if x <= xa {
            (self.hl, 0.0)
        } else if x <= xb {
            let s = c - (x - x0) / (2.0 * t);
            (4.0 / (9.0 * g) * s * s, 2.0 / 3.0 * ((x - x0) / t + c))
        } else if x <= self.shock(t) {
            (self.middle_depth(), self.middle_speed())
        } else {
            (self.hr, 0.0)
        }
    }
}

/// Thacker's radially symmetric oscillation in the bowl z(r) = −h0 (1 − r²/a²); r0 sets the
/// amplitude through A = (a² − r0²)/(a² + r0²); period T = 2π/ω, ω = √(8 g h0)/a.
pub struct ThackerRadial {
    pub h0: f64,
    pub a: f64,
    pub r0: f64,
    pub g: f64,
}

impl ThackerRadial {
    pub fn omega(&self) -> f64 {
        (8.0 * self.g * self.h0).sqrt() / self.a
    }
    pub fn period(&self) -> f64 {
        std::f64::consts::TAU / self.omega()
    }
    fn big_a(&self) -> f64 {
        let (a2, r2) = (self.a * self.a, self.r0 * self.r0);
        (a2 - r2) / (a2 + r2)
    }
    /// Depth at distance r from the bowl's centre.
    pub fn depth(&self, r: f64, t: f64) -> f64 {
        let (aa, w) = (self.big_a(), self.omega());
        let k = 1.0 - aa * (w * t).cos();
        let z = -self.h0 * (1.0 - r * r / (self.a * self.a));
        let eta = self.h0
            * ((1.0 - aa * aa).sqrt() / k
                - 1.0
                - r * r / (self.a * self.a) * ((1.0 - aa * aa) / (k * k) - 1.0));
        (eta - z).max(0.0)
    }
    /// Surface at t = 0 as η(r) = c0 − c2 r² (for the scene's water block).
    pub fn initial_surface(&self) -> (f64, f64) {
        let aa = self.big_a();
        let c0 = self.h0 * ((1.0 - aa * aa).sqrt() / (1.0 - aa) - 1.0);
        let c2 = self.h0 / (self.a * self.a) * ((1.0 - aa * aa) / (1.0 - aa).powi(2) - 1.0);
        (c0, c2)
    }
}

/// Thacker's planar surface oscillating in the same bowl; `eta` is SWASHES's η, ω = √(2 g h0)/a.
/// Coordinates relative to the bowl's centre.
pub struct ThackerPlanar {
    pub h0: f64,
    pub a: f64,
    pub eta: f64,
    pub g: f64,
}

impl ThackerPlanar {
    pub fn omega(&self) -> f64 {
        (2.0 * self.g * self.h0).sqrt() / self.a
    }
    pub fn period(&self) -> f64 {
        std::f64::consts::TAU / self.omega()
    }
    pub fn depth(&self, x: f64, y: f64, t: f64) -> f64 {
        let w = self.omega() * t;
        let z = -self.h0 * (1.0 - (x * x + y * y) / (self.a * self.a));
        let surf = self.eta * self.h0 / (self.a * self.a)
            * (2.0 * x * w.cos() + 2.0 * y * w.sin() - self.eta);
        (surf - z).max(0.0)
    }
    pub fn velocity(&self, t: f64) -> (f64, f64) {
        let w = self.omega();
        (-self.eta * w * (w * t).sin(), self.eta * w * (w * t).cos())
    }
}

/// Relative L1 error ∫|d − d_exact| / ∫ d_exact over equally weighted samples.
pub fn relative_l1(got: &[f64], exact: &[f64]) -> f64 {
    let num: f64 = got.iter().zip(exact).map(|(a, b)| (a - b).abs()).sum();
    let den: f64 = exact.iter().sum();
    num / den
}

// Checked against independent values: published SWASHES numbers, the shallow-water equations'
// residuals, conservation and the jump conditions (tests.rs).
#[cfg(test)]
mod tests;
