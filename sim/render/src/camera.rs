//! Pinhole cameras: the OpenCV intrinsics and the clip matrix built from them.
//!
//! Camera frame (OpenCV): +z along the optical axis (forward), +x right, +y down. A point
//! `p_cam` projects to pixel coordinates `u = fx x/z + cx`, `v = fy y/z + cy`, where pixel
//! (i, j) covers `[i, i+1) x [j, j+1)` and its centre is (i + 0.5, j + 0.5); row 0 is the
//! top of the image. The GPU projection is built from the same K, so a rendered point lands
//! exactly where [`Intrinsics::project`] says. There is no lens distortion.

use nalgebra::{
    Isometry3, Matrix3, Matrix4, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};

use crate::error::RenderError;

/// Everything needed to render one view.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraSpec {
    /// Image width in pixels (typically 128-640).
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Horizontal field of view in radians, in (0, pi); typically 1.0-1.6.
    pub fov_x_rad: f32,
    /// Near clipping distance along the optical axis in metres (e.g. 0.02).
    pub near_m: f32,
    /// Far clipping distance in metres (e.g. 50); surfaces beyond are background.
    pub far_m: f32,
    /// Pose of the camera frame (OpenCV axes) in the world.
    pub world_from_camera: Isometry3<f64>,
}

impl CameraSpec {
    /// The pinhole intrinsics of this camera (square pixels, centred principal point).
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::from_fov(self.width, self.height, f64::from(self.fov_x_rad))
    }

    /// Checks sizes, field of view, clip distances and the pose.
    pub fn validate(&self, max_dimension: u32) -> Result<(), RenderError> {
        let bad = |msg: String| Err(RenderError::InvalidCamera(msg));
        if self.width == 0 || self.height == 0 {
            return bad(format!(
                "size {}x{} has a zero side",
                self.width, self.height
            ));
        }
        if self.width > max_dimension || self.height > max_dimension {
            return bad(format!(
                "size {}x{} exceeds the adapter's {max_dimension} px limit",
                self.width, self.height
            ));
        }
        if !(self.fov_x_rad > 0.0 && self.fov_x_rad < std::f32::consts::PI) {
            return bad(format!("fov_x_rad {} is not in (0, pi)", self.fov_x_rad));
        }
        if !(self.near_m > 0.0 && self.far_m > self.near_m && self.far_m.is_finite()) {
            return bad(format!(
                "clip range near {} m, far {} m: need 0 < near < far < inf",
                self.near_m, self.far_m
            ));
        }
        let m = self.world_from_camera.to_homogeneous();
        if !m.iter().all(|c| c.is_finite()) {
            return Err(RenderError::NonFinite("camera pose".into()));
        }
        Ok(())
    }
}

/// The pose of an OpenCV camera at `eye` looking at `target`, with image "up" (-y) as close
/// to `up` as possible (world Z-up: pass `Vector3::z()`). Fails when `eye == target` or the
/// view direction is parallel to `up`.
pub fn look_at(
    eye: &Point3<f64>,
    target: &Point3<f64>,
    up: &Vector3<f64>,
) -> Result<Isometry3<f64>, RenderError> {
    let forward = (target - eye).try_normalize(1e-12);
    let right = forward.and_then(|z| z.cross(up).try_normalize(1e-12));
    let (Some(z), Some(x)) = (forward, right) else {
        return Err(RenderError::InvalidCamera(format!(
            "look_at from {eye} to {target} with up {up} is degenerate"
        )));
    };
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Ok(Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    ))
}

/// OpenCV pinhole intrinsics in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x in pixels.
    pub fx: f64,
    /// Focal length along y in pixels.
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

impl Default for Intrinsics {
    fn default() -> Self {
        Self::from_fov(1, 1, std::f64::consts::FRAC_PI_2)
    }
}

impl Intrinsics {
    /// Square pixels and a centred principal point: `fx = fy = (w/2) / tan(fov_x/2)`,
    /// `cx = w/2`, `cy = h/2`.
    pub fn from_fov(width: u32, height: u32, fov_x_rad: f64) -> Self {
        let f = 0.5 * f64::from(width) / (0.5 * fov_x_rad).tan();
        Self {
            fx: f,
            fy: f,
            cx: 0.5 * f64::from(width),
            cy: 0.5 * f64::from(height),
            width,
            height,
        }
    }

    /// The camera matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]].
    pub fn k_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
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

    /// The camera-frame point at pixel coordinates `pixel` and z-depth `depth_m`.
    pub fn unproject(&self, pixel: &Point2<f64>, depth_m: f64) -> Point3<f64> {
        Point3::new(
            (pixel.x - self.cx) / self.fx * depth_m,
            (pixel.y - self.cy) / self.fy * depth_m,
            depth_m,
        )
    }

    /// The wgpu clip matrix (clip_from_camera) for these intrinsics with reverse depth: z =
    /// near maps to depth 1, z = far to 0.
    ///
    /// wgpu's viewport maps NDC x in [-1, 1] to framebuffer x in [0, w] and NDC y = +1 to the
    /// top row, so `ndc_x = 2u/w - 1` and `ndc_y = 1 - 2v/h`; substituting the pinhole
    /// equations and multiplying by w_clip = z gives the first two rows.
    pub fn clip_from_camera(&self, near_m: f64, far_m: f64) -> Matrix4<f64> {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let (n, f) = (near_m, far_m);
        Matrix4::new(
            2.0 * self.fx / w,
            0.0,
            2.0 * self.cx / w - 1.0,
            0.0,
            0.0,
            -2.0 * self.fy / h,
            1.0 - 2.0 * self.cy / h,
            0.0,
            0.0,
            0.0,
            -n / (f - n),
            n * f / (f - n),
            0.0,
            0.0,
            1.0,
            0.0,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_matrix_agrees_with_project() {
        let k = Intrinsics::from_fov(320, 240, 1.2);
        let clip = k.clip_from_camera(0.1, 20.0);
        for p in [Point3::new(0.3, -0.2, 2.0), Point3::new(-1.0, 0.7, 5.5)] {
            let c = clip * p.to_homogeneous();
            let ndc = c.xyz() / c.w;
            let u = (ndc.x + 1.0) * 0.5 * 320.0;
            let v = (1.0 - ndc.y) * 0.5 * 240.0;
            let px = k.project(&p).expect("in front");
            assert!((u - px.x).abs() < 1e-9 && (v - px.y).abs() < 1e-9);
            assert!(ndc.z > 0.0 && ndc.z < 1.0);
            let back = k.unproject(&px, p.z);
            assert!((back - p).norm() < 1e-12);
        }
        let near = clip * Point3::new(0.0, 0.0, 0.1).to_homogeneous();
        let far = clip * Point3::new(0.0, 0.0, 20.0).to_homogeneous();
        assert!((near.z / near.w - 1.0).abs() < 1e-12 && (far.z / far.w).abs() < 1e-12);
    }

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let eye = Point3::new(1.0, 2.0, 3.0);
        let target = Point3::new(4.0, -1.0, 0.5);
        let pose = look_at(&eye, &target, &Vector3::z()).expect("valid");
        let t_cam = pose.inverse() * target;
        assert!(t_cam.x.abs() < 1e-12 && t_cam.y.abs() < 1e-12 && t_cam.z > 0.0);
        // Image down (+y) points down in the world.
        assert!((pose.rotation * Vector3::y()).z < 0.0);
        assert!(look_at(&eye, &eye, &Vector3::z()).is_err());
    }
}
