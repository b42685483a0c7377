//! The three-wheeled differential-drive robot of the seeds (binary-segnet-mobile-robot.txt,
//! Figure 14): a box chassis, two motorised wheels on revolute joints and one passive
//! frictionless ball caster at the back.
//!
//! Actuators: each wheel joint has a velocity motor (`MotorModel::ForceBased`; rapier's
//! default acceleration-based model stalls wheels well below the target). Sensors: wheel
//! encoders, unwrapped joint angles read from the relative rotation of wheel and chassis.
//!
//! Frames: the chassis frame has +X forward, +Y left, +Z up; its origin is the chassis
//! centre. Wheels turn about the chassis +Y axis; a positive wheel speed drives forward.

use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::prelude::{
    CoefficientCombineRule, ColliderBuilder, ColliderHandle, ImpulseJointHandle, JointAxis,
    MotorModel, RevoluteJointBuilder, RigidBodyBuilder, RigidBodyHandle,
};
use roboloop_control::{DiffDriveGeometry, Pose2, WheelCommand, WheelEncoders};
use serde::{Deserialize, Serialize};

use crate::appearance::{Appearance, SemanticClass};
use crate::convert::yaw_of;
use crate::world::SimWorld;

/// Physical parameters of the robot. Lengths in metres, masses in kilograms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DiffDriveParams {
    /// Chassis half extents (x forward, y left, z up), metres.
    pub chassis_half_extents_m: [f64; 3],
    /// Chassis mass, kg.
    pub chassis_mass_kg: f64,
    /// Wheel radius, metres.
    pub wheel_radius_m: f64,
    /// Mass of one wheel, kg.
    pub wheel_mass_kg: f64,
    /// Distance between the wheel centres, metres.
    pub track_width_m: f64,
    /// Forward offset of the wheel axle from the chassis centre, metres.
    pub wheel_offset_x_m: f64,
    /// Radius of the ball caster, metres.
    pub caster_radius_m: f64,
    /// Forward offset of the caster from the chassis centre (negative: behind), metres.
    pub caster_offset_x_m: f64,
    /// Gap between the chassis bottom and the wheel axle height, metres.
    pub chassis_clearance_m: f64,
    /// Largest torque of one wheel motor, N m.
    pub motor_max_torque_nm: f64,
    /// Velocity-motor gain (rapier's `factor` for a ForceBased motor), N m s/rad.
    pub motor_gain: f64,
    /// Largest wheel speed, rad/s.
    pub max_wheel_speed_radps: f64,
    /// Largest commanded wheel acceleration (command ramp), rad/s^2.
    pub max_wheel_accel_radps2: f64,
    /// Wheel-floor friction coefficient.
    pub wheel_friction: f64,
    /// How the chassis looks.
    pub appearance: Appearance,
}

impl Default for DiffDriveParams {
    fn default() -> Self {
        Self {
            chassis_half_extents_m: [0.15, 0.08, 0.04],
            chassis_mass_kg: 3.0,
            wheel_radius_m: 0.05,
            wheel_mass_kg: 0.2,
            track_width_m: 0.26,
            wheel_offset_x_m: 0.05,
            caster_radius_m: 0.025,
            caster_offset_x_m: -0.11,
            chassis_clearance_m: 0.02,
            motor_max_torque_nm: 5.0,
            motor_gain: 20.0,
            max_wheel_speed_radps: 15.0,
            max_wheel_accel_radps2: 20.0,
            wheel_friction: 1.0,
            appearance: Appearance {
                color: [0.15, 0.35, 0.8],
                ..Appearance::default()
            },
        }
    }
}

impl DiffDriveParams {
    /// The kinematic geometry the controllers need.
    pub fn geometry(&self) -> DiffDriveGeometry {
        DiffDriveGeometry {
            wheel_radius_m: self.wheel_radius_m,
            track_width_m: self.track_width_m,
            max_wheel_speed_radps: self.max_wheel_speed_radps,
        }
    }

    /// Height of the chassis centre above the floor when resting, metres.
    pub fn chassis_height_m(&self) -> f64 {
        self.wheel_radius_m + self.chassis_clearance_m
    }
}

/// One wheel's encoder: the last wrapped joint angle and the unwrapped total.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Encoder {
    last_wrapped_rad: f64,
    total_rad: f64,
}

impl Encoder {
    fn update(&mut self, wrapped: f64) -> f64 {
        let delta = roboloop_control::messages::wrap_angle(wrapped - self.last_wrapped_rad);
        self.last_wrapped_rad = wrapped;
        self.total_rad += delta;
        self.total_rad
    }
}

/// A spawned robot: handles into the world and its encoder state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiffDriveRobot {
    /// The chassis body.
    pub chassis: RigidBodyHandle,
    /// Left and right wheel bodies.
    pub wheels: [RigidBodyHandle; 2],
    /// Left and right wheel joints.
    pub joints: [ImpulseJointHandle; 2],
    /// Every collider of the robot (chassis, caster, wheels).
    pub colliders: Vec<ColliderHandle>,
    /// Kinematic geometry.
    pub geometry: DiffDriveGeometry,
    encoders: [Encoder; 2],
}

impl DiffDriveRobot {
    /// Builds the robot resting on the floor at `start`.
    pub fn spawn(
        world: &mut SimWorld,
        params: &DiffDriveParams,
        name: &str,
        robot_index: usize,
        start: Pose2,
    ) -> Self {
        let p = params;
        let [hx, hy, hz] = p.chassis_half_extents_m.map(|v| v as f32);
        let chassis_z = p.chassis_height_m() as f32;
        let yaw = Rotation::from_rotation_z(start.yaw as f32);
        let origin = Vector::new(start.x as f32, start.y as f32, chassis_z);
        let chassis = world
            .physics
            .insert_body(RigidBodyBuilder::dynamic().pose(Pose::from_parts(origin, yaw)));
        let chassis_collider = ColliderBuilder::cuboid(hx, hy, hz).mass(p.chassis_mass_kg as f32);
        let mut colliders = vec![world.insert_tagged(
            chassis_collider,
            chassis,
            format!("{name}/chassis"),
            SemanticClass::Robot,
            p.appearance,
            Some(robot_index),
        )];
        let caster_r = p.caster_radius_m as f32;
        let caster = ColliderBuilder::ball(caster_r)
            .translation(Vector::new(
                p.caster_offset_x_m as f32,
                0.0,
                caster_r - chassis_z,
            ))
            .mass(0.05)
            .friction(0.0)
            .friction_combine_rule(CoefficientCombineRule::Min);
        colliders.push(world.insert_tagged(
            caster,
            chassis,
            format!("{name}/caster"),
            SemanticClass::Robot,
            Appearance::default(),
            Some(robot_index),
        ));

        let wheel_r = p.wheel_radius_m as f32;
        let mut wheels = [chassis; 2];
        let mut joints = [ImpulseJointHandle::invalid(); 2];
        for (i, side) in [(0, 1.0f32), (1, -1.0f32)] {
            let anchor = Vector::new(
                p.wheel_offset_x_m as f32,
                side * 0.5 * p.track_width_m as f32,
                wheel_r - chassis_z,
            );
            let wheel_pose = Pose::from_parts(origin + yaw * anchor, yaw);
            let wheel = world
                .physics
                .insert_body(RigidBodyBuilder::dynamic().pose(wheel_pose));
            let label = if i == 0 { "left" } else { "right" };
            colliders.push(
                world.insert_tagged(
                    ColliderBuilder::ball(wheel_r)
                        .mass(p.wheel_mass_kg as f32)
                        .friction(p.wheel_friction as f32),
                    wheel,
                    format!("{name}/{label}_wheel"),
                    SemanticClass::Robot,
                    Appearance {
                        color: [0.05, 0.05, 0.05],
                        ..Appearance::default()
                    },
                    Some(robot_index),
                ),
            );
            let joint = RevoluteJointBuilder::new(Vector::Y)
                .local_anchor1(anchor)
                .local_anchor2(Vector::ZERO)
                .contacts_enabled(false)
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(0.0, p.motor_gain as f32)
                .motor_max_force(p.motor_max_torque_nm as f32);
            joints[i] = world.physics.insert_impulse_joint(chassis, wheel, joint);
            wheels[i] = wheel;
        }
        Self {
            chassis,
            wheels,
            joints,
            colliders,
            geometry: p.geometry(),
            encoders: [Encoder::default(); 2],
        }
    }

    /// Sets the wheel motors' target speeds, rad/s.
    pub fn set_wheel_speeds(&self, world: &mut SimWorld, cmd: WheelCommand, gain: f64) {
        for (joint, speed) in self.joints.iter().zip([cmd.left_radps, cmd.right_radps]) {
            if let Some(j) = world.physics.impulse_joints.get_mut(*joint, true) {
                j.data
                    .set_motor_velocity(JointAxis::AngX, speed as f32, gain as f32);
            }
        }
    }

    /// Reads the encoders: unwrapped wheel angles since spawn, radians. Call at least
    /// every half wheel turn (every physics step is the norm) so unwrapping stays exact.
    pub fn read_encoders(&mut self, world: &SimWorld) -> WheelEncoders {
        let bodies = &world.physics.bodies;
        let chassis_rot = *bodies[self.chassis].rotation();
        let mut out = [0.0; 2];
        for i in 0..2 {
            let relative = chassis_rot.inverse() * *bodies[self.wheels[i]].rotation();
            // A rotation about the chassis Y axis: (0, sin(a/2), 0, cos(a/2)).
            let wrapped = 2.0 * (relative.y as f64).atan2(relative.w as f64);
            out[i] = self.encoders[i].update(wrapped);
        }
        WheelEncoders {
            left_rad: out[0],
            right_rad: out[1],
        }
    }

    /// Ground-truth planar pose of the chassis.
    pub fn pose2(&self, world: &SimWorld) -> Pose2 {
        let pose = world.physics.bodies[self.chassis].position();
        Pose2::new(
            pose.translation.x as f64,
            pose.translation.y as f64,
            yaw_of(pose.rotation),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::PhysicsSettings;
    use roboloop_control::VelocityCommand;

    fn robot_world() -> (SimWorld, DiffDriveRobot, DiffDriveParams) {
        let mut world = SimWorld::new(&PhysicsSettings::default());
        world.add_ground([10.0, 10.0], Appearance::default(), 0.8);
        let params = DiffDriveParams::default();
        let robot = DiffDriveRobot::spawn(&mut world, &params, "rover", 0, Pose2::default());
        (world, robot, params)
    }

    /// Drive a commanded straight line: the robot travels v*t within 5 % and the encoders
    /// agree with the ground truth within 1 %.
    #[test]
    fn drives_straight_at_the_commanded_speed() {
        let (mut world, mut robot, params) = robot_world();
        let cmd = params.geometry().wheel_command(VelocityCommand {
            linear_mps: 0.3,
            angular_radps: 0.0,
        });
        let mut ramp = roboloop_control::WheelRamp::default();
        for _ in 0..3 * 240 {
            let ramped = ramp.update(cmd, params.max_wheel_accel_radps2, 1.0 / 240.0);
            robot.set_wheel_speeds(&mut world, ramped, params.motor_gain);
            world.step();
            robot.read_encoders(&world);
        }
        let pose = robot.pose2(&world);
        // The ramp to 6 rad/s takes 0.3 s, costing 0.045 m against a step start.
        assert!((pose.x - 0.855).abs() < 0.04, "x = {}", pose.x);
        assert!(pose.y.abs() < 0.01 && pose.yaw.abs() < 0.02, "{pose:?}");
        let enc = robot.read_encoders(&world);
        let rolled = 0.5 * (enc.left_rad + enc.right_rad) * params.wheel_radius_m;
        assert!(
            (rolled - pose.x).abs() < 0.01 * pose.x,
            "{rolled} vs {}",
            pose.x
        );
    }

    #[test]
    fn opposite_wheel_speeds_turn_left_on_the_spot() {
        let (mut world, robot, params) = robot_world();
        let cmd = params.geometry().wheel_command(VelocityCommand {
            linear_mps: 0.0,
            angular_radps: 1.0,
        });
        for _ in 0..240 {
            robot.set_wheel_speeds(&mut world, cmd, params.motor_gain);
            world.step();
        }
        let pose = robot.pose2(&world);
        assert!(pose.yaw > 0.8 && pose.yaw < 1.1, "yaw = {}", pose.yaw);
        assert!(pose.x.hypot(pose.y) < 0.05, "{pose:?}");
    }
}
