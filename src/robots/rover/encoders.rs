//! The wheel encoders as a sensor ([`crate::scenario::EncoderSpec`]): the wheels' true
//! angles counted in whole counts, with optional read jitter, and the calibration error
//! between the robot's true wheel radii and track width and the ones its odometry uses.
//!
//! The motors are driven on the true geometry (their speed loops are taken as
//! calibrated), so an encoder model changes what the odometry believes, never where the
//! robot goes on its own.

use rand_chacha::ChaCha8Rng;
use roboloop_control::WheelEncoders;
use serde::{Deserialize, Serialize};

use super::calibration::EffectiveGeometry;
use crate::rng::{standard_normal, stream};
use crate::scenario::EncoderSpec;

/// One run's encoders: the calibration drawn at spawn and the jitter's random stream.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EncoderState {
    /// Radians per count (0: the exact angle).
    rad_per_count: f64,
    /// Jitter std, counts.
    noise_std_counts: f64,
    /// The wheel radii (left, right) the odometry uses, metres.
    pub believed_radii_m: [f64; 2],
    /// The track width the odometry uses, metres.
    pub believed_track_width_m: f64,
    /// The jitter's stream (drawn from only when the jitter is not 0).
    rng: ChaCha8Rng,
}

impl EncoderState {
    /// The encoders of robot `name` whose odometry is calibrated on `geometry`, for run
    /// seed `seed`: the calibration errors come from their own stream, so they stay the
    /// same whatever else draws.
    pub fn new(spec: &EncoderSpec, geometry: &EffectiveGeometry, name: &str, seed: u64) -> Self {
        let mut calibration = stream(seed, &format!("encoder_calibration/{name}"));
        let mut error = |std: f64| {
            if std > 0.0 {
                1.0 + std * standard_normal(&mut calibration)
            } else {
                1.0
            }
        };
        let left = error(spec.radius_error_std);
        let right = error(spec.radius_error_std);
        let track = error(spec.track_width_error_std);
        Self {
            rad_per_count: if spec.counts_per_revolution == 0 {
                0.0
            } else {
                std::f64::consts::TAU / f64::from(spec.counts_per_revolution)
            },
            noise_std_counts: spec.noise_std_counts,
            believed_radii_m: [
                geometry.wheel_radii_m[0] * left,
                geometry.wheel_radii_m[1] * right,
            ],
            believed_track_width_m: geometry.track_width_m * track,
            rng: stream(seed, &format!("encoders/{name}")),
        }
    }

    /// What the encoders report for the wheels' true unwrapped angles: whole counts of
    /// the angle plus the jitter, in radians.
    pub fn read(&mut self, truth: WheelEncoders) -> WheelEncoders {
        WheelEncoders {
            left_rad: self.count(truth.left_rad),
            right_rad: self.count(truth.right_rad),
        }
    }

    fn count(&mut self, angle_rad: f64) -> f64 {
        if self.rad_per_count == 0.0 {
            return angle_rad;
        }
        let mut counts = angle_rad / self.rad_per_count;
        if self.noise_std_counts > 0.0 {
            counts += self.noise_std_counts * standard_normal(&mut self.rng);
        }
        counts.floor() * self.rad_per_count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> EffectiveGeometry {
        EffectiveGeometry {
            wheel_radii_m: [0.05; 2],
            track_width_m: 0.26,
        }
    }

    #[test]
    fn ideal_encoders_read_the_truth_and_know_the_geometry() {
        let mut e = EncoderState::new(&EncoderSpec::IDEAL, &geometry(), "rover", 3);
        let truth = WheelEncoders {
            left_rad: 1.234_567,
            right_rad: -7.654_321,
        };
        assert_eq!(e.read(truth), truth);
        assert_eq!(e.believed_radii_m, [0.05, 0.05]);
        assert_eq!(e.believed_track_width_m, 0.26);
    }

    #[test]
    fn counts_quantise_down_to_whole_counts() {
        let spec = EncoderSpec {
            counts_per_revolution: 4,
            ..EncoderSpec::IDEAL
        };
        let mut e = EncoderState::new(&spec, &geometry(), "rover", 3);
        let quarter = std::f64::consts::FRAC_PI_2;
        let read = |e: &mut EncoderState, a: f64| {
            e.read(WheelEncoders {
                left_rad: a,
                right_rad: -a,
            })
        };
        let r = read(&mut e, 1.9 * quarter);
        assert_eq!(r.left_rad, quarter);
        assert_eq!(r.right_rad, -2.0 * quarter);
        assert_eq!(read(&mut e, 2.0 * quarter).left_rad, 2.0 * quarter);
    }

    #[test]
    fn the_calibration_is_drawn_per_seed_and_repeatable() {
        let spec = EncoderSpec::default();
        let a = EncoderState::new(&spec, &geometry(), "rover", 1);
        let b = EncoderState::new(&spec, &geometry(), "rover", 1);
        let c = EncoderState::new(&spec, &geometry(), "rover", 2);
        assert_eq!(a.believed_radii_m, b.believed_radii_m);
        assert_ne!(a.believed_radii_m, c.believed_radii_m);
        assert_ne!(a.believed_radii_m[0], a.believed_radii_m[1]);
        // Within 5 sigma of the nominal values.
        for r in a.believed_radii_m {
            assert!((r / 0.05 - 1.0).abs() < 5.0 * spec.radius_error_std, "{r}");
        }
        assert!((a.believed_track_width_m / 0.26 - 1.0).abs() < 5.0 * spec.track_width_error_std);
    }

    #[test]
    fn jitter_moves_readings_by_about_its_std_without_accumulating() {
        let spec = EncoderSpec {
            counts_per_revolution: 1000,
            noise_std_counts: 2.0,
            ..EncoderSpec::IDEAL
        };
        let mut e = EncoderState::new(&spec, &geometry(), "rover", 5);
        let per_count = std::f64::consts::TAU / 1000.0;
        let truth = 500.5 * per_count;
        let errors: Vec<f64> = (0..2000)
            .map(|_| {
                e.read(WheelEncoders {
                    left_rad: truth,
                    right_rad: truth,
                })
                .left_rad
                    / per_count
                    - 500.0
            })
            .collect();
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let var = errors.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / errors.len() as f64;
        // floor(500.5 + 2 z) - 500 has mean ~0 and std ~2 (plus the 1/12 of counting).
        assert!(mean.abs() < 0.2, "{mean}");
        assert!((var.sqrt() - 2.0).abs() < 0.2, "{}", var.sqrt());
    }
}
