//! The quadrotor with the PX4-like flight stack in the loop: take-off and hover, a position
//! step, a straight line at 2.5 m/s, determinism and snapshots, and rotor order.
//!
//! Timing: physics at 1/400 s with the rate loop on every physics step (400 Hz, PX4's cap)
//! and the position loop at 50 Hz inside the stack; offboard setpoints stream at 50 Hz.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use roboloop_control::px4::{FlightMode, FlightStack, Px4Params, TrajectorySetpoint};
use roboloop_sim::{Appearance, PhysicsSettings, Quadrotor, QuadrotorParams, SimWorld};

const DT: f64 = 1.0 / 400.0;
const GRAVITY: f64 = 9.81;

struct Rig {
    world: SimWorld,
    quad: Quadrotor,
    stack: FlightStack,
    t: f64,
}

impl Rig {
    fn new(start: Isometry3<f64>) -> Self {
        let settings = PhysicsSettings {
            dt_secs: DT,
            gravity_mps2: [0.0, 0.0, -GRAVITY],
            ..PhysicsSettings::default()
        };
        let mut world = SimWorld::new(&settings);
        world.add_ground([400.0, 400.0], Appearance::default(), 0.8);
        let params = QuadrotorParams::default();
        let quad = Quadrotor::spawn(&mut world, &params, "quad", 0, start);
        let px4 = Px4Params {
            mpc_thr_hover: params.hover_command(GRAVITY),
            ..Px4Params::default()
        };
        let stack = FlightStack::new(px4, params.mixer().expect("quad-X geometry"));
        Self {
            world,
            quad,
            stack,
            t: 0.0,
        }
    }

    fn on_ground() -> Self {
        let z = QuadrotorParams::default().resting_height_m();
        Self::new(Isometry3::translation(0.0, 0.0, z))
    }

    fn step(&mut self) {
        let state = self.quad.state(&self.world);
        let out = self.stack.step(self.t, DT, &state);
        self.quad.apply(&mut self.world, out.commands, DT);
        self.world.step();
        self.t += DT;
    }

    fn steps(&mut self, secs: f64) {
        for _ in 0..(secs / DT).round() as usize {
            self.step();
        }
    }

    fn position(&self) -> Vector3<f64> {
        self.quad.state(&self.world).position_m
    }

    /// Arms, takes off to `altitude_m` and waits until the commander holds.
    fn take_off(&mut self, altitude_m: f64) {
        let state = self.quad.state(&self.world);
        let commander = self.stack.commander_mut();
        commander.arm().expect("arm");
        commander.takeoff(altitude_m, &state).expect("takeoff");
        for _ in 0..(15.0 / DT) as usize {
            self.step();
            if matches!(self.stack.mode(), FlightMode::Hold { .. }) {
                return;
            }
        }
        panic!("no hold after 15 s: {:?}", self.stack.mode());
    }

    /// Streams `setpoint(t)` at 50 Hz for `secs` in offboard mode, calling `each` per step.
    fn offboard(
        &mut self,
        secs: f64,
        mut setpoint: impl FnMut(f64) -> TrajectorySetpoint,
        mut each: impl FnMut(&Rig),
    ) {
        let t0 = self.t;
        self.stack.submit_setpoint(self.t, setpoint(0.0));
        self.stack.start_offboard(self.t).expect("offboard");
        let mut last = self.t;
        for _ in 0..(secs / DT).round() as usize {
            if self.t - last >= 0.02 - 1e-9 {
                self.stack.submit_setpoint(self.t, setpoint(self.t - t0));
                last = self.t;
            }
            self.step();
            each(self);
        }
    }
}

fn hold_at(p: Vector3<f64>) -> impl FnMut(f64) -> TrajectorySetpoint {
    move |_| TrajectorySetpoint {
        position_m: Some(p),
        yaw_rad: Some(0.0),
        ..Default::default()
    }
}

#[test]
fn takes_off_and_hovers_at_2_m_within_1_cm() {
    let mut rig = Rig::on_ground();
    rig.take_off(2.0);
    rig.steps(5.0);
    let mut worst = 0.0f64;
    for _ in 0..(2.0 / DT) as usize {
        rig.step();
        let p = rig.position();
        worst = worst.max((p - Vector3::new(0.0, 0.0, 2.0)).norm());
    }
    assert!(worst < 0.01, "hover error {worst} m");
    // Equilibrium: the rotors carry the weight within 1 %.
    let thrust: f64 = rig.quad.rotor_thrusts_n().iter().sum();
    let weight = rig.quad.params.mass_kg() * GRAVITY;
    assert!(
        (thrust - weight).abs() < 0.01 * weight,
        "thrust {thrust} N vs weight {weight} N"
    );
    println!(
        "hover: worst error over 2 s {worst:.4} m, thrust/weight {:.4}",
        thrust / weight
    );
    assert!(rig.world.check_finite().is_ok());
}

#[test]
fn one_metre_step_settles_with_overshoot_below_20_percent() {
    let mut rig = Rig::on_ground();
    rig.take_off(2.0);
    rig.steps(3.0);
    let target = Vector3::new(1.0, 0.0, 2.0);
    let mut max_x = f64::NEG_INFINITY;
    let mut last_outside = 0.0;
    let mut max_z_dev = 0.0f64;
    let mut t = 0.0;
    rig.offboard(8.0, hold_at(target), |r| {
        t += DT;
        let p = r.position();
        max_x = max_x.max(p.x);
        max_z_dev = max_z_dev.max((p.z - 2.0).abs());
        if (p - target).norm() > 0.05 {
            last_outside = t;
        }
    });
    let overshoot = max_x - 1.0;
    println!(
        "step: overshoot {:.1} %, settled within 5 cm after {last_outside:.2} s, \
         altitude deviation {max_z_dev:.3} m",
        overshoot * 100.0
    );
    assert!(overshoot < 0.2, "overshoot {overshoot}");
    assert!(last_outside < 5.0, "settling time {last_outside} s");
    assert!((rig.position() - target).norm() < 0.02);
}

#[test]
fn straight_line_at_2_5_mps_keeps_cross_track_error_small() {
    let mut rig = Rig::on_ground();
    rig.take_off(2.0);
    rig.steps(2.0);
    let heading = 30f64.to_radians();
    let u = Vector3::new(heading.cos(), heading.sin(), 0.0);
    let start = Vector3::new(0.0, 0.0, 2.0);
    let speed = 2.5;
    let mut t = 0.0;
    let (mut max_xte, mut sum_sq, mut n) = (0.0f64, 0.0, 0usize);
    let mut speeds = Vec::new();
    rig.offboard(
        12.0,
        |ts| TrajectorySetpoint {
            position_m: Some(start + u * speed * ts),
            velocity_mps: Some(u * speed),
            yaw_rad: Some(heading),
            ..Default::default()
        },
        |r| {
            t += DT;
            let s = r.quad.state(&r.world);
            let rel = s.position_m - start;
            let xte = (rel - u * rel.dot(&u)).norm();
            if t > 3.0 {
                max_xte = max_xte.max(xte);
                sum_sq += xte * xte;
                n += 1;
                speeds.push(s.velocity_mps.dot(&u));
            }
        },
    );
    let rms = (sum_sq / n.max(1) as f64).sqrt();
    let mean_speed = speeds.iter().sum::<f64>() / speeds.len().max(1) as f64;
    println!("line: cross-track rms {rms:.4} m, max {max_xte:.4} m, speed {mean_speed:.3} m/s");
    assert!(max_xte < 0.05, "max cross-track {max_xte} m");
    assert!((mean_speed - speed).abs() < 0.05, "speed {mean_speed}");
}

/// A fingerprint of a run: bits of every state every 10 steps.
fn flight_bits() -> Vec<u64> {
    let mut rig = Rig::on_ground();
    rig.take_off(1.5);
    let mut bits = Vec::new();
    rig.offboard(3.0, hold_at(Vector3::new(1.0, -0.5, 1.5)), |r| {
        let s = r.quad.state(&r.world);
        bits.extend(s.position_m.iter().map(|v| v.to_bits()));
        bits.extend(s.attitude.coords.iter().map(|v| v.to_bits()));
    });
    bits.extend(r_motors(&rig));
    bits
}

fn r_motors(rig: &Rig) -> Vec<u64> {
    rig.quad
        .motors()
        .rotor_speed_radps
        .iter()
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn two_runs_are_bit_identical() {
    assert_eq!(flight_bits(), flight_bits());
}

#[test]
fn snapshot_of_world_and_motors_continues_identically() {
    let mut rig = Rig::on_ground();
    rig.take_off(1.0);
    let world_bytes = rig.world.snapshot().expect("snapshot");
    let quad_bytes =
        bincode::serde::encode_to_vec(&rig.quad, bincode::config::standard()).expect("encode");
    let mut copy = Rig {
        world: SimWorld::restore(&world_bytes).expect("restore"),
        quad: bincode::serde::decode_from_slice(&quad_bytes, bincode::config::standard())
            .expect("decode")
            .0,
        stack: rig.stack.clone(),
        t: rig.t,
    };
    rig.steps(1.0);
    copy.steps(1.0);
    let bits = |r: &Rig| r.position().map(f64::to_bits);
    assert_eq!(bits(&rig), bits(&copy));
    assert_eq!(r_motors(&rig), r_motors(&copy));
}

/// Each motor alone turns the body the way control's mixer says it does.
#[test]
fn rotor_order_and_spin_match_the_mixer() {
    let params = QuadrotorParams::default();
    let mixer = params.mixer().expect("mixer");
    for motor in 0..4 {
        let mut world = SimWorld::new(&PhysicsSettings {
            dt_secs: DT,
            gravity_mps2: [0.0; 3],
            ..PhysicsSettings::default()
        });
        let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.8);
        let pose = Isometry3::from_parts(Vector3::new(3.0, -2.0, 5.0).into(), yaw);
        let mut quad = Quadrotor::spawn(&mut world, &params, "quad", 0, pose);
        let mut command = [0.0; 4];
        command[motor] = 1.0;
        for _ in 0..20 {
            quad.apply(&mut world, command, DT);
            world.step();
        }
        let rate = quad.state(&world).body_rate_radps;
        let produced = mixer.produced(&command);
        for axis in 0..3 {
            assert_eq!(
                rate[axis].signum(),
                produced[axis].signum(),
                "motor {motor} axis {axis}: rate {rate:?} vs mixer {produced:?}"
            );
        }
        // Roll and pitch acceleration ratio follows the geometry (|x| = |y| for an X).
        assert!((rate.x.abs() - rate.y.abs()).abs() < 0.05 * rate.x.abs());
    }
}
