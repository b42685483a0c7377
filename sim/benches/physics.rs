//! One rapier step of each robot alone on a floor, at the rate its scenarios run it: the
//! three-wheeled rover (240 Hz, driving a circle), the quadrotor (400 Hz, hovering on a
//! fixed hover command, no contacts) and the Panda multibody with its peg (1 kHz, motors
//! holding the ready posture, contact parameters of the peg-in-hole scenes; no contacts,
//! yet about twice the step time of the arm in `arm_peg_in_hole.ron`, which holds another
//! posture above the plate: not investigated). The same steps inside whole scenario
//! worlds, `factory.ron` included, are in the root package's `benches/physics.rs`.
//!
//! Run: `cargo bench -p roboloop-sim --bench physics`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use roboloop_control::{Pose2, WheelCommand};
use roboloop_sim::{
    Appearance, DiffDriveParams, DiffDriveRobot, Panda, PandaParams, PhysicsSettings, Quadrotor,
    QuadrotorParams, SimWorld,
};

const URDF: &str = include_str!("../../assets/robots/panda.urdf");

/// A world with a 20 m floor.
fn world(settings: &PhysicsSettings) -> SimWorld {
    let mut world = SimWorld::new(settings);
    world.add_ground([20.0, 20.0], Appearance::default(), 1.0);
    world
}

fn bench_rover(c: &mut Criterion) {
    let params = DiffDriveParams::default();
    let mut world = world(&PhysicsSettings::default());
    let robot = DiffDriveRobot::spawn(&mut world, &params, "rover", 0, Pose2::new(0.0, 0.0, 0.0));
    let wheels = WheelCommand {
        left_radps: 4.0,
        right_radps: 6.0,
    };
    // One simulated second to get it rolling on its wheels.
    for _ in 0..240 {
        robot.set_wheel_speeds(&mut world, wheels, params.motor_gain);
        world.step();
    }
    c.bench_function("physics_step/rover_alone_240hz", |b| {
        b.iter(|| {
            robot.set_wheel_speeds(&mut world, wheels, params.motor_gain);
            world.step();
            black_box(&world);
        });
    });
}

fn bench_quadrotor(c: &mut Criterion) {
    let params = QuadrotorParams::default();
    let settings = PhysicsSettings {
        dt_secs: 1.0 / 400.0,
        solver_iterations: 4,
        ..PhysicsSettings::default()
    };
    let mut world = world(&settings);
    let start = Isometry3::from_parts(Translation3::new(0.0, 0.0, 5.0), UnitQuaternion::identity());
    let mut quad = Quadrotor::spawn(&mut world, &params, "quad", 0, start);
    let hover = params.hover_command(9.81);
    c.bench_function("physics_step/quadrotor_alone_400hz", |b| {
        b.iter(|| {
            quad.apply(&mut world, [hover; 4], settings.dt_secs);
            world.step();
            black_box(&world);
        });
    });
}

fn bench_panda(c: &mut Criterion) {
    let settings = PhysicsSettings {
        dt_secs: 1.0 / 1000.0,
        contact_recycling: false,
        static_contact_hz: 300.0,
        ..PhysicsSettings::default()
    };
    let mut world = world(&settings);
    // The peg-in-hole scenes' length unit (see sim/tests/peg_in_hole.rs).
    world.physics.integration_parameters.length_unit = 0.01;
    let params = PandaParams::default();
    let base = params.base_pose();
    let panda = Panda::spawn(&mut world, "panda", 0, URDF, base, &params).expect("panda loads");
    for _ in 0..100 {
        world.step();
    }
    c.bench_function("physics_step/panda_alone_1khz", |b| {
        b.iter(|| {
            world.step();
            black_box(&panda);
        });
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = bench_rover, bench_quadrotor, bench_panda
}
criterion_main!(benches);
