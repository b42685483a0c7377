//! Protects the arm's kinematics: forward kinematics agrees with an independent chain built
//! from `assets/robots/panda.urdf`'s joint origins (so the URDF the physics loads and the
//! controller's DH model cannot drift apart), the geometric Jacobian agrees with finite
//! differences of FK, and the differential IK round-trips reachable poses to 1e-6 m.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use roboloop_control::arm::{ARM_DOF, ArmModel, DifferentialIk, IkParams, JointVector, pose_error};

/// A small deterministic generator (no `rand` in this crate's dev-dependencies).
struct Lcg(u64);

impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn configuration(&mut self, model: &ArmModel, margin: f64) -> JointVector {
        JointVector::from_fn(|i, _| {
            let l = &model.limits[i];
            l.lower_rad + margin + (l.upper_rad - l.lower_rad - 2.0 * margin) * self.uniform()
        })
    }
}

/// A joint origin as a URDF writes it.
struct UrdfJoint {
    xyz: Vector3<f64>,
    rpy: Vector3<f64>,
    revolute: bool,
}

fn attr(tag: &str, name: &str) -> Option<Vector3<f64>> {
    let start = tag.find(&format!("{name}=\""))? + name.len() + 2;
    let end = start + tag[start..].find('"')?;
    let v: Vec<f64> = tag[start..end]
        .split_whitespace()
        .filter_map(|s| s.parse().ok())
        .collect();
    (v.len() == 3).then(|| Vector3::new(v[0], v[1], v[2]))
}

/// Reads every `<joint>` of the URDF in file order (a hand-rolled reader: no URDF crate here).
fn urdf_joints() -> Vec<UrdfJoint> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/robots/panda.urdf");
    let xml = std::fs::read_to_string(path).expect("panda.urdf");
    let mut joints = Vec::new();
    let mut rest = xml.as_str();
    while let Some(start) = rest.find("<joint ") {
        let end = start + rest[start..].find("</joint>").expect("closed joint");
        let block = &rest[start..end];
        let origin_start = block.find("<origin").expect("joint origin");
        let origin_end = origin_start + block[origin_start..].find("/>").expect("origin end");
        let origin = &block[origin_start..origin_end];
        joints.push(UrdfJoint {
            xyz: attr(origin, "xyz").expect("xyz"),
            rpy: attr(origin, "rpy").expect("rpy"),
            revolute: block.contains("type=\"revolute\""),
        });
        if block.contains("type=\"revolute\"") {
            assert!(
                block.contains("<axis xyz=\"0 0 1\"/>"),
                "revolute axes are +Z"
            );
        }
        rest = &rest[end..];
    }
    joints
}

/// Flange pose from the URDF chain: origin (URDF rpy = Rz(y) Ry(p) Rx(r)) then RotZ(q).
fn urdf_flange(joints: &[UrdfJoint], q: &JointVector) -> Isometry3<f64> {
    let mut pose = Isometry3::identity();
    let mut k = 0;
    for j in joints {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), j.rpy.z)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), j.rpy.y)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), j.rpy.x);
        pose *= Isometry3::from_parts(Translation3::from(j.xyz), rot);
        if j.revolute {
            pose *= UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[k]);
            k += 1;
        }
    }
    assert_eq!(k, ARM_DOF);
    pose
}

#[test]
fn fk_matches_the_urdf_chain() {
    let model = ArmModel::panda();
    let joints = urdf_joints();
    assert_eq!(joints.len(), 8, "7 revolute + the fixed flange");
    let mut rng = Lcg(7);
    let mut worst_m = 0.0_f64;
    let mut worst_rad = 0.0_f64;
    for _ in 0..200 {
        let q = rng.configuration(&model, 0.0);
        let dh = model.flange_pose(&q);
        let urdf = urdf_flange(&joints, &q);
        worst_m = worst_m.max((dh.translation.vector - urdf.translation.vector).norm());
        worst_rad = worst_rad.max(dh.rotation.angle_to(&urdf.rotation));
    }
    println!("FK vs URDF chain: worst {worst_m:.3e} m, {worst_rad:.3e} rad");
    assert!(worst_m < 1e-8 && worst_rad < 1e-8);
}

#[test]
fn urdf_limits_match_the_model() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/robots/panda.urdf");
    let xml = std::fs::read_to_string(path).expect("panda.urdf");
    let model = ArmModel::panda();
    for (i, l) in model.limits.iter().enumerate() {
        let tag = format!(
            "<limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/>",
            l.lower_rad, l.upper_rad, l.torque_nm, l.velocity_radps
        );
        assert!(xml.contains(&tag), "joint {} limits {tag}", i + 1);
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let model = ArmModel::panda();
    let mut rng = Lcg(11);
    let h = 1e-6;
    let mut worst = 0.0_f64;
    for _ in 0..100 {
        let q = rng.configuration(&model, 0.0);
        let jac = model.jacobian(&q);
        let base = model.flange_pose(&q);
        for i in 0..ARM_DOF {
            let mut qp = q;
            let mut qm = q;
            qp[i] += h;
            qm[i] -= h;
            let (fp, fm) = (model.flange_pose(&qp), model.flange_pose(&qm));
            let dp = (fp.translation.vector - fm.translation.vector) / (2.0 * h);
            // Angular rate: axis-angle of R(q+h) R(q-h)^T over 2h.
            let dw = (fp.rotation * fm.rotation.inverse()).scaled_axis() / (2.0 * h);
            let col = jac.column(i);
            let err_lin = (col.fixed_rows::<3>(0) - dp).norm();
            let err_ang = (col.fixed_rows::<3>(3) - dw).norm();
            worst = worst.max(err_lin).max(err_ang);
        }
        assert!(base.translation.vector.iter().all(|v| v.is_finite()));
    }
    println!("Jacobian vs central differences: worst column error {worst:.3e}");
    assert!(worst < 1e-6);
}

#[test]
fn ik_round_trips_reachable_poses() {
    let model = ArmModel::panda();
    let ik = DifferentialIk::new(model.clone(), IkParams::default());
    let mut rng = Lcg(3);
    let mut worst_m = 0.0_f64;
    let mut max_iters = 0;
    let trials = 50;
    let mut near_singular = 0;
    for _ in 0..trials {
        // A reachable target: FK of a random configuration away from the limits; seed the
        // solver from a perturbation of it (the closed-loop use: targets move smoothly).
        let q_true = rng.configuration(&model, 0.3);
        let target = model.flange_pose(&q_true);
        let seed = q_true + JointVector::from_fn(|_, _| 0.3 * (rng.uniform() - 0.5));
        let sol = ik.solve(&target, &seed);
        // Near a singularity (smallest singular value < 0.02) the damped step is slow by
        // design: there the solver must stay finite, within limits and make progress.
        let sigma_min = model
            .jacobian(&q_true)
            .svd(false, false)
            .singular_values
            .min();
        if sigma_min < 0.02 {
            near_singular += 1;
            let start = pose_error(&model.flange_pose(&seed), &target)
                .fixed_rows::<3>(0)
                .norm();
            assert!(sol.q.iter().all(|v| v.is_finite()) && model.within_limits(&sol.q));
            assert!(sol.position_error_m < 0.1 * start, "{sol:?}");
            continue;
        }
        let err = pose_error(&model.flange_pose(&sol.q), &target);
        assert!(sol.converged, "{sol:?}");
        assert!(err.fixed_rows::<3>(0).norm() < 1e-6 && err.fixed_rows::<3>(3).norm() < 1e-6);
        assert!(model.within_limits(&sol.q));
        worst_m = worst_m.max(sol.position_error_m);
        max_iters = max_iters.max(sol.iterations);
    }
    println!(
        "IK: {} well-conditioned targets converged, worst {worst_m:.3e} m, at most {max_iters} \
         iterations; {near_singular} near-singular targets reduced the error >10x",
        trials - near_singular
    );
    assert!(
        near_singular < trials / 5,
        "the sample should be mostly well-conditioned"
    );
}

#[test]
fn ik_reaches_a_table_pose_from_the_ready_posture() {
    // A peg-in-hole-like target: 0.5 m in front, 0.2 m above the base, flange pointing down.
    let model = ArmModel::panda();
    let ik = DifferentialIk::new(model.clone(), IkParams::default());
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    for (x, y) in [(0.5, 0.0), (0.45, 0.25), (0.4, -0.3), (0.6, 0.1)] {
        let target = Isometry3::from_parts(Translation3::new(x, y, 0.2), down);
        let sol = ik.solve(&target, &ArmModel::ready_posture());
        println!(
            "target ({x}, {y}, 0.2): {} iterations, {:.2e} m",
            sol.iterations, sol.position_error_m
        );
        assert!(sol.converged && sol.position_error_m < 1e-6, "{sol:?}");
        assert!(model.within_limits(&sol.q));
    }
}
