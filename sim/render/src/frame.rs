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

    /// The colour without its alpha byte, 3 bytes per pixel (ROS `rgb8`, NumPy's
    /// `(h, w, 3)`).
    #[inline]
    pub fn color_rgb(&self) -> Vec<u8> {
        let mut rgb = vec![0; 3 * self.color_rgba.len() / 4];
        self.color_rgb_into(&mut rgb);
        rgb
    }

    /// [`Frame::color_rgb`] into `rgb` (as many pixels as it holds). Four pixels at a
    /// time as fixed-size arrays: pixel by pixel it was 60 % of the time a frame took to
    /// reach NumPy at 160x120, and this takes a third less (the same, packed into words,
    /// was slower). Inlined, so it runs at the caller's optimisation level.
    #[inline]
    pub fn color_rgb_into(&self, rgb: &mut [u8]) {
        let rgba = &self.color_rgba[..];
        let (src, _) = rgba.as_chunks::<16>();
        let (dst, _) = rgb.as_chunks_mut::<12>();
        let done = src.len().min(dst.len());
        for (d, s) in dst.iter_mut().zip(src) {
            *d = [
                s[0], s[1], s[2], s[4], s[5], s[6], s[8], s[9], s[10], s[12], s[13], s[14],
            ];
        }
        let rest = rgb[12 * done..].chunks_exact_mut(3);
        for (d, s) in rest.zip(rgba[16 * done..].chunks_exact(4)) {
            d.copy_from_slice(&s[..3]);
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rgb_colour_is_the_rgba_colour_without_alpha_at_every_size() {
        for (w, h) in [(1, 1), (3, 1), (4, 1), (5, 3), (160, 120), (7, 9)] {
            let mut f = Frame::new();
            f.resize(w, h);
            for (i, b) in f.color_rgba.iter_mut().enumerate() {
                *b = (i * 37 % 251) as u8;
            }
            let want: Vec<u8> = f
                .color_rgba
                .chunks_exact(4)
                .flat_map(|p| [p[0], p[1], p[2]])
                .collect();
            assert_eq!(f.color_rgb(), want, "{w}x{h}");
            // Into a shorter buffer: as many pixels as it holds.
            let mut short = vec![0; want.len().saturating_sub(3)];
            f.color_rgb_into(&mut short);
            assert_eq!(short, want[..short.len()], "{w}x{h}");
        }
    }
}
