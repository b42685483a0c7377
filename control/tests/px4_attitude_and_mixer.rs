//! Protects the inner loops on the simulated quad X: a 90 deg yaw step is tracked (with
//! PX4's yaw weight keeping roll/pitch near level meanwhile), a large attitude step never
//! commands or reaches body rates beyond MC_*RATE_MAX (220/200 deg/s), the mixer's
//! allocation inverts the rotor geometry, keeps outputs in [0, 1] and, when saturated, keeps
//! the roll/pitch torque and gives up thrust and yaw instead.

mod px4_common;

use nalgebra::{UnitQuaternion, Vector3};
use px4_common::{Quadrotor, fly, hovering_stack};
use roboloop_control::px4::{FlightMode, Px4Params, TrajectorySetpoint};

#[test]
fn yaw_step_of_90_degrees_is_tracked() {
    let mut quad = Quadrotor::new(Vector3::new(0.0, 0.0, 5.0), true);
    let mut stack = hovering_stack(&quad, Px4Params::default());
    let t = fly(&mut quad, &mut stack, 0.0, 1.0, |_, _, _| {});
    let sp = TrajectorySetpoint {
        position_m: Some(Vector3::new(0.0, 0.0, 5.0)),
        yaw_rad: Some(std::f64::consts::FRAC_PI_2),
        ..Default::default()
    };
    stack.submit_setpoint(t, sp);
    stack.start_offboard(t).expect("streaming");
    let (mut reached_at, mut max_tilt_deg, mut peak_deg) = (None::<f64>, 0.0f64, 0.0f64);
    fly(&mut quad, &mut stack, t, 6.0, |now, q, s| {
        s.submit_setpoint(now, sp);
        let yaw = q.state().yaw_rad().to_degrees();
        peak_deg = peak_deg.max(yaw);
        if reached_at.is_none() && (yaw - 90.0).abs() < 2.0 {
            reached_at = Some(now - t);
        }
        max_tilt_deg = max_tilt_deg.max((q.attitude * Vector3::z()).z.acos().to_degrees());
    });
    let final_yaw = quad.state().yaw_rad().to_degrees();
    println!(
        "yaw step: within 2 deg after {reached_at:?} s, peak {peak_deg:.1} deg, final {final_yaw:.2} deg, max tilt {max_tilt_deg:.2} deg"
    );
    assert!(matches!(stack.mode(), FlightMode::Offboard));
    assert!(reached_at.expect("reaches 90 deg") < 3.0);
    assert!((final_yaw - 90.0).abs() < 0.5, "final yaw {final_yaw}");
    assert!(peak_deg < 100.0, "yaw overshoot to {peak_deg}");
    assert!(
        max_tilt_deg < 3.0,
        "tilt {max_tilt_deg} deg during a pure yaw step"
    );
}

#[test]
fn rate_limits_are_respected() {
    let params = Px4Params::default();
    let mut quad = Quadrotor::new(Vector3::new(0.0, 0.0, 20.0), true);
    let mut stack = hovering_stack(&quad, params.clone());
    let t = fly(&mut quad, &mut stack, 0.0, 0.5, |_, _, _| {});
    // Knock the vehicle 80 deg in roll and 170 deg in yaw: the recovery saturates every rate.
    quad.attitude = UnitQuaternion::from_euler_angles(80f64.to_radians(), 0.0, 170f64.to_radians());
    let limits = Vector3::new(
        params.mc_rollrate_max,
        params.mc_pitchrate_max,
        params.mc_yawrate_max,
    )
    .map(f64::to_radians);
    let (mut max_sp, mut max_rate) = (Vector3::<f64>::zeros(), Vector3::<f64>::zeros());
    fly(&mut quad, &mut stack, t, 8.0, |_, q, s| {
        max_sp = max_sp.zip_map(&s.rate_setpoint_radps(), |m, v| m.max(v.abs()));
        max_rate = max_rate.zip_map(&q.body_rate_radps, |m, v| m.max(v.abs()));
    });
    println!(
        "max rate setpoint {:.1?} deg/s, max body rate {:.1?} deg/s",
        max_sp.map(f64::to_degrees),
        max_rate.map(f64::to_degrees)
    );
    for i in 0..3 {
        assert!(max_sp[i] <= limits[i] + 1e-12);
        assert!(
            max_rate[i] <= limits[i] * 1.1,
            "axis {i}: {} deg/s",
            max_rate[i].to_degrees()
        );
    }
    // The limit is reached (the test could fail if the rates were clamped far lower).
    assert!(max_sp.x > 0.99 * limits.x);
    let tilt = (quad.attitude * Vector3::z()).z.acos().to_degrees();
    assert!(tilt < 2.0, "recovered to {tilt} deg");
}

#[test]
fn mixer_inverts_geometry_and_keeps_roll_pitch_when_saturated() {
    let mixer = Quadrotor::new(Vector3::zeros(), false).mixer();
    let round_trip = mixer.effectiveness() * mixer.mix_matrix();
    assert!((round_trip - nalgebra::Matrix4::identity()).abs().max() < 1e-9);

    // Unsaturated: delivered exactly.
    let out = mixer.allocate(Vector3::new(0.1, -0.05, 0.02), 0.5);
    let produced = mixer.produced(&out.commands);
    assert!(
        (produced - nalgebra::Vector4::new(0.1, -0.05, 0.02, 0.5))
            .abs()
            .max()
            < 1e-9
    );

    // Near full thrust, or mid thrust with a large yaw demand: roll/pitch kept, thrust and yaw
    // give. (At low thrust airmode-off PX4 must shrink roll/pitch instead: thrust never rises.)
    for (torque, thrust) in [
        (Vector3::new(0.4, 0.2, 0.5), 0.95),
        (Vector3::new(-0.3, 0.3, -0.8), 0.5),
    ] {
        let out = mixer.allocate(torque, thrust);
        assert!(
            out.commands.iter().all(|u| (0.0..=1.0).contains(u)),
            "{:?}",
            out.commands
        );
        let produced = mixer.produced(&out.commands);
        println!("asked {torque:?} at {thrust}: got {produced:?}");
        assert!((produced.x - torque.x).abs() < 1e-9 && (produced.y - torque.y).abs() < 1e-9);
        assert!(produced.z.abs() < torque.z.abs());
        assert!(out.saturation.positive[2] || out.saturation.negative[2]);
    }
    let low = mixer.allocate(Vector3::new(0.3, 0.0, 0.0), 0.1);
    let produced = mixer.produced(&low.commands);
    assert!(low.commands.iter().all(|u| (0.0..=1.0).contains(u)));
    assert!(
        produced.x < 0.3 && (produced.w - 0.1).abs() < 1e-9,
        "{produced:?}"
    );
}
