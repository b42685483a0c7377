//! The odometry calibration of a simulated wheeled robot, measured as on a real one
//! (`sensors.encoders.calibrated_on: Measured`): the robot alone on a flat floor of the
//! scene's physics drives straight, then turns on the spot, and its effective wheel radii
//! and track width are fitted to what its encoders read against where it went (the idea
//! of UMBmark: the systematic errors are learnt from runs whose truth is known).
//!
//! rapier's soft contacts let a wheel settle into the floor (0.4 mm for the default
//! robot), so it rolls 0.75 % short of its nominal radius; a robot calibrated against
//! its nominal geometry carries that error at every metre.

use roboloop_control::{DiffDriveGeometry, Pose2, WheelCommand, WheelEncoders, WheelRamp};
use roboloop_sim::{Appearance, DiffDriveParams, DiffDriveRobot, PhysicsSettings, SimWorld};

/// Effective geometry: what the odometry should use for a perfectly calibrated robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EffectiveGeometry {
    /// Left and right rolling radii, metres.
    pub wheel_radii_m: [f64; 2],
    /// Track width, metres.
    pub track_width_m: f64,
}

/// The straight run's wheel speed as a fraction of the motors' largest.
const STRAIGHT_SPEED_FRACTION: f64 = 0.4;
/// The turn's wheel speed as a fraction of the motors' largest.
const TURN_SPEED_FRACTION: f64 = 0.2;
/// Each phase settles this long before its measured stretch, seconds.
const SETTLE_SECS: f64 = 1.0;
/// The measured stretch of each phase, seconds.
const MEASURE_SECS: f64 = 4.0;

/// Drives `params`'s robot straight and then on the spot on a flat floor of `friction`
/// under `physics`, and fits its effective radii and track width. `None` when a phase
/// does not move the robot enough to fit (a robot that cannot drive).
pub fn measure(
    physics: &PhysicsSettings,
    friction: f64,
    params: &DiffDriveParams,
) -> Option<EffectiveGeometry> {
    let nominal = params.geometry();
    let straight = STRAIGHT_SPEED_FRACTION * nominal.max_wheel_speed_radps;
    let turn = TURN_SPEED_FRACTION * nominal.max_wheel_speed_radps;
    let mut rig = Rig::new(physics, friction, params);
    let (a0, p0, _) = rig.run(straight, straight, SETTLE_SECS);
    let (a1, p1, dyaw_straight) = rig.run(straight, straight, MEASURE_SECS);
    // Straight: the distance gives the mean radius, the heading change the radii's
    // difference (with the nominal track, refined below).
    let (dl, dr) = (a1.left_rad - a0.left_rad, a1.right_rad - a0.right_rad);
    let distance = ((p1.x - p0.x).powi(2) + (p1.y - p0.y).powi(2)).sqrt();
    let (b0, _, _) = rig.run(-turn, turn, SETTLE_SECS);
    let (b1, _, dyaw_turn) = rig.run(-turn, turn, MEASURE_SECS);
    let (tl, tr) = (b1.left_rad - b0.left_rad, b1.right_rad - b0.right_rad);
    if dl.abs() + dr.abs() < 1.0 || tr - tl < 1.0 || dyaw_turn.abs() < 0.5 {
        return None;
    }
    // Each wheel's radius is r (1 -/+ d) (left, right): the straight run turns by
    // r (s + d t) / b and the spot turn by r (u + d v) / b, with s, t and u, v the
    // differences and sums of the wheel angles; their ratio gives d, the straight
    // distance r (t + d s) / 2 gives r, the turn b.
    let (s, t) = (dr - dl, dr + dl);
    let (u, v) = (tr - tl, tr + tl);
    let k = dyaw_straight / dyaw_turn;
    let d = (s - k * u) / (k * v - t);
    let radius = 2.0 * distance / (t + d * s);
    let track = radius * (u + d * v) / dyaw_turn;
    let valid = d.is_finite() && d.abs() < 0.1 && track.is_finite() && track > 0.0;
    valid.then_some(EffectiveGeometry {
        wheel_radii_m: [radius * (1.0 - d), radius * (1.0 + d)],
        track_width_m: track,
    })
}

/// The calibration world: a floor and the robot.
struct Rig {
    world: SimWorld,
    robot: DiffDriveRobot,
    ramp: WheelRamp,
    params: DiffDriveParams,
    dt: f64,
}

impl Rig {
    fn new(physics: &PhysicsSettings, friction: f64, params: &DiffDriveParams) -> Self {
        let mut world = SimWorld::new(physics);
        world.add_ground([40.0, 40.0], Appearance::default(), friction);
        let robot = DiffDriveRobot::spawn(&mut world, params, "calibration", 0, Pose2::default());
        Self {
            world,
            robot,
            ramp: WheelRamp::default(),
            params: params.clone(),
            dt: physics.dt_secs,
        }
    }

    /// Runs the wheels at (left, right) rad/s through the motors' ramp for `secs`, and
    /// returns the encoders and the pose at the end, and the heading turned meanwhile
    /// (unwrapped step by step).
    fn run(&mut self, left: f64, right: f64, secs: f64) -> (WheelEncoders, Pose2, f64) {
        let target = WheelCommand {
            left_radps: left,
            right_radps: right,
        };
        let mut yaw = self.robot.pose2(&self.world).yaw;
        let mut turned = 0.0;
        for _ in 0..(secs / self.dt).round() as u64 {
            let cmd = self
                .ramp
                .update(target, self.params.max_wheel_accel_radps2, self.dt);
            self.robot
                .set_wheel_speeds(&mut self.world, cmd, self.params.motor_gain);
            self.world.step();
            // Read every step, so that the encoders unwrap exactly.
            let _ = self.robot.read_encoders(&self.world);
            let now = self.robot.pose2(&self.world).yaw;
            turned += roboloop_control::messages::wrap_angle(now - yaw);
            yaw = now;
        }
        (
            self.robot.read_encoders(&self.world),
            self.robot.pose2(&self.world),
            turned,
        )
    }
}

/// The nominal geometry as an [`EffectiveGeometry`].
pub fn nominal(geometry: &DiffDriveGeometry) -> EffectiveGeometry {
    EffectiveGeometry {
        wheel_radii_m: [geometry.wheel_radius_m; 2],
        track_width_m: geometry.track_width_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roboloop_control::Odometry;

    /// The physics of the shipped rover scenes: 240 Hz, 8 solver iterations.
    fn physics() -> PhysicsSettings {
        PhysicsSettings {
            dt_secs: 1.0 / 240.0,
            solver_iterations: 8,
            ..PhysicsSettings::default()
        }
    }

    #[test]
    fn the_wheels_roll_short_of_their_nominal_radius_and_the_fit_finds_it() {
        let params = DiffDriveParams::default();
        let fit = measure(&physics(), 1.0, &params).expect("the robot drives");
        let r = params.wheel_radius_m;
        for radius in fit.wheel_radii_m {
            let short = 1.0 - radius / r;
            assert!(short > 0.004 && short < 0.012, "{fit:?}");
        }
        let relative = fit.track_width_m / params.track_width_m - 1.0;
        assert!(relative.abs() < 0.05, "{fit:?}");
        assert_eq!(Some(fit), measure(&physics(), 1.0, &params), "repeatable");
    }

    /// A fresh drive from rest at the fit's speeds, twice as long: straight, then a spot
    /// turn the other way. The odometry on the fitted geometry ends the straight several
    /// times closer to the truth than on the nominal, and the turn with a third less
    /// heading error (0.016 against 0.026 rad: the switch from driving to turning slips,
    /// which the fit's settled stretches leave out). (Positions after a spot turn say little: the caster's drag
    /// moves the chassis centre by centimetres, which no geometry accounts for.) The fit
    /// holds at its speeds only: the effective radius grows with speed (0.049522,
    /// 0.049650, 0.049701 m at 0.2, 0.4 and 0.6 of the motors' largest speed, measured in
    /// this rig), and on a curve the chassis also skids outwards.
    #[test]
    fn odometry_on_the_fitted_geometry_drifts_less_than_on_the_nominal() {
        let params = DiffDriveParams::default();
        let fit = measure(&physics(), 1.0, &params).expect("the robot drives");
        let mut rig = Rig::new(&physics(), 1.0, &params);
        let nominal_geometry = params.geometry();
        let mut on_nominal = Odometry::new(Pose2::default());
        let mut on_fit = Odometry::new(Pose2::default());
        let start = rig.robot.read_encoders(&rig.world);
        on_nominal.update(&nominal_geometry, start);
        on_fit.update_with(start, fit.wheel_radii_m, fit.track_width_m);
        let max = nominal_geometry.max_wheel_speed_radps;
        let mut drive = |rig: &mut Rig, left: f64, right: f64, secs: f64| {
            let target = WheelCommand {
                left_radps: left * max,
                right_radps: right * max,
            };
            for _ in 0..(secs / rig.dt).round() as u64 {
                let cmd = rig
                    .ramp
                    .update(target, params.max_wheel_accel_radps2, rig.dt);
                rig.robot
                    .set_wheel_speeds(&mut rig.world, cmd, params.motor_gain);
                rig.world.step();
                let e = rig.robot.read_encoders(&rig.world);
                on_nominal.update(&nominal_geometry, e);
                on_fit.update_with(e, fit.wheel_radii_m, fit.track_width_m);
            }
            (on_nominal.pose, on_fit.pose, rig.robot.pose2(&rig.world))
        };
        let s = STRAIGHT_SPEED_FRACTION;
        let (nominal, fitted, truth) = drive(&mut rig, s, s, 2.0 * MEASURE_SECS);
        let off = |p: Pose2| ((p.x - truth.x).powi(2) + (p.y - truth.y).powi(2)).sqrt();
        assert!(truth.x > 2.0, "{truth:?}");
        assert!(
            off(fitted) < off(nominal) / 3.0,
            "after the straight: fitted {} m off, nominal {} m",
            off(fitted),
            off(nominal)
        );
        let (y0, n0, f0) = (truth.yaw, nominal.yaw, fitted.yaw);
        let t = TURN_SPEED_FRACTION;
        let (nominal, fitted, truth) = drive(&mut rig, t, -t, MEASURE_SECS);
        let turned = |a: f64, b: f64| roboloop_control::messages::wrap_angle(b - a);
        let truth_turn = turned(y0, truth.yaw);
        let (en, ef) = (
            (turned(n0, nominal.yaw) - truth_turn).abs(),
            (turned(f0, fitted.yaw) - truth_turn).abs(),
        );
        assert!(truth_turn.abs() > 1.0, "{truth_turn}");
        assert!(
            ef < en / 1.5,
            "the turn's heading error: fitted {ef} rad, nominal {en} rad"
        );
    }
}
