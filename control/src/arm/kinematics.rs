//! Forward kinematics and the geometric Jacobian of a 7-DOF serial arm (the Franka Panda).
//!
//! Input: joint angles `q` (radians). Output: `base_from_link_i` poses of every link frame,
//! the flange pose and the 6x7 geometric Jacobian at the flange, all in f64 and the base frame.
//!
//! The arm is described by modified (Craig) Denavit-Hartenberg parameters, one row per joint:
//! `link_{i-1}_from_link_i = RotX(alpha_i) TransX(a_i) RotZ(q_i) TransZ(d_i)`, followed by a
//! fixed flange transform `TransZ(flange_d)`. This is the convention of Franka's published
//! parameters, and the same chain a URDF writes as joint origin `xyz = (a, -d sin alpha,
//! d cos alpha)`, `rpy = (alpha, 0, 0)` with the revolute axis along local +Z (see
//! `assets/robots/panda.urdf`).
//!
//! It does not model dynamics (masses live in the URDF) or collisions.

use nalgebra::{Isometry3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Number of joints of the arm.
pub const ARM_DOF: usize = 7;

/// A joint-space vector (angles in rad, rates in rad/s or torques in N m, by context).
pub type JointVector = SVector<f64, ARM_DOF>;

/// The 6x7 geometric Jacobian: rows 0-2 linear velocity (m/s), rows 3-5 angular velocity
/// (rad/s) of the flange, both in the base frame, per unit joint rate (Siciliano et al. 2009).
pub type ArmJacobian = SMatrix<f64, 6, ARM_DOF>;

/// One row of modified DH parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DhJoint {
    /// Link length along the previous X axis, metres.
    pub a_m: f64,
    /// Link offset along the new Z axis, metres.
    pub d_m: f64,
    /// Link twist about the previous X axis, radians.
    pub alpha_rad: f64,
}

impl DhJoint {
    /// `link_{i-1}_from_link_i` at joint angle `q_rad`.
    pub fn transform(&self, q_rad: f64) -> Isometry3<f64> {
        let rot_x = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.alpha_rad);
        let rot_z = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q_rad);
        // RotX(alpha) TransX(a) RotZ(q) TransZ(d): RotZ and TransZ commute.
        let origin = rot_x * Vector3::new(self.a_m, 0.0, self.d_m);
        Isometry3::from_parts(Translation3::from(origin), rot_x * rot_z)
    }
}

/// Limits of one joint, from the manufacturer's data sheet.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointLimits {
    /// Lowest angle, radians.
    pub lower_rad: f64,
    /// Highest angle, radians.
    pub upper_rad: f64,
    /// Largest speed, rad/s.
    pub velocity_radps: f64,
    /// Largest torque, N m.
    pub torque_nm: f64,
}

/// Kinematic model of a 7-DOF arm: DH rows, flange offset and joint limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmModel {
    /// Modified DH rows, base to wrist.
    pub joints: [DhJoint; ARM_DOF],
    /// Flange offset along link 7's Z axis, metres (0.107 for the Panda).
    pub flange_d_m: f64,
    /// Per-joint limits.
    pub limits: [JointLimits; ARM_DOF],
}

/// All link frames of one configuration, in the base frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmPoses {
    /// `base_from_link_i` for i = 1..=7 (index 0 is link 1).
    pub links: [Isometry3<f64>; ARM_DOF],
    /// `base_from_flange`.
    pub flange: Isometry3<f64>,
}

impl ArmModel {
    /// The Franka Emika Panda: Franka's published modified DH parameters and data-sheet limits.
    pub fn panda() -> Self {
        use std::f64::consts::FRAC_PI_2;
        let a = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088];
        let d = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0];
        let alpha = [
            0.0, -FRAC_PI_2, FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2, FRAC_PI_2,
        ];
        let lower = [
            -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
        ];
        let upper = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
        let velocity = [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100];
        let torque = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];
        Self {
            joints: std::array::from_fn(|i| DhJoint {
                a_m: a[i],
                d_m: d[i],
                alpha_rad: alpha[i],
            }),
            flange_d_m: 0.107,
            limits: std::array::from_fn(|i| JointLimits {
                lower_rad: lower[i],
                upper_rad: upper[i],
                velocity_radps: velocity[i],
                torque_nm: torque[i],
            }),
        }
    }

    /// Franka's "ready" posture (mid-range, away from singularities), radians.
    pub fn ready_posture() -> JointVector {
        use std::f64::consts::FRAC_PI_4;
        JointVector::from([
            0.0,
            -FRAC_PI_4,
            0.0,
            -3.0 * FRAC_PI_4,
            0.0,
            std::f64::consts::FRAC_PI_2,
            FRAC_PI_4,
        ])
    }

    /// Poses of every link frame and the flange for joint angles `q`.
    pub fn forward_kinematics(&self, q: &JointVector) -> ArmPoses {
        let mut pose = Isometry3::identity();
        let links = std::array::from_fn(|i| {
            pose *= self.joints[i].transform(q[i]);
            pose
        });
        let flange = pose * Translation3::new(0.0, 0.0, self.flange_d_m);
        ArmPoses { links, flange }
    }

    /// `base_from_flange` for joint angles `q`.
    pub fn flange_pose(&self, q: &JointVector) -> Isometry3<f64> {
        self.forward_kinematics(q).flange
    }

    /// The geometric Jacobian at the flange origin, base frame (linear rows first).
    ///
    /// Column i: `[z_i x (p_flange - p_i); z_i]`, with `z_i`, `p_i` the axis and origin of
    /// joint i (Siciliano et al. 2009, Eq. 3.30).
    pub fn jacobian(&self, q: &JointVector) -> ArmJacobian {
        let poses = self.forward_kinematics(q);
        self.jacobian_from_poses(&poses)
    }

    /// [`ArmModel::jacobian`] from already computed poses.
    pub fn jacobian_from_poses(&self, poses: &ArmPoses) -> ArmJacobian {
        let p_e = poses.flange.translation.vector;
        let mut jac = ArmJacobian::zeros();
        for (i, link) in poses.links.iter().enumerate() {
            let z = link.rotation * Vector3::z();
            let p = link.translation.vector;
            let lin = z.cross(&(p_e - p));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        jac
    }

    /// `q` with every joint clamped into its position limits.
    pub fn clamp_to_limits(&self, q: &JointVector) -> JointVector {
        JointVector::from_fn(|i, _| q[i].clamp(self.limits[i].lower_rad, self.limits[i].upper_rad))
    }

    /// Whether every joint of `q` lies within its position limits.
    pub fn within_limits(&self, q: &JointVector) -> bool {
        (0..ARM_DOF).all(|i| q[i] >= self.limits[i].lower_rad && q[i] <= self.limits[i].upper_rad)
    }

    /// Middle of each joint's range, radians.
    pub fn mid_range(&self) -> JointVector {
        JointVector::from_fn(|i, _| 0.5 * (self.limits[i].lower_rad + self.limits[i].upper_rad))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_posture_flange_matches_hand_computed_chain() {
        // At q = 0 the Panda's flange sits at x = a4 + (-a5)... = 0.0825 - 0.0825 + 0.088,
        // z = 0.333 + 0.316 + 0.384 - 0.107 (the flange points down).
        let model = ArmModel::panda();
        let flange = model.flange_pose(&JointVector::zeros());
        let p = flange.translation.vector;
        assert!((p - Vector3::new(0.088, 0.0, 0.926)).norm() < 1e-12, "{p}");
        let z = flange.rotation * Vector3::z();
        assert!((z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12, "{z}");
    }

    #[test]
    fn ready_posture_is_within_limits() {
        let model = ArmModel::panda();
        assert!(model.within_limits(&ArmModel::ready_posture()));
        assert!(
            !model.within_limits(&JointVector::zeros()),
            "q4 = 0 is outside [-3.07, -0.07]"
        );
    }
}
