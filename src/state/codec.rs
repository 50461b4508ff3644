//! The checkpoint codec: a magic word, then the state's numbers as little-endian bytes, exactly
//! (no decimal round trip), so a resumed run is bit-identical. Every length is checked against
//! the bytes left before it is used.

use super::{Clock, Particles, SolverState};
use glam::DVec2;

pub const MAGIC: &[u8; 12] = b"FRESHETSTA07";
/// The format before the rest levels (December 2026): still read, each level unset (taken again
/// from the particle's level at its next step), so a run checkpointed by the build before
/// resumes on this one.
const MAGIC_06: &[u8; 12] = b"FRESHETSTA06";
/// The format before the merged-particle count and the peak speed (December 2026): still read,
/// with none merged and the peak from the resumed steps on, so that a long run checkpointed by
/// the build before resumes on this one.
const MAGIC_05: &[u8; 12] = b"FRESHETSTA05";

pub fn encode(s: &SolverState) -> Vec<u8> {
    let mut w = Writer(MAGIC.to_vec());
    let c = &s.clock;
    for v in [
        c.t,
        c.dt_last,
        c.cfl_last,
        c.vol_initial,
        c.vol_in,
        c.vol_out,
        s.cell,
        c.peak_speed,
    ] {
        w.f64(v);
    }
    for v in [c.step, c.next_id as u64, c.emitted, c.removed, c.merged] {
        w.u64(v);
    }
    w.f64s(&s.pending);
    w.u64s(&s.drawn);
    w.u64(s.queued.len() as u64);
    for q in &s.queued {
        w.vec2s(q);
    }
    let p = &s.particles;
    w.u32s(&p.id);
    for v in [&p.pos, &p.prev, &p.vel, &p.acc] {
        w.vec2s(v);
    }
    for v in [
        &p.mass,
        &p.rho,
        &p.h,
        &p.omega,
        &p.z,
        &p.vz,
        &p.restraint,
        &p.area,
        &p.rest_level,
    ] {
        w.f64s(v);
    }
    w.0
}

/// Decodes [`encode`]'s bytes; `inflows` is the scene's inflow count, which they must match.
pub fn decode(bytes: &[u8], inflows: usize) -> Result<SolverState, String> {
    let mut r = Reader::new(bytes)?;
    let mut f = [0.0; 7];
    for v in f.iter_mut() {
        *v = r.f64()?;
    }
    let [t, dt_last, cfl_last, vol_initial, vol_in, vol_out, cell] = f;
    let peak_speed = if r.version == 5 { 0.0 } else { r.f64()? };
    let step = r.u64()?;
    let next_id = u32::try_from(r.u64()?).map_err(|_| "particle id counter out of range")?;
    let emitted = r.u64()?;
    let removed = r.u64()?;
    let merged = if r.version == 5 { 0 } else { r.u64()? };
    let pending = r.f64s()?;
    let drawn = r.u64s()?;
    let nq = r.u64()?;
    if pending.len() != inflows || drawn.len() != inflows || nq != inflows as u64 {
        return Err(format!(
            "checkpoint has {} inflows, the scene {inflows}",
            pending.len()
        ));
    }
    let queued = (0..inflows)
        .map(|_| r.vec2s())
        .collect::<Result<Vec<_>, _>>()?;
    let mut particles = Particles {
        id: r.u32s()?,
        pos: r.vec2s()?,
        prev: r.vec2s()?,
        vel: r.vec2s()?,
        acc: r.vec2s()?,
        mass: r.f64s()?,
        rho: r.f64s()?,
        h: r.f64s()?,
        omega: r.f64s()?,
        z: r.f64s()?,
        vz: r.f64s()?,
        restraint: r.f64s()?,
        area: r.f64s()?,
        rest_level: Vec::new(),
    };
    particles.rest_level = if r.version >= 7 {
        r.f64s()?
    } else {
        vec![f64::NAN; particles.id.len()]
    };
    r.done()?;
    if !particles.consistent() {
        return Err("checkpoint arrays disagree in length".into());
    }
    Ok(SolverState {
        clock: Clock {
            t,
            step,
            dt_last,
            cfl_last,
            vol_initial,
            vol_in,
            vol_out,
            emitted,
            removed,
            merged,
            peak_speed,
            next_id,
        },
        cell,
        drawn,
        pending,
        queued,
        particles,
    })
}

struct Writer(Vec<u8>);

impl Writer {
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.f64(*x);
        }
    }
    fn u64s(&mut self, v: &[u64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.u64(*x);
        }
    }
    fn vec2s(&mut self, v: &[DVec2]) {
        self.u64(v.len() as u64);
        for p in v {
            self.f64(p.x);
            self.f64(p.y);
        }
    }
    fn u32s(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
    /// 5, 6 or 7 (the magic's last digits).
    version: u32,
}

impl<'a> Reader<'a> {
    fn new(buf: &'a [u8]) -> Result<Reader<'a>, String> {
        let head = buf.get(..MAGIC.len());
        let version = if head == Some(MAGIC) {
            7
        } else if head == Some(MAGIC_06) {
            6
        } else if head == Some(MAGIC_05) {
            5
        } else {
            return Err("not a freshet solver state of this version (bad magic)".into());
        };
        Ok(Reader {
            buf,
            at: MAGIC.len(),
            version,
        })
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).ok_or("checkpoint is truncated")?;
        let s = self
            .buf
            .get(self.at..end)
            .ok_or("checkpoint is truncated")?;
        self.at = end;
        Ok(s)
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    /// A count of `elem`-byte items, checked against the bytes left.
    fn len(&mut self, elem: usize) -> Result<usize, String> {
        let n = usize::try_from(self.u64()?).map_err(|_| "checkpoint is truncated")?;
        if n.saturating_mul(elem) > self.buf.len() - self.at {
            return Err("checkpoint is truncated".into());
        }
        Ok(n)
    }
    fn f64s(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    fn u64s(&mut self) -> Result<Vec<u64>, String> {
        let n = self.len(8)?;
        (0..n).map(|_| self.u64()).collect()
    }
    fn vec2s(&mut self) -> Result<Vec<DVec2>, String> {
        let n = self.len(16)?;
        (0..n)
            .map(|_| Ok(DVec2::new(self.f64()?, self.f64()?)))
            .collect()
    }
    fn u32s(&mut self) -> Result<Vec<u32>, String> {
        let n = self.len(4)?;
        (0..n)
            .map(|_| {
                Ok(u32::from_le_bytes(
                    self.take(4)?.try_into().expect("4 bytes"),
                ))
            })
            .collect()
    }
    fn done(&self) -> Result<(), String> {
        if self.at == self.buf.len() {
            Ok(())
        } else {
            Err(format!(
                "{} unexpected bytes at the end of the checkpoint",
                self.buf.len() - self.at
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> SolverState {
        let mut p = Particles::default();
        for i in 0..3 {
            p.id.push(i);
            p.pos.push(DVec2::new(i as f64, 0.5));
            p.prev.push(DVec2::ZERO);
            p.vel.push(DVec2::new(0.1, -0.2));
            p.acc.push(DVec2::ZERO);
            p.mass.push(1.0);
            p.rho.push(1000.0);
            p.h.push(0.1);
            p.omega.push(1.0);
            p.z.push(if i == 1 { 3.0 } else { f64::NAN });
            p.vz.push(0.0);
            p.restraint.push(0.0);
            p.area.push(0.01);
            p.rest_level.push(if i == 1 { f64::NAN } else { 400.25 });
        }
        SolverState {
            clock: Clock {
                t: 1.25,
                step: 7,
                next_id: 3,
                vol_initial: 0.003,
                ..Default::default()
            },
            cell: 0.2,
            drawn: vec![42],
            pending: vec![0.5],
            queued: vec![vec![DVec2::new(1.0, 2.0)]],
            particles: p,
        }
    }

    #[test]
    fn round_trip_is_exact_and_damage_is_an_error() {
        let s = sample();
        let b = encode(&s);
        let back = decode(&b, 1).unwrap();
        // NaN heights compare unequal: compare the bytes of a second encoding.
        assert_eq!(encode(&back), b);
        assert!(decode(&b, 2).unwrap_err().contains("inflows"));
        for cut in [0, 11, 20, b.len() / 2, b.len() - 1] {
            assert!(decode(&b[..cut], 1).is_err(), "cut at {cut}");
        }
        // A count of 2⁶⁴ − 1 items is refused, not allocated.
        let mut huge = b.clone();
        let at = MAGIC.len() + 8 * 8 + 5 * 8;
        huge[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(decode(&huge, 1).is_err());
    }

    #[test]
    fn a_state_of_the_format_before_reads_with_none_merged() {
        let mut s = sample();
        s.clock.merged = 9;
        s.clock.peak_speed = 2.5;
        let b = encode(&s);
        // Version 05: the same bytes without the peak speed (after t … cell) and the merged
        // count (after step, next_id, emitted, removed).
        let (peak, merged) = (MAGIC.len() + 7 * 8, MAGIC.len() + 8 * 8 + 4 * 8);
        // Both before the rest levels (the last array: a count and 8 bytes a particle).
        let levels = 8 + 8 * s.particles.len();
        let mut old = MAGIC_05.to_vec();
        old.extend_from_slice(&b[MAGIC.len()..peak]);
        old.extend_from_slice(&b[peak + 8..merged]);
        old.extend_from_slice(&b[merged + 8..b.len() - levels]);
        let back = decode(&old, 1).unwrap();
        assert_eq!((back.clock.merged, back.clock.peak_speed), (0, 0.0));
        s.clock.merged = 0;
        s.clock.peak_speed = 0.0;
        s.particles.rest_level = vec![f64::NAN; s.particles.len()];
        assert_eq!(encode(&back), encode(&s));
        // Version 06: only the rest levels missing, read as unset.
        let mut v06 = MAGIC_06.to_vec();
        v06.extend_from_slice(&b[MAGIC.len()..b.len() - levels]);
        let back = decode(&v06, 1).unwrap();
        assert!(back.particles.rest_level.iter().all(|l| l.is_nan()));
        assert_eq!(back.clock.merged, 9);
    }
}
