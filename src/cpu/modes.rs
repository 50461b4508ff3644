//! Linear stability of a state at rest (docs/architecture.md §4.5).
//!
//! Near rest the semi-discrete model is ẍ = K x with K = ∂a/∂x, the Jacobian of the accelerations
//! with respect to the particle positions (velocity terms vanish at rest). A real eigenvalue
//! λ > 0 of K is a static mode: it grows as e^{√λ t} with any time step, and damping only slows
//! it (ẍ = λx − cẋ grows at about λ/c for large c), so a lake that has one will not stay at rest.
//! The search is matrix-free: K v is the central difference of the accelerations with every
//! particle moved by ±ε v, and the rightmost eigenvalue comes from power iteration on K + σI,
//! σ just above an estimate of K's spectral radius (the largest |K v| over 40 plain power
//! iterations; an overestimate only slows the convergence).

use super::CpuBackend;
use crate::model::rng::uniform;
use glam::DVec2;

/// How hard to look for the most unstable mode.
#[derive(Clone, Copy, Debug)]
pub struct ModeSearch {
    /// Most power iterations on the shifted operator (each costs two density and forces passes).
    pub max_iterations: usize,
    /// Stop when λ moved by less than this fraction of the spectral radius over 50 iterations.
    pub tolerance: f64,
}

impl Default for ModeSearch {
    fn default() -> Self {
        ModeSearch {
            max_iterations: 3000,
            tolerance: 1e-7,
        }
    }
}

/// The rightmost eigenvalue of K and where its mode lives.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RestMode {
    /// Particles on the sheet (the ones that move in the mode).
    pub particles: usize,
    /// Estimate of K's rightmost eigenvalue (1/s²); the Rayleigh quotient of the last iterate.
    pub lambda: f64,
    /// e-folding rate without damping, √λ for λ > 0 (1/s); 0 when no mode grows.
    pub growth_rate: f64,
    /// Estimate of K's spectral radius (1/s²): the fastest oscillation is about √ of it.
    pub spectral_radius: f64,
    /// |K v − λ v| / |K v| of the last iterate: small when the mode is an eigenvector.
    pub residual: f64,
    pub iterations: usize,
    /// The particle with the largest share of the mode, its position and share (0..1).
    pub particle: u32,
    pub position: [f64; 2],
    pub share: f64,
    /// Distance from that particle to the nearest boundary particle (m; infinite when none).
    pub wall_distance: f64,
    /// Largest |a| of the state itself (m/s²): near round-off when it is a state at rest, which
    /// is what the figures above assume.
    pub rest_acceleration: f64,
}

impl CpuBackend {
    /// The most unstable mode of the current state, taken as a state at rest. Leaves the state as
    /// it found it, bit for bit.
    pub fn rest_mode(&mut self, search: &ModeSearch) -> RestMode {
        let saved = self.prm;
        // The Newton solve starts from the rest h each time; converge it fully so that the
        // differences see the model's ρ(x), not its stopping rule.
        self.prm.newton_tol = 1e-13;
        self.prm.newton_iters = self.prm.newton_iters.max(20);
        let x0 = self.parts.pos.clone();
        let rest = (
            self.parts.h.clone(),
            self.parts.rho.clone(),
            self.parts.omega.clone(),
        );
        let acc0 = self.parts.acc.clone();
        let mobile: Vec<usize> = (0..x0.len()).filter(|&i| self.on_sheet(i)).collect();
        let eps = 1e-5 * self.spacing;
        let apply = |b: &mut CpuBackend, v: &[DVec2]| -> Vec<DVec2> {
            let mut acc = [Vec::new(), Vec::new()];
            for (side, sign) in [1.0, -1.0].into_iter().enumerate() {
                b.parts.pos.clone_from(&x0);
                for (k, &i) in mobile.iter().enumerate() {
                    b.parts.pos[i] += sign * eps * v[k];
                }
                b.parts.h.clone_from(&rest.0);
                b.parts.rho.clone_from(&rest.1);
                b.parts.omega.clone_from(&rest.2);
                b.rebuild_sheet();
                b.density_pass();
                b.forces_pass();
                acc[side] = mobile.iter().map(|&i| b.parts.acc[i]).collect();
            }
            acc[0]
                .iter()
                .zip(&acc[1])
                .map(|(p, m)| (*p - *m) / (2.0 * eps))
                .collect()
        };
        let norm = |v: &[DVec2]| v.iter().map(|d| d.length_squared()).sum::<f64>().sqrt();
        let dot = |a: &[DVec2], b: &[DVec2]| a.iter().zip(b).map(|(x, y)| x.dot(*y)).sum::<f64>();
        let scale = |v: &mut Vec<DVec2>| {
            let n = norm(v);
            if n > 0.0 {
                v.iter_mut().for_each(|d| *d /= n);
            }
        };
        // The state's own accelerations, with the fully converged density solve.
        self.rebuild_sheet();
        self.density_pass();
        self.forces_pass();
        let rest_acceleration = mobile
            .iter()
            .map(|&i| self.parts.acc[i].length())
            .fold(0.0, f64::max);
        let mut seed = 0x5EED_u64;
        let mut v: Vec<DVec2> = mobile
            .iter()
            .map(|_| DVec2::new(uniform(&mut seed) - 0.5, uniform(&mut seed) - 0.5))
            .collect();
        scale(&mut v);
        // Spectral radius: plain power iteration, a few dozen steps are enough for a shift.
        let mut radius = 0.0f64;
        for _ in 0..40 {
            let mut kv = apply(self, &v);
            radius = radius.max(norm(&kv));
            scale(&mut kv);
            v = kv;
        }
        let sigma = 1.05 * radius;
        let (mut lambda, mut residual) = (0.0, f64::INFINITY);
        // λ after each iteration (its length is the iteration count).
        let mut history: Vec<f64> = Vec::new();
        while history.len() < search.max_iterations && !mobile.is_empty() {
            let kv = apply(self, &v);
            lambda = dot(&v, &kv);
            let r: Vec<DVec2> = kv.iter().zip(&v).map(|(a, b)| *a - lambda * *b).collect();
            residual = norm(&r) / norm(&kv).max(f64::MIN_POSITIVE);
            history.push(lambda);
            let settled = history.len() > 50
                && (lambda - history[history.len() - 51]).abs() < search.tolerance * radius;
            if settled {
                break;
            }
            v = kv.iter().zip(&v).map(|(a, b)| *a + sigma * *b).collect();
            scale(&mut v);
        }
        // Where the mode lives.
        let (mut top, mut share) = (0usize, 0.0f64);
        for (k, d) in v.iter().enumerate() {
            if d.length_squared() > share {
                (top, share) = (k, d.length_squared());
            }
        }
        let at = mobile.get(top).map_or(DVec2::ZERO, |&i| x0[i]);
        let wall_distance = self
            .bnd
            .pos
            .iter()
            .map(|q| q.distance(at))
            .fold(f64::INFINITY, f64::min);
        // Back to the state it was given, bit for bit (a new density pass would move h within
        // the Newton tolerance).
        self.prm = saved;
        self.parts.pos = x0;
        (self.parts.h, self.parts.rho, self.parts.omega) = rest;
        self.parts.acc = acc0;
        self.rebuild_sheet();
        RestMode {
            particles: mobile.len(),
            lambda,
            growth_rate: lambda.max(0.0).sqrt(),
            spectral_radius: radius,
            residual,
            iterations: history.len(),
            particle: mobile.get(top).map_or(0, |&i| self.parts.id[i]),
            position: [at.x, at.y],
            share,
            wall_distance,
            rest_acceleration,
        }
    }
}
