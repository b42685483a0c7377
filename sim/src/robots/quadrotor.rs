//! A quadrotor in X configuration: one rigid body, four rotors with first-order motor lag,
//! thrust and drag torque proportional to the squared rotor speed, and linear body drag.
//!
//! # Frames
//! - World: roboloop's world frame, X east, Y north, Z up (the same frame as
//!   `roboloop_control::px4`, so no conversion is needed; PX4's NED appears only in that
//!   module's offboard messages).
//! - Body: FLU, X forward, Y left, Z up, origin at the centre of mass (the geometric centre:
//!   the model is symmetric). Rotors sit in the body XY plane.
//! - [`Quadrotor::state`] returns `roboloop_control::px4::VehicleState`: position and
//!   velocity of the centre of mass in the world frame, attitude `world_from_body`, and the
//!   body angular rate in the **body** frame (rapier stores the angular velocity in the world
//!   frame; it is rotated by `R^T` here, like a gyro would measure it).
//!
//! # Rotors
//! Order and spin are PX4's quad X and come from [`roboloop_control::px4::quad_x`], the same
//! function the control crate's [`Mixer`] is built from: 1 front-right CCW, 2 rear-left
//! CCW, 3 front-left CW, 4 rear-right CW (0-based indices 0..3 here). A rotor spinning
//! counter-clockwise seen from above pushes the body clockwise (`yaw_sign = -1`).
//!
//! Per physics step, [`Quadrotor::apply`]:
//! 1. clamps each command to [0, 1] (NaN counts as 0);
//! 2. maps it to a rotor-speed setpoint with PX4's thrust model (`THR_MDL_FAC` = `f`):
//!    steady thrust `= T_max ((1 - f) u + f u^2)`, i.e. `w_sp = w_max sqrt((1 - f) u + f u^2)`.
//!    With `f = 0` (the default, as PX4's default) thrust is linear in the command, which is
//!    what PX4's allocation assumes;
//! 3. advances the first-order motor lag exactly: `w += (w_sp - w) (1 - exp(-dt / tau))`;
//! 4. resets rapier's user forces and torques (rapier keeps them until reset) and applies
//!    rotor thrusts `k_f w^2` along body +Z at the rotor positions, yaw drag torques
//!    `yaw_sign k_m w^2` about body +Z, and the body drag `-R diag(c) R^T v`.
//!    The rotor forces are summed into one force and one torque about the centre of mass in
//!    f64 before they are handed to rapier (`add_force` + `add_torque`). That is exactly
//!    `add_force_at_point` per rotor, without the f32 cancellation of `point - com` far
//!    from the origin.
//!
//! # Inertia
//! Computed from the geometry ([`QuadrotorParams::inertia_kgm2`]): a solid box body, four
//! thin uniform rods (the arms) from the centre to the rotors, and four point masses (motor
//! and propeller) at the rotor positions. The X is symmetric, so the inertia is diagonal
//! with `Ixx = Iyy`.
//!
//! Not modelled: blade flapping, rotor induced drag, ground effect, battery sag, motor
//! saturation dynamics beyond `w_max`.

use nalgebra::{Isometry3, Vector3};
use rapier3d::math::Vector;
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, MassProperties, RigidBodyBuilder, RigidBodyHandle, SharedShape,
};
use roboloop_control::px4::{Mixer, Rotor, VehicleState, quad_x};
use serde::{Deserialize, Serialize};

use crate::appearance::{Appearance, SemanticClass};
use crate::convert::{from_quat, from_vec3, to_pose, to_vec3};
use crate::world::SimWorld;

/// Physical parameters of the quadrotor. SI units: metres, kilograms, seconds, radians.
///
/// The defaults are a 1.5 kg, 0.25 m-arm X frame (close to a 3DR Iris) that hovers at
/// 49 % command, so PX4's default gains (tuned for such vehicles) fly it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadrotorParams {
    /// Mass of the central body (frame plate, battery, electronics), kg (0.9).
    pub body_mass_kg: f64,
    /// Half extents of the central body box (x forward, y left, z up), m (0.09, 0.09, 0.04).
    pub body_half_extents_m: [f64; 3],
    /// Mass of one arm, a thin uniform rod from the centre to a rotor, kg (0.05).
    pub arm_mass_kg: f64,
    /// Distance from the centre to each rotor axis, m (0.25).
    pub arm_length_m: f64,
    /// Mass of one motor with its propeller, a point mass at the rotor position, kg (0.1).
    pub motor_mass_kg: f64,
    /// Propeller radius, m (0.12): only the size of the rotor-disc colliders.
    pub propeller_radius_m: f64,
    /// First-order lag time constant from rotor-speed setpoint to rotor speed, s (0.02).
    pub motor_time_constant_s: f64,
    /// Rotor speed at full command, rad/s (1000).
    pub max_rotor_speed_radps: f64,
    /// Thrust coefficient `k_f`: thrust = `k_f w^2`, N/(rad/s)^2 (7.5e-6: 7.5 N per rotor at
    /// full speed).
    pub thrust_coefficient: f64,
    /// Drag-torque coefficient `k_m`: reaction torque = `k_m w^2`, N m/(rad/s)^2 (1.2e-7,
    /// a torque-to-thrust ratio of 0.016 m).
    pub torque_coefficient: f64,
    /// PX4's `THR_MDL_FAC`: 0 makes thrust linear in the command (an ESC with a thrust
    /// curve), 1 makes rotor speed linear in it (thrust quadratic). Default 0.
    pub thrust_model_factor: f64,
    /// Linear body drag coefficients along body x, y, z, N/(m/s) (0.25, 0.25, 0.35).
    pub linear_drag_nspm: [f64; 3],
    /// How the body looks.
    pub appearance: Appearance,
}

impl Default for QuadrotorParams {
    fn default() -> Self {
        Self {
            body_mass_kg: 0.9,
            body_half_extents_m: [0.09, 0.09, 0.04],
            arm_mass_kg: 0.05,
            arm_length_m: 0.25,
            motor_mass_kg: 0.1,
            propeller_radius_m: 0.12,
            motor_time_constant_s: 0.02,
            max_rotor_speed_radps: 1000.0,
            thrust_coefficient: 7.5e-6,
            torque_coefficient: 1.2e-7,
            thrust_model_factor: 0.0,
            linear_drag_nspm: [0.25, 0.25, 0.35],
            appearance: Appearance {
                color: [0.12, 0.12, 0.14],
                secondary_color: [0.3, 0.3, 0.32],
                specular: 0.4,
                ..Appearance::default()
            },
        }
    }
}

impl QuadrotorParams {
    /// Total mass: body, four arms and four motors, kg.
    pub fn mass_kg(&self) -> f64 {
        self.body_mass_kg + 4.0 * (self.arm_mass_kg + self.motor_mass_kg)
    }

    /// Principal moments of inertia about the centre of mass (body x, y, z), kg m^2.
    ///
    /// Body box `m (b^2 + c^2) / 12` (full extents); each arm a rod of length `L` from the
    /// centre along a diagonal, `m L^2 / 3` about Z and `m L^2 / 6` about X and Y (the rod
    /// is at 45 degrees to both); each motor a point mass at `(+-L/sqrt2, +-L/sqrt2, 0)`,
    /// `m L^2 / 2` about X and Y, `m L^2` about Z. Defaults: (0.0175, 0.0175, 0.0340).
    pub fn inertia_kgm2(&self) -> [f64; 3] {
        let [hx, hy, hz] = self.body_half_extents_m.map(|h| 2.0 * h);
        let m = self.body_mass_kg;
        let l2 = self.arm_length_m * self.arm_length_m;
        let arms_xy = 4.0 * self.arm_mass_kg * l2 / 6.0;
        let arms_z = 4.0 * self.arm_mass_kg * l2 / 3.0;
        let motors_xy = 4.0 * self.motor_mass_kg * l2 / 2.0;
        let motors_z = 4.0 * self.motor_mass_kg * l2;
        [
            m * (hy * hy + hz * hz) / 12.0 + arms_xy + motors_xy,
            m * (hx * hx + hz * hz) / 12.0 + arms_xy + motors_xy,
            m * (hx * hx + hy * hy) / 12.0 + arms_z + motors_z,
        ]
    }

    /// Thrust of one rotor at full speed, N.
    pub fn max_thrust_per_rotor_n(&self) -> f64 {
        self.thrust_coefficient * self.max_rotor_speed_radps.powi(2)
    }

    /// The normalised collective command (0..1, all four motors alike) whose steady thrust
    /// carries the weight under `gravity_mps2`: what PX4's `MPC_THR_HOVER` should be.
    pub fn hover_command(&self, gravity_mps2: f64) -> f64 {
        let fraction = self.mass_kg() * gravity_mps2 / (4.0 * self.max_thrust_per_rotor_n());
        let f = self.thrust_model_factor.clamp(0.0, 1.0);
        // Solve (1 - f) u + f u^2 = fraction for u in [0, 1].
        if f < 1e-9 {
            fraction
        } else {
            let b = 1.0 - f;
            (-b + (b * b + 4.0 * f * fraction).sqrt()) / (2.0 * f)
        }
    }

    /// Drag-torque-to-thrust ratio `k_m / k_f`, m: the mixer's `yaw_moment_m`.
    pub fn yaw_moment_m(&self) -> f64 {
        if self.thrust_coefficient > 0.0 {
            self.torque_coefficient / self.thrust_coefficient
        } else {
            0.0
        }
    }

    /// The four rotors in PX4's quad-X order (body FLU).
    pub fn rotors(&self) -> [Rotor; 4] {
        quad_x(self.arm_length_m)
    }

    /// The control crate's allocator for this geometry (`None` for a degenerate one).
    pub fn mixer(&self) -> Option<Mixer> {
        Mixer::new(&self.rotors(), self.yaw_moment_m())
    }

    /// Height of the body origin above the ground when resting on it, m.
    pub fn resting_height_m(&self) -> f64 {
        self.body_half_extents_m[2]
    }

    /// Steady rotor speed for a command, rad/s (the thrust model, before the lag).
    pub fn rotor_speed_setpoint_radps(&self, command: f64) -> f64 {
        let u = sanitize_command(command);
        let f = self.thrust_model_factor.clamp(0.0, 1.0);
        let fraction = ((1.0 - f) * u + f * u * u).max(0.0);
        self.max_rotor_speed_radps.max(0.0) * fraction.sqrt()
    }
}

/// A command as the motors take it: NaN and negative values are 0, above 1 is 1.
fn sanitize_command(command: f64) -> f64 {
    if command.is_nan() {
        0.0
    } else {
        command.clamp(0.0, 1.0)
    }
}

/// The motors' dynamic state: what the root crate snapshots with the world.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MotorState {
    /// Rotor speeds, rad/s, PX4 order.
    pub rotor_speed_radps: [f64; 4],
    /// The last commands applied (sanitised to [0, 1]), PX4 order.
    pub command: [f64; 4],
}

/// A spawned quadrotor: handles into the world, its parameters and the motor state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quadrotor {
    /// The rigid body.
    pub body: RigidBodyHandle,
    /// Every collider: the body box first, then the four rotor discs (PX4 order).
    pub colliders: Vec<ColliderHandle>,
    /// The physical parameters it was built with.
    pub params: QuadrotorParams,
    motors: MotorState,
}

impl Quadrotor {
    /// Builds the quadrotor as one dynamic body at `world_from_body` (a pose of its centre
    /// of mass; on the ground use `z = params.resting_height_m()`), motors stopped.
    ///
    /// Colliders, all tagged [`SemanticClass::Robot`] with `robot_index`: `{name}/body`, a
    /// box of `body_half_extents_m` spanning the rotor positions in x and y (so it rests
    /// flat on landing) and carrying all the mass and the computed inertia; and
    /// `{name}/rotor{1..4}`, massless thin discs of `propeller_radius_m` at the rotors.
    pub fn spawn(
        world: &mut SimWorld,
        params: &QuadrotorParams,
        name: &str,
        robot_index: usize,
        world_from_body: Isometry3<f64>,
    ) -> Self {
        let p = params;
        let body = world.physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(to_pose(&world_from_body))
                .can_sleep(false),
        );
        let inertia = p.inertia_kgm2().map(|v| v.max(1e-9) as f32);
        let [_, _, hz] = p.body_half_extents_m;
        let span = p.arm_length_m / std::f64::consts::SQRT_2;
        let [hx, hy] = [
            p.body_half_extents_m[0].max(span),
            p.body_half_extents_m[1].max(span),
        ];
        let body_collider = ColliderBuilder::cuboid(hx as f32, hy as f32, hz as f32)
            .mass_properties(MassProperties::new(
                Vector::ZERO,
                p.mass_kg().max(1e-6) as f32,
                Vector::new(inertia[0], inertia[1], inertia[2]),
            ))
            .friction(0.8);
        let mut colliders = vec![world.insert_tagged(
            body_collider,
            body,
            format!("{name}/body"),
            SemanticClass::Robot,
            p.appearance,
            Some(robot_index),
        )];
        let disc_half_height = 0.005f32;
        for (i, rotor) in p.rotors().iter().enumerate() {
            // rapier's cylinders stand on local +Y; rotate them onto body +Z.
            let disc = ColliderBuilder::new(SharedShape::cylinder(
                disc_half_height,
                p.propeller_radius_m.max(0.01) as f32,
            ))
            .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
            .translation(Vector::new(
                rotor.position_m.x as f32,
                rotor.position_m.y as f32,
                (hz as f32) + disc_half_height,
            ))
            .density(0.0);
            colliders.push(world.insert_tagged(
                disc,
                body,
                format!("{name}/rotor{}", i + 1),
                SemanticClass::Robot,
                Appearance {
                    color: [0.7, 0.7, 0.72],
                    ..Appearance::default()
                },
                Some(robot_index),
            ));
        }
        Self {
            body,
            colliders,
            params: p.clone(),
            motors: MotorState::default(),
        }
    }

    /// The motor state (rotor speeds and last commands).
    pub fn motors(&self) -> &MotorState {
        &self.motors
    }

    /// Replaces the motor state (restoring a snapshot).
    pub fn set_motors(&mut self, motors: MotorState) {
        self.motors = motors;
    }

    /// Current thrust of each rotor, N, PX4 order.
    pub fn rotor_thrusts_n(&self) -> [f64; 4] {
        self.motors
            .rotor_speed_radps
            .map(|w| self.params.thrust_coefficient * w * w)
    }

    /// Advances the motors by `dt_secs` towards `commands` (PX4 order, each in [0, 1]: pass
    /// the control crate's `MotorCommands::commands`) and sets this step's forces on the
    /// body: rotor thrusts, yaw drag torques and body drag (see the module docs). Call once
    /// per physics step, before [`SimWorld::step`].
    ///
    /// Commands are sanitised (NaN -> 0, clamped to [0, 1]); a non-finite or non-positive
    /// `dt_secs` leaves the rotor speeds as they are. A missing body is ignored. Nothing here
    /// panics; a diverged body is reported by [`SimWorld::check_finite`].
    pub fn apply(&mut self, world: &mut SimWorld, commands: [f64; 4], dt_secs: f64) {
        let p = &self.params;
        let tau = p.motor_time_constant_s;
        let alpha = if !(dt_secs.is_finite() && dt_secs > 0.0) {
            0.0
        } else if tau.is_finite() && tau > 0.0 {
            1.0 - (-dt_secs / tau).exp()
        } else {
            1.0
        };
        for (i, command) in commands.iter().enumerate() {
            let u = sanitize_command(*command);
            self.motors.command[i] = u;
            let target = p.rotor_speed_setpoint_radps(u);
            let w = &mut self.motors.rotor_speed_radps[i];
            if !w.is_finite() {
                *w = 0.0;
            }
            *w += (target - *w) * alpha;
        }
        let Some(body) = world.physics.bodies.get_mut(self.body) else {
            return;
        };
        let rotation = from_quat(*body.rotation());
        let velocity = from_vec3(body.linvel());
        let mut force_body = Vector3::zeros();
        let mut torque_body = Vector3::zeros();
        for (rotor, w) in p.rotors().iter().zip(self.motors.rotor_speed_radps) {
            let thrust = Vector3::new(0.0, 0.0, p.thrust_coefficient * w * w);
            let arm = Vector3::new(rotor.position_m.x, rotor.position_m.y, 0.0);
            force_body += thrust;
            torque_body += arm.cross(&thrust);
            torque_body.z += rotor.yaw_sign * p.torque_coefficient * w * w;
        }
        let velocity_body = rotation.inverse() * velocity;
        let drag_body = -Vector3::from(p.linear_drag_nspm).component_mul(&velocity_body);
        let force = rotation * (force_body + drag_body);
        let torque = rotation * torque_body;
        let finite = |v: &Vector3<f64>| v.iter().all(|c| c.is_finite());
        body.reset_forces(true);
        body.reset_torques(true);
        if finite(&force) {
            body.add_force(to_vec3(&force), true);
        }
        if finite(&torque) {
            body.add_torque(to_vec3(&torque), true);
        }
    }

    /// What an ideal estimator reports: see the module docs for the frames. A missing body
    /// gives an all-NaN state (so `VehicleState::is_finite` is false and the flight stack
    /// cuts the motors).
    pub fn state(&self, world: &SimWorld) -> VehicleState {
        let Some(body) = world.physics.bodies.get(self.body) else {
            let nan = Vector3::repeat(f64::NAN);
            return VehicleState {
                position_m: nan,
                velocity_mps: nan,
                attitude: nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
                    f64::NAN,
                    f64::NAN,
                    f64::NAN,
                    f64::NAN,
                )),
                body_rate_radps: nan,
            };
        };
        let attitude = from_quat(*body.rotation());
        VehicleState {
            position_m: from_vec3(body.translation()),
            velocity_mps: from_vec3(body.linvel()),
            attitude,
            body_rate_radps: attitude.inverse() * from_vec3(body.angvel()),
        }
    }

    /// Pose of the body, `world_from_body`.
    pub fn pose(&self, world: &SimWorld) -> Option<Isometry3<f64>> {
        world.body_pose(self.body)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::PhysicsSettings;

    #[test]
    fn default_vehicle_matches_the_brief() {
        let p = QuadrotorParams::default();
        assert!((p.mass_kg() - 1.5).abs() < 1e-12);
        let hover = p.hover_command(9.81);
        assert!(hover > 0.4 && hover < 0.6, "hover {hover}");
        let [ixx, iyy, izz] = p.inertia_kgm2();
        assert!((ixx - iyy).abs() < 1e-12 && izz > ixx);
        assert!((ixx - 0.0175).abs() < 1e-3 && (izz - 0.034).abs() < 1e-3);
    }

    #[test]
    fn quadratic_thrust_model_inverts() {
        let p = QuadrotorParams {
            thrust_model_factor: 0.6,
            ..Default::default()
        };
        let u = p.hover_command(9.81);
        let w = p.rotor_speed_setpoint_radps(u);
        let total = 4.0 * p.thrust_coefficient * w * w;
        assert!((total - p.mass_kg() * 9.81).abs() < 1e-9, "{total}");
    }

    #[test]
    fn non_finite_commands_do_not_panic() {
        let mut world = SimWorld::new(&PhysicsSettings::default());
        let p = QuadrotorParams::default();
        let mut q = Quadrotor::spawn(
            &mut world,
            &p,
            "quad",
            0,
            Isometry3::translation(0.0, 0.0, 1.0),
        );
        q.apply(
            &mut world,
            [f64::NAN, f64::INFINITY, -1.0, 2.0],
            1.0 / 240.0,
        );
        assert_eq!(q.motors().command, [0.0, 1.0, 0.0, 1.0]);
        let speeds = q.motors().rotor_speed_radps;
        q.apply(&mut world, [0.5; 4], f64::NAN);
        assert_eq!(
            q.motors().rotor_speed_radps,
            speeds,
            "a NaN dt must not move the motors"
        );
        world.step();
        assert!(q.motors().rotor_speed_radps.iter().all(|w| w.is_finite()));
        assert!(world.check_finite().is_ok());
        assert!(q.state(&world).is_finite());
    }
}
