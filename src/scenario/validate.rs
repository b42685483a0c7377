//! Range and consistency checks of a deserialized scenario.
//!
//! Each problem names the field path that `locate` turns into a line and column. All
//! problems are collected, not just the first.

use std::collections::BTreeSet;
use std::path::Path;

use roboloop_sim::{Appearance, DiffDriveParams, Motion, ShapeSpec};

use crate::scenario::schema::*;

/// One problem: the field and what is wrong with it.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Field path, e.g. `robots[0].sensors.camera.fov_deg`.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

/// Every problem of `scenario`; `base` is the folder relative asset paths start from.
pub fn validate(scenario: &Scenario, base: &Path) -> Vec<Problem> {
    let mut c = Checker {
        problems: Vec::new(),
        physics_rate_hz: 0.0,
    };
    let s = scenario;
    if s.schema_version != SCHEMA_VERSION {
        c.fail(
            "schema_version",
            format!(
                "{} is not supported (this build reads {SCHEMA_VERSION})",
                s.schema_version
            ),
        );
    }
    c.positive("physics.dt_secs", s.physics.dt_secs);
    if s.physics.dt_secs > 0.1 {
        c.fail(
            "physics.dt_secs",
            format!("{} is too large (at most 0.1 s)", s.physics.dt_secs),
        );
    }
    c.physics_rate_hz = 1.0 / s.physics.dt_secs;
    if !(1..=200).contains(&s.physics.solver_iterations) {
        c.fail(
            "physics.solver_iterations",
            format!("{} is out of range [1, 200]", s.physics.solver_iterations),
        );
    }
    for (i, g) in s.physics.gravity_mps2.iter().enumerate() {
        c.finite(&format!("physics.gravity_mps2[{i}]"), *g);
    }
    c.positive("physics.static_contact_hz", s.physics.static_contact_hz);
    c.closed_range(
        "physics.length_unit_m",
        s.physics.length_unit_m,
        0.0001,
        100.0,
    );
    c.positive("duration_secs", s.duration_secs);
    c.rate("output.trace_rate_hz", s.output.trace_rate_hz);
    check_world(&mut c, &s.world, base, s.generator.is_some());
    check_randomization(&mut c, &s.randomization);
    if s.robots.is_empty() {
        c.fail("robots", "a scenario needs at least one robot".into());
    }
    let mut names = BTreeSet::new();
    for (i, robot) in s.robots.iter().enumerate() {
        let p = format!("robots[{i}]");
        if !names.insert(robot.name.as_str()) {
            c.fail(
                &format!("{p}.name"),
                format!("'{}' is used twice", robot.name),
            );
        }
        check_robot(&mut c, &p, robot, base);
    }
    c.problems
}

struct Checker {
    problems: Vec<Problem>,
    physics_rate_hz: f64,
}

impl Checker {
    fn fail(&mut self, field: &str, message: String) {
        self.problems.push(Problem {
            field: field.to_string(),
            message,
        });
    }

    fn finite(&mut self, field: &str, v: f64) -> bool {
        if v.is_finite() {
            return true;
        }
        self.fail(field, format!("{v} is not a finite number"));
        false
    }

    fn positive(&mut self, field: &str, v: f64) {
        if self.finite(field, v) && v <= 0.0 {
            self.fail(field, format!("{v} must be positive"));
        }
    }

    fn non_negative(&mut self, field: &str, v: f64) {
        if self.finite(field, v) && v < 0.0 {
            self.fail(field, format!("{v} must not be negative"));
        }
    }

    /// `lo < v < hi`.
    fn open_range(&mut self, field: &str, v: f64, lo: f64, hi: f64) {
        if self.finite(field, v) && !(v > lo && v < hi) {
            self.fail(field, format!("{v} is out of range ({lo}, {hi})"));
        }
    }

    /// `lo <= v <= hi`.
    fn closed_range(&mut self, field: &str, v: f64, lo: f64, hi: f64) {
        if self.finite(field, v) && !(lo..=hi).contains(&v) {
            self.fail(field, format!("{v} is out of range [{lo}, {hi}]"));
        }
    }

    /// A stage rate must be an integer divisor of the physics rate.
    fn rate(&mut self, field: &str, rate_hz: f64) {
        if !self.finite(field, rate_hz) {
            return;
        }
        if rate_hz <= 0.0 {
            self.fail(field, format!("{rate_hz} must be positive"));
            return;
        }
        let physics = self.physics_rate_hz;
        if !physics.is_finite() || physics <= 0.0 {
            return; // dt is already reported
        }
        let ratio = physics / rate_hz;
        if ratio.round() < 1.0 || (ratio - ratio.round()).abs() > 1e-6 * ratio {
            self.fail(
                field,
                format!(
                    "{rate_hz} Hz is not an integer divisor of the physics rate {} Hz",
                    fmt_hz(physics)
                ),
            );
        }
    }

    fn file(&mut self, field: &str, base: &Path, rel: &str) {
        let full = base.join(rel);
        if !full.is_file() {
            self.fail(
                field,
                format!("file '{rel}' not found (looked for {})", full.display()),
            );
        }
    }

    fn appearance(&mut self, field: &str, a: &Appearance) {
        for (name, color) in [("color", a.color), ("secondary_color", a.secondary_color)] {
            for (k, v) in color.iter().enumerate() {
                self.closed_range(&format!("{field}.{name}[{k}]"), *v as f64, 0.0, 1.0);
            }
        }
        self.positive(
            &format!("{field}.texture_scale_m"),
            a.texture_scale_m as f64,
        );
        self.closed_range(&format!("{field}.specular"), a.specular as f64, 0.0, 1.0);
    }
}

fn fmt_hz(hz: f64) -> String {
    let rounded = (hz * 1000.0).round() / 1000.0;
    format!("{rounded}")
}

/// `generated`: the world is drawn by a generator, so it may be left empty here.
fn check_world(c: &mut Checker, w: &WorldSpec, base: &Path, generated: bool) {
    match &w.ground {
        Some(g) => {
            for k in 0..2 {
                c.positive(&format!("world.ground.size_m[{k}]"), g.size_m[k]);
            }
            c.appearance("world.ground.appearance", &g.appearance);
            c.non_negative("world.ground.friction", g.friction);
        }
        None if w.road.is_none() && !generated => {
            c.fail(
                "world",
                "needs a ground (world.ground) or a road (world.road)".into(),
            );
        }
        None => {}
    }
    if let Some(road) = &w.road {
        c.positive("world.road.width_m", road.width_m);
        c.positive("world.road.sample_spacing_m", road.sample_spacing_m);
        c.non_negative("world.road.ground_margin_m", road.ground_margin_m);
        c.positive("world.road.thickness_m", road.thickness_m);
        if road.points_m.is_empty() {
            c.positive("world.road.length_m", road.length_m);
            c.positive("world.road.min_radius_m", road.min_radius_m);
        } else if road.points_m.len() < 2 {
            c.fail(
                "world.road.points_m",
                "a road needs at least two points".into(),
            );
        }
        for (i, p) in road.points_m.iter().enumerate() {
            for (k, v) in p.iter().enumerate() {
                c.finite(&format!("world.road.points_m[{i}][{k}]"), *v);
            }
        }
    }
    for (i, wall) in w.walls.iter().enumerate() {
        let p = format!("world.walls[{i}]");
        let length = (wall.to_m[0] - wall.from_m[0]).hypot(wall.to_m[1] - wall.from_m[1]);
        if c.finite(&format!("{p}.to_m"), length) && length <= 0.0 {
            c.fail(
                &format!("{p}.to_m"),
                "a wall needs two distinct end points".into(),
            );
        }
        c.positive(&format!("{p}.height_m"), wall.height_m);
        c.positive(&format!("{p}.thickness_m"), wall.thickness_m);
        c.appearance(&format!("{p}.appearance"), &wall.appearance);
    }
    let mut names = BTreeSet::new();
    for (i, o) in w.obstacles.iter().enumerate() {
        let p = format!("world.obstacles[{i}]");
        if !names.insert(o.name.as_str()) {
            c.fail(&format!("{p}.name"), format!("'{}' is used twice", o.name));
        }
        check_shape(c, &format!("{p}.shape"), &o.shape, base);
        for k in 0..3 {
            c.finite(&format!("{p}.position_m[{k}]"), o.position_m[k]);
            c.finite(&format!("{p}.rpy_deg[{k}]"), o.rpy_deg[k]);
        }
        c.appearance(&format!("{p}.appearance"), &o.appearance);
        c.non_negative(&format!("{p}.friction"), o.friction);
        if let Some(Motion::Patrol { to_m, speed_mps }) = &o.motion {
            for (k, v) in to_m.iter().enumerate() {
                c.finite(&format!("{p}.motion.to_m[{k}]"), *v);
            }
            c.positive(&format!("{p}.motion.speed_mps"), *speed_mps);
        }
    }
}

fn check_shape(c: &mut Checker, p: &str, shape: &ShapeSpec, base: &Path) {
    match shape {
        ShapeSpec::Box { half_extents_m } => {
            for (k, v) in half_extents_m.iter().enumerate() {
                c.positive(&format!("{p}.half_extents_m[{k}]"), *v);
            }
        }
        ShapeSpec::Cylinder {
            radius_m,
            half_height_m,
        }
        | ShapeSpec::Capsule {
            radius_m,
            half_height_m,
        } => {
            c.positive(&format!("{p}.radius_m"), *radius_m);
            c.positive(&format!("{p}.half_height_m"), *half_height_m);
        }
        ShapeSpec::Ball { radius_m } => c.positive(&format!("{p}.radius_m"), *radius_m),
        ShapeSpec::Mesh { path, scale, .. } => {
            c.file(&format!("{p}.path"), base, path);
            c.positive(&format!("{p}.scale"), *scale);
        }
    }
}

fn check_randomization(c: &mut Checker, r: &RandomizationSpec) {
    c.non_negative("randomization.obstacle_jitter_m", r.obstacle_jitter_m);
    c.non_negative(
        "randomization.obstacle_yaw_jitter_deg",
        r.obstacle_yaw_jitter_deg,
    );
    c.closed_range("randomization.color_jitter", r.color_jitter, 0.0, 1.0);
    for (name, range) in [
        ("light_intensity_scale", r.light_intensity_scale),
        ("camera_noise_std", r.camera_noise_std),
        ("camera_exposure", r.camera_exposure),
        ("camera_brightness", r.camera_brightness),
    ] {
        if let Some([lo, hi]) = range {
            let field = format!("randomization.{name}");
            if name != "camera_brightness" {
                c.non_negative(&format!("{field}[0]"), lo);
                c.non_negative(&format!("{field}[1]"), hi);
            } else {
                c.closed_range(&format!("{field}[0]"), lo, -1.0, 1.0);
                c.closed_range(&format!("{field}[1]"), hi, -1.0, 1.0);
            }
            if lo > hi {
                c.fail(
                    &field,
                    format!("[{lo}, {hi}] is empty (lower bound above upper)"),
                );
            }
        }
    }
}

fn check_robot(c: &mut Checker, p: &str, r: &RobotSpec, base: &Path) {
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
                    "the wheeled robot runs GoToGoal or Navigation".into(),
                );
            }
        }
        RobotKind::Arm(_) => {
            // The arm's own checks (time step, contact settings, peg vs holes) run when
            // it is compiled; here, the controller must match.
            if !matches!(r.controller, ControllerSpec::PegInHole) {
                c.fail(
                    &format!("{p}.controller"),
                    "the arm runs the PegInHole controller".into(),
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
    if let PerceptionSpec::Model { path } = &r.perception {
        c.file(&format!("{p}.perception.path"), base, path);
    }
    let q = format!("{p}.controller");
    match &r.controller {
        ControllerSpec::RoadFollowing(_) | ControllerSpec::PegInHole => {}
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
        _ => c.fail(
            &format!("{p}.controller"),
            "a quadrotor flies with the RoadFollowing controller".into(),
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
    c.open_range(&format!("{q}.fov_deg"), cam.fov_deg, 0.0, 180.0);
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
    c.positive(&format!("{q}.map_resolution_m"), n.map_resolution_m);
    c.positive(&format!("{q}.view_range_m"), n.view_range_m);
    c.positive(&format!("{q}.obstacle_range_m"), n.obstacle_range_m);
    if let Some(t) = n.obstacle_memory_secs {
        c.positive(&format!("{q}.obstacle_memory_secs"), t);
    }
    if n.mask_closing_px > 32 {
        c.fail(
            &format!("{q}.mask_closing_px"),
            format!("{} is out of range [0, 32]", n.mask_closing_px),
        );
    }
    c.open_range(
        &format!("{q}.free_probability"),
        n.free_probability as f64,
        0.0,
        0.5,
    );
    c.open_range(
        &format!("{q}.occupied_probability"),
        n.occupied_probability as f64,
        0.5,
        1.0,
    );
    c.non_negative(&format!("{q}.confident_range_m"), n.confident_range_m);
    c.non_negative(&format!("{q}.replan_hysteresis"), n.replan_hysteresis);
    c.open_range(
        &format!("{q}.far_occupied_probability"),
        n.far_occupied_probability as f64,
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
    if n.dwa.linear_samples < 2 || n.dwa.angular_samples < 2 {
        c.fail(
            &format!("{q}.dwa.linear_samples"),
            "DWA needs at least 2 samples per axis".into(),
        );
    }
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
