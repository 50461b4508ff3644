//! The CPU backend's checkpoint format: a magic word, then the state's numbers as little-endian
//! bytes, exactly (no decimal round trip), so a resumed run is bit-identical.

use glam::DVec2;

pub const MAGIC: &[u8; 12] = b"FRESHETCPU02";

#[derive(Default)]
pub struct Writer(pub Vec<u8>);

impl Writer {
    pub fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.f64(*x);
        }
    }
    pub fn vec2s(&mut self, v: &[DVec2]) {
        self.u64(v.len() as u64);
        for p in v {
            self.f64(p.x);
            self.f64(p.y);
        }
    }
    pub fn u32s(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
}

pub struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    pub fn new(buf: &'a [u8]) -> Result<Reader<'a>, String> {
        if buf.len() < MAGIC.len() || &buf[..MAGIC.len()] != MAGIC {
            return Err("not a freshet CPU checkpoint (bad magic)".into());
        }
        Ok(Reader {
            buf,
            at: MAGIC.len(),
        })
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).ok_or("checkpoint is truncated")?;
        let s = self
            .buf
            .get(self.at..end)
            .ok_or("checkpoint is truncated")?;
        self.at += n;
        Ok(s)
    }
    pub fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    pub fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn len(&mut self, elem: usize) -> Result<usize, String> {
        let n = self.u64()? as usize;
        if n.saturating_mul(elem) > self.buf.len() - self.at {
            return Err("checkpoint is truncated".into());
        }
        Ok(n)
    }
    pub fn f64s(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    pub fn vec2s(&mut self) -> Result<Vec<DVec2>, String> {
        let n = self.len(16)?;
        (0..n)
            .map(|_| Ok(DVec2::new(self.f64()?, self.f64()?)))
            .collect()
    }
    pub fn u32s(&mut self) -> Result<Vec<u32>, String> {
        let n = self.len(4)?;
        (0..n)
            .map(|_| Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap())))
            .collect()
    }
    pub fn done(&self) -> Result<(), String> {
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
