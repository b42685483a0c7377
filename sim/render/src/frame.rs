//! The rendered image a camera hands to perception: colour, labels and depth.
//!
//! A [`Frame`] is owned by the caller and refilled by [`crate::Renderer::render`]; its
//! `Vec`s keep their capacity, so a steady loop allocates nothing. All buffers are row-major,
//! row 0 at the top, `width * height` pixels.

use nalgebra::Isometry3;

use crate::camera::Intrinsics;
use crate::error::RenderError;

/// One rendered view.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// 8-bit RGBA, 4 bytes per pixel (alpha always 255).
    pub color_rgba: Vec<u8>,
    /// Metric z-depth along the optical axis (not distance along the ray), in metres;
    /// `f32::INFINITY` where no surface is within the camera's far distance.
    pub depth_m: Vec<f32>,
    /// Semantic class per pixel; 0 = background.
    pub class_id: Vec<u8>,
    /// Instance id per pixel; 0 = background.
    pub instance_id: Vec<u16>,
    /// The intrinsics this frame was rendered with.
    pub intrinsics: Intrinsics,
    /// The camera pose this frame was rendered from.
    pub world_from_camera: Isometry3<f64>,
}

impl Default for Frame {
    fn default() -> Self {
        Self::new()
    }
}

impl Frame {
    /// An empty frame; the first render sizes it.
    pub fn new() -> Self {
        Self {
            width: 0,
            height: 0,
            color_rgba: Vec::new(),
            depth_m: Vec::new(),
            class_id: Vec::new(),
            instance_id: Vec::new(),
            intrinsics: Intrinsics::default(),
            world_from_camera: Isometry3::identity(),
        }
    }

    /// Number of pixels, `width * height`.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Resizes every buffer to `width x height` (keeping capacity; no allocation when it
    /// shrinks or stays the same).
    pub fn resize(&mut self, width: u32, height: u32) {
        self.width = width;
        self.height = height;
        let n = self.pixel_count();
        self.color_rgba.resize(4 * n, 0);
        self.depth_m.resize(n, f32::INFINITY);
        self.class_id.resize(n, 0);
        self.instance_id.resize(n, 0);
    }

    /// Index of pixel (x, y) in the per-pixel buffers.
    pub fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    /// Checks that every buffer matches `width x height`.
    pub fn check_size(&self) -> Result<(), RenderError> {
        let n = self.pixel_count();
        let wrong = [
            ("color_rgba", self.color_rgba.len(), 4 * n),
            ("depth_m", self.depth_m.len(), n),
            ("class_id", self.class_id.len(), n),
            ("instance_id", self.instance_id.len(), n),
        ]
        .into_iter()
        .find(|&(_, len, want)| len != want);
        match wrong {
            Some((name, len, want)) => Err(RenderError::FrameSize {
                width: self.width,
                height: self.height,
                what: format!("{name} has {len} elements, expected {want}"),
            }),
            None => Ok(()),
        }
    }
}
