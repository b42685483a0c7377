//! The Panda multibody against the control crate's kinematics, its motors and its wrist
//! sensor.

use nalgebra::{Isometry3, Vector3};
use roboloop_control::arm::{ARM_DOF, ArmModel, JointVector};
use roboloop_sim::{Panda, PandaParams, PhysicsSettings, SimWorld};

const URDF: &str = include_str!("../../assets/robots/panda.urdf");

fn world(dt: f64) -> SimWorld {
    SimWorld::new(&PhysicsSettings {
        dt_secs: dt,
        contact_recycling: false,
        ..PhysicsSettings::default()
    })
}

fn spawn(world: &mut SimWorld, base: Isometry3<f64>) -> Panda {
    Panda::spawn(world, "panda", 0, URDF, base, &PandaParams::default()).expect("spawn")
}

/// rapier's link poses equal the DH forward kinematics (f64) to about 1e-6 m, for the base
/// off the origin and several postures set by teleport, before and after a step.
#[test]
fn link_poses_match_forward_kinematics() {
    let base = Isometry3::new(Vector3::new(0.3, -0.2, 0.1), Vector3::z() * 0.7);
    let mut w = world(1.0 / 1000.0);
    let panda = spawn(&mut w, base);
    let model = ArmModel::panda();
    let postures = [
        ArmModel::ready_posture(),
        ArmModel::ready_posture() + JointVector::from([0.4, 0.3, -0.5, 0.6, 0.7, -0.4, 1.0]),
        JointVector::from([-1.0, 0.8, 0.9, -2.0, -1.2, 2.5, -2.0]),
    ];
    let mut worst: f64 = 0.0;
    let mut worst_rot: f64 = 0.0;
    for (k, q) in postures.iter().enumerate() {
        let q_arr: [f64; ARM_DOF] = (*q).into();
        panda.set_joint_positions(&mut w, &q_arr).expect("teleport");
        panda.set_joint_targets(&mut w, &q_arr, &[0.0; ARM_DOF]);
        if k == 1 {
            for _ in 0..10 {
                w.step();
            }
        }
        let measured = panda.joint_positions(&w);
        for i in 0..ARM_DOF {
            assert!(
                (measured[i] - q[i]).abs() < 1e-4,
                "joint {i}: {measured:?} vs {q}"
            );
        }
        // Compare against FK of the measured angles (the motors may move them slightly).
        let fk = model.forward_kinematics(&JointVector::from(measured));
        for i in 0..ARM_DOF {
            let rapier = panda.link_pose_world(&w, i + 1).expect("link");
            let expect = base * fk.links[i];
            worst = worst.max((rapier.translation.vector - expect.translation.vector).norm());
            worst_rot = worst_rot.max(rapier.rotation.angle_to(&expect.rotation));
        }
        let flange = panda.flange_pose(&w);
        worst = worst.max((flange.translation.vector - fk.flange.translation.vector).norm());
        worst_rot = worst_rot.max(flange.rotation.angle_to(&fk.flange.rotation));
        let tip = panda.peg_tip_pose(&w);
        let tip_expect = fk.flange * panda.flange_from_tip;
        assert!(
            (tip.translation.vector - tip_expect.translation.vector).norm() < 2e-5,
            "peg tip {tip} vs {tip_expect}"
        );
    }
    eprintln!("FK vs rapier: {worst:.2e} m, {worst_rot:.2e} rad");
    assert!(
        worst < 2e-6 && worst_rot < 5e-6,
        "{worst} m {worst_rot} rad"
    );
}

/// The ForceBased position motors track a slow joint-space ramp closely.
#[test]
fn position_motors_track_a_ramp() {
    let dt = 1.0 / 1000.0;
    let mut w = world(dt);
    let panda = spawn(&mut w, Isometry3::identity());
    let q0 = ArmModel::ready_posture();
    let dir = JointVector::from([0.3, -0.2, 0.25, 0.3, -0.4, 0.3, 0.5]);
    let mut worst: f64 = 0.0;
    let steps = 1000;
    for k in 0..steps {
        let t = (k + 1) as f64 * dt;
        let s = t / (steps as f64 * dt);
        let q: [f64; ARM_DOF] = (q0 + dir * s).into();
        let qd: [f64; ARM_DOF] = (dir / (steps as f64 * dt)).into();
        panda.set_joint_targets(&mut w, &q, &qd);
        w.step();
        // After the start transient (the ramp starts with a velocity step).
        let m = panda.joint_positions(&w);
        for i in 0..ARM_DOF {
            if k >= 200 {
                worst = worst.max((m[i] - q[i]).abs());
            }
        }
    }
    eprintln!("ramp tracking error: {worst:.2e} rad");
    assert!(worst < 1e-3, "{worst}");
    w.check_finite().expect("finite");
}

/// The wrist sensor reads a known force applied to the peg, with the right sign (the force
/// the environment exerts on the peg) and frame (base), and torque about the flange.
#[test]
fn wrist_sensor_reads_an_applied_force() {
    let dt = 1.0 / 1000.0;
    let mut w = world(dt);
    let base = Isometry3::new(Vector3::zeros(), Vector3::z() * 0.5);
    let panda = spawn(&mut w, base);
    let applied_world = Vector3::new(3.0, -2.0, 8.0);
    // The force is applied at the peg's tip: its torque about the flange origin is r x F
    // with r the tip.
    for _ in 0..400 {
        let tip = panda.peg_tip_pose_world(&w).translation.vector;
        if let Some(b) = w.physics.bodies.get_mut(panda.peg_body) {
            b.reset_forces(true);
            b.reset_torques(true);
            b.add_force_at_point(
                roboloop_sim::convert::to_vec3(&applied_world),
                roboloop_sim::convert::to_vec3(&tip),
                true,
            );
        }
        let q: [f64; ARM_DOF] = ArmModel::ready_posture().into();
        panda.set_joint_targets(&mut w, &q, &[0.0; ARM_DOF]);
        w.step();
        if std::env::var("PANDA_DEBUG").is_ok() {
            let wr = panda.wrist_wrench(&w);
            let qm = JointVector::from(panda.joint_positions(&w)) - JointVector::from(q);
            eprintln!(
                "{:?} {:?} dq {:.2e}",
                wr.force_n.as_slice(),
                wr.torque_nm.as_slice(),
                qm.amax()
            );
        }
    }
    let wrench = panda.wrist_wrench(&w);
    let expect = base.inverse().rotation * applied_world;
    eprintln!("wrist force {:?} expected {expect:?}", wrench.force_n);
    assert!(
        (wrench.force_n - expect).norm() < 0.05 * expect.norm(),
        "{wrench:?}"
    );
    let flange = panda.flange_pose(&w);
    let r = flange.rotation * panda.flange_from_tip.translation.vector;
    let torque = r.cross(&expect);
    assert!(
        (wrench.torque_nm - torque).norm() < 0.05 * torque.norm() + 1e-3,
        "{:?} vs {torque:?}",
        wrench.torque_nm
    );
}

/// A world holding the arm snapshots and resumes bit-exactly.
#[test]
fn snapshot_of_an_arm_world_resumes_identically() {
    let mut w = world(1.0 / 500.0);
    let panda = spawn(&mut w, Isometry3::identity());
    let target: [f64; ARM_DOF] =
        (ArmModel::ready_posture() + JointVector::from([0.2; ARM_DOF])).into();
    panda.set_joint_targets(&mut w, &target, &[0.0; ARM_DOF]);
    for _ in 0..50 {
        w.step();
    }
    let bytes = w.snapshot().expect("snapshot");
    let mut copy = SimWorld::restore(&bytes).expect("restore");
    for _ in 0..100 {
        w.step();
        copy.step();
    }
    let a = panda.joint_positions(&w);
    let b = panda.joint_positions(&copy);
    assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
}
