//! Visual odometry on the floor, as indoor-segmentation-navigation.txt tracks ORB key-points
//! across frames: ORB features (oriented FAST-9 corners, steered BRIEF descriptors) where
//! the mask says floor, mapped onto the ground plane through the ground homography,
//! matched between consecutive frames, and the planar rigid motion between the two robot
//! frames fitted to the matches (RANSAC, then least squares on the inliers).
//!
//! Features are kept on the floor only because only there does the ground homography
//! give a point's true position: a corner on an obstacle, above the floor, maps to a
//! point that moves as the robot does. The floor's texture and the floor/obstacle
//! boundary (an obstacle's foot is on the floor) are what is tracked.
//!
//! The corners come from `imageproc::corners::oriented_fast` (FAST-9 at a fixed
//! threshold, orientation by the intensity centroid, Rublee et al. 2011). The descriptor
//! is written here: `imageproc`'s BRIEF samples one test pattern for all key-points,
//! where ORB's steers the pattern by each key-point's orientation. Everything is
//! deterministic: a fixed threshold (no sampling), a pattern drawn from a fixed seed, and
//! RANSAC's samples enumerated in a fixed order.

use imageproc::image::GrayImage as ByteImage;
use nalgebra::{Point2, Vector2};
use rand::Rng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::homography::Homography;
use crate::mask::Mask;

/// Bits of a descriptor.
pub const DESCRIPTOR_BITS: usize = 256;

/// Radius of the descriptor's test pattern, pixels (every test point lies within it, at
/// any orientation).
const PATTERN_RADIUS: f32 = 12.0;

/// Tuning of [`OrbExtractor`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OrbParams {
    /// FAST-9 intensity threshold, grey levels (default 12).
    pub fast_threshold: u8,
    /// Features kept per frame at most, the strongest corners on the floor (default 150).
    pub max_features: usize,
    /// Gaussian smoothing of the image the descriptor samples, pixels (default 1.5).
    pub smoothing_sigma_px: f32,
    /// Largest Hamming distance of a match, bits of 256 (default 64).
    pub max_hamming: u32,
    /// Features farther than this from the robot's origin on the floor are dropped,
    /// metres (default 2): beyond it one pixel row spans more than a decimetre.
    pub max_range_m: f64,
}

impl Default for OrbParams {
    fn default() -> Self {
        Self {
            fast_threshold: 12,
            max_features: 150,
            smoothing_sigma_px: 1.5,
            max_hamming: 64,
            max_range_m: 2.0,
        }
    }
}

/// Tuning of [`estimate_planar_motion`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionParams {
    /// RANSAC hypotheses (pairs of matches) tried (default 64).
    pub ransac_iterations: usize,
    /// A match is an inlier when the motion maps its current ground point to within this
    /// many pixels of where the previous frame saw it (default 1.5). Measured in the
    /// image, since a pixel's footprint on the floor grows with the square of its range:
    /// a far corner pins the bearing well and the range hardly at all.
    pub inlier_tolerance_px: f64,
    /// Fewest inliers for an estimate (default 8).
    pub min_inliers: usize,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            ransac_iterations: 64,
            inlier_tolerance_px: 1.5,
            min_inliers: 8,
        }
    }
}

/// A feature on the floor: its ground point in the robot's floor frame and its ORB
/// descriptor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundFeature {
    /// Ground point, metres (x forward, y left).
    pub ground_m: [f64; 2],
    /// The corner's pixel (centre of pixel (i, j) at (i + 0.5, j + 0.5)).
    pub pixel: [f64; 2],
    /// Steered BRIEF descriptor, 256 bits.
    pub descriptor: [u64; 4],
}

/// The rigid motion of the ground between two frames: `previous = rotation(yaw) * current
/// + translation`, i.e. the current robot frame's pose in the previous one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanarMotion {
    /// Translation, metres.
    pub translation_m: [f64; 2],
    /// Rotation, radians.
    pub yaw_rad: f64,
    /// Matches within the tolerance of the fitted motion.
    pub inliers: usize,
    /// Matches tried.
    pub matches: usize,
    /// RMS distance, in the previous image, of the inliers from the fitted motion's image
    /// of them, pixels.
    pub rms_px: f64,
    /// The ground distance a pixel stands for at the inliers (their footprints' weighted
    /// mean), metres per pixel.
    pub metres_per_px: f64,
    /// Weighted RMS distance of the inliers' current points from their centroid, metres
    /// (how well they pin the rotation).
    pub spread_m: f64,
}

/// Detects ORB features on the floor of a frame and maps them onto the ground.
#[derive(Clone, Debug)]
pub struct OrbExtractor {
    /// Tuning.
    pub params: OrbParams,
    pattern: Vec<([f32; 2], [f32; 2])>,
}

impl OrbExtractor {
    /// An extractor with its test pattern: 256 point pairs drawn from an isotropic
    /// Gaussian (sigma a fifth of the patch, as BRIEF's G II), clipped to the pattern's
    /// radius, from a fixed seed.
    pub fn new(params: OrbParams) -> Self {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x0b1e_b41e);
        let sigma = 2.0 * PATTERN_RADIUS / 5.0;
        let mut point = || loop {
            // Box-Muller from two uniforms.
            let (u, v): (f32, f32) = (rng.random(), rng.random());
            let r = sigma * (-2.0 * (1.0 - u).ln()).sqrt();
            let (s, c) = (std::f32::consts::TAU * v).sin_cos();
            let p = [r * c, r * s];
            if p[0].hypot(p[1]) <= PATTERN_RADIUS {
                return p;
            }
        };
        let pattern = (0..DESCRIPTOR_BITS).map(|_| (point(), point())).collect();
        Self { params, pattern }
    }

    /// The floor features of an RGBA frame: the strongest FAST-9 corners whose pixel the
    /// mask calls positive, each with its steered descriptor, mapped onto the ground by
    /// `ground_from_pixel` (corners it maps behind the camera are dropped).
    pub fn extract(
        &self,
        rgba: &[u8],
        floor: &Mask,
        ground_from_pixel: &Homography,
    ) -> Vec<GroundFeature> {
        let (w, h) = (floor.width, floor.height);
        if rgba.len() != (w * h * 4) as usize || w < 40 || h < 40 {
            return Vec::new();
        }
        let grey = ByteImage::from_fn(w, h, |x, y| {
            let i = ((y * w + x) * 4) as usize;
            let (r, g, b) = (
                u32::from(rgba[i]),
                u32::from(rgba[i + 1]),
                u32::from(rgba[i + 2]),
            );
            imageproc::image::Luma([((77 * r + 150 * g + 29 * b) >> 8) as u8])
        });
        let margin = PATTERN_RADIUS.ceil() as u32 + 1;
        // Every corner away from the border, strongest first (a stable sort: equal scores
        // keep their raster order); the floor's kept afterwards, and only the kept ones
        // are oriented.
        let mut corners: Vec<_> =
            imageproc::corners::corners_fast9(&grey, self.params.fast_threshold)
                .into_iter()
                .filter(|c| {
                    (margin..w - margin).contains(&c.x) && (margin..h - margin).contains(&c.y)
                })
                .collect();
        corners.sort_by(|a, b| b.score.total_cmp(&a.score));
        let smooth = imageproc::filter::gaussian_blur_f32(&grey, self.params.smoothing_sigma_px);
        let smooth = smooth.as_raw();
        let at = |x: f32, y: f32| {
            let x = round(x).clamp(0, i64::from(w) - 1) as usize;
            let y = round(y).clamp(0, i64::from(h) - 1) as usize;
            smooth[y * w as usize + x]
        };
        let mut out = Vec::new();
        for c in corners {
            if out.len() >= self.params.max_features {
                break;
            }
            let (x, y) = (c.x, c.y);
            if !floor.get(x, y) {
                continue;
            }
            let pixel = Point2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
            let Some(g) = ground_from_pixel.apply_in_front(&pixel) else {
                continue;
            };
            if g.coords.norm() > self.params.max_range_m {
                continue;
            }
            // The orientation is in a y-up frame; pixel rows grow downwards.
            let (s, co) = intensity_centroid(&grey, x, y, ORIENTATION_RADIUS).sin_cos();
            let (fx, fy) = (x as f32, y as f32);
            let rotate = |p: [f32; 2]| (fx + co * p[0] - s * p[1], fy - (s * p[0] + co * p[1]));
            let mut descriptor = [0u64; 4];
            for (bit, (a, b)) in self.pattern.iter().enumerate() {
                let (ax, ay) = rotate(*a);
                let (bx, by) = rotate(*b);
                if at(ax, ay) < at(bx, by) {
                    descriptor[bit / 64] |= 1 << (bit % 64);
                }
            }
            out.push(GroundFeature {
                ground_m: [g.x, g.y],
                pixel: [pixel.x, pixel.y],
                descriptor,
            });
        }
        out
    }
}

/// `x.round()` as an integer, without the C library's `roundf` (a call per test point
/// otherwise, a tenth of a visual-odometry run): from 0.5 up, `x + 0.5` is exact or
/// rounds within the same integer, so its truncation is the rounded value.
fn round(x: f32) -> i64 {
    if x >= 0.5 {
        (x + 0.5) as i64
    } else {
        x.round() as i64
    }
}

/// Half-width of the patch whose intensity centroid orients a corner, pixels (ORB's 31 x
/// 31 patch).
const ORIENTATION_RADIUS: u32 = 15;

/// The orientation of the patch around `(x, y)` (clipped to the image): the angle of its
/// intensity centroid, in a y-up frame (Rublee et al. 2011). The same sums as
/// `imageproc::corners::oriented_fast`, whose helper is private; here it runs only on
/// the corners kept, not on every corner of the frame.
fn intensity_centroid(image: &ByteImage, x: u32, y: u32, radius: u32) -> f32 {
    let (width, height) = image.dimensions();
    let (x0, y0) = (x.saturating_sub(radius), y.saturating_sub(radius));
    let (x1, y1) = ((x + radius + 1).min(width), (y + radius + 1).min(height));
    let (raw, stride) = (image.as_raw(), width as usize);
    let r = radius as i32;
    // Offsets counted from the clipped patch's corner, as imageproc counts them; integer
    // sums, so the order of the additions does not matter.
    let (mut mx, mut my) = (0i32, 0i32);
    for (row, py) in (y0..y1).enumerate() {
        let start = py as usize * stride;
        let line = &raw[start + x0 as usize..start + x1 as usize];
        let (mut sum, mut weighted) = (0i32, 0i32);
        for (column, &v) in line.iter().enumerate() {
            sum += i32::from(v);
            weighted += (column as i32 - r) * i32::from(v);
        }
        mx += weighted;
        my += (r - row as i32) * sum;
    }
    -(my as f32).atan2(mx as f32)
}

fn hamming(a: &[u64; 4], b: &[u64; 4]) -> u32 {
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum()
}

/// Mutual nearest neighbours by Hamming distance, within `max_hamming`: pairs
/// `(previous index, current index)`, in the current features' order.
pub fn match_features(
    previous: &[GroundFeature],
    current: &[GroundFeature],
    max_hamming: u32,
) -> Vec<(usize, usize)> {
    let nearest = |f: &GroundFeature, pool: &[GroundFeature]| {
        pool.iter()
            .enumerate()
            .map(|(i, g)| (hamming(&f.descriptor, &g.descriptor), i))
            .min()
    };
    current
        .iter()
        .enumerate()
        .filter_map(|(j, f)| {
            let (d, i) = nearest(f, previous)?;
            let (_, back) = nearest(&previous[i], current)?;
            (d <= max_hamming && back == j).then_some((i, j))
        })
        .collect()
}

/// The rigid motion that best maps the current ground points onto the previous ones
/// (`previous ~ R current + t`): RANSAC over pairs of matches (enumerated in a fixed
/// order), the residual of a match measured in the previous image (`ground_to_pixel`
/// maps its ground points to pixels, `previous_px` are where it saw them), then a
/// weighted least-squares fit (2-D Procrustes) on the best hypothesis's inliers, each
/// weighted by the inverse square of its ground footprint per pixel. `None` with fewer
/// than `min_inliers` inliers.
pub fn estimate_planar_motion(
    previous: &[Point2<f64>],
    previous_px: &[Point2<f64>],
    current: &[Point2<f64>],
    ground_to_pixel: &Homography,
    params: &MotionParams,
) -> Option<PlanarMotion> {
    let n = previous.len().min(current.len()).min(previous_px.len());
    let min_inliers = params.min_inliers.max(2);
    if n < min_inliers {
        return None;
    }
    let tol2 = params.inlier_tolerance_px.powi(2);
    let apply = |yaw: f64, t: Vector2<f64>, q: Point2<f64>| {
        let (s, c) = yaw.sin_cos();
        Point2::from(Vector2::new(c * q.x - s * q.y, s * q.x + c * q.y) + t)
    };
    let error_px = |yaw: f64, t: Vector2<f64>, k: usize| {
        ground_to_pixel
            .apply_in_front(&apply(yaw, t, current[k]))
            .map_or(f64::INFINITY, |p| (p - previous_px[k]).norm_squared())
    };
    let inliers_of = |yaw: f64, t: Vector2<f64>| -> Vec<usize> {
        (0..n).filter(|&k| error_px(yaw, t, k) <= tol2).collect()
    };
    // A pixel's footprint on the floor near each match: the ground distance between the
    // previous point and the one a pixel to its side or below (the larger).
    let pixel_to_ground = ground_to_pixel.inverse().ok()?;
    let footprint: Vec<f64> = (0..n)
        .map(|k| {
            let p = previous_px[k];
            let at =
                |dx: f64, dy: f64| pixel_to_ground.apply_in_front(&Point2::new(p.x + dx, p.y + dy));
            match (at(0.0, 0.0), at(1.0, 0.0), at(0.0, 1.0)) {
                (Some(a), Some(b), Some(c)) => (b - a).norm().max((c - a).norm()).max(1e-4),
                _ => f64::INFINITY,
            }
        })
        .collect();
    let mut best: Vec<usize> = Vec::new();
    for k in 0..params.ransac_iterations {
        // A fixed, well-spread enumeration of pairs.
        let i = (k * 7919) % n;
        let j = (i + 1 + (k * 104_729) % (n - 1)) % n;
        let (dp, dq) = (previous[j] - previous[i], current[j] - current[i]);
        if dq.norm() < 4.0 * footprint[i].min(footprint[j]) {
            continue;
        }
        let yaw = dp.y.atan2(dp.x) - dq.y.atan2(dq.x);
        // The translation from the match whose ground point is the better pinned.
        let a = if footprint[i] <= footprint[j] { i } else { j };
        let t = previous[a].coords - apply(yaw, Vector2::zeros(), current[a]).coords;
        let inliers = inliers_of(yaw, t);
        if inliers.len() > best.len() {
            best = inliers;
        }
    }
    if best.len() < min_inliers {
        return None;
    }
    let weights: Vec<f64> = footprint.iter().map(|f| 1.0 / (f * f)).collect();
    let (yaw, t) = procrustes(previous, current, &best, &weights);
    let inliers = inliers_of(yaw, t);
    if inliers.len() < min_inliers {
        return None;
    }
    let (yaw, t) = procrustes(previous, current, &inliers, &weights);
    let total: f64 = inliers.iter().map(|&k| weights[k]).sum();
    let centroid = inliers
        .iter()
        .map(|&k| weights[k] * current[k].coords)
        .sum::<Vector2<f64>>()
        / total;
    let (mut px2, mut spread, mut footprint_sum) = (0.0, 0.0, 0.0);
    for &k in &inliers {
        px2 += error_px(yaw, t, k);
        spread += weights[k] * (current[k].coords - centroid).norm_squared();
        footprint_sum += weights[k] * footprint[k];
    }
    let count = inliers.len() as f64;
    Some(PlanarMotion {
        translation_m: [t.x, t.y],
        yaw_rad: yaw,
        inliers: inliers.len(),
        matches: n,
        rms_px: (px2 / count).sqrt(),
        metres_per_px: footprint_sum / total,
        spread_m: (spread / total).sqrt(),
    })
}

/// The weighted least-squares rotation and translation with `previous[k] ~ R current[k] +
/// t` over `indices`.
fn procrustes(
    previous: &[Point2<f64>],
    current: &[Point2<f64>],
    indices: &[usize],
    weights: &[f64],
) -> (f64, Vector2<f64>) {
    let total: f64 = indices.iter().map(|&k| weights[k]).sum();
    let mean = |pts: &[Point2<f64>]| {
        indices
            .iter()
            .map(|&k| weights[k] * pts[k].coords)
            .sum::<Vector2<f64>>()
            / total
    };
    let (mp, mq) = (mean(previous), mean(current));
    let (mut sin, mut cos) = (0.0, 0.0);
    for &k in indices {
        let (p, q) = (previous[k].coords - mp, current[k].coords - mq);
        cos += weights[k] * (q.x * p.x + q.y * p.y);
        sin += weights[k] * (q.x * p.y - q.y * p.x);
    }
    let yaw = sin.atan2(cos);
    let (s, c) = yaw.sin_cos();
    let t = mp - Vector2::new(c * mq.x - s * mq.y, s * mq.x + c * mq.y);
    (yaw, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moved(points: &[Point2<f64>], yaw: f64, t: [f64; 2]) -> Vec<Point2<f64>> {
        let (s, c) = yaw.sin_cos();
        points
            .iter()
            .map(|q| Point2::new(c * q.x - s * q.y + t[0], s * q.x + c * q.y + t[1]))
            .collect()
    }

    #[test]
    fn round_is_the_standard_rounding() {
        let mut x = -3.0f32;
        while x < 300.0 {
            for v in [x, x.next_up(), x.next_down()] {
                assert_eq!(round(v), v.round() as i64, "{v}");
            }
            x += 0.25;
        }
        for v in [0.49999997f32, 0.5, 1.5, 2.5, 8_388_607.5, 1e9] {
            assert_eq!(round(v), v.round() as i64, "{v}");
        }
    }

    /// The corners kept and their orientations are imageproc's `oriented_fast`'s, to the
    /// bit: the same FAST-9 corners in the same order, the same centroid sums.
    #[test]
    fn corners_and_orientations_are_oriented_fasts() {
        let (w, h) = (96u32, 80u32);
        let grey = ByteImage::from_fn(w, h, |x, y| {
            let v = (x * 37 + y * 11) ^ (x * y / 7);
            imageproc::image::Luma([(v.wrapping_mul(2_654_435_761) >> 24) as u8])
        });
        let margin = 14;
        let reference =
            imageproc::corners::oriented_fast(&grey, Some(12), usize::MAX, margin, Some(0));
        let mut ours: Vec<_> = imageproc::corners::corners_fast9(&grey, 12)
            .into_iter()
            .filter(|c| (margin..w - margin).contains(&c.x) && (margin..h - margin).contains(&c.y))
            .collect();
        ours.sort_by(|a, b| b.score.total_cmp(&a.score));
        assert!(reference.len() > 50, "{} corners", reference.len());
        assert_eq!(ours.len(), reference.len());
        for (c, r) in ours.iter().zip(&reference) {
            assert_eq!(
                (c.x, c.y, c.score),
                (r.corner.x, r.corner.y, r.corner.score)
            );
            let o = intensity_centroid(&grey, c.x, c.y, ORIENTATION_RADIUS);
            assert_eq!(
                o.to_bits(),
                r.orientation.to_bits(),
                "at ({}, {})",
                c.x,
                c.y
            );
        }
    }

    #[test]
    fn ransac_recovers_a_planar_motion_through_a_third_of_outliers() {
        let current: Vec<Point2<f64>> = (0..60)
            .map(|k| {
                let a = k as f64 * 0.37;
                Point2::new(0.4 + 0.8 * (a * 1.3).sin().abs(), 0.5 * a.cos())
            })
            .collect();
        let mut previous = moved(&current, 0.05, [0.03, -0.01]);
        for (k, p) in previous.iter_mut().enumerate() {
            if k % 3 == 0 {
                *p += Vector2::new(0.2 * ((k as f64).sin()), 0.15);
            }
        }
        // A camera straight above: 100 pixels a metre.
        let h = Homography::from_matrix(nalgebra::Matrix3::new(
            100.0, 0.0, 0.0, 0.0, 100.0, 0.0, 0.0, 0.0, 1.0,
        ))
        .expect("valid");
        let px: Vec<Point2<f64>> = previous
            .iter()
            .map(|p| Point2::from(100.0 * p.coords))
            .collect();
        let m = estimate_planar_motion(&previous, &px, &current, &h, &MotionParams::default())
            .expect("estimate");
        assert_eq!(m.inliers, 40, "{m:?}");
        assert!((m.yaw_rad - 0.05).abs() < 1e-9, "{m:?}");
        assert!((m.translation_m[0] - 0.03).abs() < 1e-9, "{m:?}");
        assert!((m.translation_m[1] + 0.01).abs() < 1e-9, "{m:?}");
        assert!(m.rms_px < 1e-6);
        assert!((m.metres_per_px - 0.01).abs() < 1e-9, "{m:?}");
        // Too few consistent matches: no estimate.
        let few = MotionParams {
            min_inliers: 41,
            ..MotionParams::default()
        };
        assert!(estimate_planar_motion(&previous, &px, &current, &h, &few).is_none());
    }

    #[test]
    fn features_match_across_a_shifted_and_rotated_image() {
        // A textured floor seen straight down: pixel (u, v) is the ground point
        // (v / 100, u / 100) metres, a pure scaling, so ground motion = image motion.
        let (w, h) = (160u32, 120u32);
        let texture = |x: f64, y: f64| -> u8 {
            let v = (x * 0.31).sin() * (y * 0.27).cos() + ((x + 2.0 * y) * 0.11).sin();
            let blob = ((x * 0.05).floor() as i64 * 7 + (y * 0.05).floor() as i64 * 13) % 5;
            (128.0 + 50.0 * v + 15.0 * blob as f64).clamp(0.0, 255.0) as u8
        };
        let frame = |yaw: f64, shift: [f64; 2]| -> Vec<u8> {
            let (s, c) = yaw.sin_cos();
            let mut rgba = Vec::with_capacity((w * h * 4) as usize);
            for y in 0..h {
                for x in 0..w {
                    let (px, py) = (f64::from(x) - 80.0, f64::from(y) - 60.0);
                    let (gx, gy) = (c * px - s * py + shift[0], s * px + c * py + shift[1]);
                    let g = texture(gx + 500.0, gy + 500.0);
                    rgba.extend_from_slice(&[g, g, g, 255]);
                }
            }
            rgba
        };
        let ground_from_pixel = Homography::from_matrix(nalgebra::Matrix3::new(
            0.0, 0.01, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 1.0,
        ))
        .expect("valid");
        let mask = Mask::from_fn(w, h, |_, _| true);
        let orb = OrbExtractor::new(OrbParams::default());
        let a = orb.extract(&frame(0.0, [0.0, 0.0]), &mask, &ground_from_pixel);
        let b = orb.extract(&frame(0.06, [3.0, -2.0]), &mask, &ground_from_pixel);
        assert!(a.len() > 50 && b.len() > 50, "{} {}", a.len(), b.len());
        let matches = match_features(&a, &b, OrbParams::default().max_hamming);
        let prev: Vec<Point2<f64>> = matches.iter().map(|&(i, _)| a[i].ground_m.into()).collect();
        let cur: Vec<Point2<f64>> = matches.iter().map(|&(_, j)| b[j].ground_m.into()).collect();
        let px: Vec<Point2<f64>> = matches.iter().map(|&(i, _)| a[i].pixel.into()).collect();
        let ground_to_pixel = ground_from_pixel.inverse().expect("invertible");
        let m =
            estimate_planar_motion(&prev, &px, &cur, &ground_to_pixel, &MotionParams::default())
                .expect("motion");
        assert!(m.inliers >= 15, "{m:?}");
        // Pixel (x, y) of the second frame shows texture point R(yaw) (x - 80, y - 60) +
        // shift; in ground coordinates (v, u) / 100 the yaw is mirrored.
        assert!((m.yaw_rad + 0.06).abs() < 0.01, "{m:?}");
        // The same features, twice, bit for bit.
        assert_eq!(
            a,
            orb.extract(&frame(0.0, [0.0, 0.0]), &mask, &ground_from_pixel)
        );
        // Nothing where the mask is off.
        let none = Mask::from_fn(w, h, |_, _| false);
        assert!(
            orb.extract(&frame(0.0, [0.0, 0.0]), &none, &ground_from_pixel)
                .is_empty()
        );
    }
}
