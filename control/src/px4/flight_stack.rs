//! The whole PX4-like cascade in one step function, with its multi-rate schedule.
//!
//! Input each rate-loop step: time, `dt_secs` (the physics/gyro period) and the measured
//! [`VehicleState`]. Output: [`MotorCommands`] in [0, 1].
//!
//! Stages, top-down: commander -> position/velocity control (at `MPC_RATE_HZ`, 50 Hz) ->
//! attitude setpoint -> attitude P -> rate PID -> mixer. The position stage runs on the first
//! step and then whenever `1 / MPC_RATE_HZ` has elapsed since its last run (with the elapsed
//! time as its `dt`); its attitude setpoint is held in between (zero-order hold). Attitude,
//! rate and mixer run every step. While disarmed the motors are off; armed on the ground
//! they idle at zero thrust and the integrators are held at zero.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::attitude::{AttitudeController, attitude_setpoint};
use super::mixer::{Mixer, MotorCommands};
use super::offboard::{CommandRejected, Commander, FlightMode};
use super::params::Px4Params;
use super::position::PositionController;
use super::rate::{RateController, TorqueSaturation};
use super::setpoint::{AttitudeSetpoint, TrajectorySetpoint, VehicleState};

/// PX4's multicopter stack: parameters, commander and the controller states.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FlightStack {
    params: Px4Params,
    commander: Commander,
    position: PositionController,
    attitude: AttitudeController,
    rate: RateController,
    mixer: Mixer,
    attitude_sp: AttitudeSetpoint,
    since_position_secs: Option<f64>,
    saturation: TorqueSaturation,
    last_rate_sp: Vector3<f64>,
}

impl FlightStack {
    /// A disarmed stack for the given parameters and mixer.
    pub fn new(params: Px4Params, mixer: Mixer) -> Self {
        Self {
            attitude: AttitudeController::new(&params),
            rate: RateController::new(&params),
            params,
            commander: Commander::new(),
            position: PositionController::new(),
            mixer,
            attitude_sp: AttitudeSetpoint::default(),
            since_position_secs: None,
            saturation: TorqueSaturation::default(),
            last_rate_sp: Vector3::zeros(),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &Px4Params {
        &self.params
    }

    /// The current flight mode.
    pub fn mode(&self) -> FlightMode {
        self.commander.mode()
    }

    /// The commander, for arm / take-off / hold / land commands.
    pub fn commander_mut(&mut self) -> &mut Commander {
        &mut self.commander
    }

    /// Records an offboard setpoint (world frame) that arrived at `now_secs`.
    pub fn submit_setpoint(&mut self, now_secs: f64, setpoint: TrajectorySetpoint) {
        self.commander.submit(now_secs, setpoint);
    }

    /// Switches to offboard if setpoints are streaming.
    pub fn start_offboard(&mut self, now_secs: f64) -> Result<(), CommandRejected> {
        self.commander.start_offboard(now_secs, &self.params)
    }

    /// The last body-rate setpoint, rad/s (FLU).
    pub fn rate_setpoint_radps(&self) -> Vector3<f64> {
        self.last_rate_sp
    }

    /// The last attitude setpoint.
    pub fn attitude_setpoint(&self) -> AttitudeSetpoint {
        self.attitude_sp
    }

    /// The position controller (velocity setpoint, integrator).
    pub fn position_controller(&self) -> &PositionController {
        &self.position
    }

    /// One rate-loop step.
    pub fn step(&mut self, now_secs: f64, dt_secs: f64, state: &VehicleState) -> MotorCommands {
        let off = MotorCommands {
            commands: [0.0; 4],
            saturation: TorqueSaturation::default(),
        };
        if !state.is_finite() {
            return off;
        }
        let period = 1.0 / self.params.mpc_rate_hz.max(1.0);
        let due = match self.since_position_secs {
            None => Some(period),
            Some(s) if s + dt_secs >= period - 1e-9 => Some(s + dt_secs),
            Some(s) => {
                self.since_position_secs = Some(s + dt_secs);
                None
            }
        };
        if let Some(position_dt) = due {
            self.since_position_secs = Some(0.0);
            match self
                .commander
                .update(now_secs, position_dt, &self.params, state)
            {
                None => {
                    self.reset_integrators();
                    return off;
                }
                Some(sp) => self.run_position(&sp, state, position_dt),
            }
        }
        if matches!(
            self.commander.mode(),
            FlightMode::Disarmed | FlightMode::Armed
        ) {
            self.reset_integrators();
            return off;
        }
        let rate_sp = self.attitude.update(&state.attitude, &self.attitude_sp);
        self.last_rate_sp = rate_sp;
        let torque = self
            .rate
            .update(state.body_rate_radps, rate_sp, self.saturation, dt_secs);
        let out = self.mixer.allocate(torque, self.attitude_sp.thrust);
        self.saturation = out.saturation;
        out
    }

    fn run_position(&mut self, sp: &TrajectorySetpoint, state: &VehicleState, dt_secs: f64) {
        let thrust = self.position.update(&self.params, sp, state, dt_secs);
        let current_yaw = state.yaw_rad();
        let yaw_rate = sp.yaw_rate_radps.unwrap_or(0.0);
        let yaw = match sp.yaw_rad {
            Some(y) => y,
            // Yaw-rate control: PX4 integrates the heading setpoint from the rate.
            None => {
                let previous = self.attitude_sp.attitude * Vector3::x();
                let held = if self.attitude_sp.thrust > 0.0 {
                    previous.y.atan2(previous.x)
                } else {
                    current_yaw
                };
                held + yaw_rate * dt_secs
            }
        };
        let ff = if sp.yaw_rad.is_some() {
            sp.yaw_rate_radps.unwrap_or(0.0)
        } else {
            yaw_rate
        };
        self.attitude_sp = attitude_setpoint(thrust, yaw, ff);
    }

    fn reset_integrators(&mut self) {
        self.position.reset();
        self.rate.reset();
        self.attitude_sp = AttitudeSetpoint::default();
        self.saturation = TorqueSaturation::default();
    }
}
