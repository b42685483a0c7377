//! `report.json`: the outcome, reason, metrics and timings of one run; and atomic writes.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::each_kind;
use crate::engine::model::Model;
use crate::engine::state::RunState;
use crate::engine::tick::{Ending, Outcome, Stage, StageTimers};
use crate::error::Error;
pub use crate::robots::RobotReport;
use crate::robots::{Robot, mismatch};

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
        let mut wall = Vec::new();
        let several = model.robots.len() > 1;
        for (r, st) in model.robots.iter().zip(&state.robots) {
            let report = each_kind!(r, st, |m, s| {
                wall.extend(m.wall_timings(s));
                m.report(s, &state.world)
            }, else RobotReport {
                outcome: Outcome::Error,
                reason: mismatch(r.name()).to_string(),
                metrics: BTreeMap::new(),
            });
            for (k, v) in &report.metrics {
                let key = if several {
                    format!("{}/{k}", r.name())
                } else {
                    k.clone()
                };
                metrics.insert(key, *v);
            }
            robots.insert(r.name().to_string(), report);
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
                .chain(wall)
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
