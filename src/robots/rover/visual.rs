//! `localization: VisualOdometry`: the rover's pose from ORB features on the floor, fused
//! with its wheel odometry.
//!
//! At each camera frame the features where the mask says floor
//! ([`roboloop_perception::visual_odometry`]) are matched with the previous frame's, and
//! the planar motion between the two robot frames is fitted to them. The wheel
//! odometry's motion over the same interval is the other estimate; the two are averaged
//! component by component (x, y, yaw), each weighted by the inverse of its variance:
//! the wheels' grows with the distance driven (`wheel_slip_fraction` of it, the slip and
//! encoder error a metre costs), the features' with their residual and shrinks with
//! their number and spread. A frame without enough consistent matches (a blank floor, a
//! fast turn) leaves the wheels' motion alone. Between frames the estimate is carried on
//! by the wheels.

use roboloop_control::Pose2;
use roboloop_control::messages::wrap_angle;
use roboloop_perception::visual_odometry::{
    GroundFeature, MotionParams, OrbExtractor, estimate_planar_motion, match_features,
};
use roboloop_perception::{Homography, Mask};
use serde::{Deserialize, Serialize};

/// The slip and encoder error per metre driven that the fusion assumes for the wheels
/// (their motion's standard deviation over an interval, as a fraction of its length).
pub const WHEEL_SLIP_FRACTION: f64 = 0.05;

/// The visual odometry's state (snapshotted with the run).
///
/// Each frame is matched against a key-frame, not the frame before: at this camera's
/// resolution a corner 2 m away moves by less than a pixel in a thirtieth of a second, so
/// consecutive frames would agree on no motion at all. The key-frame is renewed once the
/// robot has moved `KEYFRAME_DISTANCE_M` or turned `KEYFRAME_YAW_RAD` from it, or when
/// its features no longer give a motion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VisualOdometryState {
    /// The fused estimate at the last camera frame.
    pub pose: Pose2,
    /// The wheel odometry's pose at that frame.
    pub wheel_at_frame: Pose2,
    /// The fused estimate at the key-frame.
    pub key_pose: Pose2,
    /// The wheel odometry's pose at the key-frame.
    pub wheel_at_key: Pose2,
    /// The key-frame's floor features, in its robot frame.
    pub key_features: Vec<GroundFeature>,
    /// Frames fused.
    pub frames: u64,
    /// Frames whose features gave a motion.
    pub estimated_frames: u64,
}

/// Distance from the key-frame after which the next frame becomes the key-frame, metres.
pub const KEYFRAME_DISTANCE_M: f64 = 0.1;
/// Turn from the key-frame after which the next frame becomes the key-frame, radians.
pub const KEYFRAME_YAW_RAD: f64 = 0.15;
/// A visual motion further from the wheels' than this many standard deviations of their
/// difference (plus 1 cm, 0.02 rad) is dropped.
pub const GATE_SIGMAS: f64 = 3.0;

/// `a⁻¹ ∘ b`: pose `b` in the frame of pose `a`.
fn relative(a: &Pose2, b: &Pose2) -> Pose2 {
    let (s, c) = a.yaw.sin_cos();
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    Pose2::new(c * dx + s * dy, -s * dx + c * dy, wrap_angle(b.yaw - a.yaw))
}

/// `a ∘ d`: the pose `d` expressed in frame `a`, in `a`'s parent frame.
fn compose(a: &Pose2, d: &Pose2) -> Pose2 {
    let (s, c) = a.yaw.sin_cos();
    Pose2::new(
        a.x + c * d.x - s * d.y,
        a.y + s * d.x + c * d.y,
        wrap_angle(a.yaw + d.yaw),
    )
}

/// The homographies of the robot's camera: ground (its floor frame) to pixels and back.
pub struct GroundMaps<'a> {
    /// Ground metres to pixels.
    pub to_pixel: &'a Homography,
    /// Pixels to ground metres.
    pub from_pixel: &'a Homography,
}

impl VisualOdometryState {
    /// Starting at `start`, with the wheel odometry at `wheel`.
    pub fn new(start: Pose2, wheel: Pose2) -> Self {
        Self {
            pose: start,
            wheel_at_frame: wheel,
            key_pose: start,
            wheel_at_key: wheel,
            key_features: Vec::new(),
            frames: 0,
            estimated_frames: 0,
        }
    }

    /// The estimate now: the last frame's, carried on by the wheels since.
    pub fn pose(&self, wheel_now: &Pose2) -> Pose2 {
        compose(&self.pose, &relative(&self.wheel_at_frame, wheel_now))
    }

    /// Fuses one camera frame (RGBA, its floor mask) taken with the wheel odometry at
    /// `wheel_now`; `track_m` is the wheels' track (a slip of the wheels' fraction on one
    /// side turns the robot by that fraction of the distance over the track).
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        orb: &OrbExtractor,
        motion: &MotionParams,
        rgba: &[u8],
        floor: &Mask,
        ground: GroundMaps<'_>,
        wheel_now: Pose2,
        track_m: f64,
    ) {
        let current = orb.extract(rgba, floor, ground.from_pixel);
        let wheel = relative(&self.wheel_at_key, &wheel_now);
        let mut step = wheel;
        let mut tracked = None;
        if !self.key_features.is_empty() {
            let key = &self.key_features;
            let pairs = match_features(key, &current, orb.params.max_hamming);
            let prev: Vec<_> = pairs.iter().map(|&(i, _)| key[i].ground_m.into()).collect();
            let prev_px: Vec<_> = pairs.iter().map(|&(i, _)| key[i].pixel.into()).collect();
            let cur: Vec<_> = pairs
                .iter()
                .map(|&(_, j)| current[j].ground_m.into())
                .collect();
            tracked = estimate_planar_motion(&prev, &prev_px, &cur, ground.to_pixel, motion);
            if let Some(m) = tracked {
                let n = m.inliers as f64;
                // A corner's position is good to about a third of a pixel at best.
                let sigma_m = m.rms_px.max(0.3) * m.metres_per_px;
                let var_vo_xy = sigma_m * sigma_m / n + 1e-8;
                let var_vo_yaw = sigma_m * sigma_m / (n * m.spread_m.max(0.05).powi(2)) + 1e-10;
                let driven = wheel.x.hypot(wheel.y);
                let var_w_xy = (WHEEL_SLIP_FRACTION * driven).powi(2) + 1e-8;
                let var_w_yaw =
                    (WHEEL_SLIP_FRACTION * (wheel.yaw.abs() + driven / track_m.max(0.01))).powi(2)
                        + 1e-10;
                let fuse = |w: f64, v: f64, var_w: f64, var_v: f64| {
                    (w / var_w + v / var_v) / (1.0 / var_w + 1.0 / var_v)
                };
                // A motion the wheels cannot have made (beyond GATE_SIGMAS of both
                // errors, plus a floor) is a false consensus, e.g. on a repeating tile
                // pattern: it is dropped.
                let agrees = |w: f64, v: f64, var: f64, floor: f64| {
                    (w - v).abs() <= GATE_SIGMAS * var.sqrt() + floor
                };
                let consistent = agrees(wheel.x, m.translation_m[0], var_w_xy + var_vo_xy, 0.01)
                    && agrees(wheel.y, m.translation_m[1], var_w_xy + var_vo_xy, 0.01)
                    && agrees(wheel.yaw, m.yaw_rad, var_w_yaw + var_vo_yaw, 0.02);
                if consistent {
                    self.estimated_frames += 1;
                    step = Pose2::new(
                        fuse(wheel.x, m.translation_m[0], var_w_xy, var_vo_xy),
                        fuse(wheel.y, m.translation_m[1], var_w_xy, var_vo_xy),
                        fuse(wheel.yaw, m.yaw_rad, var_w_yaw, var_vo_yaw),
                    );
                } else {
                    tracked = None;
                }
            }
        }
        self.pose = compose(&self.key_pose, &step);
        self.wheel_at_frame = wheel_now;
        self.frames += 1;
        let far = step.x.hypot(step.y) > KEYFRAME_DISTANCE_M || step.yaw.abs() > KEYFRAME_YAW_RAD;
        let weak = tracked.is_none_or(|m| m.inliers < 2 * motion.min_inliers);
        if self.key_features.is_empty() || far || weak {
            self.key_pose = self.pose;
            self.wheel_at_key = wheel_now;
            self.key_features = current;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_and_compose_are_inverse() {
        let a = Pose2::new(1.0, -2.0, 0.7);
        let b = Pose2::new(1.3, -1.6, 1.1);
        let back = compose(&a, &relative(&a, &b));
        assert!(back.distance_to(&b) < 1e-12 && (back.yaw - b.yaw).abs() < 1e-12);
    }
}
