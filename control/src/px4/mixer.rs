//! Control allocation for a quad X: normalised thrust and torques -> four motor commands.
//!
//! The effectiveness matrix `B` maps motor commands `u` (0..1, thrust linear in the command,
//! as PX4 assumes with `THR_MDL_FAC = 0`) to [roll, pitch, yaw, thrust]. The mix matrix is its
//! pseudo-inverse, with PX4's normalisation (`normalizeControlAllocationMatrix`): the roll and
//! pitch columns share a scale so their entries are +-1/sqrt(2) for a quad X, the yaw column
//! is scaled to a largest entry of 1 and the thrust column to entries of 1. A normalised
//! torque of 1 is therefore a motor differential of +-0.707 (roll/pitch) or +-1 (yaw).
//!
//! Desaturation is PX4's sequential desaturation with airmode off
//! (`ControlAllocationSequentialDesaturation::mixAirmodeDisabled`): mix thrust, roll and pitch;
//! lower (never raise) thrust, then shrink roll, then pitch, until the outputs fit [0, 1];
//! add yaw last and shrink only yaw (allowing 15 % headroom above the maximum); lower thrust
//! again; clip. Roll and pitch thus keep their torque at the cost of thrust and yaw.
//!
//! Motor order and spin as PX4's quad X: 1 front-right CCW, 2 rear-left CCW, 3 front-left CW,
//! 4 rear-right CW. Body frame FLU.

use nalgebra::{Matrix4, Vector2, Vector4};
use serde::{Deserialize, Serialize};

use super::rate::TorqueSaturation;

/// One rotor: where it sits and which way its drag torque turns the body.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rotor {
    /// Position in the body frame (FLU), x forward and y left, m.
    pub position_m: Vector2<f64>,
    /// Sign of the reaction (drag) torque about body +Z: -1 for a rotor spinning
    /// counter-clockwise seen from above, +1 for clockwise.
    pub yaw_sign: f64,
}

/// A quad X with PX4's motor order, arm length in metres.
pub fn quad_x(arm_m: f64) -> [Rotor; 4] {
    let d = arm_m / std::f64::consts::SQRT_2;
    [
        Rotor {
            position_m: Vector2::new(d, -d),
            yaw_sign: -1.0,
        },
        Rotor {
            position_m: Vector2::new(-d, d),
            yaw_sign: -1.0,
        },
        Rotor {
            position_m: Vector2::new(d, d),
            yaw_sign: 1.0,
        },
        Rotor {
            position_m: Vector2::new(-d, -d),
            yaw_sign: 1.0,
        },
    ]
}

/// The quad-X allocator: normalised mix and effectiveness matrices.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Mixer {
    /// Motor commands from [roll, pitch, yaw, thrust] (normalised).
    mix: Matrix4<f64>,
    /// [roll, pitch, yaw, thrust] (normalised) from motor commands; `effectiveness * mix = I`.
    effectiveness: Matrix4<f64>,
}

/// The mixer's output.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotorCommands {
    /// Motor commands in PX4's motor order, each in [0, 1].
    pub commands: [f64; 4],
    /// Torque axes that could not be delivered, for the rate integrator.
    pub saturation: TorqueSaturation,
}

impl Mixer {
    /// An allocator for four rotors; `yaw_moment_m` is the drag-torque-to-thrust ratio.
    ///
    /// Returns `None` if the geometry cannot produce all four axes.
    pub fn new(rotors: &[Rotor; 4], yaw_moment_m: f64) -> Option<Self> {
        let mut b = Matrix4::zeros();
        for (i, r) in rotors.iter().enumerate() {
            b[(0, i)] = r.position_m.y;
            b[(1, i)] = -r.position_m.x;
            b[(2, i)] = r.yaw_sign * yaw_moment_m;
            b[(3, i)] = 1.0;
        }
        let mut mix = b.pseudo_inverse(1e-12).ok()?;
        let scales = normalisation(&mix);
        for (col, s) in scales.iter().enumerate() {
            if *s <= 1e-12 {
                return None;
            }
            let c = mix.column(col) / *s;
            mix.set_column(col, &c);
        }
        let effectiveness = mix.pseudo_inverse(1e-12).ok()?;
        Some(Self { mix, effectiveness })
    }

    /// The normalised mix matrix (motors from [roll, pitch, yaw, thrust]).
    pub fn mix_matrix(&self) -> &Matrix4<f64> {
        &self.mix
    }

    /// The normalised effectiveness matrix ([roll, pitch, yaw, thrust] from motors).
    pub fn effectiveness(&self) -> &Matrix4<f64> {
        &self.effectiveness
    }

    /// [roll, pitch, yaw, thrust] that the given commands produce.
    pub fn produced(&self, commands: &[f64; 4]) -> Vector4<f64> {
        self.effectiveness * Vector4::from_column_slice(commands)
    }

    /// Allocates normalised torque (roll, pitch, yaw) and thrust (0..1) to the motors.
    pub fn allocate(&self, torque: nalgebra::Vector3<f64>, thrust: f64) -> MotorCommands {
        let col = |i: usize| -> Vector4<f64> { self.mix.column(i).into_owned() };
        let (roll, pitch, yaw, thrust_dir) = (col(0), col(1), col(2), col(3));
        let mut u = roll * torque.x + pitch * torque.y + thrust_dir * thrust;
        desaturate(&mut u, &thrust_dir, 1.0, true);
        desaturate(&mut u, &roll, 1.0, false);
        desaturate(&mut u, &pitch, 1.0, false);
        u += yaw * torque.z;
        desaturate(&mut u, &yaw, 1.15, false);
        desaturate(&mut u, &thrust_dir, 1.0, true);
        let commands = [0, 1, 2, 3].map(|i| {
            if u[i].is_finite() {
                u[i].clamp(0.0, 1.0)
            } else {
                0.0
            }
        });
        let produced = self.produced(&commands);
        let mut saturation = TorqueSaturation::default();
        for axis in 0..3 {
            let unallocated = torque[axis] - produced[axis];
            saturation.positive[axis] = unallocated > 1e-6;
            saturation.negative[axis] = unallocated < -1e-6;
        }
        MotorCommands {
            commands,
            saturation,
        }
    }
}

/// PX4's column scales: roll and pitch share one, yaw by its largest entry, thrust to ones.
fn normalisation(mix: &Matrix4<f64>) -> [f64; 4] {
    let nonzero = |c: usize| {
        mix.column(c)
            .iter()
            .filter(|v| v.abs() > 1e-9)
            .count()
            .max(1) as f64
    };
    let roll = (mix.column(0).norm_squared() / (nonzero(0) / 2.0)).sqrt();
    let pitch = (mix.column(1).norm_squared() / (nonzero(1) / 2.0)).sqrt();
    let roll_pitch = roll.max(pitch);
    let yaw = mix.column(2).iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let thrust = mix.column(3).norm() / nonzero(3).sqrt();
    [roll_pitch, roll_pitch, yaw, thrust]
}

/// Moves `u` along `direction` to bring it into [0, max] as far as possible (PX4's
/// `desaturateActuators`, two passes, the second at half gain). `lower_only` forbids moving
/// along +direction (for thrust: never raise it).
fn desaturate(u: &mut Vector4<f64>, direction: &Vector4<f64>, max: f64, lower_only: bool) {
    for pass_gain in [1.0, 0.5] {
        let mut gain = desaturation_gain(u, direction, max);
        if lower_only {
            gain = gain.min(0.0);
        }
        *u += direction * (gain * pass_gain);
    }
}

/// PX4's `computeDesaturationGain`: `k_min + k_max` over the outputs out of range.
fn desaturation_gain(u: &Vector4<f64>, direction: &Vector4<f64>, max: f64) -> f64 {
    let (mut k_min, mut k_max) = (0.0f64, 0.0f64);
    for i in 0..4 {
        if direction[i].abs() < f64::EPSILON {
            continue;
        }
        let k = if u[i] < 0.0 {
            (0.0 - u[i]) / direction[i]
        } else if u[i] > max {
            (max - u[i]) / direction[i]
        } else {
            continue;
        };
        k_min = k_min.min(k);
        k_max = k_max.max(k);
    }
    k_min + k_max
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quad_x_mix_has_px4_normalisation() {
        let m = Mixer::new(&quad_x(0.25), 0.05).expect("valid geometry");
        let half = std::f64::consts::FRAC_1_SQRT_2;
        for i in 0..4 {
            assert!((m.mix_matrix()[(i, 0)].abs() - half).abs() < 1e-9);
            assert!((m.mix_matrix()[(i, 1)].abs() - half).abs() < 1e-9);
            assert!((m.mix_matrix()[(i, 2)].abs() - 1.0).abs() < 1e-9);
            assert!((m.mix_matrix()[(i, 3)] - 1.0).abs() < 1e-9);
        }
        // Positive roll (left side up, FLU) lowers the front-right motor.
        assert!(m.mix_matrix()[(0, 0)] < 0.0);
    }
}
