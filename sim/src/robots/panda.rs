//! The 7-DOF Franka-Panda-like arm of the peg-in-hole task (`peg-in-hole-segmentation.txt`),
//! loaded from its URDF (`assets/robots/panda.urdf`) as a rapier multibody, with a peg held
//! at the flange and a wrist force/torque sensor.
//!
//! - Structure: `rapier3d-urdf` builds one multibody link per URDF link (`panda_link0` ..
//!   `panda_link8`) with a fixed root at the base pose; contacts between links of the arm
//!   are disabled (its collision solids are coarse cylinders that overlap at the joints).
//! - Actuators: one `ForceBased` position motor per revolute joint, `tau = k (q_ref - q) +
//!   d (qd_ref - qd)`, clamped to the data-sheet torque. rapier's default acceleration-based
//!   motor model ignores the link inertia and is not a torque.
//! - Gravity: the links have `gravity_scale = 0`, i.e. perfect gravity compensation. The
//!   real Panda's controller adds `g(q)` to every command internally (libfranka), so a
//!   joint-impedance command on the real robot behaves like this PD on a weightless arm;
//!   rapier has no inverse-dynamics call for `g(q)` on a multibody, and it was measured
//!   3e-6 rad tracking this way. The peg is weightless too, as if the wrist sensor had been
//!   tared with the peg mounted (what one does on a real F/T sensor), so the sensor reads the
//!   contact wrench plus the peg's (small) inertial forces.
//! - The peg: a separate dynamic cylinder on a fixed impulse joint to the flange body (a peg
//!   collider on the last multibody link jammed in the hole, measured). It does not collide
//!   with the arm (collision groups).
//! - Sensors: joint encoders (multibody joint coordinates), the flange pose, and the wrist
//!   wrench from the fixed joint's impulses, `impulse * num_solver_iterations / dt` (the
//!   impulses hold the last substep only).
//!
//! Frames: the base frame is `panda_link0` (z up, x forward); the link frames are the
//! modified-DH frames of [`roboloop_control::arm::ArmModel::panda`] (the URDF is written
//! from them), so `base_from_link_i` here equals the control crate's forward kinematics.
//! The flange frame is `panda_link8` (z out of the flange). The peg runs from the flange
//! origin along flange +z; the tip frame is the flange frame shifted by the peg length
//! (`flange_from_tip`, the convention of [`roboloop_control::arm::PegInHoleParams`]).
//! Every pose and wrench this module returns is in the **base frame** unless its name says
//! `world`.

use std::path::Path;

use nalgebra::{Isometry3, Vector3};
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, FixedJointBuilder, Group, ImpulseJointHandle,
    InteractionGroups, InteractionTestMode, JointAxis, MotorModel, RigidBodyBuilder,
    RigidBodyHandle, SharedShape,
};
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};
use roboloop_control::arm::{ARM_DOF, ArmModel, JointVector};
use serde::{Deserialize, Serialize};

use crate::appearance::{Appearance, SemanticClass};
use crate::convert::{from_vec3, to_pose};
use crate::error::SimError;
use crate::world::SimWorld;

/// Collision group of the arm's links.
const ARM_GROUP: Group = Group::GROUP_30;
/// Collision group of the peg (collides with everything but the arm).
const PEG_GROUP: Group = Group::GROUP_31;

/// Names of the URDF links, base to flange.
const LINK_NAMES: [&str; ARM_DOF + 2] = [
    "panda_link0",
    "panda_link1",
    "panda_link2",
    "panda_link3",
    "panda_link4",
    "panda_link5",
    "panda_link6",
    "panda_link7",
    "panda_link8",
];

/// Physical and control parameters of the arm and its peg. Lengths in metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PandaParams {
    /// Base position, world frame, metres.
    pub base_position_m: [f64; 3],
    /// Base heading about world +z, radians.
    pub base_yaw_rad: f64,
    /// Joint angles at spawn, radians (Franka's ready posture by default).
    pub initial_joint_positions_rad: [f64; ARM_DOF],
    /// Position-motor stiffness, N m/rad (2000 was measured to track to ~3e-6 rad).
    pub motor_stiffness_nmprad: f64,
    /// Position-motor damping, N m s/rad.
    pub motor_damping_nmsprad: f64,
    /// Per-joint torque limits, N m (Panda data sheet: 87 for joints 1-4, 12 for 5-7).
    pub motor_max_torque_nm: [f64; ARM_DOF],
    /// Peg radius, metres.
    pub peg_radius_m: f64,
    /// Peg length from the flange to its tip, metres.
    pub peg_length_m: f64,
    /// Radius of the fillet on the peg's end edges, metres (the outer size stays
    /// `peg_radius_m` x `peg_length_m`). Without it the sharp edge catches on the seams
    /// between the workpiece's convex pieces.
    pub peg_edge_radius_m: f64,
    /// Peg mass, kg (a 10 mm x 100 mm steel pin: 0.06).
    pub peg_mass_kg: f64,
    /// Peg Coulomb friction coefficient.
    pub peg_friction: f64,
    /// How the arm looks.
    pub appearance: Appearance,
    /// How the peg looks.
    pub peg_appearance: Appearance,
}

impl Default for PandaParams {
    fn default() -> Self {
        let model = ArmModel::panda();
        Self {
            base_position_m: [0.0; 3],
            base_yaw_rad: 0.0,
            initial_joint_positions_rad: ArmModel::ready_posture().into(),
            motor_stiffness_nmprad: 2000.0,
            motor_damping_nmsprad: 100.0,
            motor_max_torque_nm: model.limits.map(|l| l.torque_nm),
            peg_radius_m: 0.005,
            peg_length_m: 0.1,
            peg_edge_radius_m: 0.0005,
            peg_mass_kg: 0.06,
            peg_friction: 0.2,
            appearance: Appearance {
                color: [0.92, 0.92, 0.9],
                specular: 0.3,
                ..Appearance::default()
            },
            peg_appearance: Appearance {
                color: [0.55, 0.56, 0.6],
                specular: 0.8,
                ..Appearance::default()
            },
        }
    }
}

impl PandaParams {
    /// `world_from_base` from [`PandaParams::base_position_m`] and
    /// [`PandaParams::base_yaw_rad`].
    pub fn base_pose(&self) -> Isometry3<f64> {
        Isometry3::new(
            Vector3::from(self.base_position_m),
            Vector3::z() * self.base_yaw_rad,
        )
    }

    /// `flange_from_tip`: the peg tip frame (z along the peg, towards the tip).
    pub fn flange_from_tip(&self) -> Isometry3<f64> {
        Isometry3::translation(0.0, 0.0, self.peg_length_m)
    }
}

/// A force and a torque.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, N.
    pub force_n: Vector3<f64>,
    /// Torque, N m.
    pub torque_nm: Vector3<f64>,
}

/// A spawned arm: handles into the world plus the fixed geometry the sensors need. Holds no
/// dynamic state of its own (everything that moves lives in the world), so a world snapshot
/// plus this (serde) value resumes exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Panda {
    /// `world_from_base`.
    pub world_from_base: Isometry3<f64>,
    /// The base body (`panda_link0`, fixed).
    pub base_body: RigidBodyHandle,
    /// Bodies of links 1-7, the child links of joints 1-7.
    pub joint_bodies: [RigidBodyHandle; ARM_DOF],
    /// The flange body (`panda_link8`).
    pub flange_body: RigidBodyHandle,
    /// The peg body.
    pub peg_body: RigidBodyHandle,
    /// The peg's collider.
    pub peg_collider: ColliderHandle,
    /// The fixed joint from the flange (body 1) to the peg (body 2): the wrist sensor.
    pub peg_joint: ImpulseJointHandle,
    /// Every collider of the arm (links and peg).
    pub colliders: Vec<ColliderHandle>,
    /// `flange_from_tip`.
    pub flange_from_tip: Isometry3<f64>,
    /// `flange_from_peg`: the peg body's frame (its centre).
    pub flange_from_peg: Isometry3<f64>,
    /// Motor stiffness, N m/rad.
    pub stiffness_nmprad: f64,
    /// Motor damping, N m s/rad.
    pub damping_nmsprad: f64,
}

impl Panda {
    /// Loads the arm from `urdf_xml` (the text of `assets/robots/panda.urdf`; the caller
    /// reads the file) with its base at `world_from_base`, sets the joints to
    /// `params.initial_joint_positions_rad`, attaches the peg and tags every collider
    /// `{name}/{link}` ([`SemanticClass::Robot`], robot `robot_index`). The motors hold the
    /// initial posture until [`Panda::set_joint_targets`] says otherwise.
    pub fn spawn(
        world: &mut SimWorld,
        name: &str,
        robot_index: usize,
        urdf_xml: &str,
        world_from_base: Isometry3<f64>,
        params: &PandaParams,
    ) -> Result<Self, SimError> {
        let options = UrdfLoaderOptions {
            make_roots_fixed: true,
            squeeze_empty_fixed_links: false,
            rigid_body_blueprint: RigidBodyBuilder::dynamic()
                .gravity_scale(0.0)
                .can_sleep(false),
            collider_blueprint: ColliderBuilder::default().density(0.0).collision_groups(
                InteractionGroups::new(ARM_GROUP, Group::ALL, InteractionTestMode::And),
            ),
            ..UrdfLoaderOptions::default()
        };
        let (mut robot, urdf) = UrdfRobot::from_str(urdf_xml, options, Path::new("."))
            .map_err(|e| SimError::Shape(format!("cannot load the arm's URDF: {e}")))?;
        // The links in URDF order, by name: the loader keeps them, but do not rely on it.
        let mut order = [usize::MAX; ARM_DOF + 2];
        for (k, link) in robot.links.iter().enumerate() {
            let urdf_name = urdf
                .links
                .get(link.urdf_link_index)
                .map(|l| l.name.as_str())
                .unwrap_or_default();
            if let Some(slot) = LINK_NAMES.iter().position(|n| *n == urdf_name) {
                order[slot] = k;
            }
        }
        if let Some(missing) = order.iter().position(|k| *k == usize::MAX) {
            return Err(SimError::Shape(format!(
                "the arm's URDF has no link '{}'",
                LINK_NAMES[missing]
            )));
        }
        robot.append_transform(&to_pose(&world_from_base));
        let handles = {
            let physics = &mut world.physics;
            robot.insert_using_multibody_joints(
                &mut physics.bodies,
                &mut physics.colliders,
                &mut physics.multibody_joints,
                UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
            )
        };
        let body_of = |slot: usize| handles.links[order[slot]].body;
        let base_body = body_of(0);
        let joint_bodies: [RigidBodyHandle; ARM_DOF] = std::array::from_fn(|i| body_of(i + 1));
        let flange_body = body_of(ARM_DOF + 1);

        let mut colliders = Vec::new();
        for (slot, link_name) in LINK_NAMES.iter().enumerate() {
            for c in &handles.links[order[slot]].colliders {
                world.tag_collider(
                    c.handle,
                    format!("{name}/{link_name}"),
                    SemanticClass::Robot,
                    params.appearance,
                    Some(robot_index),
                );
                colliders.push(c.handle);
            }
        }

        let flange_from_tip = params.flange_from_tip();
        let flange_from_peg = Isometry3::translation(0.0, 0.0, 0.5 * params.peg_length_m);
        let mut panda = Self {
            world_from_base,
            base_body,
            joint_bodies,
            flange_body,
            peg_body: RigidBodyHandle::invalid(),
            peg_collider: ColliderHandle::invalid(),
            peg_joint: ImpulseJointHandle::invalid(),
            colliders,
            flange_from_tip,
            flange_from_peg,
            stiffness_nmprad: params.motor_stiffness_nmprad,
            damping_nmsprad: params.motor_damping_nmsprad,
        };

        // Motors: ForceBased, torque-limited, holding the initial posture.
        for (i, body) in joint_bodies.iter().enumerate() {
            if let Some(joint) = joint_data_mut(world, *body) {
                joint.set_motor_model(JointAxis::AngX, MotorModel::ForceBased);
                joint.set_motor_max_force(JointAxis::AngX, params.motor_max_torque_nm[i] as f32);
            }
        }
        let q0 = JointVector::from(params.initial_joint_positions_rad);
        panda.set_joint_positions(world, &params.initial_joint_positions_rad)?;
        panda.set_joint_targets(world, &q0.into(), &[0.0; ARM_DOF]);

        // The peg, at its place on the flange.
        let world_from_flange = world
            .body_pose(flange_body)
            .ok_or_else(|| SimError::Shape("the arm has no flange body".into()))?;
        let peg_body = world.physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(to_pose(&(world_from_flange * flange_from_peg)))
                .gravity_scale(0.0)
                .can_sleep(false),
        );
        // Rounded edges: the fillet keeps the contact normals on the plate's internal
        // seams (between its convex pieces) vertical, so the peg slides instead of snagging.
        let fillet = params.peg_edge_radius_m.clamp(
            0.0,
            0.5 * params.peg_radius_m.min(0.5 * params.peg_length_m),
        );
        let peg_shape = ColliderBuilder::new(SharedShape::round_cylinder(
            (0.5 * params.peg_length_m - fillet) as f32,
            (params.peg_radius_m - fillet) as f32,
            fillet as f32,
        ))
        // rapier's cylinders stand on local +Y; the peg runs along the flange's +Z.
        .rotation(rapier3d::math::Vector::new(
            std::f32::consts::FRAC_PI_2,
            0.0,
            0.0,
        ))
        .mass(params.peg_mass_kg as f32)
        .friction(params.peg_friction as f32)
        .collision_groups(InteractionGroups::new(
            PEG_GROUP,
            Group::ALL.difference(ARM_GROUP),
            InteractionTestMode::And,
        ));
        let peg_collider = world.insert_tagged(
            peg_shape,
            peg_body,
            format!("{name}/peg"),
            SemanticClass::Robot,
            params.peg_appearance,
            Some(robot_index),
        );
        let joint = FixedJointBuilder::new()
            .local_frame1(rapier3d::math::Pose::IDENTITY)
            .local_frame2(to_pose(&flange_from_peg.inverse()))
            .contacts_enabled(false);
        let peg_joint = world
            .physics
            .insert_impulse_joint(flange_body, peg_body, joint);
        panda.peg_body = peg_body;
        panda.peg_collider = peg_collider;
        panda.peg_joint = peg_joint;
        panda.colliders.push(peg_collider);
        Ok(panda)
    }

    /// Sets the position motors' targets: angles `q` (rad) and feed-forward rates `qd`
    /// (rad/s), with the stiffness and damping given at spawn.
    pub fn set_joint_targets(&self, world: &mut SimWorld, q: &[f64; ARM_DOF], qd: &[f64; ARM_DOF]) {
        self.set_joint_targets_with_gains(
            world,
            q,
            qd,
            self.stiffness_nmprad,
            self.damping_nmsprad,
        );
    }

    /// [`Panda::set_joint_targets`] with explicit motor gains (N m/rad, N m s/rad).
    pub fn set_joint_targets_with_gains(
        &self,
        world: &mut SimWorld,
        q: &[f64; ARM_DOF],
        qd: &[f64; ARM_DOF],
        stiffness: f64,
        damping: f64,
    ) {
        for (i, body) in self.joint_bodies.iter().enumerate() {
            if let Some(joint) = joint_data_mut(world, *body) {
                joint.set_motor(
                    JointAxis::AngX,
                    q[i] as f32,
                    qd[i] as f32,
                    stiffness as f32,
                    damping as f32,
                );
            }
        }
    }

    /// Joint angles, radians (the multibody's joint coordinates: exact encoders).
    pub fn joint_positions(&self, world: &SimWorld) -> [f64; ARM_DOF] {
        self.joint_bodies.map(|body| {
            link_of(world, body).map_or(f64::NAN, |link| f64::from(link.joint.coords()[3]))
        })
    }

    /// Joint rates, rad/s.
    pub fn joint_velocities(&self, world: &SimWorld) -> [f64; ARM_DOF] {
        let mbs = &world.physics.multibody_joints;
        self.joint_bodies.map(|body| {
            let Some(id) = mbs.rigid_body_link(body) else {
                return f64::NAN;
            };
            let Some(mb) = mbs.get_multibody(id.multibody) else {
                return f64::NAN;
            };
            mb.link(id.id)
                .map(|link| mb.joint_velocity(link))
                .and_then(|v| v.get(0).copied())
                .map_or(f64::NAN, f64::from)
        })
    }

    /// Teleports the arm to joint angles `q` (rad) at rest, the peg with it (if spawned).
    /// For initial conditions and tests, not for control: it bypasses the dynamics.
    pub fn set_joint_positions(
        &self,
        world: &mut SimWorld,
        q: &[f64; ARM_DOF],
    ) -> Result<(), SimError> {
        let physics = &mut world.physics;
        let mb_index = physics
            .multibody_joints
            .rigid_body_link(self.joint_bodies[0])
            .map(|id| id.multibody)
            .ok_or_else(|| SimError::Shape("the arm is not a multibody".into()))?;
        let links: Vec<usize> = self
            .joint_bodies
            .iter()
            .filter_map(|b| physics.multibody_joints.rigid_body_link(*b).map(|id| id.id))
            .collect();
        let mb = physics
            .multibody_joints
            .get_multibody_mut(mb_index)
            .ok_or_else(|| SimError::Shape("the arm's multibody is gone".into()))?;
        // Settle the root type first: before the first step a fixed-root multibody still
        // counts the six dofs of a free root (measured), and dof indices shift after.
        mb.forward_kinematics(&physics.bodies, true);
        let mut disp = vec![0.0f32; mb.ndofs()];
        for (i, link_id) in links.iter().enumerate() {
            let Some(link) = mb.link(*link_id) else {
                continue;
            };
            let current = link.joint.coords()[3];
            if let Some(slot) = disp.get_mut(link.assembly_id()) {
                *slot = q[i] as f32 - current;
            }
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(&physics.bodies, false);
        mb.update_rigid_bodies(&mut physics.bodies, true);
        for body in self.joint_bodies.iter().chain([&self.flange_body]) {
            if let Some(b) = physics.bodies.get_mut(*body) {
                b.set_linvel(rapier3d::math::Vector::ZERO, true);
                b.set_angvel(rapier3d::math::Vector::ZERO, true);
            }
        }
        if self.peg_body != RigidBodyHandle::invalid() {
            let flange = physics.bodies.get(self.flange_body).map(|b| *b.position());
            if let (Some(flange), Some(peg)) = (flange, physics.bodies.get_mut(self.peg_body)) {
                peg.set_position(flange * to_pose(&self.flange_from_peg), true);
                peg.set_linvel(rapier3d::math::Vector::ZERO, true);
                peg.set_angvel(rapier3d::math::Vector::ZERO, true);
            }
        }
        Ok(())
    }

    /// `world_from_link` of `panda_link{index}` (0 = base .. 8 = flange), from rapier.
    pub fn link_pose_world(&self, world: &SimWorld, index: usize) -> Option<Isometry3<f64>> {
        let body = match index {
            0 => self.base_body,
            i if i <= ARM_DOF => self.joint_bodies[i - 1],
            i if i == ARM_DOF + 1 => self.flange_body,
            _ => return None,
        };
        world.body_pose(body)
    }

    /// `base_from_flange`, measured (rapier's flange body pose).
    pub fn flange_pose(&self, world: &SimWorld) -> Isometry3<f64> {
        let world_from_flange = world
            .body_pose(self.flange_body)
            .unwrap_or(self.world_from_base);
        self.world_from_base.inverse() * world_from_flange
    }

    /// `base_from_tip` of the peg as it really is (from the peg body, which the fixed
    /// joint holds at the flange up to the joint's compliance).
    pub fn peg_tip_pose(&self, world: &SimWorld) -> Isometry3<f64> {
        self.world_from_base.inverse() * self.peg_tip_pose_world(world)
    }

    /// `world_from_tip` of the peg.
    pub fn peg_tip_pose_world(&self, world: &SimWorld) -> Isometry3<f64> {
        let world_from_peg = world
            .body_pose(self.peg_body)
            .unwrap_or(self.world_from_base);
        world_from_peg * self.flange_from_peg.inverse() * self.flange_from_tip
    }

    /// The wrist force/torque sensor: the wrench the environment exerts on the peg (and
    /// through it on the flange), base frame, torque about the flange origin. From the
    /// fixed joint's impulses of the last substep, `impulse * num_solver_iterations / dt`
    /// (measured), and half that for the angular rows (checked against applied forces).
    /// Includes the peg's inertial forces (`-m a`), no weight (tared).
    pub fn wrist_wrench(&self, world: &SimWorld) -> Wrench {
        let params = &world.physics.integration_parameters;
        let scale = params.num_solver_iterations as f64 / f64::from(params.dt).max(1e-12);
        let Some(joint) = world.physics.impulse_joints.get(self.peg_joint) else {
            return Wrench::default();
        };
        let imp = joint.impulses;
        // The joint's impulses are along the axes of its first frame (the flange frame) and
        // act on the flange; what the flange receives is what the peg passes on from the
        // environment.
        let lin = Vector3::new(imp[0] as f64, imp[1] as f64, imp[2] as f64) * scale;
        // The angular rows of rapier's fixed joint carry twice the torque (their error is
        // a half-angle); measured in tests/panda.rs at two lever arms: ratio 2.00.
        let ang = Vector3::new(imp[3] as f64, imp[4] as f64, imp[5] as f64) * (0.5 * scale);
        let base_from_flange = self.flange_pose(world);
        Wrench {
            force_n: base_from_flange.rotation * lin,
            torque_nm: base_from_flange.rotation * ang,
        }
    }

    /// Sum of the contact forces on the peg, base frame, N: every contact pair of the peg's
    /// collider, `total_impulse / dt`, signed so the result is the force on the peg.
    pub fn peg_contact_force(&self, world: &SimWorld) -> Vector3<f64> {
        let dt = f64::from(world.physics.integration_parameters.dt).max(1e-12);
        let mut total = Vector3::zeros();
        for pair in world.physics.contact_pairs_with(self.peg_collider) {
            let impulse = from_vec3(pair.total_impulse());
            // The normal points from collider 1 to collider 2 and pushes collider 2.
            if pair.collider2 == self.peg_collider {
                total += impulse;
            } else {
                total -= impulse;
            }
        }
        self.world_from_base.inverse().rotation * (total / dt)
    }

    /// The arm's kinematic model in the control crate (the same DH chain as the URDF).
    pub fn model() -> ArmModel {
        ArmModel::panda()
    }
}

/// The multibody link whose body is `body`.
fn link_of(world: &SimWorld, body: RigidBodyHandle) -> Option<&rapier3d::prelude::MultibodyLink> {
    let mbs = &world.physics.multibody_joints;
    let id = mbs.rigid_body_link(body)?;
    mbs.get_multibody(id.multibody)?.link(id.id)
}

/// The joint description of the multibody link whose body is `body`.
fn joint_data_mut(
    world: &mut SimWorld,
    body: RigidBodyHandle,
) -> Option<&mut rapier3d::prelude::GenericJoint> {
    let mbs = &mut world.physics.multibody_joints;
    let id = mbs.rigid_body_link(body)?;
    let (multibody, link_id) = (id.multibody, id.id);
    let link = mbs.get_multibody_mut(multibody)?.link_mut(link_id)?;
    Some(&mut link.joint.data)
}
