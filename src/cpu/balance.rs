//! Mass balancing of lakes at rest (docs/architecture.md §4, "Lakes at rest").
//!
//! With the balanced bed the surface-gradient force −g Σ_j V_j (η_j − η_i) ∇W_ij vanishes when η
//! is the same at every particle, so a lake starts at rest exactly when the SPH depth ρ_i/ρw
//! equals the stated depth L − H(x_i) at every particle. The lattice masses give the
//! kernel-smoothed depth instead, which differs wherever the bed is rough and at every shoreline.
//!
//! Balancing solves ρ_i(m) = t_i for the masses with each smoothing length held (at h0 to
//! start; with h free the problem is badly conditioned: h follows m, and the sweeps stall). In log space the
//! sweep ln m ← ln m + ln(t/ρ) is a fixed-point iteration; Anderson acceleration (Walker & Ni
//! 2011) makes it converge in a few hundred sweeps on real DEMs. Each balanced particle then
//! gets the rest area A_i = m_i h0²/(ρ_i h_i²), so that the smoothing-length rule
//! h = h0 (ρ0/ρ)^½ with ρ0 = m/A gives back its held h_i at rest: the state the sweeps balanced
//! is the model's own.
//!
//! Where the bed rises steeply from deep water, a shoreline particle's kernel already holds more
//! water from its deep neighbours than its own stated depth: no positive mass balances it at h0.
//! A particle that supplies less than `SELF_SHARE_DROP` of its own density and would need less
//! mass still has its held h shrunk by 0.8 (down to h_min), so that its density becomes more its
//! own, and the sweeps restart; only one that cannot be balanced at h_min is dropped. Dropping
//! instead (the first version) left the last row of particles metres deep on a gentle slope, a
//! cliff of water whose outward motion lowers its η: there the balanced state was unstable
//! (e-folding about 25 s on the Zürich lake against about 80 s now). The volume
//! arrived at is reported against the one asked for; a lake that does not converge is refused.

use super::CpuBackend;
use crate::error::{Error, Result};
use crate::scene::Scene;
use crate::state::retain_marked;

/// Largest |ρ_i / t_i − 1| accepted.
const TOLERANCE: f64 = 1e-12;
/// A particle that supplies less than this share of its own density, and would need less mass
/// still, has its held h shrunk (down to h_min), then is dropped (its stated depth is held by
/// its neighbours' kernels). An interior particle of the lattice supplies about 0.3
/// (Wendland, h0 = 2.66 Δx).
const SELF_SHARE_DROP: f64 = 0.05;
/// Sweeps before a lake is refused.
const MAX_SWEEPS: usize = 400;
/// Sweeps the Anderson extrapolation remembers.
const MEMORY: usize = 8;

/// What balancing did to one water block.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockBalance {
    /// Index of the `[[water]]` block.
    pub block: usize,
    /// Volume placed (stated depth × Δx² summed over the lattice), and after balancing (m³).
    pub volume_asked: f64,
    pub volume_balanced: f64,
    /// Shoreline particles dropped because no positive mass could balance them.
    pub dropped: usize,
    pub particles: usize,
}

/// The outcome of balancing every `balance` block of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct BalanceReport {
    pub blocks: Vec<BlockBalance>,
    pub sweeps: usize,
    /// Largest |ρ_i / t_i − 1| at the end.
    pub residual: f64,
}

impl BalanceReport {
    /// One line per block, for the run header and run.json.
    pub fn lines(&self) -> Vec<String> {
        self.blocks
            .iter()
            .map(|b| {
                let change = if b.volume_asked > 0.0 {
                    100.0 * (b.volume_balanced / b.volume_asked - 1.0)
                } else {
                    0.0
                };
                format!(
                    "water[{}] balanced as a lake at rest ({} sweeps, residual {:.1e}): volume \
                     {:.6e} m³ asked, {:.6e} m³ arrived at ({change:+.3} %); {} of {} particles \
                     dropped at the shoreline",
                    b.block,
                    self.sweeps,
                    self.residual,
                    b.volume_asked,
                    b.volume_balanced,
                    b.dropped,
                    b.particles + b.dropped,
                )
            })
            .collect()
    }
}

impl CpuBackend {
    /// Balances the masses of the particles of every `balance` block (module docs). `None` when
    /// no block asks for it.
    pub(super) fn balance_masses(&mut self, scene: &Scene) -> Result<Option<BalanceReport>> {
        let rw = self.prm.water_density as f64;
        let dx2 = self.spacing * self.spacing;
        // Block and target density of each particle (None: not balanced).
        let mut targets: Vec<Option<(usize, f64)>> = self
            .parts
            .pos
            .iter()
            .map(|&p| {
                let bed = self.terrain.height_at(p);
                scene
                    .water
                    .iter()
                    .enumerate()
                    .find(|(_, w)| w.region.contains(p))
                    .filter(|(_, w)| w.balance)
                    .map(|(k, w)| (k, w.depth.at(p, bed) * rw))
            })
            .collect();
        if targets.iter().all(Option::is_none) {
            return Ok(None);
        }
        let mut blocks: Vec<BlockBalance> = Vec::new();
        for (k, w) in scene.water.iter().enumerate() {
            if w.balance {
                let mine = || targets.iter().flatten().filter(|(b, _)| *b == k);
                blocks.push(BlockBalance {
                    block: k,
                    volume_asked: mine().map(|(_, t)| t / rw * dx2).sum(),
                    volume_balanced: 0.0,
                    dropped: 0,
                    particles: mine().count(),
                });
            }
        }
        let kernel = self.prm.kernel_kind();
        let mut accel = Anderson::new(MEMORY);
        let mut pin_h: Vec<f64> = vec![self.prm.h0 as f64; targets.len()];
        let mut sweeps = 0;
        let mut residual = f64::INFINITY;
        while sweeps < MAX_SWEEPS {
            let pinned: Vec<f64> = (0..targets.len())
                .map(|i| {
                    if targets[i].is_some() {
                        pin_h[i]
                    } else {
                        f64::NAN
                    }
                })
                .collect();
            self.density_pass_pinning(&pinned);
            // In log space the sweep m ← m t/ρ is x ← x + f with f = ln t − ln ρ.
            let idx: Vec<usize> = (0..targets.len())
                .filter(|&i| targets[i].is_some())
                .collect();
            let f: Vec<f64> = idx
                .iter()
                .map(|&i| (targets[i].expect("target").1 / self.parts.rho[i]).ln())
                .collect();
            residual = f.iter().map(|r| r.exp_m1().abs()).fold(0.0, f64::max);
            if residual < TOLERANCE {
                break;
            }
            sweeps += 1;
            // Shoreline particles that supply almost none of their own density and would need
            // less mass still: a smaller kernel makes their density their own (down to h_min),
            // else they are dropped.
            let h_floor = self.prm.h_min as f64;
            let mut shrunk = false;
            let keep: Vec<bool> = (0..targets.len())
                .map(|i| match targets[i] {
                    Some((_, t)) => {
                        let own =
                            self.parts.mass[i] * kernel.w(0.0, self.parts.h[i]) / self.parts.rho[i];
                        if own < SELF_SHARE_DROP && t < self.parts.rho[i] {
                            if pin_h[i] > h_floor * 1.0001 {
                                pin_h[i] = (0.8 * pin_h[i]).max(h_floor);
                                shrunk = true;
                                true
                            } else {
                                false
                            }
                        } else {
                            true
                        }
                    }
                    None => true,
                })
                .collect();
            if keep.iter().any(|k| !k) || shrunk {
                for (i, t) in targets.iter().enumerate() {
                    if let (false, Some((b, _))) = (keep[i], t) {
                        let blk = blocks.iter_mut().find(|x| x.block == *b).expect("block");
                        blk.dropped += 1;
                        blk.particles -= 1;
                    }
                }
                self.parts.retain(&keep);
                retain_marked(&mut targets, &keep);
                retain_marked(&mut pin_h, &keep);
                accel = Anderson::new(MEMORY);
                self.rebuild_sheet();
                continue;
            }
            let x: Vec<f64> = idx.iter().map(|&i| self.parts.mass[i].ln()).collect();
            let next = accel.step(&x, &f);
            for (k, &i) in idx.iter().enumerate() {
                // At most a factor e a sweep, whatever the extrapolation says.
                self.parts.mass[i] = (x[k] + (next[k] - x[k]).clamp(-1.0, 1.0)).exp();
            }
            self.rebuild_sheet();
        }
        if residual >= TOLERANCE {
            let (i, _) = targets
                .iter()
                .enumerate()
                .filter_map(|(i, t)| t.map(|(_, t)| (i, (self.parts.rho[i] / t - 1.0).abs())))
                .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
            let p = self.parts.pos[i] + scene.terrain.origin;
            return Err(Error::bad(format!(
                "water[{}]: mass balancing did not converge in {MAX_SWEEPS} sweeps (the SPH \
                 depth misses the stated depth by {:.2e} relative at ({:.2}, {:.2})); set \
                 balance = false to start from the lattice masses",
                targets[i].map_or(0, |t| t.0),
                residual,
                p.x,
                p.y
            )));
        }
        // Rest area m/ρ: the smoothing-length rule then puts h0 at ρ = t, as the sweeps had it.
        for (i, t) in targets.iter().enumerate() {
            if t.is_some() {
                // A = m h0²/(ρ h²): the rule h = h0 (m/(A ρ))^½ gives back the pinned h.
                let h0 = self.prm.h0 as f64;
                let hp = pin_h[i] as f32 as f64;
                self.parts.area[i] = self.parts.mass[i] * h0 * h0 / (self.parts.rho[i] * hp * hp);
            }
        }
        self.settle_density();
        for b in &mut blocks {
            b.volume_balanced = targets
                .iter()
                .zip(&self.parts.mass)
                .filter(|(t, _)| t.is_some_and(|(k, _)| k == b.block))
                .map(|(_, m)| m / rw)
                .sum();
        }
        Ok(Some(BalanceReport {
            blocks,
            sweeps,
            residual,
        }))
    }
}

impl CpuBackend {
    /// Density passes until every smoothing length is stationary (each pass takes one more
    /// Newton step from the last h), so that ρ is a function of the masses alone.
    fn settle_density(&mut self) {
        for _ in 0..50 {
            let before = self.parts.h.clone();
            self.density_pass();
            let moved = before
                .iter()
                .zip(&self.parts.h)
                .map(|(a, b)| ((a - b) / b).abs())
                .fold(0.0, f64::max);
            if moved < 1e-14 {
                break;
            }
        }
    }
}

/// Anderson acceleration of a fixed-point iteration x ← x + f(x) (Walker & Ni 2011, mixing 1):
/// the next x combines the last `memory` iterates so that the linearised residual is least.
struct Anderson {
    memory: usize,
    last: Option<(Vec<f64>, Vec<f64>)>,
    dx: Vec<Vec<f64>>,
    df: Vec<Vec<f64>>,
}

impl Anderson {
    fn new(memory: usize) -> Anderson {
        Anderson {
            memory,
            last: None,
            dx: Vec::new(),
            df: Vec::new(),
        }
    }

    fn step(&mut self, x: &[f64], f: &[f64]) -> Vec<f64> {
        if let Some((lx, lf)) = self.last.take() {
            self.dx
                .push(x.iter().zip(&lx).map(|(a, b)| a - b).collect());
            self.df
                .push(f.iter().zip(&lf).map(|(a, b)| a - b).collect());
            if self.dx.len() > self.memory {
                self.dx.remove(0);
                self.df.remove(0);
            }
        }
        self.last = Some((x.to_vec(), f.to_vec()));
        let m = self.df.len();
        let mut next: Vec<f64> = x.iter().zip(f).map(|(a, b)| a + b).collect();
        if m == 0 {
            return next;
        }
        // Normal equations (ΔFᵀΔF + εI) γ = ΔFᵀ f, solved by Gaussian elimination.
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>();
        let mut a: Vec<Vec<f64>> = self
            .df
            .iter()
            .map(|r| {
                let mut row: Vec<f64> = self.df.iter().map(|c| dot(r, c)).collect();
                row.push(dot(r, f));
                row
            })
            .collect();
        let scale = (0..m).map(|r| a[r][r]).fold(0.0, f64::max).max(1e-300);
        for (r, row) in a.iter_mut().enumerate() {
            row[r] += 1e-10 * scale;
        }
        let Some(gamma) = solve(a) else {
            self.dx.clear();
            self.df.clear();
            return next;
        };
        for (k, g) in gamma.iter().enumerate() {
            for (i, v) in next.iter_mut().enumerate() {
                *v -= g * (self.dx[k][i] + self.df[k][i]);
            }
        }
        next
    }
}

/// Solves the augmented m × (m + 1) system by Gaussian elimination with partial pivoting.
fn solve(mut a: Vec<Vec<f64>>) -> Option<Vec<f64>> {
    let m = a.len();
    for c in 0..m {
        let p = (c..m).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        let (top, rest) = a.split_at_mut(c + 1);
        let pivot = &top[c];
        for row in rest {
            let k = row[c] / pivot[c];
            for (x, y) in row[c..].iter_mut().zip(&pivot[c..]) {
                *x -= k * y;
            }
        }
    }
    let mut x = vec![0.0; m];
    for r in (0..m).rev() {
        let s: f64 = (r + 1..m).map(|c| a[r][c] * x[c]).sum();
        x[r] = (a[r][m] - s) / a[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}
