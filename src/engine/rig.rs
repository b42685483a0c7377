//! The sensor rig: the renderer, the scene it draws and each camera's latest frame.
//!
//! The rig holds what a run needs besides its model and state: a GPU (or llvmpipe)
//! device, uploaded meshes, frame buffers. None of it is simulation state: a frame is a
//! pure function of the world at the moment it is taken (plus the camera's noise stream,
//! which lives in the state), so the rig is rebuilt, not snapshotted. It is created only
//! when some robot has a camera.

use roboloop_sim::SceneView;
use roboloop_sim::render::{self, BackendChoice, Renderer};
use roboloop_sim::scene_view::LightSpec;

use crate::engine::model::Model;
use crate::engine::state::RunState;
use crate::error::Error;
use crate::robots::rover::Controller;
use crate::robots::{Robot, RobotModel, RobotScratch, Shooter, mismatch};

/// Serialises opening and closing render devices across threads. Mesa's EGL display
/// set-up and tear-down are not reliably thread-safe: a batch of parallel runs crashed
/// once, rarely, while devices came and went. Rendering itself runs unlocked.
static DEVICE_LIFECYCLE: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The renderer and per-robot scratch (camera outputs, planner buffers) of a run.
pub struct SensorRig {
    /// Always `Some` until the rig is dropped (under [`DEVICE_LIFECYCLE`]).
    renderer: Option<Renderer>,
    view: SceneView,
    /// Indexed like the model's robots; `None` for robots that take no frames.
    pub scratch: Vec<Option<RobotScratch>>,
    /// Indexed like the model's robots: each calibrated rover's ground homography.
    calibrations: Vec<Option<crate::engine::calibration::Calibration>>,
}

/// Each robot's scratch (`None` for robots that take no frames).
fn scratch_of(model: &Model, state: &RunState) -> Result<Vec<Option<RobotScratch>>, Error> {
    model
        .robots
        .iter()
        .zip(&state.robots)
        .map(|(r, s)| r.scratch(s))
        .collect()
}

/// Whether robot `r`'s navigation takes a calibrated ground homography.
fn wants_calibration(r: &RobotModel) -> bool {
    matches!(r, RobotModel::Rover(m) if m.camera.is_some()
        && matches!(&m.controller, Controller::Navigation(n)
            if n.tuning.homography == crate::scenario::HomographySource::Calibrated))
}

/// Drops a renderer under [`DEVICE_LIFECYCLE`].
fn release(renderer: Renderer) {
    let _guard = DEVICE_LIFECYCLE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    drop(renderer);
}

impl SensorRig {
    /// The rig for `model`, or `None` when no robot takes frames. A rover whose
    /// navigation takes a calibrated homography (`controller.homography: Calibrated`) is
    /// calibrated here, with this rig's renderer, before the run's first frame (see
    /// [`crate::engine::calibration`]).
    pub fn new(
        model: &Model,
        state: &RunState,
        backend: BackendChoice,
    ) -> Result<Option<Self>, Error> {
        if state.robots.len() != model.robots.len() {
            return Err(mismatch("(any)"));
        }
        let scratch = scratch_of(model, state)?;
        if scratch.iter().all(Option::is_none) {
            return Ok(None);
        }
        let renderer = {
            let _guard = DEVICE_LIFECYCLE
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            Renderer::new(backend)?
        };
        let mut slot = Some(renderer);
        let mut calibrations = Vec::with_capacity(model.robots.len());
        for (i, r) in model.robots.iter().enumerate() {
            if !wants_calibration(r) {
                calibrations.push(None);
                continue;
            }
            match crate::engine::calibration::calibrate(model, i, &mut slot) {
                Ok(c) => calibrations.push(Some(c)),
                Err(e) => {
                    if let Some(r) = slot {
                        release(r);
                    }
                    return Err(e);
                }
            }
        }
        let built = Self::build(model, state, &mut slot, scratch);
        if let Some(r) = slot {
            release(r);
        }
        let mut rig = built?;
        for (i, c) in calibrations.iter().enumerate() {
            if let (Some(c), RobotModel::Rover(m), Some(RobotScratch::Rover(x))) =
                (c, &model.robots[i], rig.scratch[i].as_mut())
                && let (Controller::Navigation(nav), Some(nav_scratch)) =
                    (&m.controller, &mut x.nav)
            {
                nav_scratch.set_homography(m, nav, &c.homography)?;
            }
        }
        rig.calibrations = calibrations;
        Ok(Some(rig))
    }

    /// A rig for `model` (no calibration) on the renderer in `slot`, which gets it back
    /// when this fails.
    pub fn with_renderer(
        model: &Model,
        state: &RunState,
        slot: &mut Option<Renderer>,
    ) -> Result<Self, Error> {
        let scratch = scratch_of(model, state)?;
        Self::build(model, state, slot, scratch)
    }

    fn build(
        model: &Model,
        state: &RunState,
        slot: &mut Option<Renderer>,
        scratch: Vec<Option<RobotScratch>>,
    ) -> Result<Self, Error> {
        let mut renderer = slot
            .take()
            .ok_or_else(|| Error::Unsupported("no renderer for the sensor rig".into()))?;
        let lights = light_specs(model);
        match SceneView::new(&mut renderer, &state.world, model.lights.ambient, &lights) {
            Ok(view) => Ok(Self {
                renderer: Some(renderer),
                view,
                scratch,
                calibrations: vec![None; model.robots.len()],
            }),
            Err(e) => {
                *slot = Some(renderer);
                Err(e.into())
            }
        }
    }

    /// The renderer, the rig given up.
    pub fn into_renderer(mut self) -> Option<Renderer> {
        self.renderer.take()
    }

    /// Robot `i`'s ground-homography calibration, when it was calibrated.
    pub fn calibration(&self, i: usize) -> Option<&crate::engine::calibration::Calibration> {
        self.calibrations.get(i)?.as_ref()
    }

    /// Robot `i`'s camera output, if it takes frames.
    pub fn camera_output(&self, i: usize) -> Option<&crate::robots::CameraOutput> {
        self.scratch.get(i)?.as_ref()?.camera_output()
    }

    /// What the renderer runs on.
    pub fn adapter(&self) -> Option<render::AdapterSummary> {
        self.renderer.as_ref().map(Renderer::adapter_info)
    }

    /// Takes a frame with every camera that is due at step `n`, then applies its sensor
    /// effects (noise drawn from the robot's camera stream in `state`).
    pub fn capture(&mut self, model: &Model, state: &mut RunState, n: u64) -> Result<(), Error> {
        let due = model
            .robots
            .iter()
            .zip(&state.robots)
            .any(|(r, s)| crate::each_kind!(r, s, |m, s| m.wants_frame(s, n), else false));
        if !due {
            return Ok(());
        }
        self.view.update(&state.world);
        let Some(renderer) = self.renderer.as_mut() else {
            return Ok(());
        };
        let mut shooter = Shooter {
            renderer,
            view: &self.view,
        };
        let world = &state.world;
        for ((r, s), x) in model
            .robots
            .iter()
            .zip(&mut state.robots)
            .zip(&mut self.scratch)
        {
            crate::each_kind!(r, s, x.as_mut(), |m, s, x| if let Some(x) = x {
                m.capture(s, x, &mut shooter, world, n)?;
            }, else return Err(mismatch(r.name())));
        }
        Ok(())
    }
}

impl Drop for SensorRig {
    fn drop(&mut self) {
        let _guard = DEVICE_LIFECYCLE
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        drop(self.renderer.take());
    }
}

/// The scenario's directional lights as the renderer takes them.
pub fn light_specs(model: &Model) -> Vec<LightSpec> {
    model
        .lights
        .directional
        .iter()
        .map(|l| LightSpec {
            travel_direction: l.direction,
            color: l.color,
            intensity: l.intensity,
        })
        .collect()
}
