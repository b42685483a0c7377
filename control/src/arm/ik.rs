//! Damped-least-squares differential inverse kinematics with a nullspace posture task.
//!
//! Input: the [`ArmModel`], a desired `base_from_flange` pose and the current joint angles.
//! Output: [`JointTargets`] (angles for the joint position motors) and the residual error.
//!
//! One step is the classic closed-loop IK update (Siciliano et al. 2009, Eq. 3.70 with the
//! damped pseudo-inverse of Eq. 3.59; Nakamura's singularity-robust damping):
//!
//! `dq = J^T (J J^T + lambda^2 I)^-1 K e + (I - J^+ J) k_n grad`,
//!
//! where `e = [p_d - p; axis-angle(R_d R^T)]`, the damping `lambda` grows only near a
//! singularity (smallest singular value below `singular_threshold`), and `grad` pulls towards
//! a posture while pushing away from the joint limits (Liegeois' gradient projection). The
//! nullspace projector uses the exact (undamped) pseudo-inverse so the posture task does not
//! leak into the pose task to first order; [`DifferentialIk::solve`] fades it (and the damping)
//! out below 1 mm of error so the iteration converges to machine-level pose error.
//!
//! [`IkMethod::Clik`] is the paper's alternative (peg-in-hole-segmentation.txt, Eq. 4-5,
//! Table 3): one integration step per control tick of
//!
//! `dq_r = J_a^+ (-k |z_e - n|^2) + J_P^+ (dp_r + K (p_r - p_e))`,
//!
//! two tasks summed as the paper writes them (no nullspace projection between them): the
//! alignment of the flange's z axis `z_e` with the target axis `n` (a scalar task, Jacobian
//! `J_a = 2 (n - z_e)^T S(z_e) J_O`) and the flange position (`J_P`), with `K = 150 I` and
//! `k = 5` (1/s). The rotation about the peg axis and the remaining three degrees of freedom
//! are left to the pseudo-inverses' minimum-norm solution ([`DifferentialIk::clik_step`]).
//!
//! It does not avoid obstacles or self-collisions.

use nalgebra::{Isometry3, Matrix3, Matrix6, SMatrix, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::kinematics::{ARM_DOF, ArmModel, JointVector};

/// Joint position targets for the arm's position motors (a plain message).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointTargets {
    /// Target angle per joint, radians.
    pub positions_rad: [f64; ARM_DOF],
    /// Feed-forward rate per joint, rad/s (zero when unknown).
    pub velocities_radps: [f64; ARM_DOF],
}

/// Tuning of [`DifferentialIk`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkParams {
    /// Largest damping factor, applied at a singularity (typically 0.05-0.1).
    pub max_damping: f64,
    /// Smallest singular value below which damping starts (typically 0.05).
    pub singular_threshold: f64,
    /// Fraction of the pose error corrected per iteration, 0..1 (1 = Newton step).
    pub task_gain: f64,
    /// Gain of the nullspace posture / joint-limit gradient, per iteration (typically 0.1).
    pub nullspace_gain: f64,
    /// Weight of the joint-limit repulsion relative to the posture pull.
    pub limit_weight: f64,
    /// Largest joint change per iteration, radians.
    pub max_step_rad: f64,
    /// Iteration cap of [`DifferentialIk::solve`].
    pub max_iterations: usize,
    /// Position tolerance, metres.
    pub tolerance_m: f64,
    /// Orientation tolerance, radians.
    pub tolerance_rad: f64,
    /// Preferred posture for the nullspace, radians (the Panda's ready pose by default).
    pub posture_rad: [f64; ARM_DOF],
    /// How the peg-in-hole controller's desired pose becomes joint targets each tick.
    pub method: IkMethod,
}

/// How a desired flange pose becomes joint targets each control tick.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum IkMethod {
    /// Ours: [`DifferentialIk::solve`] to convergence every tick (the full pose, with the
    /// nullspace posture task).
    #[default]
    DampedLeastSquares,
    /// The paper's closed-loop IK (Eq. 5): one step of [`DifferentialIk::clik_step`] per
    /// tick; the axis and the position only.
    Clik(ClikGains),
}

/// The gains of the paper's closed-loop IK (Eq. 5, Table 3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClikGains {
    /// `K` (times the 3x3 identity), the position task's gain, 1/s (the paper: 150).
    pub position_gain_per_s: f64,
    /// `k`, the alignment task's gain, 1/s (the paper: 5).
    pub alignment_gain_per_s: f64,
}

impl Default for ClikGains {
    fn default() -> Self {
        Self {
            position_gain_per_s: 150.0,
            alignment_gain_per_s: 5.0,
        }
    }
}

impl ClikGains {
    /// Checks that both gains are positive and that the explicit Euler step of the position
    /// task is stable at the control period `dt_secs` (`K dt < 2`; the error shrinks by
    /// `1 - K dt` a tick).
    pub fn validate(&self, dt_secs: f64) -> Result<(), String> {
        for (field, v) in [
            ("position_gain_per_s", self.position_gain_per_s),
            ("alignment_gain_per_s", self.alignment_gain_per_s),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(format!("{field} must be positive and finite, not {v}"));
            }
        }
        for (field, v) in [
            ("position_gain_per_s", self.position_gain_per_s),
            ("alignment_gain_per_s", self.alignment_gain_per_s),
        ] {
            if v * dt_secs >= 2.0 {
                return Err(format!(
                    "{field} {v} at a {dt_secs} s control period is unstable (gain x period \
                     must stay below 2)"
                ));
            }
        }
        Ok(())
    }
}

impl Default for IkParams {
    fn default() -> Self {
        Self {
            max_damping: 0.08,
            singular_threshold: 0.05,
            task_gain: 1.0,
            nullspace_gain: 0.1,
            limit_weight: 0.5,
            max_step_rad: 0.2,
            max_iterations: 200,
            tolerance_m: 1e-7,
            tolerance_rad: 1e-7,
            posture_rad: ArmModel::ready_posture().into(),
            method: IkMethod::DampedLeastSquares,
        }
    }
}

/// Result of an IK solve.
#[derive(Clone, Debug, PartialEq)]
pub struct IkSolution {
    /// Joint angles, radians, within limits.
    pub q: JointVector,
    /// Remaining flange position error, metres.
    pub position_error_m: f64,
    /// Remaining flange orientation error, radians.
    pub rotation_error_rad: f64,
    /// Iterations used.
    pub iterations: usize,
    /// Whether both tolerances were met.
    pub converged: bool,
}

impl IkSolution {
    /// The solution as joint position targets (zero feed-forward rates).
    pub fn targets(&self) -> JointTargets {
        JointTargets {
            positions_rad: self.q.into(),
            velocities_radps: [0.0; ARM_DOF],
        }
    }
}

/// Differential IK for one [`ArmModel`].
#[derive(Clone, Debug, PartialEq)]
pub struct DifferentialIk {
    /// The arm.
    pub model: ArmModel,
    /// Tuning.
    pub params: IkParams,
}

/// Pose error `[p_d - p; axis-angle(R_d R^T)]` in the base frame.
pub fn pose_error(current: &Isometry3<f64>, desired: &Isometry3<f64>) -> Vector6<f64> {
    let dp = desired.translation.vector - current.translation.vector;
    let dr = (desired.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

impl DifferentialIk {
    /// An IK solver for `model`.
    pub fn new(model: ArmModel, params: IkParams) -> Self {
        Self { model, params }
    }

    /// One damped-least-squares step from `q` towards `desired`; returns the new angles
    /// (clamped into the joint limits). Call once per control tick for closed-loop IK.
    pub fn step(&self, q: &JointVector, desired: &Isometry3<f64>) -> JointVector {
        self.step_scaled(q, desired, 1.0)
    }

    /// [`DifferentialIk::step`] with the nullspace gain and the damping scaled by
    /// `nullspace_scale`.
    fn step_scaled(
        &self,
        q: &JointVector,
        desired: &Isometry3<f64>,
        nullspace_scale: f64,
    ) -> JointVector {
        let poses = self.model.forward_kinematics(q);
        let jac = self.model.jacobian_from_poses(&poses);
        let err = pose_error(&poses.flange, desired) * self.params.task_gain;

        let svd = jac.svd(true, true);
        let lambda_sq = self.damping_sq(svd.singular_values.min()) * nullspace_scale;
        let jjt = jac * jac.transpose() + Matrix6::identity() * lambda_sq;
        let task_dq = match jjt.cholesky() {
            Some(chol) => jac.transpose() * chol.solve(&err),
            None => JointVector::zeros(),
        };

        // Exact nullspace projector I - V_r V_r^T over the non-negligible singular vectors.
        let mut projector = SMatrix::<f64, ARM_DOF, ARM_DOF>::identity();
        if let Some(v_t) = svd.v_t.as_ref() {
            for (k, s) in svd.singular_values.iter().enumerate() {
                if *s > 1e-9 {
                    let v = v_t.row(k).transpose();
                    projector -= v * v.transpose();
                }
            }
        }
        let null_dq =
            projector * self.posture_gradient(q) * (self.params.nullspace_gain * nullspace_scale);

        let mut dq = task_dq + null_dq;
        let norm = dq.amax();
        if norm > self.params.max_step_rad {
            dq *= self.params.max_step_rad / norm;
        }
        self.model.clamp_to_limits(&(q + dq))
    }

    /// The squared damping factor at smallest singular value `sigma_min`: zero above
    /// `singular_threshold`, growing to `max_damping^2` at a singularity.
    fn damping_sq(&self, sigma_min: f64) -> f64 {
        let eps = self.params.singular_threshold;
        if sigma_min < eps {
            (1.0 - (sigma_min / eps).powi(2)) * self.params.max_damping.powi(2)
        } else {
            0.0
        }
    }

    /// Descent direction of `0.5 |q - q_posture|^2 + w sum 1 / (distance to limit)` scaled by
    /// the range: pulls to the posture, pushes away from the limits.
    fn posture_gradient(&self, q: &JointVector) -> JointVector {
        JointVector::from_fn(|i, _| {
            let lim = &self.model.limits[i];
            let range = lim.upper_rad - lim.lower_rad;
            let pull = (self.params.posture_rad[i] - q[i]) / range;
            let to_upper = (lim.upper_rad - q[i]).max(1e-3) / range;
            let to_lower = (q[i] - lim.lower_rad).max(1e-3) / range;
            let push = 0.01 * (1.0 / to_lower.powi(2) - 1.0 / to_upper.powi(2));
            pull + self.params.limit_weight * push
        })
    }

    /// One tick of the paper's closed-loop IK (Eq. 5) from the reference joints `q`:
    /// returns the new reference `q + dq_r dt` (clamped into the limits) and its rate.
    ///
    /// `desired` is a flange pose; `flange_from_tool` places the tool point (the peg's
    /// tip) whose position the position task tracks (the paper's `p_e`, "the position of
    /// the peg", so that a residual tilt does not move the tip). The target position `p_r`
    /// is `desired * flange_from_tool`'s, and `desired`'s z axis is the target axis `n`;
    /// its rotation about that axis is not tracked. `desired_velocity_mps` is `dp_r` (the
    /// reference's velocity, feed-forward). `J_P^+` is damped near a singularity as in
    /// [`DifferentialIk::step`]; the scalar alignment task's pseudo-inverse
    /// `J_a^T / (J_a J_a^T)` is dropped once `J_a` vanishes (the axes agree to within
    /// about 1e-6).
    pub fn clik_step(
        &self,
        gains: &ClikGains,
        q: &JointVector,
        desired: &Isometry3<f64>,
        flange_from_tool: &Isometry3<f64>,
        desired_velocity_mps: &Vector3<f64>,
        dt_secs: f64,
    ) -> (JointVector, JointVector) {
        let poses = self.model.forward_kinematics(q);
        let jac = self.model.jacobian_from_poses(&poses);
        let j_o = jac.fixed_rows::<3>(3).into_owned();
        // The tool point's Jacobian: v_tool = v_flange + omega x r = (J_v - S(r) J_O) dq.
        let tool = (poses.flange * flange_from_tool).translation.vector;
        let target = (desired * flange_from_tool).translation.vector;
        let r = tool - poses.flange.translation.vector;
        let j_p = jac.fixed_rows::<3>(0).into_owned() - r.cross_matrix() * j_o;

        // Alignment: sigma = |z_e - n|^2 driven to zero at rate k.
        let z_e = poses.flange.rotation * Vector3::z();
        let n = desired.rotation * Vector3::z();
        let sigma = (z_e - n).norm_squared();
        let j_a = ((n - z_e).transpose() * z_e.cross_matrix() * j_o) * 2.0;
        let j_a_sq = j_a.norm_squared();
        let align_dq = if j_a_sq > 1e-12 {
            j_a.transpose() * (-gains.alignment_gain_per_s * sigma / j_a_sq)
        } else {
            JointVector::zeros()
        };

        // Position: J_P^+ (dp_r + K (p_r - p_e)), damped near a singularity.
        let v = desired_velocity_mps + (target - tool) * gains.position_gain_per_s;
        let lambda_sq = self.damping_sq(j_p.svd(false, false).singular_values.min());
        let jjt = j_p * j_p.transpose() + Matrix3::identity() * lambda_sq;
        let pos_dq = match jjt.cholesky() {
            Some(chol) => j_p.transpose() * chol.solve(&v),
            None => JointVector::zeros(),
        };

        let mut dq = (align_dq + pos_dq) * dt_secs;
        let largest = dq.amax();
        if largest > self.params.max_step_rad {
            dq *= self.params.max_step_rad / largest;
        }
        let next = self.model.clamp_to_limits(&(q + dq));
        let rate = (next - q) / dt_secs.max(1e-12);
        (next, rate)
    }

    /// Iterates [`DifferentialIk::step`] from `seed` until the tolerances are met.
    pub fn solve(&self, desired: &Isometry3<f64>, seed: &JointVector) -> IkSolution {
        let mut q = self.model.clamp_to_limits(seed);
        let mut iterations = 0;
        loop {
            let err = pose_error(&self.model.flange_pose(&q), desired);
            let position_error_m = err.fixed_rows::<3>(0).norm();
            let rotation_error_rad = err.fixed_rows::<3>(3).norm();
            let converged = position_error_m <= self.params.tolerance_m
                && rotation_error_rad <= self.params.tolerance_rad;
            if converged
                || iterations >= self.params.max_iterations
                || !q.iter().all(|v| v.is_finite())
            {
                return IkSolution {
                    q,
                    position_error_m,
                    rotation_error_rad,
                    iterations,
                    converged,
                };
            }
            // A finite nullspace step adds a second-order pose error and damping slows the
            // step near a singularity; fading both with the error (below 1 mm) keeps the
            // Newton iteration's quadratic convergence.
            let scale = (position_error_m.max(rotation_error_rad) / 1e-3).min(1.0);
            q = self.step_scaled(&q, desired, scale);
            iterations += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve_recovers_a_pose_from_a_nearby_seed() {
        let ik = DifferentialIk::new(ArmModel::panda(), IkParams::default());
        let q_true =
            ArmModel::ready_posture() + JointVector::from([0.3, 0.2, -0.2, 0.3, 0.1, -0.2, 0.4]);
        let target = ik.model.flange_pose(&q_true);
        let sol = ik.solve(&target, &ArmModel::ready_posture());
        assert!(sol.converged, "{sol:?}");
        assert!(ik.model.within_limits(&sol.q));
    }

    /// Eq. 5 at a fixed target: the position error shrinks by `1 - K dt` a tick (to first
    /// order) and the axis converges at the slower `k`; the yaw about the axis is free.
    #[test]
    fn clik_converges_at_its_gains() {
        let ik = DifferentialIk::new(ArmModel::panda(), IkParams::default());
        let gains = ClikGains::default();
        let q0 = ArmModel::ready_posture();
        let start = ik.model.flange_pose(&q0);
        let mut target = start;
        target.translation.vector += Vector3::new(0.01, -0.02, 0.015);
        target.rotation = nalgebra::UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.05, 0.3))
            * target.rotation;
        let n = target.rotation * Vector3::z();
        let dt = 0.001;
        // A tool point 0.1 m along the flange's z, as the peg's tip.
        let tool = Isometry3::translation(0.0, 0.0, 0.1);
        let mut q = q0;
        let tip_error = |q: &JointVector, target: &Isometry3<f64>| {
            ((target * tool).translation.vector
                - (ik.model.flange_pose(q) * tool).translation.vector)
                .norm()
        };
        let position_error = |q: &JointVector| tip_error(q, &target);
        let axis_error =
            |q: &JointVector| (ik.model.flange_pose(q).rotation * Vector3::z() - n).norm();
        // With the axis already aligned, one tick shrinks the tip's error by 1 - K dt.
        let mut shifted = start;
        shifted.translation.vector = target.translation.vector;
        let (q1, _) = ik.clik_step(&gains, &q0, &shifted, &tool, &Vector3::zeros(), dt);
        let ratio = tip_error(&q1, &shifted) / tip_error(&q0, &shifted);
        assert!(
            (ratio - (1.0 - 150.0 * dt)).abs() < 0.01,
            "one tick shrinks by {ratio}"
        );
        let a0 = axis_error(&q);
        for _ in 0..250 {
            (q, _) = ik.clik_step(&gains, &q, &target, &tool, &Vector3::zeros(), dt);
        }
        // The axis error |z_e - n| = sqrt(sigma) starts decaying at k / 2 ...
        let rate = (a0 / axis_error(&q)).ln() / 0.25;
        assert!((rate - 2.5).abs() < 0.25, "axis error decays at {rate} 1/s");
        for _ in 250..3000 {
            (q, _) = ik.clik_step(&gains, &q, &target, &tool, &Vector3::zeros(), dt);
        }
        // ... and slows down as it shrinks (0.104 to 4.3e-3 in 3 s, measured): the two
        // tasks are summed, not prioritised, so the position task's correction of the
        // alignment's motion (which swings the tip) undoes part of it, more so along one
        // tilt direction than the other. The tip lags by about that motion / K (22 um).
        assert!(axis_error(&q) < 5e-3, "axis {}", axis_error(&q));
        assert!(position_error(&q) < 5e-5, "position {}", position_error(&q));
        assert!(ik.model.within_limits(&q));
    }

    #[test]
    fn clik_gains_refuse_an_unstable_period() {
        let gains = ClikGains::default();
        assert!(gains.validate(0.001).is_ok());
        assert!(
            gains
                .validate(0.02)
                .expect_err("unstable")
                .contains("unstable")
        );
        let bad = ClikGains {
            alignment_gain_per_s: 0.0,
            ..ClikGains::default()
        };
        assert!(
            bad.validate(0.001)
                .expect_err("refused")
                .contains("alignment_gain_per_s")
        );
    }
}
