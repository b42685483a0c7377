//! Each robot: its body, camera, controller and task.

use std::path::Path;

use roboloop_sim::DiffDriveParams;

use super::{Checker, num};
use crate::scenario::schema::*;

pub(super) fn check_robot(c: &mut Checker, p: &str, r: &RobotSpec, base: &Path) {
    let t = format!("{p}.task");
    match &r.kind {
        RobotKind::DiffDrive(d) => {
            check_diff_drive(c, &format!("{p}.kind"), d);
            if r.task.goal.is_none() {
                c.fail(&t, "the wheeled robot's task needs a goal".into());
            }
            if matches!(
                r.controller,
                ControllerSpec::RoadFollowing(_) | ControllerSpec::PegInHole
            ) {
                c.fail(
                    &format!("{p}.controller"),
                    "the wheeled robot runs GoToGoal, Navigation or External".into(),
                );
            }
        }
        RobotKind::Arm(_) => {
            // The arm's own checks (time step, contact settings, peg vs holes) run when
            // it is compiled; here, the controller must match.
            if !matches!(
                r.controller,
                ControllerSpec::PegInHole | ControllerSpec::External(_)
            ) {
                c.fail(
                    &format!("{p}.controller"),
                    "the arm runs the PegInHole or External controller".into(),
                );
            }
        }
        RobotKind::Quadrotor(q) => check_quadrotor(c, p, q, r),
    }
    if let Some(s) = r.start.along_road_m {
        c.non_negative(&format!("{p}.start.along_road_m"), s);
    }
    if let Some(d) = r.task.follow_road_m {
        c.positive(&format!("{t}.follow_road_m"), d);
    }
    if let Some(d) = r.task.max_cross_track_m {
        c.positive(&format!("{t}.max_cross_track_m"), d);
    }
    for k in 0..2 {
        c.finite(&format!("{p}.start.position_m[{k}]"), r.start.position_m[k]);
    }
    c.finite(&format!("{p}.start.yaw_deg"), r.start.yaw_deg);
    if let Some(cam) = &r.sensors.camera {
        check_camera(c, &format!("{p}.sensors.camera"), cam);
    }
    let e = &r.sensors.encoders;
    let q = format!("{p}.sensors.encoders");
    if matches!(r.kind, RobotKind::DiffDrive(_)) {
        c.closed_range(
            &format!("{q}.noise_std_counts"),
            e.noise_std_counts,
            0.0,
            1e3,
        );
        for (name, v) in [
            ("radius_error_std", e.radius_error_std),
            ("track_width_error_std", e.track_width_error_std),
        ] {
            c.closed_range(&format!("{q}.{name}"), v, 0.0, 0.1);
        }
    } else if *e != EncoderSpec::default() {
        c.fail(&q, "only a wheeled robot has wheel encoders".into());
    }
    if let PerceptionSpec::Model {
        path,
        threshold_logit,
    } = &r.perception
    {
        c.file(&format!("{p}.perception.path"), base, path);
        c.finite(
            &format!("{p}.perception.threshold_logit"),
            f64::from(*threshold_logit),
        );
    }
    let q = format!("{p}.controller");
    match &r.controller {
        ControllerSpec::RoadFollowing(_) | ControllerSpec::PegInHole => {}
        ControllerSpec::External(e) => {
            c.rate(&format!("{q}.rate_hz"), e.rate_hz);
            if let Some(a) = e.altitude_m {
                c.positive(&format!("{q}.altitude_m"), a);
            }
        }
        ControllerSpec::Navigation(n) => {
            if r.sensors.camera.is_none() {
                c.fail(&q, "Navigation needs a camera (sensors.camera)".into());
            }
            check_navigation(c, &q, n);
        }
        ControllerSpec::GoToGoal {
            rate_hz,
            waypoints_m,
            tuning,
        } => check_go_to_goal(c, &q, *rate_hz, waypoints_m, tuning),
    }
    if let Some(goal) = &r.task.goal {
        c.finite(&format!("{t}.goal.position_m[0]"), goal.position_m[0]);
        c.finite(&format!("{t}.goal.position_m[1]"), goal.position_m[1]);
        c.positive(&format!("{t}.goal.radius_m"), goal.radius_m);
    }
    if let Some(limit) = r.task.time_limit_secs {
        c.positive(&format!("{t}.time_limit_secs"), limit);
    }
}

/// A quadrotor's body, controller and camera.
fn check_quadrotor(c: &mut Checker, p: &str, q: &roboloop_sim::QuadrotorParams, r: &RobotSpec) {
    let k = format!("{p}.kind");
    for (name, v) in [
        ("body_mass_kg", q.body_mass_kg),
        ("arm_length_m", q.arm_length_m),
        ("motor_mass_kg", q.motor_mass_kg),
        ("motor_time_constant_s", q.motor_time_constant_s),
        ("max_rotor_speed_radps", q.max_rotor_speed_radps),
        ("thrust_coefficient", q.thrust_coefficient),
        ("torque_coefficient", q.torque_coefficient),
    ] {
        c.positive(&format!("{k}.{name}"), v);
    }
    c.closed_range(
        &format!("{k}.thrust_model_factor"),
        q.thrust_model_factor,
        0.0,
        1.0,
    );
    match &r.controller {
        ControllerSpec::RoadFollowing(f) => {
            let q = format!("{p}.controller");
            c.positive(&format!("{q}.altitude_m"), f.altitude_m);
            c.rate(&format!("{q}.guidance_rate_hz"), f.guidance_rate_hz);
            c.positive(
                &format!("{q}.guidance.max_speed_mps"),
                f.guidance.max_speed_mps,
            );
        }
        ControllerSpec::External(_) => {}
        _ => c.fail(
            &format!("{p}.controller"),
            "a quadrotor flies with the RoadFollowing or External controller".into(),
        ),
    }
    if r.sensors.camera.is_none() {
        c.fail(
            &format!("{p}.sensors"),
            "road following needs a camera".into(),
        );
    }
}

/// A camera at `q`.
fn check_camera(c: &mut Checker, q: &str, cam: &CameraSpec) {
    for (name, v) in [("width_px", cam.width_px), ("height_px", cam.height_px)] {
        if !(8..=4096).contains(&v) {
            c.fail(
                &format!("{q}.{name}"),
                format!("{v} is out of range [8, 4096]"),
            );
        }
    }
    c.closed_range(&format!("{q}.fov_deg"), cam.fov_deg, 1.0, 179.0);
    c.rate(&format!("{q}.rate_hz"), cam.rate_hz);
    for k in 0..3 {
        c.finite(
            &format!("{q}.mount_position_m[{k}]"),
            cam.mount_position_m[k],
        );
    }
    c.closed_range(
        &format!("{q}.tilt_down_deg"),
        cam.tilt_down_deg,
        -90.0,
        90.0,
    );
    c.positive(&format!("{q}.near_m"), cam.near_m);
    if cam.far_m <= cam.near_m {
        c.fail(
            &format!("{q}.far_m"),
            format!("{} must exceed near_m ({})", cam.far_m, cam.near_m),
        );
    }
    c.non_negative(&format!("{q}.noise_std"), cam.noise_std);
    c.non_negative(&format!("{q}.blur_sigma_px"), cam.blur_sigma_px);
    c.closed_range(&format!("{q}.exposure"), cam.exposure, 0.0, 10.0);
    c.closed_range(&format!("{q}.brightness"), cam.brightness, -1.0, 1.0);
}

/// The navigation pipeline's tuning at `q`.
fn check_navigation(c: &mut Checker, q: &str, n: &NavigationSpec) {
    c.rate(&format!("{q}.rate_hz"), n.rate_hz);
    c.rate(&format!("{q}.planner_rate_hz"), n.planner_rate_hz);
    // The grid's cells per side are view range over resolution: bounded to 2000 here.
    c.closed_range(
        &format!("{q}.map_resolution_m"),
        n.map_resolution_m,
        0.005,
        1.0,
    );
    c.closed_range(&format!("{q}.view_range_m"), n.view_range_m, 0.1, 50.0);
    c.closed_range(
        &format!("{q}.obstacle_range_m"),
        n.obstacle_range_m,
        0.1,
        50.0,
    );
    if n.view_range_m / n.map_resolution_m > 2000.0 {
        c.fail(
            &format!("{q}.map_resolution_m"),
            format!(
                "{} m cells over a {} m view are more than 2000 cells a side",
                n.map_resolution_m, n.view_range_m
            ),
        );
    }
    if let Some(t) = n.clear_map_after_secs {
        c.positive(&format!("{q}.clear_map_after_secs"), t);
    }
    if let Some(t) = n.obstacle_memory_secs {
        c.positive(&format!("{q}.obstacle_memory_secs"), t);
    }
    if n.mask_closing_px > 32 {
        c.fail(
            &format!("{q}.mask_closing_px"),
            format!("{} is out of range [0, 32]", n.mask_closing_px),
        );
    }
    if n.mask_fill_holes_px > 100_000 {
        c.fail(
            &format!("{q}.mask_fill_holes_px"),
            format!("{} is out of range [0, 100000]", n.mask_fill_holes_px),
        );
    }
    c.open_range(
        &format!("{q}.free_probability"),
        shortest_f64(n.free_probability),
        0.0,
        0.5,
    );
    let o = &n.occupancy;
    c.open_range(
        &format!("{q}.occupancy.occupied_probability"),
        shortest_f64(o.occupied_probability),
        0.0,
        1.0,
    );
    c.open_range(
        &format!("{q}.occupancy.max_observation_probability"),
        shortest_f64(o.max_observation_probability),
        0.5,
        1.0,
    );
    if o.min_log_odds >= 0.0 {
        c.fail(
            &format!("{q}.occupancy.min_log_odds"),
            format!("{} must be negative", num(shortest_f64(o.min_log_odds))),
        );
    }
    if o.max_log_odds <= 0.0 {
        c.fail(
            &format!("{q}.occupancy.max_log_odds"),
            format!("{} must be positive", num(shortest_f64(o.max_log_odds))),
        );
    }
    if let Some(near) = &n.near_free {
        c.non_negative(&format!("{q}.near_free.range_m"), near.range_m);
        c.closed_range(
            &format!("{q}.near_free.probability"),
            shortest_f64(near.probability),
            shortest_f64(n.free_probability),
            0.5,
        );
    }
    c.open_range(
        &format!("{q}.occupied_probability"),
        shortest_f64(n.occupied_probability),
        0.5,
        1.0,
    );
    c.non_negative(&format!("{q}.confident_range_m"), n.confident_range_m);
    c.non_negative(&format!("{q}.replan_hysteresis"), n.replan_hysteresis);
    c.closed_range(
        &format!("{q}.obstacle_overhang_m"),
        n.obstacle_overhang_m,
        0.0,
        0.5,
    );
    c.open_range(
        &format!("{q}.far_occupied_probability"),
        shortest_f64(n.far_occupied_probability),
        0.5,
        1.0,
    );
    c.positive(
        &format!("{q}.inflation.robot_radius_m"),
        n.inflation.robot_radius_m,
    );
    if n.inflation.inflation_radius_m < n.inflation.robot_radius_m {
        c.fail(
            &format!("{q}.inflation.inflation_radius_m"),
            format!(
                "{} must be at least robot_radius_m ({})",
                n.inflation.inflation_radius_m, n.inflation.robot_radius_m
            ),
        );
    }
    c.non_negative(&format!("{q}.astar.safety_weight"), n.astar.safety_weight);
    c.positive(&format!("{q}.dwa.max_speed_mps"), n.dwa.max_speed_mps);
    c.positive(
        &format!("{q}.dwa.max_turn_rate_radps"),
        n.dwa.max_turn_rate_radps,
    );
    c.positive(&format!("{q}.dwa.max_accel_mps2"), n.dwa.max_accel_mps2);
    c.positive(&format!("{q}.dwa.horizon_secs"), n.dwa.horizon_secs);
    c.positive(&format!("{q}.dwa.sim_step_secs"), n.dwa.sim_step_secs);
    if n.dwa.horizon_secs / n.dwa.sim_step_secs > 1000.0 {
        c.fail(
            &format!("{q}.dwa.sim_step_secs"),
            "a DWA rollout is at most 1000 steps (horizon_secs / sim_step_secs)".into(),
        );
    }
    for (name, samples) in [
        ("linear_samples", n.dwa.linear_samples),
        ("angular_samples", n.dwa.angular_samples),
    ] {
        if !(2..=256).contains(&samples) {
            c.fail(
                &format!("{q}.dwa.{name}"),
                format!("{samples} is out of range [2, 256]"),
            );
        }
    }
    for (name, v) in [
        ("robot_radius_m", n.dwa.robot_radius_m),
        ("safety_margin_m", n.dwa.safety_margin_m),
        ("lookahead_m", n.dwa.lookahead_m),
        ("min_lookahead_m", n.dwa.min_lookahead_m),
    ] {
        c.non_negative(&format!("{q}.dwa.{name}"), v);
    }
    c.closed_range(
        &format!("{q}.inflation.inflation_radius_m"),
        n.inflation.inflation_radius_m,
        0.0,
        10.0,
    );
}

/// The waypoint follower at `q`.
fn check_go_to_goal(
    c: &mut Checker,
    q: &str,
    rate_hz: f64,
    waypoints_m: &[[f64; 2]],
    tuning: &roboloop_control::GoToGoalParams,
) {
    c.rate(&format!("{q}.rate_hz"), rate_hz);
    for (i, w) in waypoints_m.iter().enumerate() {
        c.finite(&format!("{q}.waypoints_m[{i}][0]"), w[0]);
        c.finite(&format!("{q}.waypoints_m[{i}][1]"), w[1]);
    }
    let t = format!("{q}.tuning");
    c.positive(&format!("{t}.max_speed_mps"), tuning.max_speed_mps);
    c.positive(
        &format!("{t}.max_turn_rate_radps"),
        tuning.max_turn_rate_radps,
    );
    c.positive(&format!("{t}.heading_gain"), tuning.heading_gain);
    c.positive(
        &format!("{t}.waypoint_tolerance_m"),
        tuning.waypoint_tolerance_m,
    );
    c.non_negative(
        &format!("{t}.slowdown_distance_m"),
        tuning.slowdown_distance_m,
    );
}

fn check_diff_drive(c: &mut Checker, p: &str, d: &DiffDriveParams) {
    for (k, v) in d.chassis_half_extents_m.iter().enumerate() {
        c.positive(&format!("{p}.chassis_half_extents_m[{k}]"), *v);
    }
    for (name, v) in [
        ("chassis_mass_kg", d.chassis_mass_kg),
        ("wheel_mass_kg", d.wheel_mass_kg),
        ("wheel_radius_m", d.wheel_radius_m),
        ("track_width_m", d.track_width_m),
        ("caster_radius_m", d.caster_radius_m),
        ("motor_max_torque_nm", d.motor_max_torque_nm),
        ("motor_gain", d.motor_gain),
        ("max_wheel_speed_radps", d.max_wheel_speed_radps),
        ("max_wheel_accel_radps2", d.max_wheel_accel_radps2),
    ] {
        c.positive(&format!("{p}.{name}"), v);
    }
    for (name, v) in [
        ("wheel_offset_x_m", d.wheel_offset_x_m),
        ("caster_offset_x_m", d.caster_offset_x_m),
    ] {
        c.finite(&format!("{p}.{name}"), v);
    }
    c.non_negative(&format!("{p}.chassis_clearance_m"), d.chassis_clearance_m);
    c.non_negative(&format!("{p}.wheel_friction"), d.wheel_friction);
    c.appearance(&format!("{p}.appearance"), &d.appearance);
}

/// An `f32` as the `f64` with the same shortest decimal form (0.35, not
/// 0.3499999940395355), so a message shows the number as it was written.
fn shortest_f64(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}
