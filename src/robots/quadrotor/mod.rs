//! The quadrotor's closed loop (edrsnet-uav-road-following.txt, Section III-E):
//!
//! downward camera -> road mask (labels or the model) -> RENA boundaries and target point
//! -> the target's ray onto the ground -> PID velocity and yaw-rate setpoints -> offboard
//! interface -> PX4-like position, attitude and rate cascade -> mixer -> rotors.
//!
//! Stages and rates: the camera renders at its rate; RENA, guidance and the offboard
//! setpoint run at the guidance rate (40 Hz: the paper's 25 ms); the flight stack's rate
//! loop runs every physics step (position control inside it at `MPC` 50 Hz); rotor forces
//! are applied every physics step. The flight starts with arm and take-off; road following
//! begins once the vehicle holds its altitude.
//!
//! Metrics: distance flown along the road and the mean speed along it, cross-track error
//! (mean, RMS, max), altitude error, frames without a road, and the steering-angle
//! statistics of the heading sampled at the guidance rate (as for the wheeled robot).

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use roboloop_control::px4::{
    FlightMode, FlightStack, Px4Params, RenaGuidance, RenaGuidanceParams, TrajectorySetpoint,
    VehicleState,
};
use roboloop_control::{Pose2, SteeringMeter};
use roboloop_perception::{Rena, RenaParams, RenaResult};
use roboloop_sim::render::Frame;
use roboloop_sim::{Quadrotor, QuadrotorParams, RoadWorld, SimWorld};
use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::robots::camera::{CameraModel, CameraOutput, Perception, Shooter, mounted};
use crate::robots::{
    Command, KindScratch, Observation, Robot, RobotReport, StepContext, TaskStatus, no_command,
    period_steps, task_report,
};

mod robot;

/// The compiled description of one quadrotor.
#[derive(Clone, Debug)]
pub struct QuadrotorModel {
    /// Unique name.
    pub name: String,
    /// The vehicle.
    pub params: QuadrotorParams,
    /// PX4 parameters (hover thrust set from the vehicle unless kept).
    pub px4: Px4Params,
    /// Guidance gains.
    pub guidance: RenaGuidanceParams,
    /// RENA's tunables.
    pub rena: RenaParams,
    /// Flight altitude above the ground, metres.
    pub altitude_m: f64,
    /// Guidance runs every this many physics steps.
    pub guidance_period: u64,
    /// Whether the setpoints come from the caller (controller `External`) instead of
    /// RENA and the guidance; they are taken every `guidance_period` steps.
    pub external: bool,
    /// Start pose on the ground.
    pub start: Isometry3<f64>,
    /// Along-road position of the start, metres.
    pub start_along_m: f64,
    /// The downward camera.
    pub camera: CameraModel,
    /// Where the road mask comes from.
    pub perception: Perception,
    /// Class ids of the road mask.
    pub positive_classes: Vec<u8>,
    /// Success after flying this far along the road, metres.
    pub follow_road_m: f64,
    /// Failure when farther than this from the centre line while following, metres.
    pub max_cross_track_m: f64,
    /// Failure when the task is not done by this step.
    pub time_limit_steps: u64,
}

/// Where the flight is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    /// Armed, climbing to the flight altitude.
    TakingOff,
    /// Following the road in offboard mode.
    Following,
}

/// Running metrics of one quadrotor.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct QuadMetrics {
    /// Along-road position now, metres.
    pub along_m: f64,
    /// Along-road position when following began, metres.
    pub follow_start_along_m: f64,
    /// Time following began, seconds.
    pub follow_start_secs: Option<f64>,
    /// Cross-track samples (one per physics step while following).
    pub samples: u64,
    /// Sum of the cross-track error, metres.
    pub cross_track_sum_m: f64,
    /// Sum of its square, m^2.
    pub cross_track_sum_sq: f64,
    /// Largest cross-track error, metres.
    pub cross_track_max_m: f64,
    /// Sum of the squared altitude error, m^2.
    pub altitude_sum_sq: f64,
    /// 3D distance flown, metres.
    pub path_length_m: f64,
    /// Guidance steps.
    pub frames: u64,
    /// Guidance steps where RENA found no road.
    pub no_road_frames: u64,
    /// Camera frames taken.
    pub camera_frames: u64,
    /// Sum of per-frame mask IoU against the labels (with a model).
    pub mask_iou_sum: f64,
    /// Frames in `mask_iou_sum`.
    pub mask_frames: u64,
    /// Heading changes per guidance step.
    pub steering: SteeringMeter,
}

/// The mutable state of one quadrotor.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct QuadState {
    /// The rigid body and its motors.
    pub body: Quadrotor,
    /// The flight stack: commander, controllers, mixer.
    pub stack: FlightStack,
    /// The guidance PID.
    pub guidance: RenaGuidance,
    /// Where the flight is.
    pub phase: Phase,
    /// The last setpoint sent.
    pub setpoint: Option<TrajectorySetpoint>,
    /// The last motor commands.
    pub motors: [f64; 4],
    /// Position at the last evaluation (for the path length).
    pub last_position_m: Vector3<f64>,
    /// Running metrics.
    pub metrics: QuadMetrics,
    /// Task status.
    pub status: TaskStatus,
    /// The camera's sensor-noise stream.
    pub camera_rng: rand_chacha::ChaCha8Rng,
    /// RENA, with its remembered road width.
    pub rena: Rena,
    /// The caller's setpoint for the next guidance instant (controller `External`).
    pub external: Option<Command>,
}

/// Compiles the quadrotor `r` of `scenario`.
pub fn compile(
    scenario: &crate::scenario::Scenario,
    r: &crate::scenario::RobotSpec,
    params: &QuadrotorParams,
    road: Option<&RoadWorld>,
    camera: Option<CameraModel>,
    perception: Perception,
    positive_classes: Vec<u8>,
) -> Result<QuadrotorModel, Error> {
    let dt = scenario.physics.dt_secs;
    let external_spec;
    let (spec, external) = match &r.controller {
        crate::scenario::ControllerSpec::RoadFollowing(spec) => (spec, false),
        crate::scenario::ControllerSpec::External(e) => {
            let default = crate::scenario::RoadFollowingSpec::default();
            external_spec = crate::scenario::RoadFollowingSpec {
                altitude_m: e.altitude_m.unwrap_or(default.altitude_m),
                guidance_rate_hz: e.rate_hz,
                ..default
            };
            (&external_spec, true)
        }
        _ => {
            return Err(Error::Unsupported(format!(
                "robot '{}': a quadrotor flies with the RoadFollowing or External controller",
                r.name
            )));
        }
    };
    let road = road.ok_or_else(|| {
        Error::Unsupported(format!(
            "robot '{}': road following needs world.road",
            r.name
        ))
    })?;
    let camera = camera.ok_or_else(|| {
        Error::Unsupported(format!("robot '{}': road following needs a camera", r.name))
    })?;
    let gravity = -scenario.physics.gravity_mps2[2];
    let mut px4 = spec.px4.clone();
    if !spec.keep_hover_thrust {
        px4.mpc_thr_hover = params.hover_command(gravity);
    }
    let c = &road.centreline;
    let (xy, yaw, along) = match r.start.along_road_m {
        Some(s) => {
            let p = c.point_at(s);
            (p, c.heading_at(s) + r.start.yaw_deg.to_radians(), s)
        }
        None => {
            let p = Vector2::new(r.start.position_m[0], r.start.position_m[1]);
            (p, r.start.yaw_deg.to_radians(), c.progress_m(p))
        }
    };
    let start = Isometry3::from_parts(
        Translation3::new(
            xy.x,
            xy.y,
            road.surface_height_m + params.resting_height_m(),
        ),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    );
    let time_limit = r.task.time_limit_secs.unwrap_or(scenario.duration_secs);
    Ok(QuadrotorModel {
        name: r.name.clone(),
        params: params.clone(),
        px4,
        guidance: spec.guidance.clone(),
        rena: spec.rena.clone(),
        altitude_m: spec.altitude_m,
        guidance_period: period_steps(dt, spec.guidance_rate_hz),
        external,
        start,
        start_along_m: along,
        camera,
        perception,
        positive_classes,
        follow_road_m: r.task.follow_road_m.unwrap_or(c.length_m() - along),
        max_cross_track_m: r.task.max_cross_track_m.unwrap_or(0.5 * road.width_m),
        time_limit_steps: ((time_limit / dt).round() as u64)
            .min((scenario.duration_secs / dt).round() as u64),
    })
}

/// The state at t = 0: on the ground at the start, disarmed.
fn initial_state(
    world: &mut SimWorld,
    q: &QuadrotorModel,
    index: usize,
    seed: u64,
) -> Result<QuadState, Error> {
    let body = Quadrotor::spawn(world, &q.params, &q.name, index, q.start);
    let mixer = q.params.mixer().ok_or_else(|| {
        Error::Unsupported(format!(
            "robot '{}': the rotor layout gives no invertible mixer",
            q.name
        ))
    })?;
    Ok(QuadState {
        body,
        stack: FlightStack::new(q.px4.clone(), mixer),
        guidance: RenaGuidance::new(),
        phase: Phase::TakingOff,
        setpoint: None,
        motors: [0.0; 4],
        last_position_m: q.start.translation.vector,
        metrics: QuadMetrics {
            along_m: q.start_along_m,
            ..QuadMetrics::default()
        },
        status: TaskStatus::Running,
        camera_rng: crate::rng::stream(seed, &format!("camera/{}", q.name)),
        rena: Rena::new(q.rena.clone()),
        external: None,
    })
}

/// The rig-side buffers of one quadrotor: its camera output.
pub struct QuadScratch {
    /// The camera's latest frame and masks.
    pub out: CameraOutput,
}

impl KindScratch for QuadScratch {
    fn camera_output(&self) -> Option<&CameraOutput> {
        Some(&self.out)
    }

    fn camera_output_mut(&mut self) -> Option<&mut CameraOutput> {
        Some(&mut self.out)
    }
}

/// Where the ray through pixel `(u, v)` of `frame` meets the plane `z = ground_z`, or
/// `None` when it does not point down to it.
pub fn ground_point(frame: &Frame, u: f64, v: f64, ground_z: f64) -> Option<Vector2<f64>> {
    let k = &frame.intrinsics;
    let ray = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
    let d = frame.world_from_camera.rotation * ray;
    let o: Point3<f64> = frame.world_from_camera.translation.vector.into();
    if d.z >= -1e-9 {
        return None;
    }
    let s = (ground_z - o.z) / d.z;
    (s > 0.0).then(|| Vector2::new(o.x + s * d.x, o.y + s * d.y))
}

fn pose2(s: &VehicleState) -> Pose2 {
    Pose2::new(s.position_m.x, s.position_m.y, s.yaw_rad())
}

/// Control at step `n`: take-off at t = 0; once holding, RENA and the guidance at the
/// guidance rate, streamed to the offboard interface.
fn control(
    q: &QuadrotorModel,
    st: &mut QuadState,
    scratch: Option<&mut QuadScratch>,
    world: &SimWorld,
    road: &RoadWorld,
    n: u64,
    dt_secs: f64,
) -> Result<(), String> {
    let t = n as f64 * dt_secs;
    let s = st.body.state(world);
    if n == 0 {
        let c = st.stack.commander_mut();
        // A disarmed vehicle on the ground accepts both; a refusal leaves it on the ground,
        // which the evaluation reports as a failure to take off.
        if c.arm().is_ok() {
            let _ = c.takeoff(road.surface_height_m + q.altitude_m, &s);
        }
    }
    if st.status != TaskStatus::Running {
        if matches!(st.stack.mode(), FlightMode::Offboard) {
            let _ = st.stack.commander_mut().hold(&s);
        }
        return Ok(());
    }
    if st.phase == Phase::TakingOff && matches!(st.stack.mode(), FlightMode::Hold { .. }) {
        st.phase = Phase::Following;
        st.metrics.follow_start_secs = Some(t);
        st.metrics.follow_start_along_m = st.metrics.along_m;
    }
    if st.phase != Phase::Following || !n.is_multiple_of(q.guidance_period) {
        return Ok(());
    }
    if q.external {
        let setpoint = match st.external.take() {
            Some(Command::QuadVelocity {
                velocity_mps,
                yaw_rate_radps,
            }) => TrajectorySetpoint {
                velocity_mps: Some(Vector3::from(velocity_mps)),
                yaw_rate_radps: Some(yaw_rate_radps),
                ..Default::default()
            },
            Some(Command::QuadPosition {
                position_m,
                yaw_rad,
            }) => TrajectorySetpoint {
                position_m: Some(Vector3::from(position_m)),
                yaw_rad: Some(yaw_rad),
                ..Default::default()
            },
            _ => return Err(no_command(&q.name, t)),
        };
        st.metrics.frames += 1;
        st.metrics.steering.push_heading(pose2(&s).yaw);
        submit(st, t, setpoint);
        return Ok(());
    }
    let Some(scratch) = scratch else {
        return Ok(());
    };
    let pose = pose2(&s);
    st.metrics.frames += 1;
    st.metrics.steering.push_heading(pose.yaw);
    let dt = q.guidance_period as f64 * dt_secs;
    let target = match st.rena.extract(&scratch.out.floor) {
        RenaResult::Road(r) => ground_point(
            &scratch.out.frame,
            r.target_px.x,
            r.target_px.y,
            road.surface_height_m,
        ),
        RenaResult::NoRoad(_) => None,
    };
    let altitude = road.surface_height_m + q.altitude_m;
    let setpoint = match target {
        Some(target) => st
            .guidance
            .update(&q.guidance, target, &pose, dt)
            .to_setpoint(altitude),
        None => {
            st.metrics.no_road_frames += 1;
            TrajectorySetpoint {
                position_m: Some(Vector3::new(f64::NAN, f64::NAN, altitude)),
                velocity_mps: Some(Vector3::zeros()),
                yaw_rate_radps: Some(0.0),
                ..Default::default()
            }
        }
    };
    submit(st, t, setpoint);
    Ok(())
}

/// Streams `setpoint` to the offboard interface, entering offboard mode on the first.
fn submit(st: &mut QuadState, t: f64, setpoint: TrajectorySetpoint) {
    st.stack.submit_setpoint(t, setpoint);
    st.setpoint = Some(setpoint);
    if !matches!(st.stack.mode(), FlightMode::Offboard) {
        let _ = st.stack.start_offboard(t);
    }
}

/// Actuate every physics step: the rate loop and the mixer, then rotor forces.
fn actuate(st: &mut QuadState, world: &mut SimWorld, t: f64, dt: f64) {
    let s = st.body.state(world);
    let out = st.stack.step(t, dt, &s);
    st.motors = out.commands;
    st.body.apply(world, out.commands, dt);
}

/// Evaluate after the physics step: progress along the road, errors, and the task.
fn evaluate(
    q: &QuadrotorModel,
    st: &mut QuadState,
    world: &SimWorld,
    road: &RoadWorld,
    step: u64,
    dt_secs: f64,
) {
    let t = step as f64 * dt_secs;
    let s = st.body.state(world);
    let p = s.position_m;
    let m = &mut st.metrics;
    m.path_length_m += (p - st.last_position_m).norm();
    st.last_position_m = p;
    let proj = road
        .centreline
        .project_near(Vector2::new(p.x, p.y), m.along_m, 10.0);
    m.along_m = proj.arc_length_m;
    if st.phase != Phase::Following || st.status != TaskStatus::Running {
        if st.status == TaskStatus::Running && step >= q.time_limit_steps {
            st.status = TaskStatus::Failed(format!(
                "did not reach its flight altitude within {:.3} s",
                t
            ));
        }
        return;
    }
    let xte = proj.distance_m;
    m.samples += 1;
    m.cross_track_sum_m += xte;
    m.cross_track_sum_sq += xte * xte;
    m.cross_track_max_m = m.cross_track_max_m.max(xte);
    let altitude_error = p.z - (road.surface_height_m + q.altitude_m);
    m.altitude_sum_sq += altitude_error * altitude_error;
    let flown = m.along_m - m.follow_start_along_m;
    if flown >= q.follow_road_m {
        st.status = TaskStatus::Succeeded(t);
    } else if xte > q.max_cross_track_m {
        st.status = TaskStatus::Failed(format!(
            "left the road: {xte:.2} m from its centre line at t={t:.3} s, {flown:.1} m along"
        ));
    } else if p.z < road.surface_height_m + 0.5 * q.altitude_m.min(2.0) {
        st.status = TaskStatus::Failed(format!(
            "crashed: lost altitude, z = {:.2} m at t={t:.3} s",
            p.z
        ));
    } else if (s.attitude * Vector3::z()).z < 0.5 {
        st.status = TaskStatus::Failed(format!(
            "crashed: tilted beyond 60 deg at t={t:.3} s, {flown:.1} m along"
        ));
    } else if step >= q.time_limit_steps {
        st.status = TaskStatus::Failed(format!(
            "flew {flown:.1} m of {:.1} m along the road within {:.3} s",
            q.follow_road_m, t
        ));
    }
}

/// The report metrics of one quadrotor.
pub fn metrics(st: &QuadState) -> std::collections::BTreeMap<String, f64> {
    let m = &st.metrics;
    let mut out = std::collections::BTreeMap::new();
    let flown = m.along_m - m.follow_start_along_m;
    // The names: distance flown along the road's centre line since following
    // began, the flight time of that stretch, and the mean speed along the road.
    out.insert("distance_flown_m".into(), flown);
    out.insert("path_length_m".into(), m.path_length_m);
    out.insert(
        "completed".into(),
        f64::from(u8::from(matches!(st.status, TaskStatus::Succeeded(_)))),
    );
    if let Some(t0) = m.follow_start_secs {
        let t1 = match st.status {
            TaskStatus::Succeeded(t) => Some(t),
            _ => None,
        };
        if let Some(t1) = t1 {
            out.insert("time_to_goal_secs".into(), t1);
            if t1 > t0 {
                out.insert("flight_time_secs".into(), t1 - t0);
                out.insert("mean_speed_mps".into(), flown / (t1 - t0));
            }
        }
    }
    if m.samples > 0 {
        let n = m.samples as f64;
        out.insert("cross_track_mean_m".into(), m.cross_track_sum_m / n);
        out.insert(
            "cross_track_rms_m".into(),
            (m.cross_track_sum_sq / n).sqrt(),
        );
        out.insert("cross_track_max_m".into(), m.cross_track_max_m);
        out.insert(
            "altitude_rms_error_m".into(),
            (m.altitude_sum_sq / n).sqrt(),
        );
    }
    out.insert("guidance_frames".into(), m.frames as f64);
    out.insert("no_road_frames".into(), m.no_road_frames as f64);
    out.insert("camera_frames".into(), m.camera_frames as f64);
    if m.mask_frames > 0 {
        out.insert("mask_iou".into(), m.mask_iou_sum / m.mask_frames as f64);
    }
    let st_ = m.steering.stats();
    out.insert(
        "steering_angle_max_change_rad".into(),
        st_.max_abs_change_rad,
    );
    out.insert(
        "steering_angle_change_mean_abs_rad".into(),
        st_.mean_abs_change_rad,
    );
    out.insert("steering_angle_change_std_rad".into(), st_.std_rad);
    out.insert(
        "steering_angle_change_variance_rad2".into(),
        st_.variance_rad2,
    );
    out.insert(
        "reached_goal".into(),
        f64::from(u8::from(matches!(st.status, TaskStatus::Succeeded(_)))),
    );
    out
}

/// Trace columns of one quadrotor.
pub const TRACE_COLUMNS: [&str; 12] = [
    "x_m",
    "y_m",
    "z_m",
    "yaw_rad",
    "vx_mps",
    "vy_mps",
    "vz_mps",
    "along_road_m",
    "motor0",
    "motor1",
    "motor2",
    "motor3",
];

/// The trace values of one quadrotor, in [`TRACE_COLUMNS`] order.
pub fn trace_values(st: &QuadState, world: &SimWorld) -> [f64; 12] {
    let s = st.body.state(world);
    [
        s.position_m.x,
        s.position_m.y,
        s.position_m.z,
        s.yaw_rad(),
        s.velocity_mps.x,
        s.velocity_mps.y,
        s.velocity_mps.z,
        st.metrics.along_m,
        st.motors[0],
        st.motors[1],
        st.motors[2],
        st.motors[3],
    ]
}
