//! What the outputs read: frame statistics and the depth and speed at points. The CPU twin of
//! stats.wgsl and probe.wgsl.

use super::{density, CpuBackend};
use crate::backend::FrameStats;
use glam::DVec2;
use rayon::prelude::*;

impl CpuBackend {
    /// The frame's figures (docs/architecture.md §8), in particle order.
    pub(super) fn frame_stats(&self) -> FrameStats {
        let rw = self.prm.water_density as f64;
        let g = self.prm.gravity as f64;
        let wet = self.prm.wet_depth as f64 * rw;
        let mut st = FrameStats {
            t: self.clock.t,
            step: self.clock.step,
            dt: self.clock.dt_last,
            emitted: self.clock.emitted,
            removed: self.clock.removed,
            merged: self.clock.merged,
            peak_speed: self.clock.peak_speed,
            volume_initial: self.clock.vol_initial,
            volume_in: self.clock.vol_in,
            volume_out: self.clock.vol_out,
            cfl: self.clock.cfl_last,
            neighbours_min: u32::MAX,
            rho_ratio_min: f64::INFINITY,
            rho_ratio_max: 0.0,
            ..Default::default()
        };
        let (mut sum, mut sum2, mut nwet) = (0.0, 0.0, 0usize);
        let mut speeds = Vec::new();
        let mut nsum = 0u64;
        for i in 0..self.parts.pos.len() {
            let bad = !(self.parts.pos[i].is_finite()
                && self.parts.vel[i].is_finite()
                && self.parts.rho[i].is_finite());
            st.nan_count += bad as u64;
            let v2 = self.parts.vel[i].length_squared();
            let bed = self.terrain.height_at(self.parts.pos[i]);
            if !self.on_sheet(i) {
                st.airborne += 1;
                st.energy += self.parts.mass[i]
                    * (0.5 * (v2 + self.parts.vz[i] * self.parts.vz[i]) + g * self.parts.z[i]);
                continue;
            }
            st.active += 1;
            let d = self.parts.rho[i] / rw;
            st.energy += self.parts.mass[i] * (0.5 * v2 + g * (bed + 0.5 * d));
            st.max_speed = st.max_speed.max(v2.sqrt());
            if self.parts.rho[i] > wet {
                sum += self.parts.rho[i];
                sum2 += self.parts.rho[i] * self.parts.rho[i];
                nwet += 1;
                speeds.push(v2.sqrt());
                st.restraint_mean += self.parts.restraint[i];
                st.restraint_max = st.restraint_max.max(self.parts.restraint[i]);
                let r0 = self.parts.mass[i] / self.parts.area[i];
                st.rho_ratio_min = st.rho_ratio_min.min(self.parts.rho[i] / r0);
                st.rho_ratio_max = st.rho_ratio_max.max(self.parts.rho[i] / r0);
            }
        }
        let counts: Vec<u32> = (0..self.sheet.n_real)
            .into_par_iter()
            .map(|k| {
                density::neighbour_count(
                    self.sheet.pos[k],
                    self.parts.h[self.sheet.src[k] as usize],
                    &self.sheet,
                )
            })
            .collect();
        for &c in &counts {
            st.neighbours_min = st.neighbours_min.min(c);
            st.neighbours_max = st.neighbours_max.max(c);
            nsum += c as u64;
        }
        if counts.is_empty() {
            st.neighbours_min = 0;
        } else {
            st.neighbours_mean = nsum as f64 / counts.len() as f64;
        }
        if nwet > 0 {
            let mean = sum / nwet as f64;
            st.density_spread = ((sum2 / nwet as f64 - mean * mean).max(0.0)).sqrt() / mean;
            st.restraint_mean /= nwet as f64;
            speeds.sort_by(f64::total_cmp);
            st.p99_speed = speeds[((speeds.len() - 1) as f64 * 0.99).round() as usize];
        } else {
            st.rho_ratio_min = 0.0;
        }
        st.volume = self.volume();
        st.ledger_error = self.clock.ledger_error(st.volume);
        st
    }

    /// Sheet depth at a point: Σ_j m_j W(x − x_j, h_j) / ρw.
    pub(super) fn depth_point(&self, p: DVec2) -> f64 {
        let s = &self.sheet;
        let k = self.prm.kernel_kind();
        let mut d = 0.0;
        s.grid.for_each_near(p, |j| {
            let r = p.distance(s.pos[j]);
            if r < s.h[j] {
                d += s.mass[j] * k.w(r, s.h[j]);
            }
        });
        d / self.prm.water_density as f64
    }

    /// Σ m_j |v_j| W / Σ m_j W at a point: the speed of the water there.
    pub(super) fn speed_point(&self, p: DVec2) -> f64 {
        let s = &self.sheet;
        let k = self.prm.kernel_kind();
        let (mut num, mut den) = (0.0, 0.0);
        s.grid.for_each_near(p, |j| {
            let r = p.distance(s.pos[j]);
            if r < s.h[j] {
                let w = s.mass[j] * k.w(r, s.h[j]);
                num += w * s.vel[j].length();
                den += w;
            }
        });
        if den > self.prm.wet_depth as f64 * self.prm.water_density as f64 {
            num / den
        } else {
            0.0
        }
    }
}
