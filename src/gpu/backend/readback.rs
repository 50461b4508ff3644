//! Device→host traffic: every readback goes through `finish_and_read` (counted, and failing
//! as a lost device would when a test injects it); particle downloads, probes and statistics.

use super::*;

impl GpuBackend {
    /// Submits `enc` with copies of `(buffer, offset, bytes)` appended and returns their bytes.
    pub(super) fn finish_and_read(
        &self,
        mut enc: wgpu::CommandEncoder,
        copies: &[(&wgpu::Buffer, u64, u64)],
    ) -> Result<Vec<Vec<u8>>> {
        if self.readbacks() >= self.fail_readbacks_from.load(Ordering::SeqCst) {
            return Err(Error::run(
                "cannot read the GPU back: injected readback failure (test)",
            ));
        }
        let total: u64 = copies.iter().map(|c| c.2.next_multiple_of(4)).sum();
        let staging = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: total.max(16),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut at = 0;
        let mut spans = Vec::new();
        for &(buf, off, n) in copies {
            let n4 = n.next_multiple_of(4);
            if n4 > 0 {
                enc.copy_buffer_to_buffer(buf, off, &staging, at, n4);
            }
            spans.push((at, n));
            at += n4;
        }
        let scope = self
            .ctx
            .device
            .push_error_scope(wgpu::ErrorFilter::Validation);
        self.ctx.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::run(format!("GPU validation error: {e}")));
        }
        self.ctx.map_read(&staging)?;
        let slice = staging.slice(..);
        self.readbacks.fetch_add(1, Ordering::Relaxed);
        if self.stepping.load(Ordering::Relaxed) {
            self.batch_readbacks.fetch_add(1, Ordering::Relaxed);
        }
        let data = slice
            .get_mapped_range()
            .map_err(|e| Error::run(format!("cannot read the GPU back: {e}")))?;
        let out = spans
            .iter()
            .map(|&(a, n)| data[a as usize..(a + n) as usize].to_vec())
            .collect();
        drop(data);
        staging.unmap();
        Ok(out)
    }

    pub(super) fn encoder(&self) -> wgpu::CommandEncoder {
        self.ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("freshet"),
            })
    }

    pub(super) fn read_control(
        &self,
        enc: wgpu::CommandEncoder,
        dts: u32,
    ) -> Result<(Control, Vec<f32>)> {
        let out = self.finish_and_read(
            enc,
            &[
                (&self.res.ctl, 0, std::mem::size_of::<Control>() as u64),
                (&self.res.dts, 0, 4 * dts as u64),
            ],
        )?;
        Ok((
            bytemuck::pod_read_unaligned(&out[0]),
            bytemuck::pod_collect_to_vec(&out[1]),
        ))
    }

    /// Particles in id order (the CPU backend's order).
    pub(super) fn download(&self) -> Result<Particles> {
        let n = self.n_alive as u64;
        let s = &self.res.sets[self.parity];
        let out = self.finish_and_read(
            self.encoder(),
            &[
                (&s.pv, 0, 16 * n),
                (&s.mr, 0, 16 * n),
                (&s.pz, 0, 16 * n),
                (&s.ax, 0, 16 * n),
                (&s.ids, 0, 4 * n),
            ],
        )?;
        let v4 = |b: &[u8]| bytemuck::pod_collect_to_vec::<u8, [f32; 4]>(b);
        let (pv, mr, pz, ax) = (v4(&out[0]), v4(&out[1]), v4(&out[2]), v4(&out[3]));
        let ids: Vec<u32> = bytemuck::pod_collect_to_vec(&out[4]);
        let mut idx: Vec<usize> = (0..n as usize).collect();
        idx.sort_by_key(|&i| ids[i]);
        let d2 = |a: f32, b: f32| DVec2::new(a as f64, b as f64);
        let mut p = Particles::default();
        for i in idx {
            p.id.push(ids[i]);
            p.pos.push(d2(pv[i][0], pv[i][1]));
            p.vel.push(d2(pv[i][2], pv[i][3]));
            p.prev.push(d2(pz[i][0], pz[i][1]));
            p.acc.push(d2(ax[i][0], ax[i][1]));
            p.mass.push(mr[i][0] as f64);
            p.rho.push(mr[i][1] as f64);
            p.h.push(mr[i][2] as f64);
            p.omega.push(mr[i][3] as f64);
            // pz.w is the vertical speed in the air and the rest level on the sheet.
            let [_, _, z, w] = pz[i];
            let in_air = z.abs() < 1e38;
            p.z.push(if in_air { z as f64 } else { f64::NAN });
            p.vz.push(if in_air { w as f64 } else { 0.0 });
            p.rest_level.push(if !in_air && w > UNSET_LEVEL {
                w as f64
            } else {
                f64::NAN
            });
            p.restraint.push(ax[i][2] as f64);
            p.area.push(ax[i][3] as f64);
        }
        Ok(p)
    }

    /// (depth, speed) at points.
    pub(super) fn probe_points(&self, pts: &[DVec2]) -> Result<Vec<[f32; 2]>> {
        if pts.is_empty() {
            return Ok(vec![]);
        }
        let mut guard = self.probe.lock().expect("probe lock");
        if guard.as_ref().is_none_or(|p| p.points < pts.len()) {
            let points = pts.len().next_power_of_two();
            let buf = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("probe"),
                size: 16 * points as u64,
                usage: STORAGE,
                mapped_at_creation: false,
            });
            let group = self
                .ctx
                .device
                .create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("probe"),
                    layout: &self.layouts.probe,
                    entries: &[wgpu::BindGroupEntry {
                        binding: 0,
                        resource: buf.as_entire_binding(),
                    }],
                });
            *guard = Some(ProbeBuffer { buf, group, points });
        }
        let pb = guard.as_ref().expect("probe buffer");
        let data: Vec<[f32; 4]> = pts.iter().map(|p| f32x4(p.x, p.y, 0.0, 0.0)).collect();
        let q = &self.ctx.queue;
        q.write_buffer(&pb.buf, 0, bytemuck::cast_slice(&data));
        q.write_buffer(
            &self.res.params,
            N_ITEMS_OFFSET,
            &(pts.len() as u32).to_le_bytes(),
        );
        let mut enc = self.encoder();
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("probe"),
                timestamp_writes: None,
            });
            pass.set_bind_group(1, &pb.group, &[]);
            self.passes.probe.record(
                &mut pass,
                self.res.bind(self.parity),
                pts.len() as u32,
                MAX_DIM,
            );
        }
        let out = self.finish_and_read(enc, &[(&pb.buf, 0, 16 * pts.len() as u64)])?;
        let v: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&out[0]);
        Ok(v.iter().map(|r| [r[2], r[3]]).collect())
    }

    pub(super) fn gpu_stats(&self) -> Result<FrameStats> {
        let n = self.n_alive;
        let records = StatsPass::records(n, MAX_DIM);
        self.ctx
            .queue
            .write_buffer(&self.res.params, N_ITEMS_OFFSET, &records.to_le_bytes());
        let mut enc = self.encoder();
        enc.clear_buffer(&self.res.hist, 0, None);
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("stats"),
                timestamp_writes: None,
            });
            let b = self.res.bind(self.parity);
            self.passes.stats.record(&mut pass, b, n, MAX_DIM);
        }
        let nq = STAT_QUANTITIES as u64;
        let out = self.finish_and_read(
            enc,
            &[
                (&self.res.partials, 4 * nq * records as u64, 4 * nq),
                (&self.res.hist, 0, 4 * HIST_BINS as u64),
                (&self.res.sets[self.parity].mr, 0, 16),
            ],
        )?;
        let q: Vec<f32> = bytemuck::pod_collect_to_vec(&out[0]);
        let hist: Vec<u32> = bytemuck::pod_collect_to_vec(&out[1]);
        let rho_ref = bytemuck::pod_collect_to_vec::<u8, f32>(&out[2])[1] as f64;
        let q: Vec<f64> = q.iter().map(|&x| x as f64).collect();
        let c = &self.clock;
        let rw = self.params.sim.water_density as f64;
        let mut st = FrameStats {
            t: c.t,
            step: c.step,
            dt: c.dt_last,
            cfl: c.cfl_last,
            emitted: c.emitted,
            removed: c.removed,
            merged: c.merged,
            peak_speed: c.peak_speed,
            volume_initial: c.vol_initial,
            volume_in: c.vol_in,
            volume_out: c.vol_out,
            nan_count: q[0] as u64,
            active: q[1] as u64,
            airborne: q[2] as u64,
            energy: q[3],
            max_speed: q[4],
            ..Default::default()
        };
        let nwet = q[5];
        if nwet > 0.0 {
            let d = q[6] / nwet;
            let mean = rho_ref + d;
            st.density_spread = (q[7] / nwet - d * d).max(0.0).sqrt() / mean;
            st.restraint_mean = q[8] / nwet;
            st.restraint_max = q[9];
            st.rho_ratio_min = q[10];
            st.rho_ratio_max = q[11];
            let rank = ((nwet - 1.0) * 0.99).round() as u64;
            let mut seen = 0u64;
            for (b, &count) in hist.iter().enumerate() {
                seen += count as u64;
                if seen > rank {
                    st.p99_speed = if b == 0 {
                        0.0
                    } else {
                        2f64.powf((b as f64 - 0.5) / HIST_PER_OCTAVE + HIST_LO)
                    };
                    break;
                }
            }
        }
        if st.active > 0 {
            st.neighbours_min = q[12] as u32;
            st.neighbours_max = q[13] as u32;
            st.neighbours_mean = q[14] / st.active as f64;
        }
        st.volume = q[15] / rw;
        st.ledger_error = c.ledger_error(st.volume);
        Ok(st)
    }
}
