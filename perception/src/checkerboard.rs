//! Ground-homography calibration from a checkerboard lying on the floor.
//!
//! Input: a grey image of the floor with a [`CheckerboardSpec`] board on it, and a nominal
//! ground homography (e.g. from the designed camera mount) good to a few pixels. Output: the
//! inner corners in the image to sub-pixel accuracy and the DLT homography fitted to them
//! (IRDC-Net section 4.2 and Fig. 19a, Binary-SegNet Fig. 10: "using the checkerboard, ...
//! the homography transformation").
//!
//! Corner method, per inner corner:
//! 1. Predict its pixel through the nominal homography.
//! 2. Snap: within `search_radius_px`, take the pixel with the strongest saddle response
//!    `-(Ixx Iyy - Ixy^2)` of the image smoothed with a Gaussian of `snap_sigma_px` (an
//!    x-junction is a saddle of the intensity surface; a plain edge is not).
//! 3. Refine (Forstner 1987; OpenCV's `cornerSubPix`): every straight edge through the corner
//!    q has its gradient orthogonal to the ray from q, so q minimises
//!    `sum_p w(p) (g(p) . (p - q))^2` over the window pixels p, which is the 2x2 linear
//!    system `(sum w g g^T) q = sum w g g^T p`. Iterate, re-centring the Gaussian-weighted
//!    window on q. Perspective keeps edges straight, so this is unbiased under any view.
//!
//! It does not find a board with no prior (no quad detection or ordering): the nominal
//! homography supplies the order and the rough positions.

use nalgebra::{Isometry2, Matrix2, Point2, Vector2};
use serde::{Deserialize, Serialize};

use crate::camera::GrayImage;
use crate::error::{PerceptionError, Result};
use crate::homography::{DEFAULT_REFINE_ITERATIONS, Homography, ReprojectionError};

/// A planar checkerboard lying on the ground plane.
///
/// Board frame: origin at inner corner (0, 0), x along the columns of inner corners, y
/// along the rows, metres. Inner corner (i, j) is at (i, j) * `square_m`; the squares run
/// from -1 to `inner_cols` (resp. `inner_rows`) squares, so the board has
/// `(inner_cols + 1) x (inner_rows + 1)` squares, and square (-1, -1) is dark.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckerboardSpec {
    /// Inner corners along the board's x axis (e.g. 9 for a 10-square-wide board).
    pub inner_cols: u32,
    /// Inner corners along the board's y axis.
    pub inner_rows: u32,
    /// Side of one square in metres (e.g. 0.1).
    pub square_m: f64,
    /// Pose of the board frame in the ground plane (metres, radians).
    pub ground_from_board: Isometry2<f64>,
}

impl CheckerboardSpec {
    /// Checks for at least 2x2 inner corners and a positive finite square size.
    pub fn validate(&self) -> Result<()> {
        if self.inner_cols < 2 || self.inner_rows < 2 {
            return Err(PerceptionError::InvalidParameter(format!(
                "checkerboard needs at least 2x2 inner corners, got {}x{}",
                self.inner_cols, self.inner_rows
            )));
        }
        if !(self.square_m.is_finite() && self.square_m > 0.0) {
            return Err(PerceptionError::InvalidParameter(format!(
                "checkerboard square_m {} must be positive",
                self.square_m
            )));
        }
        Ok(())
    }

    /// Ground-plane positions of the inner corners, row-major (`j * inner_cols + i`).
    pub fn corner_ground_points(&self) -> Vec<Point2<f64>> {
        let mut out = Vec::with_capacity((self.inner_cols * self.inner_rows) as usize);
        for j in 0..self.inner_rows {
            for i in 0..self.inner_cols {
                let board = Point2::new(f64::from(i), f64::from(j)) * self.square_m;
                out.push(self.ground_from_board * board);
            }
        }
        out
    }

    /// Whether the ground point lies on a dark square (`Some(true)`), a light one
    /// (`Some(false)`) or off the board (`None`).
    pub fn is_dark(&self, ground: &Point2<f64>) -> Option<bool> {
        let b = self.ground_from_board.inverse() * ground;
        let ix = (b.x / self.square_m).floor();
        let iy = (b.y / self.square_m).floor();
        let on_board = ix >= -1.0
            && iy >= -1.0
            && ix < f64::from(self.inner_cols)
            && iy < f64::from(self.inner_rows);
        on_board.then(|| (ix + iy).rem_euclid(2.0) == 0.0)
    }
}

/// Tuning of the corner search; the defaults suit squares of 6 px or more in the image.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CornerParams {
    /// Radius in pixels around the prediction searched by the saddle snap (typically 3).
    pub search_radius_px: u32,
    /// Gaussian smoothing for the saddle snap, pixels (typically 1).
    pub snap_sigma_px: f64,
    /// Half-side of the refinement window in pixels (typically 3; keep it under the
    /// smallest square's side in the image).
    pub window_radius_px: u32,
    /// Refinement iterations at most (typically 20).
    pub max_iterations: u32,
    /// Stop when an iteration moves the corner less than this, pixels (typically 1e-3).
    pub epsilon_px: f64,
    /// Reject a corner that ends further than this from its prediction, pixels.
    pub max_shift_px: f64,
}

impl Default for CornerParams {
    fn default() -> Self {
        Self {
            search_radius_px: 3,
            snap_sigma_px: 1.0,
            window_radius_px: 3,
            max_iterations: 20,
            epsilon_px: 1e-3,
            max_shift_px: 5.0,
        }
    }
}

/// A fitted ground homography and the evidence it rests on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundCalibration {
    /// Ground plane (metres) -> pixels, DLT then Levenberg-Marquardt.
    pub homography: Homography,
    /// Ground positions of the inner corners, row-major.
    pub ground_points: Vec<Point2<f64>>,
    /// Detected pixel positions of the same corners.
    pub corners_px: Vec<Point2<f64>>,
    /// Residual of the fit at the corners, pixels.
    pub reprojection: ReprojectionError,
}

/// Detects the board's inner corners near where `nominal` (ground -> pixels) predicts them.
/// Returns them row-major, matching [`CheckerboardSpec::corner_ground_points`].
pub fn checkerboard_corners(
    image: &GrayImage,
    board: &CheckerboardSpec,
    nominal: &Homography,
    params: &CornerParams,
) -> Result<Vec<Point2<f64>>> {
    board.validate()?;
    let mut guesses = Vec::new();
    for (index, g) in board.corner_ground_points().iter().enumerate() {
        let p = nominal
            .apply_in_front(g)
            .ok_or_else(|| PerceptionError::CornerNotFound {
                index,
                u: f64::NAN,
                v: f64::NAN,
                reason: "predicted behind the camera".into(),
            })?;
        guesses.push(p);
    }
    refine_corners(image, &guesses, params)
}

/// Calibrates the ground homography: [`checkerboard_corners`], then a DLT fit of the
/// board geometry to them, refined by Levenberg-Marquardt.
pub fn calibrate_ground_homography(
    image: &GrayImage,
    board: &CheckerboardSpec,
    nominal: &Homography,
    params: &CornerParams,
) -> Result<GroundCalibration> {
    let corners_px = checkerboard_corners(image, board, nominal, params)?;
    let ground_points = board.corner_ground_points();
    let dlt = Homography::estimate(&ground_points, &corners_px)?;
    let homography = dlt.refine(&ground_points, &corners_px, DEFAULT_REFINE_ITERATIONS)?;
    let reprojection = homography.reprojection_error(&ground_points, &corners_px)?;
    Ok(GroundCalibration {
        homography,
        ground_points,
        corners_px,
        reprojection,
    })
}

/// Snaps and refines each approximate x-junction location in `guesses` (pixel coordinates,
/// centre of pixel (i, j) at (i + 0.5, j + 0.5)); see the module docs for the method.
pub fn refine_corners(
    image: &GrayImage,
    guesses: &[Point2<f64>],
    params: &CornerParams,
) -> Result<Vec<Point2<f64>>> {
    crate::error::check_len("grey image", image.width, image.height, 1, image.data.len())?;
    if !(params.snap_sigma_px > 0.0 && params.epsilon_px > 0.0 && params.max_shift_px > 0.0) {
        return Err(PerceptionError::InvalidParameter(format!(
            "corner params {params:?}: sigma, epsilon and max shift must be positive"
        )));
    }
    let smooth = gaussian_blur(image, params.snap_sigma_px);
    let mut out = Vec::with_capacity(guesses.len());
    for (index, guess) in guesses.iter().enumerate() {
        let fail = |reason: &str| PerceptionError::CornerNotFound {
            index,
            u: guess.x,
            v: guess.y,
            reason: reason.to_owned(),
        };
        if !(guess.x.is_finite() && guess.y.is_finite()) {
            return Err(fail("prediction is not finite"));
        }
        let snapped = snap_to_saddle(&smooth, guess, params.search_radius_px)
            .ok_or_else(|| fail("no saddle within the search radius"))?;
        let corner = refine_one(image, snapped, params).map_err(&fail)?;
        if (corner - guess).norm() > params.max_shift_px {
            return Err(fail("refined corner moved beyond max_shift_px"));
        }
        out.push(corner);
    }
    Ok(out)
}

/// The pixel centre of strongest saddle response within `radius` of `guess`.
fn snap_to_saddle(smooth: &GrayImage, guess: &Point2<f64>, radius: u32) -> Option<Point2<f64>> {
    let (w, h) = (i64::from(smooth.width), i64::from(smooth.height));
    let (gx, gy) = (
        (guess.x - 0.5).round() as i64,
        (guess.y - 0.5).round() as i64,
    );
    let r = i64::from(radius);
    let at = |x: i64, y: i64| f64::from(smooth.data[(y * w + x) as usize]);
    let mut best: Option<(f64, i64, i64)> = None;
    for y in (gy - r).max(1)..=(gy + r).min(h - 2) {
        for x in (gx - r).max(1)..=(gx + r).min(w - 2) {
            if (x - gx).pow(2) + (y - gy).pow(2) > r * r {
                continue;
            }
            let ixx = at(x + 1, y) - 2.0 * at(x, y) + at(x - 1, y);
            let iyy = at(x, y + 1) - 2.0 * at(x, y) + at(x, y - 1);
            let ixy =
                0.25 * (at(x + 1, y + 1) - at(x + 1, y - 1) - at(x - 1, y + 1) + at(x - 1, y - 1));
            let response = ixy * ixy - ixx * iyy;
            if response > 0.0 && best.is_none_or(|(b, _, _)| response > b) {
                best = Some((response, x, y));
            }
        }
    }
    best.map(|(_, x, y)| Point2::new(x as f64 + 0.5, y as f64 + 0.5))
}

/// Gradient-orthogonality refinement of one corner starting at `start`.
fn refine_one(
    image: &GrayImage,
    start: Point2<f64>,
    params: &CornerParams,
) -> std::result::Result<Point2<f64>, &'static str> {
    let (w, h) = (i64::from(image.width), i64::from(image.height));
    let r = i64::from(params.window_radius_px.max(1));
    let sigma = 0.5 * r as f64 + 0.5;
    let at = |x: i64, y: i64| f64::from(image.data[(y * w + x) as usize]);
    let mut q = start;
    for _ in 0..params.max_iterations.max(1) {
        let (cx, cy) = ((q.x - 0.5).round() as i64, (q.y - 0.5).round() as i64);
        if cx - r < 1 || cy - r < 1 || cx + r > w - 2 || cy + r > h - 2 {
            return Err("refinement window leaves the image");
        }
        let mut a = Matrix2::<f64>::zeros();
        let mut b = Vector2::<f64>::zeros();
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                let p = Vector2::new(x as f64 + 0.5, y as f64 + 0.5);
                let g =
                    0.5 * Vector2::new(at(x + 1, y) - at(x - 1, y), at(x, y + 1) - at(x, y - 1));
                let weight = (-(p - q.coords).norm_squared() / (2.0 * sigma * sigma)).exp();
                let ggt = g * g.transpose() * weight;
                a += ggt;
                b += ggt * p;
            }
        }
        let det = a.determinant();
        if det.is_nan() || det <= 1e-9 * a.trace().powi(2) {
            return Err("window has no x-junction (gradients in one direction only)");
        }
        let next = a
            .try_inverse()
            .map(|inv| Point2::from(inv * b))
            .ok_or("singular")?;
        let moved = (next - q).norm();
        q = next;
        if moved < params.epsilon_px {
            break;
        }
    }
    Ok(q)
}

/// Separable Gaussian blur with clamped borders (kernel radius 3 sigma).
fn gaussian_blur(image: &GrayImage, sigma: f64) -> GrayImage {
    let radius = (3.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|d| (-(d * d) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f64 = kernel.iter().sum();
    let (w, h) = (i64::from(image.width), i64::from(image.height));
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut dst = vec![0.0f32; src.len()];
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for (k, d) in kernel.iter().zip(-radius..=radius) {
                    let (sx, sy) = if horizontal {
                        ((x + d).clamp(0, w - 1), y)
                    } else {
                        (x, (y + d).clamp(0, h - 1))
                    };
                    acc += k * f64::from(src[(sy * w + sx) as usize]);
                }
                dst[(y * w + x) as usize] = (acc / total) as f32;
            }
        }
        dst
    };
    let rows = pass(&image.data, true);
    GrayImage {
        width: image.width,
        height: image.height,
        data: pass(&rows, false),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;
    use crate::homography::analytic_ground_homography;
    use crate::test_support::{floor_camera, render_checkerboard};
    use nalgebra::{Isometry3, Vector3};

    struct Scene {
        k: Intrinsics,
        truth: Homography,
        nominal: Homography,
        board: CheckerboardSpec,
        image: GrayImage,
    }

    /// A 0.5 m high camera pitched down 0.5 rad, a board on the floor ahead of it rendered
    /// with 8x8 supersampling and +-0.02 noise; the nominal homography comes from a mount
    /// pose 1 cm higher and 0.01 rad off in pitch and yaw.
    fn scene(width: u32, height: u32, board: CheckerboardSpec) -> Scene {
        let k = Intrinsics::from_fov(width, height, 1.2).expect("valid");
        let pose = |h: f64, yaw: f64, pitch: f64| -> Isometry3<f64> {
            floor_camera(Vector3::new(0.0, 0.0, h), yaw, pitch)
        };
        let ground_h = |p: Isometry3<f64>| {
            analytic_ground_homography(&k.k_matrix(), &p.inverse()).expect("above floor")
        };
        let truth = ground_h(pose(0.5, 0.0, 0.5));
        let nominal = ground_h(pose(0.51, 0.01, 0.51));
        let mut seed = 99;
        let image = render_checkerboard(&k, &truth, &board, 0.05, 8, 0.02, &mut seed);
        Scene {
            k,
            truth,
            nominal,
            board,
            image,
        }
    }

    fn board(cols: u32, rows: u32, square_m: f64, x: f64, y: f64, yaw: f64) -> CheckerboardSpec {
        CheckerboardSpec {
            inner_cols: cols,
            inner_rows: rows,
            square_m,
            ground_from_board: Isometry2::new(Vector2::new(x, y), yaw),
        }
    }

    /// Largest distance between `estimate(truth^-1(p))` and p over every pixel centre whose
    /// ray meets the floor in front of the camera.
    fn max_disagreement_px(k: &Intrinsics, truth: &Homography, estimate: &Homography) -> f64 {
        let inv = truth.inverse().expect("invertible");
        let mut worst = 0.0f64;
        for j in 0..k.height {
            for i in 0..k.width {
                let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
                if let Some(g) = inv.apply_in_front(&p) {
                    let q = estimate.apply(&g).map_or(f64::INFINITY, |q| (q - p).norm());
                    worst = worst.max(q);
                }
            }
        }
        worst
    }

    fn check_calibration(s: &Scene, corner_tol_px: f64, image_tol_px: f64) {
        let calib =
            calibrate_ground_homography(&s.image, &s.board, &s.nominal, &CornerParams::default())
                .expect("board found");
        let mut corner_err = 0.0f64;
        for (g, c) in calib.ground_points.iter().zip(&calib.corners_px) {
            let want = s.truth.apply(g).expect("finite");
            corner_err = corner_err.max((want - c).norm());
        }
        let nominal_err = max_disagreement_px(&s.k, &s.truth, &s.nominal);
        let fitted_err = max_disagreement_px(&s.k, &s.truth, &calib.homography);
        println!(
            "{}x{}: corner max err {corner_err:.3} px, fit rms {:.3} px, image max err {fitted_err:.3} px (nominal {nominal_err:.1} px)",
            s.k.width, s.k.height, calib.reprojection.rms
        );
        assert!(corner_err < corner_tol_px, "corner error {corner_err} px");
        assert!(nominal_err > 2.0, "the nominal guess must be genuinely off");
        assert!(
            fitted_err < image_tol_px,
            "calibrated H off by {fitted_err} px"
        );
    }

    #[test]
    fn calibrated_homography_agrees_within_a_pixel_over_the_image_320x240() {
        let b = board(7, 5, 0.1, 0.75, 0.35, -std::f64::consts::FRAC_PI_2 + 0.25);
        check_calibration(&scene(320, 240, b), 0.15, 1.0);
    }

    #[test]
    fn calibrated_homography_agrees_within_a_pixel_over_the_image_160x120() {
        let b = board(6, 4, 0.15, 0.7, 0.45, -std::f64::consts::FRAC_PI_2 + 0.15);
        check_calibration(&scene(160, 120, b), 0.2, 1.0);
    }

    #[test]
    fn corners_off_the_board_or_image_are_reported() {
        let b = board(7, 5, 0.1, 0.75, 0.35, -std::f64::consts::FRAC_PI_2 + 0.25);
        let s = scene(320, 240, b);
        // A flat grey patch has no saddle.
        let flat = GrayImage::from_data(320, 240, vec![0.5; 320 * 240]).expect("sized");
        let err = checkerboard_corners(&flat, &s.board, &s.nominal, &CornerParams::default());
        assert!(matches!(
            err,
            Err(PerceptionError::CornerNotFound { index: 0, .. })
        ));
        // A board partly behind the camera cannot be predicted.
        let behind = board(3, 3, 0.1, -0.5, 0.0, 0.0);
        let err = checkerboard_corners(&s.image, &behind, &s.nominal, &CornerParams::default());
        assert!(matches!(err, Err(PerceptionError::CornerNotFound { .. })));
        assert!(board(1, 3, 0.1, 0.0, 0.0, 0.0).validate().is_err());
    }

    #[test]
    fn board_colouring_alternates_around_the_origin_corner() {
        let b = board(3, 2, 0.1, 0.0, 0.0, 0.0);
        assert_eq!(b.is_dark(&Point2::new(-0.05, -0.05)), Some(true));
        assert_eq!(b.is_dark(&Point2::new(0.05, -0.05)), Some(false));
        assert_eq!(b.is_dark(&Point2::new(0.05, 0.05)), Some(true));
        assert_eq!(b.is_dark(&Point2::new(0.35, 0.05)), None);
        assert_eq!(b.corner_ground_points().len(), 6);
    }
}
