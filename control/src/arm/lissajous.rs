//! The Lissajous search pattern around an estimated hole position.
//!
//! Input: time since contact `t - t_c`. Output: the peg tip's lateral offset `(x, y)` in the
//! hole's tangent plane, metres.
//!
//! `peg-in-hole-segmentation.txt`, Eq. 6: `x = a_x sin(omega_x (t - t_c))`, `y = a_y
//! sin(omega_y (t - t_c))`, with Table 3's `a_x = 0.0175 m`, `a_y = 0.0245 m`, `omega_x =
//! 2.5 rad/s`, `omega_y = 3.5 rad/s`. Written here as `x = A sin(a w t + delta(t))`, `y = B
//! sin(b w t)` with `w = 0.5 rad/s`, `a = 5`, `b = 7`, so the curve closes after one period
//! `T = 2 pi / w = 12.57 s`.
//!
//! With `delta = 0` and `a`, `b` both odd, the paper's curve is degenerate: `x(T/2 - t) =
//! x(t)` and `y(T/2 - t) = y(t)`, so every quarter period retraces the previous one and a
//! 10 mm search disc keeps a 6.5 mm gap however long it runs (measured by `tests/arm_lissajous_coverage.rs`). The optional
//! phase `delta` and its drift per period make later periods fill the gaps; the drift is our
//! addition, not the paper's, and `paper()` leaves it at zero.
//!
//! It does not decide when the hole is found (the state machine watches the depth).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Parameters of the Lissajous search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LissajousParams {
    /// Amplitude along the hole frame's x, metres (paper: 0.0175).
    pub amplitude_x_m: f64,
    /// Amplitude along the hole frame's y, metres (paper: 0.0245).
    pub amplitude_y_m: f64,
    /// Base frequency `w`, rad/s (paper: 0.5, so `omega_x = a w = 2.5`).
    pub base_omega_radps: f64,
    /// Integer multiplier of `w` along x (paper: 5).
    pub ratio_x: u32,
    /// Integer multiplier of `w` along y (paper: 7).
    pub ratio_y: u32,
    /// Phase of the x sine at contact, radians (paper: 0).
    pub phase_rad: f64,
    /// Phase advance of the x sine per period, radians (paper: 0; ours: see module docs).
    pub phase_drift_per_period_rad: f64,
}

impl Default for LissajousParams {
    fn default() -> Self {
        Self::paper()
    }
}

impl LissajousParams {
    /// Table 3 of the paper, Eq. 6 exactly (no phase, no drift).
    pub fn paper() -> Self {
        Self {
            amplitude_x_m: 0.0175,
            amplitude_y_m: 0.0245,
            base_omega_radps: 0.5,
            ratio_x: 5,
            ratio_y: 7,
            phase_rad: 0.0,
            phase_drift_per_period_rad: 0.0,
        }
    }

    /// The paper's amplitudes and frequencies with a phase drift of 0.2 rad per period that
    /// fills the gaps (of the drifts 0.05-0.5 rad tried, the fastest to cover a 10 mm disc:
    /// 2.0 mm gap after 2 periods, 0.8 mm after 5).
    pub fn drifting() -> Self {
        Self {
            phase_drift_per_period_rad: 0.2,
            ..Self::paper()
        }
    }

    /// `omega_x = a w`, rad/s.
    pub fn omega_x_radps(&self) -> f64 {
        f64::from(self.ratio_x) * self.base_omega_radps
    }

    /// `omega_y = b w`, rad/s.
    pub fn omega_y_radps(&self) -> f64 {
        f64::from(self.ratio_y) * self.base_omega_radps
    }

    /// One period of the closed curve, `2 pi / w`, seconds.
    pub fn period_secs(&self) -> f64 {
        TAU / self.base_omega_radps
    }

    fn phase_at(&self, t_secs: f64) -> f64 {
        self.phase_rad + self.phase_drift_per_period_rad * t_secs / self.period_secs()
    }

    /// Lateral offset at `t_secs` since contact, metres (Eq. 6).
    pub fn offset_at(&self, t_secs: f64) -> Vector2<f64> {
        Vector2::new(
            self.amplitude_x_m * (self.omega_x_radps() * t_secs + self.phase_at(t_secs)).sin(),
            self.amplitude_y_m * (self.omega_y_radps() * t_secs).sin(),
        )
    }

    /// Lateral velocity at `t_secs` since contact, m/s.
    pub fn velocity_at(&self, t_secs: f64) -> Vector2<f64> {
        let wx = self.omega_x_radps() + self.phase_drift_per_period_rad / self.period_secs();
        Vector2::new(
            self.amplitude_x_m * wx * (self.omega_x_radps() * t_secs + self.phase_at(t_secs)).cos(),
            self.amplitude_y_m * self.omega_y_radps() * (self.omega_y_radps() * t_secs).cos(),
        )
    }

    /// Largest distance from any point of the disc of `disc_radius_m` around the estimate to
    /// the pattern traced over `duration_secs` (the coverage gap), metres, on a grid of
    /// `grid_step_m`. Gaps beyond `cap_m` are reported as `cap_m` (cost grows with
    /// `(cap_m / grid_step_m)^2`).
    pub fn coverage_gap_m(
        &self,
        disc_radius_m: f64,
        duration_secs: f64,
        grid_step_m: f64,
        cap_m: f64,
    ) -> f64 {
        let n = (disc_radius_m / grid_step_m).ceil() as i64;
        let side = (2 * n + 1) as usize;
        let mut best = vec![cap_m; side * side];
        let reach = (cap_m / grid_step_m).ceil() as i64;
        // Samples spaced well under the grid step (the tip moves <= 0.1 m/s).
        let speed =
            self.amplitude_x_m * self.omega_x_radps() + self.amplitude_y_m * self.omega_y_radps();
        let dt = 0.25 * grid_step_m / speed.max(1e-9);
        let steps = (duration_secs / dt).ceil() as usize;
        for k in 0..=steps {
            let p = self.offset_at(k as f64 * dt);
            let ci = (p.x / grid_step_m).round() as i64;
            let cj = (p.y / grid_step_m).round() as i64;
            for i in (ci - reach).max(-n)..=(ci + reach).min(n) {
                for j in (cj - reach).max(-n)..=(cj + reach).min(n) {
                    let g = Vector2::new(i as f64, j as f64) * grid_step_m;
                    let idx = (i + n) as usize * side + (j + n) as usize;
                    let dist = (g - p).norm();
                    if dist < best[idx] {
                        best[idx] = dist;
                    }
                }
            }
        }
        let mut gap = 0.0_f64;
        for i in -n..=n {
            for j in -n..=n {
                let g = Vector2::new(i as f64, j as f64) * grid_step_m;
                if g.norm() <= disc_radius_m {
                    gap = gap.max(best[(i + n) as usize * side + (j + n) as usize]);
                }
            }
        }
        gap
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_starts_at_the_estimate_and_matches_table_3() {
        let p = LissajousParams::paper();
        assert_eq!(p.offset_at(0.0), Vector2::zeros());
        assert!((p.omega_x_radps() - 2.5).abs() < 1e-12 && (p.omega_y_radps() - 3.5).abs() < 1e-12);
        let closed = p.offset_at(p.period_secs());
        assert!(closed.norm() < 1e-12, "{closed}");
    }

    #[test]
    fn velocity_matches_finite_difference() {
        let p = LissajousParams::drifting();
        let h = 1e-6;
        for t in [0.3, 2.0, 17.0] {
            let fd = (p.offset_at(t + h) - p.offset_at(t - h)) / (2.0 * h);
            assert!((fd - p.velocity_at(t)).norm() < 1e-7);
        }
    }
}
