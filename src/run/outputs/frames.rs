//! Rendered frames (`freshet render`, `freshet run --frames`): at each output frame the
//! particles are drawn offscreen and written to `frames/frame_%06d.png`; at the end,
//! `render.json` (ms per pass) and, when asked, the video.

use super::{Ending, Output, RenderRate, Sample};
use crate::backend::DeviceParticles;
use crate::error::{Error, Result};
use crate::render::feed::{renderer_for, submit_state, Fed};
use crate::render::frames::FrameWriter;
use crate::render::video::{self, Assembled};
use crate::render::{RenderSettings, RenderedFrame, Renderer, WaterKind, PASSES};
use crate::scene::Scene;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Clone)]
pub struct FrameOptions {
    pub settings: RenderSettings,
    /// Assemble the frames into this video at the end (ffmpeg).
    pub video: Option<PathBuf>,
    /// Render only the frame at this simulated time (a still).
    pub at: Option<f64>,
    /// A progress bar on stderr (frames, frames/s, ETA).
    pub progress: bool,
}

/// Time statistics of one pass over the frames (ms).
#[derive(Debug, Clone, Default, Serialize)]
struct PassStat {
    frames: u64,
    mean_ms: f64,
    max_ms: f64,
}

impl PassStat {
    fn add(&mut self, ms: f64) {
        self.mean_ms = (self.mean_ms * self.frames as f64 + ms) / (self.frames + 1) as f64;
        self.max_ms = self.max_ms.max(ms);
        self.frames += 1;
    }
}

#[derive(Serialize)]
struct RenderReport<'a> {
    adapter: String,
    settings: &'a RenderSettings,
    colour_range: Option<[f64; 2]>,
    particle_radius_m: f64,
    frames: u64,
    /// Device time of each pass (timestamp queries; absent where the adapter has none).
    passes_device_ms: Vec<(&'static str, PassStat)>,
    /// Host wall time from a frame's snapshot to its submission (ms).
    submit_ms: PassStat,
    /// Frames per second of wall time over the whole run, simulation included.
    frames_per_s: f64,
    png_encode_ms: f64,
    /// "device": drawn from the solver's buffers on its device; "host": from snapshots.
    particles_from: &'static str,
    /// Frames whose particles came through the host.
    host_frames: u64,
    video: Option<String>,
}

pub struct Frames {
    scene_end: f64,
    opts: FrameOptions,
    renderer: Renderer,
    writer: FrameWriter,
    run_dir: PathBuf,
    frames_dir: PathBuf,
    fps: f64,
    /// The next frame's number (its file name).
    next: u64,
    written: u64,
    passes: Vec<PassStat>,
    submit: PassStat,
    bar: Option<ProgressBar>,
    started: Instant,
    /// Told to the dashboard feed.
    rate: RenderRate,
    /// The particles are drawn from the solver's buffers; frames that still came through the
    /// host (the first with water, which fixes the colour range and attenuation).
    on_device: bool,
    host_frames: u64,
}

impl Frames {
    pub fn create(
        dir: &Path,
        scene: &Scene,
        end: f64,
        opts: &FrameOptions,
        rate: RenderRate,
        device: Option<DeviceParticles>,
    ) -> Result<Frames> {
        let (renderer, on_device) = renderer_for(scene, opts.settings.clone(), device)?;
        let frames_dir = dir.join("frames");
        let threads = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(2)
            .clamp(1, 4);
        let writer = FrameWriter::new(&frames_dir, threads)?;
        let total = if opts.at.is_some() {
            1
        } else {
            crate::run::targets(scene, end)
                .iter()
                .filter(|(_, field_only)| !field_only)
                .count() as u64
        };
        let bar = opts.progress.then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{spinner} {bar:40} {pos}/{len} frames  {per_sec}  ETA {eta}  {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        });
        Ok(Frames {
            // The camera's orbit spans the scene's run, whatever `--until` or `--at` stop at.
            scene_end: scene.spec.time.end,
            opts: opts.clone(),
            renderer,
            writer,
            run_dir: dir.to_path_buf(),
            frames_dir,
            fps: scene.spec.render.fps,
            next: 0,
            written: 0,
            passes: vec![PassStat::default(); PASSES.len()],
            submit: PassStat::default(),
            bar,
            started: Instant::now(),
            rate,
            on_device,
            host_frames: 0,
        })
    }

    fn take(&mut self, done: Vec<RenderedFrame>) -> Result<()> {
        for mut f in done {
            if let Some(range) = self.renderer.range() {
                let by = self.opts.settings.colour_by;
                crate::render::label::label_colour_bar(&mut f.rgba, f.width, f.height, by, range);
            }
            for (k, ms) in self.renderer.pass_ms(&f).into_iter().enumerate() {
                if let Some(ms) = ms {
                    self.passes[k].add(ms);
                }
            }
            self.writer.write(f.index, f)?;
            self.written += 1;
            let secs = self.started.elapsed().as_secs_f64();
            self.rate
                .set((secs > 0.0).then(|| self.written as f64 / secs));
            if let Some(b) = &self.bar {
                b.inc(1);
            }
        }
        Ok(())
    }

    fn report(&self, video: Option<String>, png_ms: f64) -> Result<()> {
        let r = RenderReport {
            adapter: self.renderer.adapter(),
            settings: &self.opts.settings,
            colour_range: self.renderer.range(),
            particle_radius_m: self.renderer.radius(),
            frames: self.written,
            passes_device_ms: PASSES
                .iter()
                .zip(&self.passes)
                .filter(|(_, s)| s.frames > 0)
                .map(|(n, s)| (*n, s.clone()))
                .collect(),
            submit_ms: self.submit.clone(),
            frames_per_s: self.written as f64 / self.started.elapsed().as_secs_f64().max(1e-9),
            png_encode_ms: png_ms,
            particles_from: if self.on_device { "device" } else { "host" },
            host_frames: self.host_frames,
            video,
        };
        let json =
            serde_json::to_vec_pretty(&r).map_err(|e| Error::run(format!("render.json: {e}")))?;
        crate::report::write_atomic(&self.run_dir.join("render.json"), &json)
    }
}

impl Output for Frames {
    fn name(&self) -> &'static str {
        "frames"
    }

    fn frame(&mut self, at: &Sample) -> Result<()> {
        if at.stats.is_none() {
            return Ok(());
        }
        if let Some(t) = self.opts.at {
            if (at.t - t).abs() > 1e-9 * t.abs().max(1.0) {
                return Ok(());
            }
        }
        let start = Instant::now();
        let f = if self.scene_end > 0.0 {
            at.t / self.scene_end
        } else {
            0.0
        };
        let fed = submit_state(
            &mut self.renderer,
            at.backend,
            at.scene,
            self.next,
            f,
            self.on_device,
        )?;
        if fed == Fed::Host && self.opts.settings.water == WaterKind::Particles {
            self.host_frames += 1;
        }
        self.submit.add(start.elapsed().as_secs_f64() * 1e3);
        self.next += 1;
        let done = self.renderer.poll(false)?;
        self.take(done)
    }

    fn finish(&mut self, _end: &Ending) -> Result<()> {
        let done = self.renderer.poll(true)?;
        self.take(done)?;
        let png_ms = self.writer.finish()?;
        if let Some(b) = &self.bar {
            b.finish();
        }
        let video = match &self.opts.video {
            Some(v) if self.written > 0 => {
                Some(match video::assemble(&self.frames_dir, self.fps, v)? {
                    Assembled::Written => {
                        super::say(&format!("video: {}", v.display()))?;
                        v.display().to_string()
                    }
                    Assembled::NoFfmpeg(cmd) => {
                        super::say(&format!(
                            "ffmpeg is not installed; to assemble the video run:\n  {cmd}"
                        ))?;
                        format!("not written (no ffmpeg): {cmd}")
                    }
                })
            }
            _ => None,
        };
        self.report(video, png_ms)
    }

    /// The next frame's number, and the colour range and attenuation (NaN: not fixed yet).
    /// Frames still in the readback ring or the PNG queue at a hard kill are lost; a clean
    /// stop finishes them first.
    fn save(&self) -> Vec<u8> {
        let (range, attenuation) = self.renderer.calibration();
        let [lo, hi] = range.unwrap_or([f64::NAN; 2]);
        let mut b = self.next.to_le_bytes().to_vec();
        for v in [lo, hi, attenuation.unwrap_or(f64::NAN)] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    }

    fn check(&self, bytes: &[u8]) -> Result<()> {
        if bytes.len() == 32 {
            Ok(())
        } else {
            Err(Error::bad(
                "checkpoint: the frames section is not a frame number and a calibration",
            ))
        }
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<()> {
        self.check(bytes)?;
        let word = |k: usize| <[u8; 8]>::try_from(&bytes[8 * k..8 * k + 8]).unwrap_or_default();
        self.next = u64::from_le_bytes(word(0));
        let f = |k| Some(f64::from_le_bytes(word(k))).filter(|v| v.is_finite());
        let range = f(1).zip(f(2)).map(|(lo, hi)| [lo, hi]);
        self.renderer.set_calibration(range, f(3));
        Ok(())
    }
}
