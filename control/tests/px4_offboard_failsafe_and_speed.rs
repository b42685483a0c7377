//! Protects the offboard interface on the simulated quad X: the full arm -> take-off ->
//! hold -> offboard sequence from the ground; PX4's streaming rule (setpoints stopping for
//! more than COM_OF_LOSS_T = 0.5 s, i.e. below 2 Hz, make the vehicle hold, then land and
//! disarm); offboard is refused without a stream; and a velocity setpoint of 2.47 m/s along
//! X (the paper's 150 m road flown at 2.47 m/s mean) is reached and held at altitude.

mod px4_common;

use nalgebra::Vector3;
use px4_common::{Quadrotor, fly, hovering_stack};
use roboloop_control::px4::{
    CommandRejected, FlightMode, FlightStack, OffboardSetpoint, Px4Params, TrajectorySetpoint,
};

#[test]
fn takeoff_from_ground_then_setpoint_loss_holds_then_lands() {
    let params = Px4Params {
        com_fail_act_t: 2.0,
        ..Default::default()
    };
    let mut quad = Quadrotor::new(Vector3::zeros(), false);
    let mut stack = FlightStack::new(params.clone(), quad.mixer());
    assert!(matches!(
        stack.start_offboard(0.0),
        Err(CommandRejected::WrongMode { .. })
    ));
    stack.commander_mut().arm().expect("disarmed");
    stack
        .commander_mut()
        .takeoff(3.0, &quad.state())
        .expect("armed");
    let mut t = fly(&mut quad, &mut stack, 0.0, 6.0, |_, _, _| {});
    assert!(
        matches!(stack.mode(), FlightMode::Hold { .. }),
        "{:?}",
        stack.mode()
    );
    assert!(
        (quad.position_m.z - 3.0).abs() < 0.1,
        "altitude {}",
        quad.position_m.z
    );
    assert!(matches!(
        stack.start_offboard(t),
        Err(CommandRejected::NoSetpointStream { .. })
    ));

    // Stream a NED setpoint 1 m north (world +Y) at 10 Hz for 3 s, then stop.
    let sp = OffboardSetpoint {
        position_ned_m: Some(Vector3::new(1.0, 0.0, -3.0)),
        yaw_ned_rad: Some(std::f64::consts::FRAC_PI_2),
        ..Default::default()
    }
    .to_world();
    stack.submit_setpoint(t, sp);
    stack.start_offboard(t).expect("streaming");
    let mut next_send = t;
    t = fly(&mut quad, &mut stack, t, 3.0, |now, _, s| {
        if now >= next_send {
            s.submit_setpoint(now, sp);
            next_send += 0.1;
        }
    });
    assert!(matches!(stack.mode(), FlightMode::Offboard));
    let stop_t = t;
    let (mut failsafe_at, mut land_at, mut disarm_at) = (None, None, None);
    let mut pos_at_failsafe = Vector3::zeros();
    let mut max_drift: f64 = 0.0;
    fly(&mut quad, &mut stack, t, 12.0, |now, q, s| match s.mode() {
        FlightMode::FailsafeHold { position_m, .. } => {
            if failsafe_at.is_none() {
                failsafe_at = Some(now - stop_t);
                pos_at_failsafe = position_m;
            }
            max_drift = max_drift.max((q.position_m - pos_at_failsafe).norm());
        }
        FlightMode::Land { .. } if land_at.is_none() => land_at = Some(now - stop_t),
        FlightMode::Disarmed if disarm_at.is_none() => disarm_at = Some(now - stop_t),
        _ => {}
    });
    let failsafe_at = failsafe_at.expect("failsafe hold");
    let land_at = land_at.expect("lands");
    println!(
        "last setpoint at 0 s: hold at {failsafe_at:.3} s (drift {max_drift:.3} m), land at {land_at:.2} s, disarmed at {disarm_at:?} s, final z {:.3} m",
        quad.position_m.z
    );
    assert!(failsafe_at > params.com_of_loss_t - 0.1 && failsafe_at < params.com_of_loss_t + 0.05);
    assert!((land_at - failsafe_at - params.com_fail_act_t).abs() < 0.05);
    assert!(max_drift < 0.1, "drift in hold {max_drift}");
    assert!(disarm_at.is_some(), "disarmed after landing");
    assert!(quad.position_m.z < 0.01);
    // It landed where it held: 1 m north of the take-off point.
    assert!(
        (quad.position_m.y - 1.0).abs() < 0.1 && quad.position_m.x.abs() < 0.1,
        "{:?}",
        quad.position_m
    );
}

#[test]
fn velocity_setpoint_of_2_47_mps_is_reached() {
    let mut quad = Quadrotor::new(Vector3::new(0.0, 0.0, 10.0), true);
    let mut stack = hovering_stack(&quad, Px4Params::default());
    let t = fly(&mut quad, &mut stack, 0.0, 1.0, |_, _, _| {});
    let sp = TrajectorySetpoint {
        position_m: Some(Vector3::new(f64::NAN, f64::NAN, 10.0)),
        velocity_mps: Some(Vector3::new(2.47, 0.0, 0.0)),
        yaw_rad: Some(0.0),
        ..Default::default()
    };
    stack.submit_setpoint(t, sp);
    stack.start_offboard(t).expect("streaming");
    let mut reached_at = None;
    let (mut speed_err_max, mut alt_err_max): (f64, f64) = (0.0, 0.0);
    let end = fly(&mut quad, &mut stack, t, 62.0, |now, q, s| {
        s.submit_setpoint(now, sp);
        if reached_at.is_none() && (q.velocity_mps.x - 2.47).abs() < 0.05 {
            reached_at = Some(now - t);
        }
        if now - t > 15.0 {
            speed_err_max =
                speed_err_max.max((q.velocity_mps - Vector3::new(2.47, 0.0, 0.0)).norm());
            alt_err_max = alt_err_max.max((q.position_m.z - 10.0).abs());
        }
    });
    let distance = quad.position_m.x;
    println!(
        "2.47 m/s: within 0.05 m/s after {reached_at:?} s; after 15 s max speed error {speed_err_max:.4} m/s, max altitude error {alt_err_max:.4} m; {distance:.1} m in {:.1} s",
        end - t
    );
    assert!(reached_at.expect("reaches 2.47 m/s") < 4.0);
    assert!(speed_err_max < 0.02);
    assert!(alt_err_max < 0.02);
    assert!(distance > 150.0, "{distance} m");
}
