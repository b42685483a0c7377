//! Offboard setpoints (MAVLink SET_POSITION_TARGET_LOCAL_NED-like) and the commander's
//! arm / take-off / hold / offboard / failsafe / land state machine.
//!
//! Input: commands (arm, take off, hold, offboard, land), offboard setpoints with their
//! arrival time, and the vehicle state each step. Output: the [`TrajectorySetpoint`] the
//! position controller tracks, or `None` while the motors must be off.
//!
//! PX4's offboard rule: setpoints must keep streaming (above 2 Hz: at most `COM_OF_LOSS_T`
//! apart). Offboard can only be entered while they stream; when they stop the vehicle holds
//! its position (failsafe) for `COM_FAIL_ACT_T`, then lands. Landing descends at
//! `MPC_LAND_SPEED` and disarms once the vehicle has stopped descending for a second.
//! It does not model RC, geofences, battery failsafes or the landing detector's subtleties.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::params::Px4Params;
use super::setpoint::{TrajectorySetpoint, VehicleState, world_from_ned, world_yaw_from_ned};

/// A setpoint as MAVLink's SET_POSITION_TARGET_LOCAL_NED carries it (frame LOCAL_NED).
///
/// `None` is a field masked out by `type_mask`. Convert with [`OffboardSetpoint::to_world`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OffboardSetpoint {
    /// Position (north, east, down), m.
    pub position_ned_m: Option<Vector3<f64>>,
    /// Velocity (north, east, down), m/s; feed-forward if a position is given.
    pub velocity_ned_mps: Option<Vector3<f64>>,
    /// Acceleration (north, east, down), m/s^2.
    pub acceleration_ned_mps2: Option<Vector3<f64>>,
    /// Heading, rad, clockwise from north.
    pub yaw_ned_rad: Option<f64>,
    /// Heading rate, rad/s, clockwise seen from above.
    pub yaw_rate_ned_radps: Option<f64>,
}

impl OffboardSetpoint {
    /// The same setpoint in roboloop's world frame (see [`world_from_ned`]).
    pub fn to_world(&self) -> TrajectorySetpoint {
        TrajectorySetpoint {
            position_m: self.position_ned_m.map(world_from_ned),
            velocity_mps: self.velocity_ned_mps.map(world_from_ned),
            acceleration_mps2: self.acceleration_ned_mps2.map(world_from_ned),
            yaw_rad: self.yaw_ned_rad.map(world_yaw_from_ned),
            yaw_rate_radps: self.yaw_rate_ned_radps.map(|r| -r),
        }
    }
}

/// The commander's flight modes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum FlightMode {
    /// Motors off.
    Disarmed,
    /// Armed on the ground, motors at idle, waiting for a take-off.
    Armed,
    /// Climbing to `altitude_m` above the take-off point.
    Takeoff {
        /// Target altitude (world Z), m.
        altitude_m: f64,
        /// Current ramped altitude setpoint, m.
        ramp_m: f64,
        /// Take-off point, m.
        origin_m: Vector3<f64>,
        /// Heading to hold, rad.
        yaw_rad: f64,
    },
    /// Holding a position and heading.
    Hold {
        /// Position to hold, m.
        position_m: Vector3<f64>,
        /// Heading to hold, rad.
        yaw_rad: f64,
    },
    /// Following streamed offboard setpoints.
    Offboard,
    /// Setpoints stopped: holding, then landing at `land_at_secs`.
    FailsafeHold {
        /// Position to hold, m.
        position_m: Vector3<f64>,
        /// Heading to hold, rad.
        yaw_rad: f64,
        /// When the hold turns into a landing, s.
        land_at_secs: f64,
    },
    /// Descending at `MPC_LAND_SPEED` over a fixed horizontal position.
    Land {
        /// Horizontal position to land at (its Z is ignored), m.
        position_m: Vector3<f64>,
        /// Heading to hold, rad.
        yaw_rad: f64,
        /// How long the vehicle has not descended, s.
        stopped_secs: f64,
    },
}

/// Why the commander refused a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandRejected {
    /// The command needs a mode other than the current one.
    #[error("command '{command}' not allowed in mode {mode}")]
    WrongMode {
        /// The refused command.
        command: &'static str,
        /// The mode at the time, as text.
        mode: String,
    },
    /// Offboard needs setpoints already streaming (PX4 refuses the switch otherwise).
    #[error("offboard refused: no setpoint in the last {timeout_secs} s")]
    NoSetpointStream {
        /// The loss timeout, s.
        timeout_secs: f64,
    },
}

/// The commander: mode, last offboard setpoint and its arrival time.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Commander {
    mode: FlightMode,
    last_setpoint: Option<(f64, TrajectorySetpoint)>,
}

impl Default for Commander {
    fn default() -> Self {
        Self {
            mode: FlightMode::Disarmed,
            last_setpoint: None,
        }
    }
}

impl Commander {
    /// A disarmed commander.
    pub fn new() -> Self {
        Self::default()
    }

    /// The current mode.
    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    fn wrong_mode(&self, command: &'static str) -> CommandRejected {
        CommandRejected::WrongMode {
            command,
            mode: format!("{:?}", self.mode),
        }
    }

    /// Arms the motors (from `Disarmed` only).
    pub fn arm(&mut self) -> Result<(), CommandRejected> {
        match self.mode {
            FlightMode::Disarmed => {
                self.mode = FlightMode::Armed;
                Ok(())
            }
            _ => Err(self.wrong_mode("arm")),
        }
    }

    /// Takes off from the current position to `altitude_m` (world Z), then holds.
    pub fn takeoff(
        &mut self,
        altitude_m: f64,
        state: &VehicleState,
    ) -> Result<(), CommandRejected> {
        match self.mode {
            FlightMode::Armed => {
                self.mode = FlightMode::Takeoff {
                    altitude_m,
                    ramp_m: state.position_m.z,
                    origin_m: state.position_m,
                    yaw_rad: state.yaw_rad(),
                };
                Ok(())
            }
            _ => Err(self.wrong_mode("takeoff")),
        }
    }

    /// Holds the current position and heading (from any airborne mode).
    pub fn hold(&mut self, state: &VehicleState) -> Result<(), CommandRejected> {
        match self.mode {
            FlightMode::Disarmed | FlightMode::Armed => Err(self.wrong_mode("hold")),
            _ => {
                self.mode = FlightMode::Hold {
                    position_m: state.position_m,
                    yaw_rad: state.yaw_rad(),
                };
                Ok(())
            }
        }
    }

    /// Lands at the current horizontal position (from any airborne mode).
    pub fn land(&mut self, state: &VehicleState) -> Result<(), CommandRejected> {
        match self.mode {
            FlightMode::Disarmed | FlightMode::Armed => Err(self.wrong_mode("land")),
            _ => {
                self.mode = FlightMode::Land {
                    position_m: state.position_m,
                    yaw_rad: state.yaw_rad(),
                    stopped_secs: 0.0,
                };
                Ok(())
            }
        }
    }

    /// Records an offboard setpoint that arrived at `now_secs`.
    pub fn submit(&mut self, now_secs: f64, setpoint: TrajectorySetpoint) {
        self.last_setpoint = Some((now_secs, setpoint));
    }

    /// Switches to offboard, if airborne and setpoints are streaming.
    pub fn start_offboard(
        &mut self,
        now_secs: f64,
        params: &Px4Params,
    ) -> Result<(), CommandRejected> {
        if matches!(self.mode, FlightMode::Disarmed | FlightMode::Armed) {
            return Err(self.wrong_mode("offboard"));
        }
        if !self.streaming(now_secs, params) {
            return Err(CommandRejected::NoSetpointStream {
                timeout_secs: params.com_of_loss_t,
            });
        }
        self.mode = FlightMode::Offboard;
        Ok(())
    }

    fn streaming(&self, now_secs: f64, params: &Px4Params) -> bool {
        self.last_setpoint
            .is_some_and(|(t, _)| now_secs - t <= params.com_of_loss_t)
    }

    /// Advances the mode machine and returns the setpoint to track (`None`: motors off,
    /// `Some` with no position/velocity while `Armed` means idle on the ground).
    pub fn update(
        &mut self,
        now_secs: f64,
        dt_secs: f64,
        params: &Px4Params,
        state: &VehicleState,
    ) -> Option<TrajectorySetpoint> {
        self.transition(now_secs, dt_secs, params, state);
        let hold = |p: Vector3<f64>, yaw: f64| TrajectorySetpoint {
            position_m: Some(p),
            yaw_rad: Some(yaw),
            ..Default::default()
        };
        match self.mode {
            FlightMode::Disarmed | FlightMode::Armed => None,
            FlightMode::Takeoff {
                ramp_m,
                origin_m,
                yaw_rad,
                ..
            } => Some(hold(Vector3::new(origin_m.x, origin_m.y, ramp_m), yaw_rad)),
            FlightMode::Hold {
                position_m,
                yaw_rad,
            }
            | FlightMode::FailsafeHold {
                position_m,
                yaw_rad,
                ..
            } => Some(hold(position_m, yaw_rad)),
            FlightMode::Offboard => self.last_setpoint.map(|(_, sp)| sp),
            FlightMode::Land {
                position_m,
                yaw_rad,
                ..
            } => Some(TrajectorySetpoint {
                position_m: None,
                velocity_mps: Some(Vector3::new(
                    params.mpc_xy_p * (position_m.x - state.position_m.x),
                    params.mpc_xy_p * (position_m.y - state.position_m.y),
                    -params.mpc_land_speed,
                )),
                yaw_rad: Some(yaw_rad),
                ..Default::default()
            }),
        }
    }

    fn transition(
        &mut self,
        now_secs: f64,
        dt_secs: f64,
        params: &Px4Params,
        state: &VehicleState,
    ) {
        self.mode = match self.mode {
            FlightMode::Takeoff {
                altitude_m,
                ramp_m,
                origin_m,
                yaw_rad,
            } => {
                let ramp_m = (ramp_m + params.mpc_tko_speed * dt_secs).min(altitude_m);
                if (state.position_m.z - altitude_m).abs() < 0.1 && ramp_m >= altitude_m {
                    FlightMode::Hold {
                        position_m: Vector3::new(origin_m.x, origin_m.y, altitude_m),
                        yaw_rad,
                    }
                } else {
                    FlightMode::Takeoff {
                        altitude_m,
                        ramp_m,
                        origin_m,
                        yaw_rad,
                    }
                }
            }
            FlightMode::Offboard if !self.streaming(now_secs, params) => FlightMode::FailsafeHold {
                position_m: state.position_m,
                yaw_rad: state.yaw_rad(),
                land_at_secs: now_secs + params.com_fail_act_t,
            },
            FlightMode::FailsafeHold {
                position_m,
                yaw_rad,
                land_at_secs,
            } if now_secs >= land_at_secs => FlightMode::Land {
                position_m,
                yaw_rad,
                stopped_secs: 0.0,
            },
            FlightMode::Land {
                position_m,
                yaw_rad,
                stopped_secs,
            } => {
                let stopped = if state.velocity_mps.z > -0.1 {
                    stopped_secs + dt_secs
                } else {
                    0.0
                };
                if stopped >= 1.0 {
                    FlightMode::Disarmed
                } else {
                    FlightMode::Land {
                        position_m,
                        yaw_rad,
                        stopped_secs: stopped,
                    }
                }
            }
            other => other,
        };
    }
}
