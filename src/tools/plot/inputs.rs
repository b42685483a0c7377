//! Reading the folders that `roboloop run` and `roboloop batch` write, for the figures.
//!
//! A run folder holds `report.json` and `trace.csv` (and with `--record`, `run.mcap`); a
//! batch folder holds `summary.json` and `runs.jsonl`. What the outputs do not hold (the
//! obstacles, the road) is rebuilt from the scenario file named in the report, compiled
//! with the report's seed, so the domain randomisation is the run's: no physics runs.
//! Every problem with a file is an [`Error::Io`] naming that file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::engine::model::Model;
use crate::error::Error;
use crate::outputs::report::Report;
use crate::tools::batch::Summary;
use crate::tools::batch::results::{RUNS_FILE, corrupt_error, read_runs};

/// An error about `path`: what is wrong with its contents.
pub fn invalid(path: &Path, message: impl Into<String>) -> Error {
    Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, message.into()),
    }
}

fn read_text(path: &Path) -> Result<String, Error> {
    std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn parse_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, Error> {
    let text = read_text(path)?;
    serde_json::from_str(&text).map_err(|e| invalid(path, e.to_string()))
}

/// What the trace's columns say a robot is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceKind {
    /// A wheeled robot (`x_m`, `y_m`, `yaw_rad`, commands, odometry).
    Wheeled,
    /// A quadrotor (`x_m`, `y_m`, `z_m`, `yaw_rad`, velocities, `along_road_m`).
    Quadrotor,
    /// An arm (the peg tip, phase, hole, wrist force).
    Arm,
}

/// `trace.csv`, column by column.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    /// Column names in file order (`t_secs`, then `robot.column`).
    pub header: Vec<String>,
    /// Simulated time of each row, seconds.
    pub t_secs: Vec<f64>,
    columns: BTreeMap<String, Vec<f64>>,
}

impl Trace {
    /// Parses the text of `path`; every row must have the header's number of numbers.
    pub fn parse(text: &str, path: &Path) -> Result<Self, Error> {
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .filter(|h| h.starts_with("t_secs"))
            .ok_or_else(|| invalid(path, "no header line starting with t_secs"))?
            .split(',')
            .map(str::to_string)
            .collect();
        let mut values: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
        for (i, line) in lines.enumerate() {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != header.len() {
                return Err(invalid(
                    path,
                    format!(
                        "line {}: {} fields, the header has {}",
                        i + 2,
                        fields.len(),
                        header.len()
                    ),
                ));
            }
            for (column, field) in values.iter_mut().zip(fields) {
                let v: f64 = field.trim().parse().map_err(|_| {
                    invalid(path, format!("line {}: '{field}' is not a number", i + 2))
                })?;
                column.push(v);
            }
        }
        let mut iter = header.iter().cloned().zip(values);
        let t_secs = iter.next().map(|(_, v)| v).unwrap_or_default();
        let columns = iter.collect();
        Ok(Self {
            header,
            t_secs,
            columns,
        })
    }

    /// The values of `robot.column`, one per row.
    pub fn column(&self, robot: &str, column: &str) -> Option<&[f64]> {
        self.columns
            .get(&format!("{robot}.{column}"))
            .map(Vec::as_slice)
    }

    /// `(x, y)` of `robot` per row, when the trace has both columns.
    pub fn xy(&self, robot: &str, x: &str, y: &str) -> Option<Vec<(f64, f64)>> {
        let (xs, ys) = (self.column(robot, x)?, self.column(robot, y)?);
        Some(xs.iter().copied().zip(ys.iter().copied()).collect())
    }

    /// The robots in header order, with what their columns say they are.
    pub fn robots(&self) -> Vec<(String, TraceKind)> {
        let mut out: Vec<(String, TraceKind)> = Vec::new();
        for name in self.header.iter().skip(1) {
            let Some((robot, column)) = name.rsplit_once('.') else {
                continue;
            };
            let kind = match column {
                "cmd_linear_mps" => TraceKind::Wheeled,
                "along_road_m" => TraceKind::Quadrotor,
                "tip_x_m" => TraceKind::Arm,
                _ => continue,
            };
            if !out.iter().any(|(r, _)| r == robot) {
                out.push((robot.to_string(), kind));
            }
        }
        out
    }
}

/// Per robot, its global plans in order, each a polyline of world (x, y), m.
pub type Plans = BTreeMap<String, Vec<Vec<[f64; 2]>>>;

/// One run's folder, read.
pub struct RunFolder {
    /// `report.json`.
    pub report: Report,
    /// `trace.csv`.
    pub trace: Trace,
    /// The run's model rebuilt from its scenario file and seed, when that file loads.
    pub model: Option<Model>,
    /// Per robot, the distinct global plans in `run.mcap` in order (world (x, y), m).
    pub plans: Plans,
    /// Whether `run.mcap` was there and read.
    pub recorded: bool,
    /// What could not be drawn, and why.
    pub notes: Vec<String>,
}

/// Reads `dir/report.json`, `dir/trace.csv`, `dir/run.mcap` if present, and rebuilds the
/// run's model from the scenario file the report names (relative to the working folder,
/// as `roboloop run` was given it); a scenario that no longer loads is a note, not an
/// error: the figures are then drawn from the outputs alone.
pub fn read_run(dir: &Path) -> Result<RunFolder, Error> {
    let report: Report = parse_json(&dir.join("report.json"))?;
    let trace_path = dir.join("trace.csv");
    let trace = Trace::parse(&read_text(&trace_path)?, &trace_path)?;
    let mut notes = Vec::new();
    let model = match crate::run::prepare(Path::new(&report.scenario_file), Some(report.seed)) {
        Ok(m) => Some(m),
        Err(e) => {
            notes.push(format!(
                "the scene (obstacles, goal, road) is not drawn: {e}"
            ));
            None
        }
    };
    let mcap_path = dir.join("run.mcap");
    let (plans, recorded) = if mcap_path.is_file() {
        match read_plans(&mcap_path) {
            Ok(p) => (p, true),
            Err(e) => {
                notes.push(format!("planned paths not drawn: {e}"));
                (BTreeMap::new(), false)
            }
        }
    } else {
        (BTreeMap::new(), false)
    };
    Ok(RunFolder {
        report,
        trace,
        model,
        plans,
        recorded,
        notes,
    })
}

/// The `/<robot>/path` messages (`foxglove.PosesInFrame`) of a recording, per robot,
/// consecutive repeats dropped.
fn read_plans(path: &Path) -> Result<Plans, Error> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| invalid(path, e.to_string()))?;
    let mut plans = Plans::new();
    for message in stream {
        let m = message.map_err(|e| invalid(path, e.to_string()))?;
        let Some(robot) = m
            .channel
            .topic
            .strip_prefix('/')
            .and_then(|t| t.strip_suffix("/path"))
        else {
            continue;
        };
        let value: serde_json::Value = serde_json::from_slice(&m.data)
            .map_err(|e| invalid(path, format!("{}: {e}", m.channel.topic)))?;
        let points: Vec<[f64; 2]> = value["poses"]
            .as_array()
            .map(|poses| {
                poses
                    .iter()
                    .filter_map(|p| {
                        let q = &p["position"];
                        Some([q["x"].as_f64()?, q["y"].as_f64()?])
                    })
                    .collect()
            })
            .unwrap_or_default();
        let list = plans.entry(robot.to_string()).or_default();
        if points.len() >= 2 && list.last() != Some(&points) {
            list.push(points);
        }
    }
    Ok(plans)
}

/// A batch folder's summary: `summary.json`, or when it is missing, the summary of
/// `runs.jsonl`, with a note for each line of `runs.jsonl` left out. An empty
/// `runs.jsonl`, a summary without rows, or a corrupt line (any line that is not a record
/// other than a torn last one, which a resumed batch redoes) unless `skip_corrupt` is an
/// error naming the file and each `FILE:LINE`.
pub fn read_summary(
    dir: &Path,
    skip_corrupt: bool,
) -> Result<(Summary, PathBuf, Vec<String>), Error> {
    let runs = dir.join(RUNS_FILE);
    let mut notes = Vec::new();
    if runs.is_file() {
        let text = read_runs(&runs)?;
        let corrupt = text.corrupt();
        if !skip_corrupt && !corrupt.is_empty() {
            return Err(corrupt_error(&runs, &corrupt));
        }
        notes.extend(text.bad.iter().map(|b| format!("{b}: left out")));
        if text.records.is_empty() {
            return Err(invalid(&runs, "no finished run in the file"));
        }
        let summary_path = dir.join("summary.json");
        if !summary_path.is_file() {
            return Ok((Summary::of(&text.records), runs, notes));
        }
    }
    let path = dir.join("summary.json");
    let summary: Summary = parse_json(&path)?;
    if summary.groups.is_empty() {
        return Err(invalid(&path, "no rows (groups is empty)"));
    }
    Ok((summary, path, notes))
}
