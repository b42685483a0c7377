//! `trace.csv`: the time series of every robot's pose, commands and odometry.
//!
//! Numbers are written with Rust's shortest round-trip formatting, so equal bits give
//! equal text and the file's digest is a determinism check. The file is written under a
//! temporary name and renamed into place when the run ends, so an interrupted run never
//! leaves a half-written `trace.csv`.

use std::fmt::Write as _;
use std::io::Write;

use sha2::{Digest, Sha256};

use crate::model::Model;
use crate::state::RunState;

/// Per robot, the column names after the robot's name and a dot.
const ROBOT_COLUMNS: [&str; 11] = [
    "x_m",
    "y_m",
    "z_m",
    "yaw_rad",
    "cmd_linear_mps",
    "cmd_angular_radps",
    "wheel_left_radps",
    "wheel_right_radps",
    "odom_x_m",
    "odom_y_m",
    "odom_yaw_rad",
];

/// Formats trace rows and hashes them; the bytes go to any `Write`.
pub struct TraceWriter<W: Write> {
    out: W,
    line: String,
    hasher: Sha256,
}

impl<W: Write> TraceWriter<W> {
    /// A writer that first emits the header for `model`'s robots.
    pub fn new(model: &Model, out: W) -> std::io::Result<Self> {
        let mut writer = Self {
            out,
            line: String::with_capacity(512),
            hasher: Sha256::new(),
        };
        writer.line.push_str("t_secs");
        for r in &model.robots {
            for c in ROBOT_COLUMNS {
                let _ = write!(writer.line, ",{}.{c}", r.name);
            }
        }
        for q in &model.quadrotors {
            for c in crate::quadrotor::TRACE_COLUMNS {
                let _ = write!(writer.line, ",{}.{c}", q.name);
            }
        }
        for a in &model.arms {
            for c in crate::arm::TRACE_COLUMNS {
                let _ = write!(writer.line, ",{}.{c}", a.name);
            }
        }
        writer.emit()?;
        Ok(writer)
    }

    /// Appends the row for the current state.
    pub fn row(&mut self, model: &Model, state: &RunState) -> std::io::Result<()> {
        let _ = write!(self.line, "{}", state.time_secs(model));
        for robot in &state.robots {
            let pose = state
                .world
                .body_pose(robot.body.chassis)
                .unwrap_or_else(nalgebra::Isometry3::identity);
            let gt = robot.body.pose2(&state.world);
            let o = robot.odometry.pose;
            let values = [
                gt.x,
                gt.y,
                pose.translation.z,
                gt.yaw,
                robot.held_velocity.linear_mps,
                robot.held_velocity.angular_radps,
                robot.ramp.current.left_radps,
                robot.ramp.current.right_radps,
                o.x,
                o.y,
                o.yaw,
            ];
            for v in values {
                let _ = write!(self.line, ",{v}");
            }
        }
        for q in &state.quadrotors {
            for v in crate::quadrotor::trace_values(q, &state.world) {
                let _ = write!(self.line, ",{v}");
            }
        }
        for a in &state.arms {
            for v in crate::arm::trace_values(a, &state.world) {
                let _ = write!(self.line, ",{v}");
            }
        }
        self.emit()
    }

    fn emit(&mut self) -> std::io::Result<()> {
        self.line.push('\n');
        self.hasher.update(self.line.as_bytes());
        self.out.write_all(self.line.as_bytes())?;
        self.line.clear();
        Ok(())
    }

    /// Flushes and returns the sink and the SHA-256 of everything written, hex.
    pub fn finish(mut self) -> std::io::Result<(W, String)> {
        self.out.flush()?;
        let digest = self.hasher.finalize();
        let hex = digest.iter().map(|b| format!("{b:02x}")).collect();
        Ok((self.out, hex))
    }
}
