//! A PX4-like multicopter flight stack: the cascade PX4 runs on a quadrotor, in f64 and
//! without a physics engine (the caller integrates the vehicle).
//!
//! Data flow, one name a stage (each module documents its inputs and outputs):
//! [`offboard`] setpoints and commands -> [`Commander`] mode machine -> [`position`]
//! (position P -> velocity PID -> acceleration -> thrust vector, 50 Hz) -> [`attitude`]
//! (thrust + yaw -> attitude setpoint, quaternion P with yaw weight) -> [`rate`] (body-rate
//! PID, gyro rate) -> [`mixer`] (quad-X allocation with desaturation) -> four motor
//! commands in [0, 1]. [`FlightStack`] runs them with their rates; [`rena_guidance`] is the
//! road-following paper's PID that turns a target point into offboard setpoints.
//!
//! Frames and units: world frame X east, Y north, Z up; body FLU; SI units and radians
//! except where PX4 parameters keep degrees ([`params`]). PX4's NED enters only through
//! [`world_from_ned`]. Gains are PX4's normalised ones ([`params`] says what 1 means).
//!
//! Not here: estimation (the caller passes the true or estimated state), trajectory
//! smoothing, airmode, fixed-wing or VTOL, PX4's landing detector beyond "stopped
//! descending".

pub mod attitude;
pub mod flight_stack;
pub mod mixer;
pub mod offboard;
pub mod params;
pub mod position;
pub mod rate;
pub mod rena_guidance;
pub mod setpoint;

pub use attitude::{AttitudeController, attitude_setpoint};
pub use flight_stack::FlightStack;
pub use mixer::{Mixer, MotorCommands, Rotor, quad_x};
pub use offboard::{CommandRejected, Commander, FlightMode, OffboardSetpoint};
pub use params::{LowPass, Px4Params};
pub use position::{ONE_G_MPS2, PositionController, limit_tilt, thrust_from_acceleration};
pub use rate::{RateController, TorqueSaturation};
pub use rena_guidance::{
    GuidanceCommand, RenaGuidance, RenaGuidanceParams, ground_from_nadir_pixel,
};
pub use setpoint::{
    AttitudeSetpoint, TrajectorySetpoint, VehicleState, world_from_ned, world_yaw_from_ned, wrap_pi,
};
