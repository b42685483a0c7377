//! A robot's sensors: its camera and, on a wheeled robot, its wheel encoders.

use serde::{Deserialize, Serialize};

/// The sensors of a robot.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsSpec {
    /// An optional monocular camera.
    pub camera: Option<CameraSpec>,
    /// A wheeled robot's wheel encoders, read at the physics rate (the other kinds have
    /// none).
    pub encoders: EncoderSpec,
}

/// Wheel encoders and the calibration the odometry works with. The default is a
/// quadrature encoder of 4096 counts per wheel revolution on a calibrated robot, whose
/// effective wheel radii (measured on the simulated robot) are known to 0.02 % and whose
/// effective track width to 0.1 % (what a UMBmark-style calibration leaves; an
/// uncalibrated robot errs about ten times more: 0.2 % and 1 %, from its nominal
/// geometry); [`EncoderSpec::IDEAL`] reads the exact angles of a robot that knows its
/// nominal geometry exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderSpec {
    /// Counts per wheel revolution after quadrature decoding; 0 reads the exact angle.
    pub counts_per_revolution: u32,
    /// Gaussian jitter on each reading before it is counted, counts (std; it does not
    /// accumulate: each reading counts the true angle plus a fresh draw).
    pub noise_std_counts: f64,
    /// Std of each wheel's radius error: the odometry's radius is the true one times
    /// `1 + e`, `e` drawn once per run from the seed, per wheel.
    pub radius_error_std: f64,
    /// Std of the effective track width's error, drawn once per run like the radii.
    pub track_width_error_std: f64,
    /// What the errors are relative to: `Measured` (the default: the effective radii and
    /// track, fitted when the run is compiled to a straight run and a spot turn of the
    /// robot alone on a floor of the scene's physics, as UMBmark calibrates a real robot;
    /// rapier's wheels roll about 0.75 % short of their nominal radius) or `Nominal`
    /// (the robot's nominal radius and track).
    pub calibrated_on: CalibrationReference,
}

/// See [`EncoderSpec::calibrated_on`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum CalibrationReference {
    /// The nominal wheel radius and track width.
    Nominal,
    /// The effective ones, measured on the simulated robot.
    #[default]
    Measured,
}

impl EncoderSpec {
    /// Exact wheel angles and a perfectly calibrated robot.
    pub const IDEAL: Self = Self {
        counts_per_revolution: 0,
        noise_std_counts: 0.0,
        radius_error_std: 0.0,
        track_width_error_std: 0.0,
        calibrated_on: CalibrationReference::Nominal,
    };
}

impl Default for EncoderSpec {
    fn default() -> Self {
        Self {
            counts_per_revolution: 4096,
            noise_std_counts: 0.0,
            radius_error_std: 0.0002,
            track_width_error_std: 0.001,
            calibrated_on: CalibrationReference::Measured,
        }
    }
}

/// A pinhole camera fixed to the robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSpec {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Horizontal field of view, degrees, in (0, 180).
    pub fov_deg: f64,
    /// Frame rate, Hz; must divide the physics rate.
    pub rate_hz: f64,
    /// Mount position in the robot's base frame (x forward, y left, z up), metres.
    pub mount_position_m: [f64; 3],
    /// Downward tilt of the optical axis below the horizontal, degrees.
    pub tilt_down_deg: f64,
    /// Near clipping distance, metres.
    pub near_m: f64,
    /// Far clipping distance, metres.
    pub far_m: f64,
    /// Gaussian noise std on colour in [0, 1] (0: none).
    pub noise_std: f64,
    /// Gaussian blur sigma, pixels (0: none).
    pub blur_sigma_px: f64,
    /// Exposure gain on colour (1: none).
    pub exposure: f64,
    /// Brightness offset on the 0..1 colour scale, after the gain (0: none).
    pub brightness: f64,
    /// On a gimbal that cancels the body's roll and pitch (a drone camera): the mount and
    /// tilt then apply to a frame that only yaws with the body.
    pub stabilized: bool,
}

impl Default for CameraSpec {
    fn default() -> Self {
        Self {
            width_px: 160,
            height_px: 120,
            fov_deg: 70.0,
            rate_hz: 30.0,
            mount_position_m: [0.12, 0.0, 0.12],
            tilt_down_deg: 25.0,
            near_m: 0.02,
            far_m: 20.0,
            noise_std: 0.0,
            blur_sigma_px: 0.0,
            exposure: 1.0,
            brightness: 0.0,
            stabilized: false,
        }
    }
}
