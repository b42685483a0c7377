//! Smooth Cartesian point-to-point motion: minimum-jerk position, slerp orientation.
//!
//! Input: a start and a goal pose and [`CartesianLimits`]. Output: the pose (and linear
//! velocity) at any time of the segment.
//!
//! Both position and orientation follow the same minimum-jerk time law (Flash and Hogan
//! 1985) `s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`, `tau = t / T`, so they start and end at
//! rest with zero acceleration. Its peak rate is `s' = 1.875 / T` (at tau = 1/2) and its
//! peak acceleration `10 / sqrt(3) / T^2`, which fix the shortest duration `T` that keeps
//! the linear and angular speeds and the linear acceleration inside the limits.
//!
//! It does not avoid obstacles or check reachability (the IK reports that).

use nalgebra::{Isometry3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

/// Peak of `ds/dtau` for the minimum-jerk law.
const PEAK_RATE: f64 = 1.875;
/// Peak of `d2s/dtau2` for the minimum-jerk law, `10 / sqrt(3)`.
const PEAK_ACCEL: f64 = 5.773_502_691_896_258;

/// Cartesian speed limits of the flange.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CartesianLimits {
    /// Largest linear speed, m/s (Panda data sheet: 1.7; 0.1-0.25 is typical near parts).
    pub max_speed_mps: f64,
    /// Largest angular speed, rad/s (Panda data sheet: 2.5).
    pub max_angular_speed_radps: f64,
    /// Largest linear acceleration, m/s^2 (Panda data sheet: 13).
    pub max_accel_mps2: f64,
    /// Shortest duration of any segment, seconds.
    pub min_duration_secs: f64,
}

impl Default for CartesianLimits {
    fn default() -> Self {
        Self {
            max_speed_mps: 0.2,
            max_angular_speed_radps: 1.0,
            max_accel_mps2: 1.0,
            min_duration_secs: 0.1,
        }
    }
}

/// One minimum-jerk segment between two poses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MinJerkSegment {
    /// Pose at t = 0.
    pub start: Isometry3<f64>,
    /// Pose at t = duration.
    pub goal: Isometry3<f64>,
    /// Duration, seconds.
    pub duration_secs: f64,
}

/// `(s, ds/dtau)` of the minimum-jerk law at `tau` in [0, 1].
pub fn min_jerk(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    let s = t2 * t * (10.0 - 15.0 * t + 6.0 * t2);
    let ds = 30.0 * t2 * (1.0 - 2.0 * t + t2);
    (s, ds)
}

impl MinJerkSegment {
    /// The shortest segment from `start` to `goal` within `limits`.
    pub fn new(start: Isometry3<f64>, goal: Isometry3<f64>, limits: &CartesianLimits) -> Self {
        let dist_m = (goal.translation.vector - start.translation.vector).norm();
        let angle_rad = start.rotation.angle_to(&goal.rotation);
        let by_speed = PEAK_RATE * dist_m / limits.max_speed_mps.max(1e-9);
        let by_turn = PEAK_RATE * angle_rad / limits.max_angular_speed_radps.max(1e-9);
        let by_accel = (PEAK_ACCEL * dist_m / limits.max_accel_mps2.max(1e-9)).sqrt();
        let duration_secs = by_speed
            .max(by_turn)
            .max(by_accel)
            .max(limits.min_duration_secs);
        Self {
            start,
            goal,
            duration_secs,
        }
    }

    /// Pose at time `t_secs` since the start (held at the ends outside [0, T]).
    pub fn pose_at(&self, t_secs: f64) -> Isometry3<f64> {
        let (s, _) = min_jerk(t_secs / self.duration_secs);
        let p = self
            .start
            .translation
            .vector
            .lerp(&self.goal.translation.vector, s);
        let r = self
            .start
            .rotation
            .try_slerp(&self.goal.rotation, s, 1e-12)
            .unwrap_or(self.goal.rotation);
        Isometry3::from_parts(Translation3::from(p), r)
    }

    /// Linear velocity at `t_secs`, m/s (a feed-forward term for closed-loop IK).
    pub fn linear_velocity_at(&self, t_secs: f64) -> Vector3<f64> {
        if !(0.0..=self.duration_secs).contains(&t_secs) {
            return Vector3::zeros();
        }
        let (_, ds) = min_jerk(t_secs / self.duration_secs);
        (self.goal.translation.vector - self.start.translation.vector) * (ds / self.duration_secs)
    }

    /// Whether `t_secs` is at or past the end.
    pub fn finished(&self, t_secs: f64) -> bool {
        t_secs >= self.duration_secs
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn segment_respects_the_speed_limit_and_hits_both_ends() {
        let limits = CartesianLimits::default();
        let start = Isometry3::translation(0.4, 0.0, 0.5);
        let goal = Isometry3::from_parts(
            Translation3::new(0.5, 0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.3, 0.0, 0.5),
        );
        let seg = MinJerkSegment::new(start, goal, &limits);
        let n = 2000;
        let mut peak = 0.0_f64;
        let mut prev = seg.pose_at(0.0);
        for k in 1..=n {
            let t = seg.duration_secs * k as f64 / n as f64;
            let pose = seg.pose_at(t);
            let v = (pose.translation.vector - prev.translation.vector).norm()
                / (seg.duration_secs / n as f64);
            peak = peak.max(v);
            prev = pose;
        }
        assert!(peak <= limits.max_speed_mps * 1.001, "peak {peak}");
        assert!(
            peak >= limits.max_speed_mps * 0.95,
            "speed-limited segment peak {peak}"
        );
        assert!(
            (seg.pose_at(seg.duration_secs).translation.vector - goal.translation.vector).norm()
                < 1e-12
        );
        assert!(
            seg.pose_at(seg.duration_secs)
                .rotation
                .angle_to(&goal.rotation)
                < 1e-9
        );
        assert!(seg.pose_at(0.0).translation.vector == start.translation.vector);
    }
}
