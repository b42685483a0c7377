//! `--record-format ros2`: the run as MCAP in ROS 2's profile (`ros2msg` schemas, CDR
//! messages), so `ros2 bag info` / `ros2 bag play`, rviz, Foxglove and any rosbag2 reader
//! take it as a bag.
//!
//! Topics (simulated time as ROS time, so `ros2 bag play --clock` drives `/clock`; frames: `world`, `<robot>` for each body,
//! `<robot>/camera` with OpenCV axes, the optical frame of ROS' camera convention):
//!
//! | topic | type | when |
//! |---|---|---|
//! | `/tf` | `tf2_msgs/msg/TFMessage` | `world -> <robot>` at the trace rate; `world -> <robot>/camera` with each frame |
//! | `/<robot>/camera/image_raw` | `sensor_msgs/msg/Image` (`rgb8`) | each frame |
//! | `/<robot>/camera/depth` | `sensor_msgs/msg/Image` (`32FC1`, metres) | each frame |
//! | `/<robot>/camera/mask` | `sensor_msgs/msg/Image` (`mono8`, 255 = positive) | each frame: the mask the loop used |
//! | `/<robot>/camera/camera_info` | `sensor_msgs/msg/CameraInfo` (the frame's `K`) | each frame |
//! | `/<robot>/odom` | `nav_msgs/msg/Odometry` (ground truth) | rover, quadrotor: trace rate |
//! | `/<robot>/cmd_vel` | `geometry_msgs/msg/Twist` | rover: the held velocity command; quadrotor: the offboard setpoint's velocity and yaw rate |
//! | `/<robot>/path` | `nav_msgs/msg/Path` | a rover that plans: trace rate |
//! | `/<robot>/map` | `nav_msgs/msg/OccupancyGrid` | a rover that maps: when the map changed, at most once per simulated second |
//! | `/<robot>/joint_states` | `sensor_msgs/msg/JointState` | arm: trace rate |
//! | `/<robot>/wrench` | `geometry_msgs/msg/WrenchStamped` (base frame) | arm: trace rate |
//!
//! CDR comes from `cdr-encoding` (serde); the message definitions are ROS 2's own, written
//! out below with their dependencies as rosbag2 stores them.

use std::path::Path;

use nalgebra::Isometry3;
use serde::Serialize;

use crate::each_kind;
use crate::engine::model::Model;
use crate::engine::rig::SensorRig;
use crate::engine::state::RunState;
use crate::error::Error;
use crate::outputs::record::{McapSink, new_frames};
use crate::robots::{CameraOutput, Robot, RobotModel, RobotState};

mod messages;
use messages::*;

/// One robot's topics.
struct Channels {
    image: Option<u16>,
    depth: Option<u16>,
    mask: Option<u16>,
    info: Option<u16>,
    odom: Option<u16>,
    cmd_vel: Option<u16>,
    path: Option<u16>,
    map: Option<u16>,
    joints: Option<u16>,
    wrench: Option<u16>,
    /// The map version last written, and when.
    map_written: Option<(u64, u64)>,
    joint_names: Vec<String>,
}

/// Writes one run's ROS 2 MCAP file.
pub struct Ros2Recorder {
    sink: McapSink,
    tf: u16,
    robots: Vec<Channels>,
    /// Camera frames recorded so far, per robot.
    frames: Vec<u64>,
    buffer: Vec<u8>,
}

impl Ros2Recorder {
    /// Creates `path` (MCAP profile `ros2`) and declares every topic of `model`.
    pub fn create(path: &Path, model: &Model) -> Result<Self, Error> {
        let mut writer = McapSink::create_with_profile(path, "ros2")?;
        let channel = |w: &mut McapSink, t: &MsgType, topic: &str| -> Result<u16, Error> {
            w.add_channel(t.name, "ros2msg", &t.schema(), topic, "cdr")
        };
        let tf = channel(&mut writer, &TF_MESSAGE, "/tf")?;
        let mut robots = Vec::new();
        for r in &model.robots {
            let n = r.name();
            let camera = r.camera().is_some();
            let mut on = |cond: bool, t: &MsgType, topic: &str| -> Result<Option<u16>, Error> {
                if cond {
                    channel(&mut writer, t, &format!("/{n}/{topic}")).map(Some)
                } else {
                    Ok(None)
                }
            };
            let moving = !matches!(r, RobotModel::Arm(_));
            let arm = matches!(r, RobotModel::Arm(_));
            let maps = r.as_rover().is_some_and(|m| {
                matches!(
                    m.controller,
                    crate::robots::rover::Controller::Navigation(_)
                )
            });
            let planned = each_kind!(model r, |m| m.plans_path());
            robots.push(Channels {
                image: on(camera, &IMAGE, "camera/image_raw")?,
                depth: on(camera, &IMAGE, "camera/depth")?,
                mask: on(camera, &IMAGE, "camera/mask")?,
                info: on(camera, &CAMERA_INFO, "camera/camera_info")?,
                odom: on(moving, &ODOMETRY, "odom")?,
                cmd_vel: on(moving, &TWIST_MSG, "cmd_vel")?,
                path: on(planned, &PATH, "path")?,
                map: on(maps, &OCCUPANCY_GRID, "map")?,
                joints: on(arm, &JOINT_STATE, "joint_states")?,
                wrench: on(arm, &WRENCH_STAMPED, "wrench")?,
                map_written: None,
                joint_names: (1..=7).map(|i| format!("{n}_joint{i}")).collect(),
            });
        }
        Ok(Self {
            sink: writer,
            tf,
            frames: vec![0; robots.len()],
            robots,
            buffer: Vec::new(),
        })
    }

    fn write<T: Serialize>(&mut self, channel: u16, t_ns: u64, msg: &T) -> Result<(), Error> {
        self.buffer.clear();
        // The encapsulation header: CDR, little-endian.
        self.buffer.extend_from_slice(&[0, 1, 0, 0]);
        let body =
            cdr_encoding::to_vec::<T, byteorder::LittleEndian>(msg).map_err(|e| Error::Io {
                path: self.sink.path().to_path_buf(),
                source: std::io::Error::other(e),
            })?;
        self.buffer.extend_from_slice(&body);
        self.sink.write(channel, t_ns, &self.buffer)
    }

    /// One camera frame: colour, depth, mask, camera info and the camera's transform.
    fn camera(&mut self, i: usize, t_ns: u64, name: &str, out: &CameraOutput) -> Result<(), Error> {
        let f = &out.frame;
        if f.width == 0 {
            return Ok(());
        }
        let (w, h) = (f.width, f.height);
        let frame_id = format!("{name}/camera");
        let header = || Header {
            stamp: time(t_ns),
            frame_id: &frame_id,
        };
        let ch = &self.robots[i];
        let (image, depth, mask, info) = (ch.image, ch.depth, ch.mask, ch.info);
        let rgb = f.color_rgb();
        let image_msg = |encoding: &'static str, step: u32, data: Vec<u8>| (encoding, step, data);
        let mut images = Vec::new();
        if let Some(c) = image {
            images.push((c, image_msg("rgb8", 3 * w, rgb)));
        }
        if let Some(c) = depth {
            let bytes: Vec<u8> = f.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect();
            images.push((c, image_msg("32FC1", 4 * w, bytes)));
        }
        if let (Some(c), true) = (mask, out.floor.data.len() == (w * h) as usize) {
            let m: Vec<u8> = out.floor.data.iter().map(|&v| v * 255).collect();
            images.push((c, image_msg("mono8", w, m)));
        }
        for (c, (encoding, step, data)) in &images {
            let msg = Image {
                header: header(),
                height: h,
                width: w,
                encoding,
                is_bigendian: 0,
                step: *step,
                data: Bytes(data),
            };
            self.write(*c, t_ns, &msg)?;
        }
        if let Some(c) = info {
            let k = &f.intrinsics;
            let km = [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0];
            let r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
            let p = [
                k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
            ];
            let msg = CameraInfo {
                header: header(),
                height: h,
                width: w,
                distortion_model: "plumb_bob",
                d: vec![0.0; 5],
                k: Fixed(&km),
                r: Fixed(&r),
                p: Fixed(&p),
                binning_x: 0,
                binning_y: 0,
                roi: RegionOfInterest {
                    x_offset: 0,
                    y_offset: 0,
                    height: 0,
                    width: 0,
                    do_rectify: false,
                },
            };
            self.write(c, t_ns, &msg)?;
        }
        let camera_tf = transform(t_ns, frame_id.clone(), &f.world_from_camera);
        let tf = self.tf;
        self.write(
            tf,
            t_ns,
            &TfMessage {
                transforms: vec![camera_tf],
            },
        )
    }

    /// Records the tick that ran at step `n` (`state` is after it): camera topics for the
    /// cameras that fired (stamped `n`, when the frame was taken), the rest when the state
    /// is at a trace step.
    pub fn record(
        &mut self,
        model: &Model,
        state: &RunState,
        rig: Option<&SensorRig>,
        n: u64,
    ) -> Result<(), Error> {
        let t_ns = (n as f64 * model.dt_secs * 1e9).round() as u64;
        for (i, out) in new_frames(rig, &mut self.frames) {
            self.camera(i, t_ns, model.robots[i].name(), out)?;
        }
        // The rest at the trace's steps, stamped with the state's own time (after the
        // tick's physics step), so each message has the trace.csv row of its time.
        if !state.step.is_multiple_of(model.trace_period) {
            return Ok(());
        }
        let t_ns = (state.step as f64 * model.dt_secs * 1e9).round() as u64;
        let mut transforms = Vec::new();
        for (r, st) in model.robots.iter().zip(&state.robots) {
            let pose = each_kind!(r, st, |m, s| m.body_pose(s, &state.world), else None);
            if let Some(pose) = pose {
                transforms.push(transform(t_ns, r.name().to_string(), &pose));
            }
        }
        let tf = self.tf;
        self.write(tf, t_ns, &TfMessage { transforms })?;
        for (i, (r, st)) in model.robots.iter().zip(&state.robots).enumerate() {
            self.robot(i, r, st, state, t_ns)?;
        }
        Ok(())
    }

    fn robot(
        &mut self,
        i: usize,
        r: &RobotModel,
        st: &RobotState,
        state: &RunState,
        t_ns: u64,
    ) -> Result<(), Error> {
        let name = r.name();
        let world_header = || Header {
            stamp: time(t_ns),
            frame_id: "world",
        };
        let obs = r.observation(st, &state.world);
        let (odom, cmd_vel, path, map, joints, wrench) = {
            let c = &self.robots[i];
            (c.odom, c.cmd_vel, c.path, c.map, c.joints, c.wrench)
        };
        if let Some(c) = odom {
            let p = obs.pose;
            let pose = Pose {
                position: vector([p[0], p[1], p[2]]),
                orientation: Quaternion {
                    x: p[3],
                    y: p[4],
                    z: p[5],
                    w: p[6],
                },
            };
            // Ground truth: zero covariance. The twist is in the world frame (not the
            // child frame of REP 105's odometry), as the observation gives it.
            let zeros = [0.0; 36];
            let v = obs.velocity;
            let msg = Odometry {
                header: world_header(),
                child_frame_id: name,
                pose,
                pose_covariance: Fixed(&zeros),
                twist: Twist {
                    linear: vector([v[0], v[1], v[2]]),
                    angular: vector([v[3], v[4], v[5]]),
                },
                twist_covariance: Fixed(&zeros),
            };
            self.write(c, t_ns, &msg)?;
        }
        if let Some(c) = cmd_vel
            && let Some(twist) = command_twist(st)
        {
            self.write(c, t_ns, &twist)?;
        }
        if let (Some(c), Some(points)) = (
            path,
            each_kind!(r, st, |m, s| m.planned_path(s).map(<[[f64; 2]]>::to_vec), else None),
        ) {
            let poses = points
                .iter()
                .map(|p| PoseStamped {
                    header: world_header(),
                    pose: Pose::of(&Isometry3::translation(p[0], p[1], 0.01)),
                })
                .collect();
            self.write(
                c,
                t_ns,
                &PathMsg {
                    header: world_header(),
                    poses,
                },
            )?;
        }
        if let (Some(c), Some(nav)) = (map, st.as_rover().and_then(|s| s.nav.as_ref())) {
            let due = match self.robots[i].map_written {
                None => true,
                Some((version, at)) => nav.map_version != version && t_ns >= at + 1_000_000_000,
            };
            if due {
                self.robots[i].map_written = Some((nav.map_version, t_ns));
                let g = *nav.map.geometry();
                let data: Vec<u8> = (0..g.len())
                    .map(|k| {
                        let p = nav.map.probability(g.cell(k));
                        if p == 0.5 {
                            -1i8 as u8
                        } else {
                            (p * 100.0).round().clamp(0.0, 100.0) as u8
                        }
                    })
                    .collect();
                let msg = OccupancyGrid {
                    header: world_header(),
                    map_load_time: time(t_ns),
                    resolution: g.resolution_m as f32,
                    width: g.width as u32,
                    height: g.height as u32,
                    origin: Pose::of(&Isometry3::translation(g.origin_m[0], g.origin_m[1], 0.0)),
                    data: Bytes(&data),
                };
                self.write(c, t_ns, &msg)?;
            }
        }
        if let Some(c) = joints {
            let n = obs.joints.len() / 2;
            let names = self.robots[i].joint_names.clone();
            let msg = JointState {
                header: Header {
                    stamp: time(t_ns),
                    frame_id: "",
                },
                name: &names[..n.min(names.len())],
                position: &obs.joints[..n],
                velocity: &obs.joints[n..],
                effort: &[],
            };
            self.write(c, t_ns, &msg)?;
        }
        if let Some(c) = wrench {
            let w = obs.wrench;
            let frame = format!("{name}/base");
            let msg = WrenchStamped {
                header: Header {
                    stamp: time(t_ns),
                    frame_id: &frame,
                },
                force: vector([w[0], w[1], w[2]]),
                torque: vector([w[3], w[4], w[5]]),
            };
            self.write(c, t_ns, &msg)?;
        }
        Ok(())
    }

    /// Writes the summary and closes the file.
    pub fn finish(self) -> Result<(), Error> {
        self.sink.close()
    }
}

fn transform(t_ns: u64, child: String, pose: &Isometry3<f64>) -> TransformStamped<'static> {
    let p = Pose::of(pose);
    TransformStamped {
        header: Header {
            stamp: time(t_ns),
            frame_id: "world",
        },
        child_frame_id: child,
        translation: p.position,
        rotation: p.orientation,
    }
}

/// The robot's command as a twist: the rover's held velocity, the quadrotor's offboard
/// velocity and yaw rate (zero where its setpoint holds a position).
fn command_twist(st: &RobotState) -> Option<Twist> {
    if let Some(s) = st.as_rover() {
        let c = s.held_velocity;
        return Some(Twist {
            linear: vector([c.linear_mps, 0.0, 0.0]),
            angular: vector([0.0, 0.0, c.angular_radps]),
        });
    }
    if let Some(s) = st.as_quadrotor() {
        let sp = s.setpoint.unwrap_or_default();
        let v = sp.velocity_mps.unwrap_or_default();
        let finite = |x: f64| if x.is_finite() { x } else { 0.0 };
        return Some(Twist {
            linear: vector([finite(v.x), finite(v.y), finite(v.z)]),
            angular: vector([0.0, 0.0, finite(sp.yaw_rate_radps.unwrap_or(0.0))]),
        });
    }
    None
}
