//! Pinhole intrinsics and grey images: the two camera facts perception needs.
//!
//! Camera frame (OpenCV): +z along the optical axis (forward), +x right, +y down. A point
//! `p_cam` projects to `u = fx x/z + cx`, `v = fy y/z + cy` (IRDC-Net, Eq. 4-7); pixel
//! (i, j) covers `[i, i+1) x [j, j+1)`, so its centre is (i + 0.5, j + 0.5), and row 0 is
//! the top of the image. There is no lens distortion. These are the same conventions as
//! the renderer's `Intrinsics`; this crate keeps its own copy so it does not depend on the
//! renderer. It does not render or load images.

use nalgebra::{Matrix3, Point2, Point3};
use serde::{Deserialize, Serialize};

use crate::error::{PerceptionError, Result, check_len};

/// OpenCV pinhole intrinsics in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x in pixels (about 117 for 160 px at a 1.2 rad field of view).
    pub fx: f64,
    /// Focal length along y in pixels (equal to `fx` for square pixels).
    pub fy: f64,
    /// Principal point x in pixels (w/2 for a centred camera).
    pub cx: f64,
    /// Principal point y in pixels (h/2 for a centred camera).
    pub cy: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Intrinsics {
    /// Square pixels and a centred principal point: `fx = fy = (w/2) / tan(fov_x/2)`,
    /// `cx = w/2`, `cy = h/2`. Fails on a zero size or a field of view outside (0, pi).
    pub fn from_fov(width: u32, height: u32, fov_x_rad: f64) -> Result<Self> {
        if !(fov_x_rad > 0.0 && fov_x_rad < std::f64::consts::PI) {
            return Err(PerceptionError::InvalidParameter(format!(
                "fov_x_rad {fov_x_rad} is not in (0, pi)"
            )));
        }
        let f = 0.5 * f64::from(width) / (0.5 * fov_x_rad).tan();
        let k = Self {
            fx: f,
            fy: f,
            cx: 0.5 * f64::from(width),
            cy: 0.5 * f64::from(height),
            width,
            height,
        };
        k.validate()?;
        Ok(k)
    }

    /// Checks for a non-zero size and finite, positive focal lengths.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            return Err(PerceptionError::InvalidParameter(format!(
                "image size {}x{} has a zero side",
                self.width, self.height
            )));
        }
        let all_finite = [self.fx, self.fy, self.cx, self.cy]
            .iter()
            .all(|c| c.is_finite());
        if !all_finite {
            return Err(PerceptionError::NonFinite("intrinsics".into()));
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(PerceptionError::InvalidParameter(format!(
                "focal lengths fx {} fy {} must be positive",
                self.fx, self.fy
            )));
        }
        Ok(())
    }

    /// The camera matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]].
    pub fn k_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Number of pixels, `width * height`.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Pixel coordinates of a camera-frame point, or `None` behind the camera (z <= 0).
    /// The result may lie outside the image.
    pub fn project(&self, p_cam: &Point3<f64>) -> Option<Point2<f64>> {
        (p_cam.z > 0.0).then(|| {
            Point2::new(
                self.fx * p_cam.x / p_cam.z + self.cx,
                self.fy * p_cam.y / p_cam.z + self.cy,
            )
        })
    }

    /// The camera-frame point at pixel coordinates `pixel` and z-depth `depth_m` (along the
    /// optical axis, not along the ray).
    pub fn unproject(&self, pixel: &Point2<f64>, depth_m: f64) -> Point3<f64> {
        Point3::new(
            (pixel.x - self.cx) / self.fx * depth_m,
            (pixel.y - self.cy) / self.fy * depth_m,
            depth_m,
        )
    }
}

/// A single-channel image with intensities as `f32`, row-major, row 0 at the top.
///
/// Intensities are typically in [0, 1]; nothing here requires it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GrayImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` intensities.
    pub data: Vec<f32>,
}

impl GrayImage {
    /// Wraps `data`, checking its length against `width x height`.
    pub fn from_data(width: u32, height: u32, data: Vec<f32>) -> Result<Self> {
        check_len("grey image", width, height, 1, data.len())?;
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Luma (Rec. 601 weights, in [0, 1]) of an 8-bit RGBA buffer such as a rendered frame's
    /// `color_rgba`.
    pub fn from_rgba8(width: u32, height: u32, rgba: &[u8]) -> Result<Self> {
        check_len("RGBA image", width, height, 4, rgba.len())?;
        let data = rgba
            .chunks_exact(4)
            .map(|p| {
                (0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2]))
                    / 255.0
            })
            .collect();
        Ok(Self {
            width,
            height,
            data,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_and_unproject_are_inverse() {
        let k = Intrinsics::from_fov(160, 120, 1.2).expect("valid");
        let p = Point3::new(0.3, -0.2, 2.5);
        let px = k.project(&p).expect("in front");
        let back = k.unproject(&px, 2.5);
        assert!((back - p).norm() < 1e-12);
        assert!(k.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn from_fov_matches_the_convention() {
        let k = Intrinsics::from_fov(200, 100, std::f64::consts::FRAC_PI_2).expect("valid");
        assert!((k.fx - 100.0).abs() < 1e-12 && (k.cx - 100.0).abs() < 1e-12);
        assert!((k.cy - 50.0).abs() < 1e-12);
        assert!(Intrinsics::from_fov(0, 10, 1.0).is_err());
        assert!(Intrinsics::from_fov(10, 10, 4.0).is_err());
    }

    #[test]
    fn rgba_luma_and_size_check() {
        let img = GrayImage::from_rgba8(2, 1, &[255, 255, 255, 255, 0, 0, 0, 255]).expect("ok");
        assert!((img.data[0] - 1.0).abs() < 1e-6 && img.data[1] == 0.0);
        assert!(GrayImage::from_rgba8(2, 2, &[0; 8]).is_err());
    }
}
