//! The one place where rapier's glam math meets nalgebra.
//!
//! rapier 0.36 computes in f32 glam types; `control` and `perception` work in f64 nalgebra.
//! Conversions round to f32 on the way in and widen exactly on the way out.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose, Rotation, Vector};

/// nalgebra vector -> glam vector.
pub fn to_vec3(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// glam vector -> nalgebra vector.
pub fn from_vec3(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// nalgebra rotation -> glam quaternion.
pub fn to_quat(q: &UnitQuaternion<f64>) -> Rotation {
    let c = q.quaternion().coords;
    Rotation::from_xyzw(c.x as f32, c.y as f32, c.z as f32, c.w as f32).normalize()
}

/// glam quaternion -> nalgebra rotation.
pub fn from_quat(q: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(Quaternion::new(
        q.w as f64, q.x as f64, q.y as f64, q.z as f64,
    ))
}

/// nalgebra isometry -> rapier pose.
pub fn to_pose(iso: &Isometry3<f64>) -> Pose {
    Pose::from_parts(to_vec3(&iso.translation.vector), to_quat(&iso.rotation))
}

/// rapier pose -> nalgebra isometry.
pub fn from_pose(pose: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(from_vec3(pose.translation)),
        from_quat(pose.rotation),
    )
}

/// Heading (rotation about +Z) of a pose, radians.
pub fn yaw_of(rotation: Rotation) -> f64 {
    let q = from_quat(rotation);
    q.euler_angles().2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trip_is_exact_to_f32() {
        let iso = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.1, 0.2, 0.3));
        let back = from_pose(&to_pose(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-6);
    }

    #[test]
    fn yaw_matches_rotation_about_z() {
        let rot = Rotation::from_rotation_z(0.7);
        assert!((yaw_of(rot) - 0.7).abs() < 1e-6);
    }
}
