//! `freshet bench`'s per-pass timing: each pass group repeated alone between device syncs.

use super::*;

impl GpuBackend {
    /// Wall-clock milliseconds per step of each pass group, each repeated `reps` times alone
    /// (with a device sync around each group). The state is left as it was.
    pub fn profile(&mut self, reps: u32) -> Result<Vec<(&'static str, f64)>> {
        let n = self.n_alive;
        self.start_batch(0.0, 0);
        let p = self.parity;
        let mut out = Vec::new();
        type Rec<'a> = Box<dyn Fn(&mut wgpu::ComputePass) + 'a>;
        let groups: Vec<(&'static str, u32, Rec)> = vec![
            (
                "sort + reorder",
                2,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    // Twice, so the state returns to its buffer set.
                    for k in [p, 1 - p] {
                        let b = self.res.bind(k);
                        self.passes.sort.record(pass, b, &self.res, n, MAX_DIM);
                    }
                }),
            ),
            (
                "density",
                1,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    self.passes
                        .density
                        .record(pass, self.res.bind(p), n, MAX_DIM);
                }),
            ),
            (
                "forces",
                1,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    self.passes
                        .forces
                        .record(pass, self.res.bind(p), n, MAX_DIM);
                }),
            ),
            (
                "integrate (kicks, drift)",
                1,
                Box::new(|pass: &mut wgpu::ComputePass| {
                    self.passes
                        .integrate
                        .record_end(pass, self.res.bind(p), n, MAX_DIM);
                }),
            ),
        ];
        for (name, per, rec) in &groups {
            // Warm up, then time.
            for timed in [false, true] {
                let t0 = std::time::Instant::now();
                let mut enc = self.encoder();
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some(name),
                        timestamp_writes: None,
                    });
                    for _ in 0..(if timed { reps } else { 1 }) {
                        rec(&mut pass);
                    }
                }
                self.finish_and_read(enc, &[(&self.res.ctl, 0, 16)])?;
                if timed {
                    let ms = t0.elapsed().as_secs_f64() * 1e3 / (reps * per) as f64;
                    out.push((*name, ms * *per as f64));
                }
            }
        }
        drop(groups);
        self.ctx
            .queue
            .write_buffer(&self.res.ctl, 8, &0u32.to_le_bytes());
        Ok(out)
    }
}
