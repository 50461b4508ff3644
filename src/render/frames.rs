//! PNG encoding of rendered frames on worker threads, each file written to a temporary name and
//! renamed (`frames/frame_%06d.png`), so the render thread only hands frames over.

use super::RenderedFrame;
use crate::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

/// The file name of frame `index`.
pub fn frame_name(index: u64) -> String {
    format!("frame_{index:06}.png")
}

/// Encodes RGBA8 as PNG bytes.
pub fn encode_png(width: u32, height: u32, rgba: &[u8]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Fast);
    let err = |e: png::EncodingError| Error::run(format!("cannot encode a PNG frame: {e}"));
    let mut w = enc.write_header().map_err(err)?;
    w.write_image_data(rgba).map_err(err)?;
    w.finish().map_err(err)?;
    Ok(out)
}

/// Decodes an RGBA8 PNG (tests, golden images): width, height, pixels.
pub fn decode_png(path: &Path) -> Result<(u32, u32, Vec<u8>)> {
    let file = std::fs::File::open(path).map_err(|e| Error::input_io(path, e))?;
    let err = |e: png::DecodingError| Error::bad(format!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .map_err(err)?;
    let size = reader.output_buffer_size().unwrap_or(0);
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(err)?;
    if info.color_type != png::ColorType::Rgba || info.bit_depth != png::BitDepth::Eight {
        return Err(Error::bad(format!(
            "{}: not an 8-bit RGBA PNG",
            path.display()
        )));
    }
    buf.truncate(info.buffer_size());
    Ok((info.width, info.height, buf))
}

/// Writes frames on worker threads; the first error is kept and returned by
/// [`FrameWriter::finish`].
pub struct FrameWriter {
    dir: PathBuf,
    send: Option<mpsc::SyncSender<(PathBuf, RenderedFrame)>>,
    workers: Vec<JoinHandle<()>>,
    error: Arc<Mutex<Option<Error>>>,
    /// Milliseconds spent encoding and writing, summed over frames, and the frame count.
    encode: Arc<Mutex<(f64, u64)>>,
}

impl FrameWriter {
    /// Writes into `dir` (created), with `threads` encoders.
    pub fn new(dir: &Path, threads: usize) -> Result<FrameWriter> {
        std::fs::create_dir_all(dir).map_err(|e| Error::output_io(dir, e))?;
        // A bounded queue: a slow disk holds the renderer back instead of filling memory.
        let (send, recv) = mpsc::sync_channel::<(PathBuf, RenderedFrame)>(2 * threads.max(1));
        let recv = Arc::new(Mutex::new(recv));
        let error = Arc::new(Mutex::new(None));
        let encode = Arc::new(Mutex::new((0.0, 0)));
        let workers = (0..threads.max(1))
            .map(|_| {
                let (recv, error, encode) = (recv.clone(), error.clone(), encode.clone());
                std::thread::spawn(move || loop {
                    let job = recv.lock().ok().and_then(|r| r.recv().ok());
                    let Some((path, f)) = job else { return };
                    let start = Instant::now();
                    let written = encode_png(f.width, f.height, &f.rgba)
                        .and_then(|png| crate::report::write_atomic(&path, &png));
                    if let Ok(mut e) = encode.lock() {
                        e.0 += start.elapsed().as_secs_f64() * 1e3;
                        e.1 += 1;
                    }
                    if let Err(e) = written {
                        if let Ok(mut slot) = error.lock() {
                            slot.get_or_insert(e);
                        }
                    }
                })
            })
            .collect();
        Ok(FrameWriter {
            dir: dir.to_path_buf(),
            send: Some(send),
            workers,
            error,
            encode,
        })
    }

    /// Queues `frame` as `frame_<number>.png`.
    pub fn write(&self, number: u64, frame: RenderedFrame) -> Result<()> {
        if let Some(e) = self.error.lock().ok().and_then(|mut e| e.take()) {
            return Err(e);
        }
        let path = self.dir.join(frame_name(number));
        self.send
            .as_ref()
            .and_then(|s| s.send((path, frame)).ok())
            .ok_or_else(|| Error::run("the PNG writers stopped"))
    }

    /// Waits for every queued frame; the mean encoding time per frame (ms).
    pub fn finish(&mut self) -> Result<f64> {
        self.send = None;
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
        if let Some(e) = self.error.lock().ok().and_then(|mut e| e.take()) {
            return Err(e);
        }
        let (ms, n) = self.encode.lock().map(|e| *e).unwrap_or((0.0, 0));
        Ok(if n > 0 { ms / n as f64 } else { 0.0 })
    }
}

impl Drop for FrameWriter {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}
