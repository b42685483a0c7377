//! Admittance control along one Cartesian axis, and the insertion success criterion.
//!
//! Input: the measured force along the axis (N) each tick. Output: a position offset (m)
//! to add to the position-controlled reference, so the robot yields to contact forces.
//!
//! The law (Villani and De Schutter 2008; the paper's search and insertion phases, Section
//! 7) per axis: `M x'' + D x' + K (x - x_ref) = F_ext - F_des`, with `x` along the axis,
//! `F_ext` the measured force on the tool along the same axis (positive when the
//! environment pushes the tool along +axis) and `F_des` the force we want it to push back
//! with. Along the hole axis (pointing out of the hole) `K = 0` makes it a force regulator:
//! at rest `F_ext = F_des`, i.e. the peg presses with `F_des`. Across the axis `K > 0`,
//! `F_des = 0` makes the peg compliant around its reference (the paper: "rigid along the peg
//! axis and compliant along the other directions", Table 3).
//!
//! A naive loop on rapier oscillated between 3 and 36 N (measured): the measured force is
//! filtered by a first-order low-pass, the damping is high relative to the contact stiffness
//! (the loop's crossover `k_contact / D` stays well under the filter's cutoff) and the law
//! is integrated implicitly (backward Euler), so a small `M` cannot destabilise it.

use serde::{Deserialize, Serialize};

/// A first-order low-pass filter `tau y' + y = u`, discretised exactly for a held input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LowPassFilter {
    /// Cutoff frequency, Hz (`tau = 1 / (2 pi f_c)`).
    pub cutoff_hz: f64,
    /// Filtered value (None until the first sample).
    pub value: Option<f64>,
}

impl LowPassFilter {
    /// A filter with the given cutoff, empty.
    pub fn new(cutoff_hz: f64) -> Self {
        Self {
            cutoff_hz,
            value: None,
        }
    }

    /// Feeds one sample taken `dt_secs` after the previous one; returns the filtered value.
    /// The first sample initialises the filter.
    pub fn update(&mut self, sample: f64, dt_secs: f64) -> f64 {
        let y = match self.value {
            None => sample,
            Some(prev) => {
                let tau = 1.0 / (std::f64::consts::TAU * self.cutoff_hz.max(1e-9));
                let alpha = 1.0 - (-dt_secs / tau).exp();
                prev + alpha * (sample - prev)
            }
        };
        self.value = Some(y);
        y
    }
}

/// Tuning of one admittance axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdmittanceParams {
    /// Virtual mass `M`, kg (typically 0.5-2).
    pub mass_kg: f64,
    /// Virtual damping `D`, N s/m (along the hole axis ~2000: with a contact stiffness of
    /// 5e4-1e5 N/m the loop crosses over at 25-50 rad/s).
    pub damping_nspm: f64,
    /// Virtual stiffness `K`, N/m (0 along the hole axis, a few hundred across it).
    pub stiffness_npm: f64,
    /// Cutoff of the force low-pass, Hz (typically 10-30).
    pub filter_cutoff_hz: f64,
    /// Largest offset speed, m/s.
    pub max_speed_mps: f64,
    /// Largest offset magnitude, metres.
    pub max_offset_m: f64,
}

impl Default for AdmittanceParams {
    fn default() -> Self {
        Self::axial()
    }
}

impl AdmittanceParams {
    /// Along the hole axis: a force regulator (K = 0), heavily damped.
    pub fn axial() -> Self {
        Self {
            mass_kg: 1.0,
            damping_nspm: 2000.0,
            stiffness_npm: 0.0,
            filter_cutoff_hz: 20.0,
            max_speed_mps: 0.02,
            max_offset_m: 0.1,
        }
    }

    /// Across the hole axis: compliant around the reference.
    pub fn lateral() -> Self {
        Self {
            mass_kg: 1.0,
            damping_nspm: 100.0,
            stiffness_npm: 1000.0,
            filter_cutoff_hz: 20.0,
            max_speed_mps: 0.1,
            max_offset_m: 0.005,
        }
    }

    /// Across the hole axis with the peg in the bore: 20x stiffer than [`Self::lateral`].
    /// The walls and the arm in series push back at ~5e3 N/m (measured in
    /// `sim/tests/peg_in_hole.rs`, `probe_bore_radius`); against the 1000 N/m of
    /// `lateral` the loop's static gain was ~5, and the peg rattled from wall to wall at
    /// 5-15 N, squeezing 0.2-0.4 mm into them (rapier's walls give ~0.25 mm at 7 N). At
    /// 2e4 N/m the gain is ~0.25 and the damping ratio ~1.
    pub fn in_bore() -> Self {
        Self {
            damping_nspm: 300.0,
            stiffness_npm: 20000.0,
            ..Self::lateral()
        }
    }
}

/// State of one admittance axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdmittanceAxis {
    /// Tuning.
    pub params: AdmittanceParams,
    /// Offset `x - x_ref`, metres.
    pub offset_m: f64,
    /// Offset rate, m/s.
    pub velocity_mps: f64,
    /// The force filter.
    pub filter: LowPassFilter,
}

impl AdmittanceAxis {
    /// An axis at rest with zero offset.
    pub fn new(params: AdmittanceParams) -> Self {
        let filter = LowPassFilter::new(params.filter_cutoff_hz);
        Self {
            params,
            offset_m: 0.0,
            velocity_mps: 0.0,
            filter,
        }
    }

    /// Back to rest with zero offset and an empty filter.
    pub fn reset(&mut self) {
        *self = Self::new(self.params.clone());
    }

    /// Advances the law by `dt_secs` with the measured `f_ext_n` and desired `f_des_n`;
    /// returns the new offset, metres. Backward Euler on `(x, x')`:
    /// `v' (1 + dt D / M + dt^2 K / M) = v + dt / M (F - K x)`, `x' = x + dt v'`.
    pub fn step(&mut self, f_ext_n: f64, f_des_n: f64, dt_secs: f64) -> f64 {
        if !f_ext_n.is_finite() || !dt_secs.is_finite() || dt_secs <= 0.0 {
            return self.offset_m;
        }
        let f = self.filter.update(f_ext_n, dt_secs) - f_des_n;
        let p = &self.params;
        let m = p.mass_kg.max(1e-9);
        let denom = 1.0 + dt_secs * p.damping_nspm / m + dt_secs * dt_secs * p.stiffness_npm / m;
        let v = (self.velocity_mps + dt_secs / m * (f - p.stiffness_npm * self.offset_m)) / denom;
        self.velocity_mps = v.clamp(-p.max_speed_mps, p.max_speed_mps);
        self.offset_m =
            (self.offset_m + dt_secs * self.velocity_mps).clamp(-p.max_offset_m, p.max_offset_m);
        self.offset_m
    }

    /// The continuous law's response from rest to a constant force `f_n` (no filter, no
    /// limits): `x(t)` of `M x'' + D x' + K x = f`, metres. For `K = 0` it is a ramp towards
    /// `x' = f / D`.
    pub fn analytic_step_response(params: &AdmittanceParams, f_n: f64, t_secs: f64) -> f64 {
        let (m, d, k) = (params.mass_kg, params.damping_nspm, params.stiffness_npm);
        if k <= 0.0 {
            let tau = m / d;
            return f_n / d * (t_secs - tau * (1.0 - (-t_secs / tau).exp()));
        }
        let wn = (k / m).sqrt();
        let zeta = d / (2.0 * (k * m).sqrt());
        let x_ss = f_n / k;
        if (zeta - 1.0).abs() < 1e-9 {
            return x_ss * (1.0 - (1.0 + wn * t_secs) * (-wn * t_secs).exp());
        }
        if zeta < 1.0 {
            let wd = wn * (1.0 - zeta * zeta).sqrt();
            let decay = (-zeta * wn * t_secs).exp();
            return x_ss
                * (1.0 - decay * ((wd * t_secs).cos() + zeta * wn / wd * (wd * t_secs).sin()));
        }
        let s = (zeta * zeta - 1.0).sqrt();
        let (r1, r2) = (-wn * (zeta - s), -wn * (zeta + s));
        x_ss * (1.0 + (r2 * (r1 * t_secs).exp() - r1 * (r2 * t_secs).exp()) / (r1 - r2))
    }
}

/// When a peg counts as inserted: deep enough AND laterally inside the hole.
///
/// Soft contacts let a peg be pushed "into" a rim it is misaligned with by more than the
/// clearance (measured in rapier): depth alone would call that a success. Requiring the peg axis to
/// be within the radial clearance of the true hole axis over the inserted length rules it
/// out: a peg past the rim by more than the clearance is penetrating the wall.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InsertionCriterion {
    /// Required insertion depth below the hole's entry plane, metres.
    pub depth_m: f64,
    /// Radial clearance, metres (hole radius - peg radius; 0.0005 in the scenario).
    pub clearance_m: f64,
    /// Allowed lateral penetration beyond the clearance (solver slop), metres.
    pub penetration_tolerance_m: f64,
}

impl Default for InsertionCriterion {
    fn default() -> Self {
        Self {
            depth_m: 0.02,
            clearance_m: 0.0005,
            penetration_tolerance_m: 0.0002,
        }
    }
}

impl InsertionCriterion {
    /// Whether a peg at `depth_m` below the entry plane with its axis `lateral_error_m` from
    /// the true hole axis is inserted.
    pub fn inserted(&self, depth_m: f64, lateral_error_m: f64) -> bool {
        depth_m >= self.depth_m
            && lateral_error_m <= self.clearance_m + self.penetration_tolerance_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn low_pass_reaches_63_percent_after_one_time_constant() {
        let mut f = LowPassFilter::new(1.0 / std::f64::consts::TAU);
        f.update(0.0, 0.01);
        let mut y = 0.0;
        for _ in 0..100 {
            y = f.update(1.0, 0.01);
        }
        assert!((y - (1.0 - (-1.0_f64).exp())).abs() < 1e-9, "{y}");
    }

    #[test]
    fn criterion_needs_depth_and_alignment() {
        let c = InsertionCriterion::default();
        assert!(c.inserted(0.021, 0.0003));
        assert!(!c.inserted(0.019, 0.0003), "too shallow");
        assert!(!c.inserted(0.021, 0.0015), "slipped past a misaligned rim");
    }
}
