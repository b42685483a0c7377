//! Steering-angle change statistics, as the papers report them.
//!
//! Input: a sequence of headings (one per control step), poses, commanded turn rates, or a
//! path's segment headings. Output: [`SteeringStats`] over the per-step changes
//! `delta_k = wrap(theta_(k+1) - theta_k)` (for turn rates: `delta_k = w_k * dt`).
//!
//! What the papers claim: Binary-SegNet (Section 4.4, Figure 16, and Section 5) tracks its
//! path "with steering angle variations of less than 0.2 rad"; IRDC-Net (Section 5) reports
//! "a lower 0.05 rad steering angle change", and its Table 4 tabulates segmentation accuracy
//! against the "steering angle changing (rad)" per step (0.00-0.15). Both are bounds on the
//! size of the change from one control step to the next, so the *steering-angle variation*
//! here is [`SteeringStats::max_abs_change_rad`], the largest `|delta_k|`, which a run
//! satisfies with `variation_rad() < 0.2`. The standard deviation of `delta_k` is reported
//! too, for Binary-SegNet's "stability and deviation of the MR's steering angle".
//!
//! Figures 16 (Binary-SegNet) and 22 (IRDC-Net) split the change "between coordinates in x"
//! and "y"; for a planar robot the only steering angle is the heading about +Z, so these
//! statistics are of the yaw. The numbers depend on the control period: compare runs at
//! the same rate (the papers do not state theirs).

use serde::{Deserialize, Serialize};

use crate::astar::Path;
use crate::messages::{Pose2, wrap_angle};

/// Statistics of per-step steering-angle changes, radians.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SteeringStats {
    /// Number of changes (one fewer than the headings).
    pub steps: usize,
    /// Mean signed change, rad (net turning per step).
    pub mean_change_rad: f64,
    /// Population variance of the change, rad^2.
    pub variance_rad2: f64,
    /// Standard deviation of the change, rad.
    pub std_rad: f64,
    /// Root mean square of the change, rad.
    pub rms_change_rad: f64,
    /// Mean of the absolute change, rad.
    pub mean_abs_change_rad: f64,
    /// Largest absolute change, rad: the steering-angle variation the papers bound.
    pub max_abs_change_rad: f64,
    /// Non-finite inputs skipped.
    pub skipped: usize,
}

impl SteeringStats {
    /// The steering-angle variation, `max_abs_change_rad` (see the module docs).
    pub fn variation_rad(&self) -> f64 {
        self.max_abs_change_rad
    }

    /// Statistics of consecutive heading changes (wrapped, so crossing +-pi is a small step).
    pub fn from_headings(headings_rad: &[f64]) -> Self {
        let mut meter = SteeringMeter::default();
        headings_rad.iter().for_each(|&h| meter.push_heading(h));
        meter.stats()
    }

    /// Statistics of the yaw of consecutive poses.
    pub fn from_poses(poses: &[Pose2]) -> Self {
        let mut meter = SteeringMeter::default();
        poses.iter().for_each(|p| meter.push_heading(p.yaw));
        meter.stats()
    }

    /// Statistics of commanded turn rates integrated over one control period each.
    pub fn from_angular_rates(rates_radps: &[f64], dt_secs: f64) -> Self {
        let mut meter = SteeringMeter::default();
        rates_radps
            .iter()
            .for_each(|&w| meter.push_change(w * dt_secs));
        meter.stats()
    }

    /// Statistics of the heading changes between a path's segments (zero-length segments
    /// skipped): the geometric steering a follower of the path needs.
    pub fn from_path(path: &Path) -> Self {
        let mut meter = SteeringMeter::default();
        for w in path.points_m.windows(2) {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            if dx.hypot(dy) > 1e-12 {
                meter.push_heading(dy.atan2(dx));
            }
        }
        meter.stats()
    }
}

/// Streaming accumulator of [`SteeringStats`] (Welford's mean and variance), for use inside
/// the control loop without storing the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SteeringMeter {
    last_heading_rad: Option<f64>,
    count: usize,
    mean: f64,
    m2: f64,
    sum_sq: f64,
    sum_abs: f64,
    max_abs: f64,
    skipped: usize,
}

impl SteeringMeter {
    /// Adds the next heading; the first only sets the reference. Non-finite values are
    /// skipped (and counted) without breaking the chain.
    pub fn push_heading(&mut self, heading_rad: f64) {
        if !heading_rad.is_finite() {
            self.skipped += 1;
            return;
        }
        if let Some(last) = self.last_heading_rad {
            self.push_change(wrap_angle(heading_rad - last));
        }
        self.last_heading_rad = Some(heading_rad);
    }

    /// Adds one steering-angle change directly, rad.
    pub fn push_change(&mut self, change_rad: f64) {
        if !change_rad.is_finite() {
            self.skipped += 1;
            return;
        }
        self.count += 1;
        let delta = change_rad - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (change_rad - self.mean);
        self.sum_sq += change_rad * change_rad;
        self.sum_abs += change_rad.abs();
        self.max_abs = self.max_abs.max(change_rad.abs());
    }

    /// The statistics so far (all zero before the first change).
    pub fn stats(&self) -> SteeringStats {
        if self.count == 0 {
            return SteeringStats {
                skipped: self.skipped,
                ..SteeringStats::default()
            };
        }
        let n = self.count as f64;
        let variance = (self.m2 / n).max(0.0);
        SteeringStats {
            steps: self.count,
            mean_change_rad: self.mean,
            variance_rad2: variance,
            std_rad: variance.sqrt(),
            rms_change_rad: (self.sum_sq / n).sqrt(),
            mean_abs_change_rad: self.sum_abs / n,
            max_abs_change_rad: self.max_abs,
            skipped: self.skipped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn constant_turn_has_zero_variance() {
        let headings: Vec<f64> = (0..11).map(|k| 0.03 * k as f64).collect();
        let s = SteeringStats::from_headings(&headings);
        assert_eq!(s.steps, 10);
        assert!((s.mean_change_rad - 0.03).abs() < 1e-12);
        assert!(s.variance_rad2 < 1e-20 && s.std_rad < 1e-9);
        assert!((s.max_abs_change_rad - 0.03).abs() < 1e-12);
        assert!((s.rms_change_rad - 0.03).abs() < 1e-12);
    }

    #[test]
    fn alternating_steps_have_known_moments() {
        // Changes +0.1, -0.1, +0.1, -0.1: mean 0, variance 0.01, max 0.1.
        let s = SteeringStats::from_headings(&[0.0, 0.1, 0.0, 0.1, 0.0]);
        assert_eq!(s.steps, 4);
        assert!(s.mean_change_rad.abs() < 1e-12);
        assert!((s.variance_rad2 - 0.01).abs() < 1e-12);
        assert!((s.std_rad - 0.1).abs() < 1e-12);
        assert!((s.variation_rad() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn crossing_pi_is_a_small_change() {
        let s = SteeringStats::from_headings(&[PI - 0.05, -PI + 0.05]);
        assert!((s.max_abs_change_rad - 0.1).abs() < 1e-12, "{s:?}");
    }

    #[test]
    fn rates_paths_and_poses_agree() {
        let rates = [0.5, -1.0, 0.25];
        let s = SteeringStats::from_angular_rates(&rates, 0.1);
        assert!((s.max_abs_change_rad - 0.1).abs() < 1e-12);
        assert!((s.mean_change_rad - (-0.025 / 3.0)).abs() < 1e-12);
        // A right-angle corner in a path: one change of pi/2.
        let path = Path {
            points_m: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
        };
        let p = SteeringStats::from_path(&path);
        assert_eq!(p.steps, 1);
        assert!((p.max_abs_change_rad - PI / 2.0).abs() < 1e-12);
        let poses = [Pose2::new(0.0, 0.0, 0.2), Pose2::new(1.0, 0.0, -0.1)];
        assert!((SteeringStats::from_poses(&poses).mean_change_rad + 0.3).abs() < 1e-12);
    }

    #[test]
    fn non_finite_samples_are_skipped_not_spread() {
        let s = SteeringStats::from_headings(&[0.0, f64::NAN, 0.2, f64::INFINITY, 0.3]);
        assert_eq!((s.steps, s.skipped), (2, 2));
        assert!((s.max_abs_change_rad - 0.2).abs() < 1e-12);
        assert!(s.std_rad.is_finite());
        assert_eq!(
            SteeringStats::from_headings(&[1.0]),
            SteeringStats::default()
        );
    }
}
