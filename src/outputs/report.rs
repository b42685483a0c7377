//! `report.json`: the outcome, reason, metrics and timings of one run; and atomic writes.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::model::Model;
use crate::state::{RunState, TaskStatus};
use crate::tick::{Ending, Outcome, Stage, StageTimers};

/// The report of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The scenario's name.
    pub scenario: String,
    /// The scenario file.
    pub scenario_file: String,
    /// The seed the run used.
    pub seed: u64,
    /// roboloop's version.
    pub version: String,
    /// `success`, `failure` or `error`.
    pub outcome: Outcome,
    /// Why the run ended.
    pub reason: String,
    /// Named numbers. With one robot its metrics are unprefixed; with several each is
    /// prefixed `robot_name/`.
    pub metrics: BTreeMap<String, f64>,
    /// Per robot: outcome, reason and metrics.
    pub robots: BTreeMap<String, RobotReport>,
    /// Simulated time, seconds.
    pub sim_time_secs: f64,
    /// Physics steps taken.
    pub steps: u64,
    /// Wall-clock time of the loop, seconds.
    pub wall_time_secs: f64,
    /// `sim_time_secs / wall_time_secs`.
    pub real_time_factor: f64,
    /// Wall time per stage of the tick, seconds; also `ARM/registration`, the wall time of
    /// an arm scan's registration (ICP, turn choice and hole slide), within `plan`.
    pub stage_wall_secs: BTreeMap<String, f64>,
    /// SHA-256 of `trace.csv`, hex: equal digests mean bit-identical runs.
    pub trace_sha256: String,
}

/// One robot's part of the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotReport {
    /// `success` or `failure` of its task.
    pub outcome: Outcome,
    /// Why.
    pub reason: String,
    /// Its metrics.
    pub metrics: BTreeMap<String, f64>,
}

impl Report {
    /// Assembles the report of a finished run.
    pub fn new(
        model: &Model,
        state: &RunState,
        ending: &Ending,
        timers: &StageTimers,
        wall_time_secs: f64,
        trace_sha256: String,
    ) -> Self {
        let mut robots = BTreeMap::new();
        let mut metrics = BTreeMap::new();
        let several = model.robots.len() + model.quadrotors.len() + model.arms.len() > 1;
        for (robot, r) in state.robots.iter().zip(&model.robots) {
            let mut m: BTreeMap<String, f64> = BTreeMap::new();
            m.insert("path_length_m".into(), robot.metrics.path_length_m);
            m.insert("collisions".into(), robot.metrics.collisions as f64);
            if r.camera.is_some() {
                m.insert("camera_frames".into(), robot.metrics.camera_frames as f64);
            }
            if let Some(nav) = &robot.nav {
                // Steering angle psi sampled at the control rate, delta_k = wrap(psi_k -
                // psi_(k-1)): binary-segnet-mobile-robot.txt bounds the largest |delta|
                // (its "steering-angle variation", < 0.2 rad), irdc-net-mobile-robot.txt
                // < 0.05 rad. The same four statistics for the commanded angular velocity
                // times the control period follow. README "Metrics" defines each.
                for (prefix, st) in [
                    ("steering_angle", nav.steering.stats()),
                    ("steering_command", nav.command_steering.stats()),
                ] {
                    m.insert(format!("{prefix}_max_change_rad"), st.max_abs_change_rad);
                    m.insert(
                        format!("{prefix}_change_mean_abs_rad"),
                        st.mean_abs_change_rad,
                    );
                    m.insert(format!("{prefix}_change_std_rad"), st.std_rad);
                    m.insert(format!("{prefix}_change_variance_rad2"), st.variance_rad2);
                }
                m.insert("global_plans".into(), nav.plans as f64);
                m.insert("failed_plans".into(), nav.failed_plans as f64);
            }
            let gt = robot.body.pose2(&state.world);
            m.insert(
                "odometry_error_m".into(),
                gt.distance_to(&robot.odometry.pose),
            );
            m.insert(
                "distance_to_goal_m".into(),
                (gt.x - r.goal_m[0]).hypot(gt.y - r.goal_m[1]),
            );
            if let Some(d) = robot.metrics.min_clearance_m {
                m.insert("min_clearance_m".into(), d);
            }
            if let Some(d) = robot.metrics.optimal_path_length_m {
                m.insert("optimal_path_length_m".into(), d);
            }
            if robot.metrics.mask_frames > 0 {
                m.insert(
                    "mask_iou".into(),
                    robot.metrics.mask_iou_sum / robot.metrics.mask_frames as f64,
                );
            }
            m.insert(
                "reached_goal".into(),
                f64::from(u8::from(matches!(robot.status, TaskStatus::Succeeded(_)))),
            );
            let (outcome, reason) = match &robot.status {
                TaskStatus::Succeeded(t) => {
                    m.insert("time_to_goal_secs".into(), *t);
                    (Outcome::Success, format!("goal reached at t={t:.3} s"))
                }
                TaskStatus::Failed(why) => (Outcome::Failure, why.clone()),
                TaskStatus::Running => {
                    (Outcome::Failure, "still running when the run ended".into())
                }
            };
            for (k, v) in &m {
                let key = if several {
                    format!("{}/{k}", r.name)
                } else {
                    k.clone()
                };
                metrics.insert(key, *v);
            }
            robots.insert(
                r.name.clone(),
                RobotReport {
                    outcome,
                    reason,
                    metrics: m,
                },
            );
        }
        let mut add = |name: &str, status: &TaskStatus, done: &str, m: BTreeMap<String, f64>| {
            let (outcome, reason) = match status {
                TaskStatus::Succeeded(t) => (Outcome::Success, format!("{done} by t={t:.3} s")),
                TaskStatus::Failed(why) => (Outcome::Failure, why.clone()),
                TaskStatus::Running => (
                    Outcome::Failure,
                    "still at its task when the run ended".into(),
                ),
            };
            for (k, v) in &m {
                let key = if several {
                    format!("{name}/{k}")
                } else {
                    k.clone()
                };
                metrics.insert(key, *v);
            }
            robots.insert(
                name.to_string(),
                RobotReport {
                    outcome,
                    reason,
                    metrics: m,
                },
            );
        };
        for (st, q) in state.quadrotors.iter().zip(&model.quadrotors) {
            let m = crate::quadrotor::metrics(st);
            add(&q.name, &st.status, "flew its stretch of road", m);
        }
        for (st, a) in state.arms.iter().zip(&model.arms) {
            add(
                &a.name,
                &st.status,
                "every hole filled",
                crate::arm::metrics(st),
            );
        }
        let sim_time_secs = state.time_secs(model);
        Self {
            scenario: model.scenario.name.clone(),
            scenario_file: model.source.display().to_string(),
            seed: model.scenario.seed,
            version: env!("CARGO_PKG_VERSION").into(),
            outcome: ending.outcome,
            reason: ending.reason.clone(),
            metrics,
            robots,
            sim_time_secs,
            steps: state.step,
            wall_time_secs,
            real_time_factor: if wall_time_secs > 0.0 {
                sim_time_secs / wall_time_secs
            } else {
                0.0
            },
            stage_wall_secs: Stage::ALL
                .iter()
                .map(|s| (s.name().to_string(), timers.secs[*s as usize]))
                .chain(state.arms.iter().zip(&model.arms).filter_map(|(st, a)| {
                    // The scan's registration (inside plan): wall time, so here and not
                    // among the metrics, which stay bit-identical between runs.
                    let scan = st.scan.as_ref()?;
                    let secs = scan.result.registration_wall_secs;
                    (secs > 0.0).then(|| (format!("{}/registration", a.name), secs))
                }))
                .collect(),
            trace_sha256,
        }
    }
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, then
/// renamed over the target. A reader sees the old file or the new one, never half of one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = temp_path(path);
    let mut file = std::fs::File::create(&tmp).map_err(io)?;
    file.write_all(bytes).map_err(io)?;
    file.sync_all().map_err(io)?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(io)
}

/// The temporary name `path` is written under before the rename.
pub fn temp_path(path: &Path) -> std::path::PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.partial"))
}
