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
//! It does not avoid obstacles or self-collisions.

use nalgebra::{Isometry3, Matrix6, SMatrix, Vector6};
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
        let sigma_min = svd.singular_values.min();
        let eps = self.params.singular_threshold;
        let lambda_sq = if sigma_min < eps {
            (1.0 - (sigma_min / eps).powi(2)) * self.params.max_damping.powi(2) * nullspace_scale
        } else {
            0.0
        };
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
}
