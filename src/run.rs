//! Running a model from t = 0 to its end, writing `trace.csv` and `report.json`.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::Error;
use roboloop_sim::render::BackendChoice;

use crate::engine::model::{Model, compile};
use crate::engine::rig::SensorRig;
use crate::engine::state::RunState;
use crate::engine::tick::{StageTimers, tick};
use crate::outputs::record::{RecordFormat, Recorder};
use crate::outputs::report::{Report, temp_path, write_atomic};
use crate::outputs::trace::TraceWriter;
use crate::scenario::{self, overrides, overrides::Assignment};

/// Loads, validates and compiles a scenario file, with an optional seed override.
pub fn prepare(path: &Path, seed: Option<u64>) -> Result<Model, Error> {
    prepare_with(path, seed, &[])
}

/// [`prepare`] with `--set` assignments applied (and validated) before the seed override.
pub fn prepare_with(path: &Path, seed: Option<u64>, sets: &[Assignment]) -> Result<Model, Error> {
    let mut scenario = load_with(path, sets)?;
    if let Some(seed) = seed {
        scenario.seed = seed;
    }
    compile(scenario, path)
}

/// Everything before a run's first step: [`prepare_with`], then the initial world built
/// (and dropped). `roboloop check` runs this, so a file it accepts is one a run starts on.
pub fn preflight(path: &Path, seed: Option<u64>, sets: &[Assignment]) -> Result<Model, Error> {
    let model = prepare_with(path, seed, sets)?;
    RunState::initial(&model)?;
    Ok(model)
}

/// Loads and validates a scenario file with `--set` assignments applied.
pub fn load_with(path: &Path, sets: &[Assignment]) -> Result<scenario::Scenario, Error> {
    let scenario = scenario::load(path)?;
    overrides::apply(&scenario, &overrides::pairs(sets), path)
}

/// Runs `model` to its end on the default render backend (`WGPU_BACKEND` or the best
/// available), streaming the trace into `trace`. Returns the report and the sink.
pub fn simulate<W: Write>(model: &Model, trace: W) -> Result<(Report, W), Error> {
    let state = RunState::initial(model)?;
    simulate_from(model, state, BackendChoice::Auto, trace)
}

/// Runs from a given state (for instance one restored from a snapshot) to the end.
pub fn simulate_from<W: Write>(
    model: &Model,
    state: RunState,
    backend: BackendChoice,
    trace: W,
) -> Result<(Report, W), Error> {
    simulate_recorded(model, state, backend, trace, Vec::new())
}

/// [`simulate_from`], handing every tick to `recorders` too (MCAP recordings, the live
/// view).
pub fn simulate_recorded<W: Write>(
    model: &Model,
    mut state: RunState,
    backend: BackendChoice,
    trace: W,
    mut recorders: Vec<Recorder>,
) -> Result<(Report, W), Error> {
    let mut rig = SensorRig::new(model, &state, backend)?;
    let io = |source| Error::Io {
        path: PathBuf::from("trace.csv"),
        source,
    };
    let mut writer = TraceWriter::new(model, trace).map_err(io)?;
    let mut timers = StageTimers::default();
    let start = Instant::now();
    if state.step.is_multiple_of(model.trace_period) {
        writer.row(model, &state).map_err(io)?;
    }
    let ending = loop {
        let n = state.step;
        let ending = tick(model, &mut state, rig.as_mut(), &mut timers);
        for r in &mut recorders {
            r.record(model, &state, rig.as_ref(), n)?;
        }
        if state.step.is_multiple_of(model.trace_period) || ending.is_some() {
            writer.row(model, &state).map_err(io)?;
        }
        if let Some(ending) = ending {
            break ending;
        }
    };
    let wall = start.elapsed().as_secs_f64();
    for r in recorders {
        r.finish()?;
    }
    let (sink, digest) = writer.finish().map_err(io)?;
    let mut report = Report::new(model, &state, &ending, &timers, wall, digest);
    if let Some(rig) = &rig {
        add_calibrations(model, rig, &mut report);
    }
    Ok((report, sink))
}

/// Each calibrated rover's fit, as metrics of its report: `homography_rms_px` (the
/// corners' residual) and `homography_vs_analytic_px` (the largest difference from the
/// analytic homography over the bird's-eye view).
pub fn add_calibrations(model: &Model, rig: &SensorRig, report: &mut Report) {
    let several = model.robots.len() > 1;
    for (i, r) in model.robots.iter().enumerate() {
        let Some(c) = rig.calibration(i) else {
            continue;
        };
        for (k, v) in [
            ("homography_rms_px", c.reprojection_rms_px),
            ("homography_vs_analytic_px", c.max_difference_px),
        ] {
            if let Some(rr) = report.robots.get_mut(r.name()) {
                rr.metrics.insert(k.into(), v);
            }
            // The run's metrics name a robot's as `Report::new` does.
            let key = if several {
                format!("{}/{k}", r.name())
            } else {
                k.to_string()
            };
            report.metrics.insert(key, v);
        }
    }
}

/// Runs `model` and writes `out_dir/trace.csv` and `out_dir/report.json`, each atomically,
/// and with `record`, `out_dir/run.mcap` in that format.
pub fn run_to_dir(
    model: &Model,
    backend: BackendChoice,
    out_dir: &Path,
    record: Option<RecordFormat>,
) -> Result<Report, Error> {
    run_to_dir_with(model, backend, out_dir, record, Vec::new())
}

/// [`run_to_dir`], handing every tick to `more` recorders too (the live view).
pub fn run_to_dir_with(
    model: &Model,
    backend: BackendChoice,
    out_dir: &Path,
    record: Option<RecordFormat>,
    more: Vec<Recorder>,
) -> Result<Report, Error> {
    std::fs::create_dir_all(out_dir).map_err(|source| Error::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let trace_path = out_dir.join("trace.csv");
    let partial = temp_path(&trace_path);
    let file = std::fs::File::create(&partial).map_err(|source| Error::Io {
        path: partial.clone(),
        source,
    })?;
    let state = RunState::initial(model)?;
    let mut recorders = Vec::new();
    if let Some(format) = record {
        recorders.push(Recorder::create_as(
            &out_dir.join("run.mcap"),
            model,
            format,
        )?);
    }
    recorders.extend(more);
    let (report, sink) = simulate_recorded(model, state, backend, BufWriter::new(file), recorders)?;
    let file = sink.into_inner().map_err(|e| Error::Io {
        path: partial.clone(),
        source: e.into_error(),
    })?;
    file.sync_all().map_err(|source| Error::Io {
        path: partial.clone(),
        source,
    })?;
    std::fs::rename(&partial, &trace_path).map_err(|source| Error::Io {
        path: trace_path.clone(),
        source,
    })?;
    let json = serde_json::to_vec_pretty(&report).map_err(|e| Error::Io {
        path: out_dir.join("report.json"),
        source: e.into(),
    })?;
    write_atomic(&out_dir.join("report.json"), &json)?;
    Ok(report)
}
