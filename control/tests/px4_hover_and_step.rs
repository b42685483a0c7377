//! Protects the PX4-like cascade's basic flying qualities on a simulated 1.5 kg quad X: from
//! an offset, tilted start it settles to hover within 5 mm of its setpoint with thrust equal
//! to the weight within 1 %, and a raw 1 m position step (no trajectory smoothing) settles
//! within 6 s. Overshoot bounds: vertical 10 %; horizontal 16 %, because with PX4's default
//! MPC_XY_VEL_I_ACC = 0.4 and the attitude loop's lag (MC_PITCH_P = 4) a raw step measures
//! 15.3 % here (9.4 % without the integrator). PX4 itself smooths position steps upstream.

mod px4_common;

use nalgebra::Vector3;
use px4_common::{G, MASS_KG, Quadrotor, fly, hovering_stack};
use roboloop_control::px4::{FlightMode, Px4Params, TrajectorySetpoint};

#[test]
fn hovers_within_5_mm_with_weight_equal_thrust() {
    let mut quad = Quadrotor::new(Vector3::new(0.0, 0.0, 5.0), true);
    let mut stack = hovering_stack(&quad, Px4Params::default());
    // Hold is latched at (0, 0, 5); now displace and tilt the vehicle.
    fly(&mut quad, &mut stack, 0.0, 0.1, |_, _, _| {});
    quad.position_m = Vector3::new(0.3, -0.2, 4.6);
    quad.attitude = nalgebra::UnitQuaternion::from_euler_angles(0.2, -0.1, 0.3);
    let t = fly(&mut quad, &mut stack, 0.1, 20.0, |_, _, _| {});
    assert!(
        matches!(stack.mode(), FlightMode::Hold { .. }),
        "{:?}",
        stack.mode()
    );
    let mut max_err: f64 = 0.0;
    let mut thrust_sum = 0.0;
    let mut n = 0.0;
    fly(&mut quad, &mut stack, t, 5.0, |_, q, _| {
        max_err = max_err.max((q.position_m - Vector3::new(0.0, 0.0, 5.0)).norm());
        thrust_sum += q
            .rotor_speed_radps
            .iter()
            .map(|w| q.k_thrust * w * w)
            .sum::<f64>();
        n += 1.0;
    });
    let thrust = thrust_sum / n;
    println!(
        "hover after 20 s from a 0.5 m / 0.4 rad offset: max position error {:.3e} m, mean thrust {:.4} N vs weight {:.4} N",
        max_err,
        thrust,
        MASS_KG * G
    );
    assert!(max_err < 0.005, "hover error {max_err} m");
    assert!(
        (thrust / (MASS_KG * G) - 1.0).abs() < 0.01,
        "thrust {thrust}"
    );
}

#[test]
fn one_metre_step_settles_without_large_overshoot() {
    for axis in [0usize, 2] {
        let mut quad = Quadrotor::new(Vector3::new(0.0, 0.0, 5.0), true);
        let mut stack = hovering_stack(&quad, Px4Params::default());
        let t = fly(&mut quad, &mut stack, 0.0, 3.0, |_, _, _| {});
        let mut target = Vector3::new(0.0, 0.0, 5.0);
        target[axis] += 1.0;
        let sp = TrajectorySetpoint {
            position_m: Some(target),
            yaw_rad: Some(0.0),
            ..Default::default()
        };
        stack.submit_setpoint(t, sp);
        stack.start_offboard(t).expect("streaming");
        let (mut peak, mut settled_at) = (0.0f64, None::<f64>);
        fly(&mut quad, &mut stack, t, 10.0, |now, q, s| {
            s.submit_setpoint(now, sp);
            let progress = q.position_m[axis] - if axis == 2 { 5.0 } else { 0.0 };
            peak = peak.max(progress);
            let inside = (progress - 1.0).abs() < 0.05;
            match (inside, settled_at) {
                (true, None) => settled_at = Some(now - t),
                (false, Some(_)) => settled_at = None,
                _ => {}
            }
        });
        let overshoot = (peak - 1.0).max(0.0) * 100.0;
        let settle = settled_at.expect("settles within 10 s");
        println!("axis {axis}: overshoot {overshoot:.1} %, 5 % settling time {settle:.2} s");
        let bound = if axis == 2 { 10.0 } else { 16.0 };
        assert!(overshoot <= bound, "overshoot {overshoot} %");
        assert!(settle < 6.0, "settling time {settle} s");
    }
}
