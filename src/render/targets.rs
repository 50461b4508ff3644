//! The textures one frame is drawn into, sized once per renderer.

use crate::error::{Error, Result};
use crate::gpu::GpuContext;

pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
pub const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// The water's linear view depth, as the bits of an f32: every adapter renders to R32Uint,
/// while GL ones cannot render to R32Float.
pub const WATER_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
pub const THICKNESS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

/// Which of the three particle-depth images holds a result: the spheres' raw depth, or one of
/// the filter's ping-pong pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthImage {
    Raw,
    Ping,
    Pong,
}

pub struct Targets {
    pub width: u32,
    pub height: u32,
    /// The terrain pass's colour (alpha 1 where terrain or an obstacle was drawn) and depth.
    pub colour: wgpu::TextureView,
    pub depth: wgpu::TextureView,
    /// Linear view depth of the water: raw, and the filter's pair.
    raw: wgpu::Texture,
    pub raw_view: wgpu::TextureView,
    ping: wgpu::Texture,
    pub ping_view: wgpu::TextureView,
    pong: wgpu::Texture,
    pub pong_view: wgpu::TextureView,
    pub thickness: wgpu::TextureView,
    /// The composite, read back.
    pub colour_out: wgpu::Texture,
    pub colour_out_view: wgpu::TextureView,
}

fn texture(
    ctx: &GpuContext,
    label: &str,
    (w, h): (u32, u32),
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> (wgpu::Texture, wgpu::TextureView) {
    let t = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    });
    let v = t.create_view(&wgpu::TextureViewDescriptor::default());
    (t, v)
}

/// Bytes per row of a texture copy into a buffer: `width × texel` padded to 256.
pub fn padded_row(width: u32, texel: u32) -> u32 {
    let a = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    (width * texel).div_ceil(a) * a
}

impl Targets {
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Targets {
        use wgpu::TextureUsages as U;
        let size = (width, height);
        let attach = U::RENDER_ATTACHMENT | U::TEXTURE_BINDING;
        let (_, colour) = texture(ctx, "terrain colour", size, COLOUR_FORMAT, attach);
        let (_, depth) = texture(ctx, "depth", size, DEPTH_FORMAT, U::RENDER_ATTACHMENT);
        let water = attach | U::COPY_SRC | U::COPY_DST;
        let (raw, raw_view) = texture(ctx, "water depth", size, WATER_DEPTH_FORMAT, water);
        let (ping, ping_view) = texture(ctx, "filter ping", size, WATER_DEPTH_FORMAT, water);
        let (pong, pong_view) = texture(ctx, "filter pong", size, WATER_DEPTH_FORMAT, water);
        let (_, thickness) = texture(ctx, "thickness", size, THICKNESS_FORMAT, attach);
        let (colour_out, colour_out_view) = texture(
            ctx,
            "frame",
            size,
            COLOUR_FORMAT,
            U::RENDER_ATTACHMENT | U::COPY_SRC,
        );
        Targets {
            width,
            height,
            colour,
            depth,
            raw,
            raw_view,
            ping,
            ping_view,
            pong,
            pong_view,
            thickness,
            colour_out,
            colour_out_view,
        }
    }

    pub fn depth_view(&self, which: DepthImage) -> &wgpu::TextureView {
        match which {
            DepthImage::Raw => &self.raw_view,
            DepthImage::Ping => &self.ping_view,
            DepthImage::Pong => &self.pong_view,
        }
    }

    fn depth_texture(&self, which: DepthImage) -> &wgpu::Texture {
        match which {
            DepthImage::Raw => &self.raw,
            DepthImage::Ping => &self.ping,
            DepthImage::Pong => &self.pong,
        }
    }

    /// A frame without water: the water's depth and thickness are cleared, nothing drawn.
    pub fn clear_water(&self, enc: &mut wgpu::CommandEncoder) {
        let targets = [&self.raw_view, &self.thickness];
        drop(super::passes::begin(
            enc,
            "no water",
            &targets,
            super::passes::Depth::None,
            None,
        ));
    }

    /// Replaces the raw water depth (row 0 at the top).
    pub fn write_raw_depth(&self, ctx: &GpuContext, depth: &[f32]) {
        assert_eq!(depth.len(), (self.width * self.height) as usize);
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &self.raw,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            bytemuck::cast_slice(depth),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(self.width * 4),
                rows_per_image: Some(self.height),
            },
            self.extent(),
        );
    }

    pub fn extent(&self) -> wgpu::Extent3d {
        wgpu::Extent3d {
            width: self.width,
            height: self.height,
            depth_or_array_layers: 1,
        }
    }

    /// One of the water-depth images, read back (blocking), row 0 at the top.
    pub fn read_depth(&self, ctx: &GpuContext, which: DepthImage) -> Result<Vec<f32>> {
        let row = padded_row(self.width, 4);
        let buf = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("depth readback"),
            size: row as u64 * self.height as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: self.depth_texture(which),
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buf,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(self.height),
                },
            },
            self.extent(),
        );
        ctx.queue.submit([enc.finish()]);
        ctx.map_read(&buf)?;
        let data = buf
            .slice(..)
            .get_mapped_range()
            .map_err(|e| Error::run(format!("cannot read the GPU back: {e}")))?;
        let mut out = Vec::with_capacity((self.width * self.height) as usize);
        for r in 0..self.height as usize {
            let line = &data[r * row as usize..r * row as usize + 4 * self.width as usize];
            out.extend_from_slice(bytemuck::cast_slice::<u8, f32>(line));
        }
        Ok(out)
    }
}
