//! A rigid-body quadrotor integrated in the tests themselves (no physics engine), used by the
//! `px4_*` tests: 1.5 kg, quad X with 0.25 m arms, inertia from its geometry (a box hub plus
//! four point motors), first-order motor lag (0.03 s), thrust `k w^2` and drag torque
//! `km k w^2` per rotor, linear body drag, semi-implicit Euler at 400 Hz, a flat ground at
//! z = 0. The command maps to rotor speed as `w = w_max sqrt(u)`, so thrust is linear in the
//! command at steady state (what PX4 assumes with `THR_MDL_FAC = 0`); hover is at u = 0.5.

#![allow(dead_code)]

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use roboloop_control::px4::{FlightStack, Mixer, Px4Params, Rotor, VehicleState, quad_x};

/// Physics rate, Hz.
pub const PHYSICS_HZ: f64 = 400.0;
/// Total mass, kg.
pub const MASS_KG: f64 = 1.5;
/// Arm length, m.
pub const ARM_M: f64 = 0.25;
/// Drag-torque-to-thrust ratio, m.
pub const YAW_MOMENT_M: f64 = 0.05;
/// Motor time constant, s.
pub const MOTOR_TAU_SECS: f64 = 0.03;
/// Gravity, m/s^2.
pub const G: f64 = 9.80665;

/// The simulated vehicle.
#[derive(Clone, Debug)]
pub struct Quadrotor {
    pub rotors: [Rotor; 4],
    pub inertia: Matrix3<f64>,
    pub thrust_max_n: f64,
    pub omega_max_radps: f64,
    pub k_thrust: f64,
    pub drag_ns_per_m: f64,
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub attitude: UnitQuaternion<f64>,
    pub body_rate_radps: Vector3<f64>,
    pub rotor_speed_radps: [f64; 4],
}

impl Quadrotor {
    /// At rest at `position_m`, rotors spinning at hover speed if `hovering`.
    pub fn new(position_m: Vector3<f64>, hovering: bool) -> Self {
        let motor_kg = 0.075;
        let hub_kg = MASS_KG - 4.0 * motor_kg;
        let (hx, hy, hz) = (0.15, 0.15, 0.06);
        let d2 = (ARM_M / std::f64::consts::SQRT_2).powi(2);
        let ixx = hub_kg / 12.0 * (hy * hy + hz * hz) + 4.0 * motor_kg * d2;
        let iyy = hub_kg / 12.0 * (hx * hx + hz * hz) + 4.0 * motor_kg * d2;
        let izz = hub_kg / 12.0 * (hx * hx + hy * hy) + 4.0 * motor_kg * ARM_M * ARM_M;
        // Thrust-to-weight 2: hover at half command.
        let thrust_max_n = MASS_KG * G * 2.0 / 4.0;
        let omega_max_radps = 1000.0;
        let k_thrust = thrust_max_n / (omega_max_radps * omega_max_radps);
        let hover_speed = omega_max_radps * 0.5f64.sqrt();
        Self {
            rotors: quad_x(ARM_M),
            inertia: Matrix3::from_diagonal(&Vector3::new(ixx, iyy, izz)),
            thrust_max_n,
            omega_max_radps,
            k_thrust,
            drag_ns_per_m: 0.1,
            position_m,
            velocity_mps: Vector3::zeros(),
            attitude: UnitQuaternion::identity(),
            body_rate_radps: Vector3::zeros(),
            rotor_speed_radps: [if hovering { hover_speed } else { 0.0 }; 4],
        }
    }

    /// The mixer for this geometry.
    pub fn mixer(&self) -> Mixer {
        Mixer::new(&self.rotors, YAW_MOMENT_M).expect("quad X is allocatable")
    }

    /// What the flight stack measures (perfect state).
    pub fn state(&self) -> VehicleState {
        VehicleState {
            position_m: self.position_m,
            velocity_mps: self.velocity_mps,
            attitude: self.attitude,
            body_rate_radps: self.body_rate_radps,
        }
    }

    /// One semi-implicit Euler step with motor commands in [0, 1].
    pub fn step(&mut self, commands: &[f64; 4], dt: f64) {
        let mut thrust_total = 0.0;
        let mut torque = Vector3::zeros();
        for (i, rotor) in self.rotors.iter().enumerate() {
            let target = self.omega_max_radps * commands[i].clamp(0.0, 1.0).sqrt();
            let w = &mut self.rotor_speed_radps[i];
            *w += (target - *w) * (dt / MOTOR_TAU_SECS).min(1.0);
            let f = self.k_thrust * *w * *w;
            thrust_total += f;
            let r = Vector3::new(rotor.position_m.x, rotor.position_m.y, 0.0);
            torque += r.cross(&Vector3::new(0.0, 0.0, f));
            torque.z += rotor.yaw_sign * YAW_MOMENT_M * f;
        }
        let force = self.attitude * Vector3::new(0.0, 0.0, thrust_total)
            - Vector3::new(0.0, 0.0, MASS_KG * G)
            - self.velocity_mps * self.drag_ns_per_m;
        self.velocity_mps += force / MASS_KG * dt;
        self.position_m += self.velocity_mps * dt;
        let w = self.body_rate_radps;
        let gyro = w.cross(&(self.inertia * w));
        let inv = self.inertia.try_inverse().expect("positive inertia");
        self.body_rate_radps += inv * (torque - gyro) * dt;
        self.attitude *= UnitQuaternion::from_scaled_axis(self.body_rate_radps * dt);
        if self.position_m.z < 0.0 {
            self.position_m.z = 0.0;
            self.velocity_mps = Vector3::zeros();
            self.body_rate_radps = Vector3::zeros();
        }
    }
}

/// A flight stack with the default PX4 parameters for `quad`, already hovering in `Hold` at
/// the vehicle's position: arm, take off to the current altitude (instant: already there).
pub fn hovering_stack(quad: &Quadrotor, params: Px4Params) -> FlightStack {
    let mut stack = FlightStack::new(params, quad.mixer());
    let state = quad.state();
    stack.commander_mut().arm().expect("disarmed");
    stack
        .commander_mut()
        .takeoff(state.position_m.z, &state)
        .expect("armed");
    stack
}

/// Runs `seconds` of closed loop, calling `each` after every physics step with the time.
pub fn fly(
    quad: &mut Quadrotor,
    stack: &mut FlightStack,
    t0: f64,
    seconds: f64,
    mut each: impl FnMut(f64, &Quadrotor, &mut FlightStack),
) -> f64 {
    let dt = 1.0 / PHYSICS_HZ;
    let steps = (seconds * PHYSICS_HZ).round() as usize;
    let mut t = t0;
    for _ in 0..steps {
        let out = stack.step(t, dt, &quad.state());
        quad.step(&out.commands, dt);
        t += dt;
        each(t, quad, stack);
    }
    t
}
