//! Shared test fixtures: a deterministic random stream, a floor-facing camera pose and an
//! antialiased checkerboard renderer. Compiled for tests only.

use nalgebra::{Isometry3, Matrix3, Point2, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::camera::{GrayImage, Intrinsics};
use crate::checkerboard::CheckerboardSpec;
use crate::homography::{Homography, analytic_ground_homography};

/// splitmix64 uniform in [0, 1).
pub fn uniform(seed: &mut u64) -> f64 {
    *seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *seed;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// A camera at `(x, y, height_m)` looking along world +x (turned by `yaw_rad` about z),
/// pitched down by `pitch_rad`, OpenCV axes.
pub fn floor_camera(position: Vector3<f64>, yaw_rad: f64, pitch_rad: f64) -> Isometry3<f64> {
    let (s, c) = pitch_rad.sin_cos();
    let forward = Vector3::new(c, 0.0, -s);
    let right = Vector3::new(0.0, -1.0, 0.0);
    let down = forward.cross(&right);
    let tilt = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
    let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_rad);
    Isometry3::from_parts(
        Translation3::from(position),
        UnitQuaternion::from_rotation_matrix(&(yaw * tilt)),
    )
}

/// Intrinsics, pose and ground homography of a typical robot camera: `width x height`,
/// 1.2 rad field of view, 0.5 m above the floor, pitched down 0.5 rad.
pub fn robot_camera(width: u32, height: u32) -> (Intrinsics, Isometry3<f64>, Homography) {
    let k = Intrinsics::from_fov(width, height, 1.2).expect("valid intrinsics");
    let world_from_camera = floor_camera(Vector3::new(0.0, 0.0, 0.5), 0.0, 0.5);
    let h = analytic_ground_homography(&k.k_matrix(), &world_from_camera.inverse())
        .expect("camera above the floor");
    (k, world_from_camera, h)
}

/// Renders the floor seen through `ground_to_pixel`: the board's squares (dark 0.1, light
/// 0.9), a light margin of `margin_m` around it, grey floor (0.45) elsewhere and 0.7 above
/// the horizon. Each pixel averages `supersample^2` samples; uniform noise of amplitude
/// `noise` is added.
pub fn render_checkerboard(
    k: &Intrinsics,
    ground_to_pixel: &Homography,
    board: &CheckerboardSpec,
    margin_m: f64,
    supersample: u32,
    noise: f64,
    seed: &mut u64,
) -> GrayImage {
    let pixel_to_ground = ground_to_pixel.inverse().expect("invertible");
    let board_from_ground = board.ground_from_board.inverse();
    let n = f64::from(supersample);
    let mut data = Vec::with_capacity(k.pixel_count());
    for j in 0..k.height {
        for i in 0..k.width {
            let mut sum = 0.0;
            for a in 0..supersample {
                for b in 0..supersample {
                    let p = Point2::new(
                        f64::from(i) + (f64::from(a) + 0.5) / n,
                        f64::from(j) + (f64::from(b) + 0.5) / n,
                    );
                    sum += match pixel_to_ground.apply_in_front(&p) {
                        None => 0.7,
                        Some(g) => match board.is_dark(&g) {
                            Some(true) => 0.1,
                            Some(false) => 0.9,
                            None => {
                                let bp = board_from_ground * g;
                                let (lo, s) = (-board.square_m - margin_m, board.square_m);
                                let hi_x = f64::from(board.inner_cols) * s + margin_m;
                                let hi_y = f64::from(board.inner_rows) * s + margin_m;
                                let in_margin =
                                    bp.x >= lo && bp.y >= lo && bp.x < hi_x && bp.y < hi_y;
                                if in_margin { 0.9 } else { 0.45 }
                            }
                        },
                    };
                }
            }
            let value = sum / (n * n) + noise * (2.0 * uniform(seed) - 1.0);
            data.push(value as f32);
        }
    }
    GrayImage::from_data(k.width, k.height, data).expect("sized")
}
