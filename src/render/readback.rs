//! Frames back to the host through a ring of staging buffers (rows padded to 256 bytes): a
//! frame's copy is mapped asynchronously while the next one is simulated and drawn; only when
//! every buffer of the ring is in flight does a submit wait for the oldest.

use super::targets::{padded_row, DepthImage};
use crate::error::{Error, Result};
use crate::gpu::GpuContext;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;

/// Staging buffers in the ring.
pub const RING: usize = 3;

/// A frame back on the host.
#[derive(Debug, Clone)]
pub struct RenderedFrame {
    pub index: u64,
    pub width: u32,
    pub height: u32,
    /// RGBA8, row 0 at the top, no padding.
    pub rgba: Vec<u8>,
    /// The passes' begin and end timestamps (empty without timestamp queries).
    pub ticks: Vec<u64>,
    /// Bit k set: pass `PASSES[k]` ran.
    pub ran: u32,
}

impl RenderedFrame {
    /// Whether water was drawn (a particle or a mesh pass ran).
    pub fn water(&self) -> bool {
        ["thickness", "spheres", "water_mesh"]
            .iter()
            .any(|p| self.ran & (1 << super::pass_index(p)) != 0)
    }
}

const MAPPED: u8 = 1;
const FAILED: u8 = 2;

enum State {
    Free,
    /// Recorded into a command buffer, not yet submitted and mapped.
    Recorded,
    InFlight {
        index: u64,
        ran: u32,
        mapped: Arc<AtomicU8>,
        submission: wgpu::SubmissionIndex,
    },
}

struct Slot {
    buffer: wgpu::Buffer,
    state: State,
}

pub struct Readback {
    slots: Vec<Slot>,
    width: u32,
    height: u32,
    row: u32,
    image_bytes: u64,
    /// In-flight slots, oldest first (frames come back in the order they were sent).
    order: VecDeque<usize>,
    done: Vec<RenderedFrame>,
    last_filtered: DepthImage,
}

/// Bytes of the timestamps copied after the image.
pub const STAMP_BYTES: u64 = 16 * super::PASSES.len() as u64;

impl Readback {
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Readback {
        let row = padded_row(width, 4);
        let image_bytes = row as u64 * height as u64;
        let slots = (0..RING)
            .map(|_| Slot {
                buffer: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("frame staging"),
                    size: image_bytes + STAMP_BYTES,
                    usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                    mapped_at_creation: false,
                }),
                state: State::Free,
            })
            .collect();
        Readback {
            slots,
            width,
            height,
            row,
            image_bytes,
            order: VecDeque::new(),
            done: Vec::new(),
            last_filtered: DepthImage::Raw,
        }
    }

    /// A staging buffer for the next frame, waiting for the oldest in flight if need be.
    pub fn free_slot(&mut self, ctx: &GpuContext) -> Result<usize> {
        loop {
            if let Some(k) = self
                .slots
                .iter()
                .position(|s| matches!(s.state, State::Free))
            {
                self.slots[k].state = State::Recorded;
                return Ok(k);
            }
            if self.order.is_empty() {
                return Err(Error::run("every frame staging buffer is lost"));
            }
            self.harvest(ctx, true)?;
        }
    }

    /// Copies the frame (and the resolved timestamps) into slot `k`.
    pub fn record(
        &self,
        enc: &mut wgpu::CommandEncoder,
        k: usize,
        frame: &wgpu::Texture,
        stamps: Option<&wgpu::Buffer>,
    ) {
        let buffer = &self.slots[k].buffer;
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: frame,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        if let Some(s) = stamps {
            enc.copy_buffer_to_buffer(s, 0, buffer, self.image_bytes, STAMP_BYTES);
        }
    }

    /// Slot `k` was submitted: map it, to come back from [`Readback::poll`].
    pub fn sent(
        &mut self,
        k: usize,
        (index, submission): (u64, wgpu::SubmissionIndex),
        ran: u32,
        filtered: DepthImage,
    ) {
        let mapped = Arc::new(AtomicU8::new(0));
        let flag = mapped.clone();
        self.slots[k]
            .buffer
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |r| {
                flag.store(if r.is_ok() { MAPPED } else { FAILED }, Ordering::Release);
            });
        self.slots[k].state = State::InFlight {
            index,
            ran,
            mapped,
            submission,
        };
        self.order.push_back(k);
        self.last_filtered = filtered;
    }

    /// Which image held the filtered depth of the last frame sent.
    pub fn last_filtered(&self) -> DepthImage {
        self.last_filtered
    }

    /// Frames that have come back, in order; with `wait`, every frame sent.
    pub fn poll(&mut self, ctx: &GpuContext, wait: bool) -> Result<Vec<RenderedFrame>> {
        self.harvest(ctx, wait)?;
        while wait && !self.order.is_empty() {
            self.harvest(ctx, true)?;
        }
        Ok(std::mem::take(&mut self.done))
    }

    /// Takes the frames that have come back; with `wait`, waits for the oldest one in flight
    /// (only for its submission: the solver's later work on a shared device goes on).
    fn harvest(&mut self, ctx: &GpuContext, wait: bool) -> Result<()> {
        let oldest = self
            .order
            .front()
            .and_then(|&k| match &self.slots[k].state {
                State::InFlight { submission, .. } => Some(submission.clone()),
                _ => None,
            });
        let poll = match oldest {
            Some(index) if wait => wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: None,
            },
            _ => wgpu::PollType::Poll,
        };
        ctx.device
            .poll(poll)
            .map_err(|e| Error::run(format!("GPU device lost or timed out: {e}")))?;
        while let Some(&k) = self.order.front() {
            let State::InFlight {
                index,
                ran,
                ref mapped,
                ..
            } = self.slots[k].state
            else {
                unreachable!("a slot in the ring's order is in flight");
            };
            match mapped.load(Ordering::Acquire) {
                0 => break,
                FAILED => {
                    return Err(Error::run(format!(
                        "cannot map frame {index} back from the GPU"
                    )))
                }
                _ => {}
            }
            let slot = &self.slots[k];
            let frame = {
                let data = slot
                    .buffer
                    .slice(..)
                    .get_mapped_range()
                    .map_err(|e| Error::run(format!("cannot read frame {index} back: {e}")))?;
                let w = 4 * self.width as usize;
                let mut rgba = Vec::with_capacity(w * self.height as usize);
                for r in 0..self.height as usize {
                    let at = r * self.row as usize;
                    rgba.extend_from_slice(&data[at..at + w]);
                }
                let ticks = bytemuck::cast_slice::<u8, u64>(
                    &data[self.image_bytes as usize..(self.image_bytes + STAMP_BYTES) as usize],
                )
                .to_vec();
                RenderedFrame {
                    index,
                    width: self.width,
                    height: self.height,
                    rgba,
                    ticks,
                    ran,
                }
            };
            slot.buffer.unmap();
            self.slots[k].state = State::Free;
            self.order.pop_front();
            self.done.push(frame);
        }
        Ok(())
    }
}
