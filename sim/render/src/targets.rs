//! Render targets, their staging buffer, and the readback into a [`Frame`].
//!
//! One [`Targets`] per resolution: colour (Rgba8Unorm), label (R32Uint: class | instance <<
//! 8), depth bits (R32Uint holding the f32 camera z; GL/llvmpipe cannot render R32Float) and
//! a Depth32Float z-buffer, plus one MAP_READ buffer holding the three colour targets, rows
//! padded to 256 bytes. (One Rg32Uint target for label + depth was tried: its readback on
//! GL/llvmpipe cost 0.3 ms more per 160x120 frame than two R32Uint ones.) [`TargetCache`] keeps a few resolutions alive so cameras of
//! different sizes do not re-create textures every frame.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};

use crate::error::RenderError;
use crate::frame::Frame;

/// Colour target format.
pub(crate) const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Label and depth-bits target format.
pub(crate) const UINT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
/// Z-test format.
pub(crate) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Resolutions kept alive at once; the least recently used goes first.
const CACHE_SIZE: usize = 8;

/// Readback states shared with the map callback.
const MAP_PENDING: u8 = 0;
const MAP_OK: u8 = 1;
const MAP_FAILED: u8 = 2;

/// The textures and staging buffer for one resolution.
pub(crate) struct Targets {
    pub width: u32,
    pub height: u32,
    color: wgpu::Texture,
    label: wgpu::Texture,
    depth_bits: wgpu::Texture,
    pub color_view: wgpu::TextureView,
    pub label_view: wgpu::TextureView,
    pub depth_bits_view: wgpu::TextureView,
    pub depth_view: wgpu::TextureView,
    staging: wgpu::Buffer,
    /// Bytes per staging row (4 * width rounded up to 256; all three targets are 4 bytes
    /// per pixel).
    padded_row: u32,
    /// Bytes per target in the staging buffer.
    plane: u64,
    last_used: u64,
}

impl Targets {
    fn new(device: &wgpu::Device, width: u32, height: u32) -> Self {
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label: &str, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let readable = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let color = texture("colour target", COLOR_FORMAT, readable);
        let label = texture("label target", UINT_FORMAT, readable);
        let depth_bits = texture("depth-bits target", UINT_FORMAT, readable);
        let depth = texture(
            "z-buffer",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = (4 * width).div_ceil(align) * align;
        let plane = u64::from(padded_row) * u64::from(height);
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback staging"),
            size: 3 * plane,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let view = |t: &wgpu::Texture| t.create_view(&wgpu::TextureViewDescriptor::default());
        Self {
            width,
            height,
            color_view: view(&color),
            label_view: view(&label),
            depth_bits_view: view(&depth_bits),
            depth_view: view(&depth),
            color,
            label,
            depth_bits,
            staging,
            padded_row,
            plane,
            last_used: 0,
        }
    }

    /// Records copies of the three colour targets into the staging buffer.
    pub fn encode_copies(&self, encoder: &mut wgpu::CommandEncoder) {
        let size = wgpu::Extent3d {
            width: self.width,
            height: self.height,
            depth_or_array_layers: 1,
        };
        let copies = [
            (&self.color, 0),
            (&self.label, self.plane),
            (&self.depth_bits, 2 * self.plane),
        ];
        let bytes_per_row = self.padded_row;
        for (texture, offset) in copies {
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &self.staging,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset,
                        bytes_per_row: Some(bytes_per_row),
                        rows_per_image: Some(self.height),
                    },
                },
                size,
            );
        }
    }

    /// Maps the staging buffer (after the submit that filled it), waits, and unpacks it
    /// into `frame`, which must already be sized to this resolution.
    pub fn read_into(
        &self,
        device: &wgpu::Device,
        map_state: &Arc<AtomicU8>,
        frame: &mut Frame,
    ) -> Result<(), RenderError> {
        map_state.store(MAP_PENDING, Ordering::Release);
        let state = Arc::clone(map_state);
        self.staging
            .map_async(wgpu::MapMode::Read, .., move |result| {
                let s = if result.is_ok() { MAP_OK } else { MAP_FAILED };
                state.store(s, Ordering::Release);
            });
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        match map_state.load(Ordering::Acquire) {
            MAP_OK => {}
            MAP_FAILED => return Err(RenderError::Readback("buffer mapping failed".into())),
            _ => return Err(RenderError::Readback("mapping did not finish".into())),
        }
        let unpacked = self.unpack(frame);
        self.staging.unmap();
        unpacked
    }

    fn unpack(&self, frame: &mut Frame) -> Result<(), RenderError> {
        let view = self
            .staging
            .get_mapped_range(..)
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let bytes: &[u8] = &view;
        let (w, row, plane) = (
            self.width as usize,
            self.padded_row as usize,
            self.plane as usize,
        );
        for y in 0..self.height as usize {
            let src = |k: usize| &bytes[k * plane + y * row..k * plane + y * row + 4 * w];
            let px = y * w..(y + 1) * w;
            frame.color_rgba[4 * px.start..4 * px.end].copy_from_slice(src(0));
            let class = &mut frame.class_id[px.clone()];
            let instance = &mut frame.instance_id[px.clone()];
            for ((c, i), b) in class.iter_mut().zip(instance).zip(src(1).chunks_exact(4)) {
                let label = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                *c = (label & 0xff) as u8;
                *i = (label >> 8) as u16;
            }
            for (d, b) in frame.depth_m[px].iter_mut().zip(src(2).chunks_exact(4)) {
                *d = f32::from_bits(u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            }
        }
        Ok(())
    }
}

/// A few [`Targets`], keyed by resolution.
#[derive(Default)]
pub(crate) struct TargetCache {
    entries: Vec<Targets>,
    clock: u64,
}

impl TargetCache {
    /// The targets for `width x height`, created (evicting the least recently used) if new.
    pub fn get(&mut self, device: &wgpu::Device, width: u32, height: u32) -> &Targets {
        self.clock += 1;
        let found = self
            .entries
            .iter()
            .position(|t| t.width == width && t.height == height);
        let index = match found {
            Some(i) => i,
            None if self.entries.len() < CACHE_SIZE => {
                self.entries.push(Targets::new(device, width, height));
                self.entries.len() - 1
            }
            None => {
                let oldest = (0..self.entries.len())
                    .min_by_key(|&i| self.entries[i].last_used)
                    .unwrap_or(0);
                self.entries[oldest] = Targets::new(device, width, height);
                oldest
            }
        };
        let entry = &mut self.entries[index];
        entry.last_used = self.clock;
        entry
    }
}
