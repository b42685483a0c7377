//! A closed loop in steady state for the root package's benches: a scenario prepared,
//! its rig on the GL backend (llvmpipe here), warmed up, and restarted (untimed) when its
//! run ends.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use roboloop::Model;
use roboloop::engine::rig::SensorRig;
use roboloop::engine::state::RunState;
use roboloop::engine::tick::{Stage, StageTimers, tick};
use roboloop_sim::render::BackendChoice;

/// Every shipped scenario, `scenes/*.ron`, sorted by name.
pub fn shipped_scenes() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("scenes/ is readable")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .collect();
    scenes.sort();
    scenes
}

/// The bench id of a scene: its file stem.
pub fn scene_name(path: &Path) -> String {
    path.file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
}

/// One scenario's loop.
pub struct Loop {
    path: PathBuf,
    model: Model,
    state: RunState,
    rig: Option<SensorRig>,
    timers: StageTimers,
}

impl Loop {
    /// Prepares `path` (paths in scenario files are relative to the package root, so the
    /// bench runs from there) and warms it up: 3 simulated seconds (first frames, plans and
    /// buffers), 10 when it flies a quadrotor (take-off ends at about 8 s).
    pub fn new(path: &Path) -> Self {
        std::env::set_current_dir(env!("CARGO_MANIFEST_DIR")).expect("package root");
        let model = roboloop::prepare(path, None).expect("scenario loads");
        let state = RunState::initial(&model).expect("initial state");
        let rig = SensorRig::new(&model, &state, BackendChoice::Gl).expect("renderer");
        let mut lp = Self {
            path: path.to_path_buf(),
            model,
            state,
            rig,
            timers: StageTimers::default(),
        };
        let warm_up_secs = if lp.model.robots.iter().all(|r| r.as_quadrotor().is_none()) {
            3.0
        } else {
            10.0
        };
        for _ in 0..(warm_up_secs / lp.model.dt_secs).round() as u64 {
            if lp.step() {
                break;
            }
        }
        lp
    }

    /// One tick; true when the run ended.
    fn step(&mut self) -> bool {
        tick(
            &self.model,
            &mut self.state,
            self.rig.as_mut(),
            &mut self.timers,
        )
        .is_some()
    }

    /// Runs `ticks` ticks, restarting when the run ends; returns the wall time of the
    /// ticks alone (restarts excluded).
    pub fn ticks(&mut self, ticks: u64) -> Duration {
        let mut total = Duration::ZERO;
        for _ in 0..ticks {
            let start = Instant::now();
            let ended = self.step();
            total += start.elapsed();
            if ended {
                *self = Self::new(&self.path);
            }
        }
        total
    }

    /// Runs `ticks` ticks, restarting when the run ends; returns the wall time of their
    /// physics stage alone (as `report.json` counts it).
    pub fn physics(&mut self, ticks: u64) -> Duration {
        let mut total = 0.0;
        for _ in 0..ticks {
            let before = self.timers.secs[Stage::Physics as usize];
            let ended = self.step();
            total += self.timers.secs[Stage::Physics as usize] - before;
            if ended {
                *self = Self::new(&self.path);
            }
        }
        Duration::from_secs_f64(total)
    }
}
