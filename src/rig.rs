//! The sensor rig: the renderer, the scene it draws and each camera's latest frame.
//!
//! The rig holds what a run needs besides its model and state: a GPU (or llvmpipe)
//! device, uploaded meshes, frame buffers. None of it is simulation state: a frame is a
//! pure function of the world at the moment it is taken (plus the camera's noise stream,
//! which lives in the state), so the rig is rebuilt, not snapshotted. It is created only
//! when some robot has a camera.

use roboloop_perception::Mask;
use roboloop_sim::SceneView;
use roboloop_sim::render::{self, BackendChoice, Frame, Renderer, SensorEffects};
use roboloop_sim::scene_view::{LightSpec, robot_from_camera};

use crate::error::Error;
use crate::model::{Controller, Model};
use crate::navigation::NavScratch;
use crate::state::RunState;

/// One robot's camera output.
pub struct CameraOutput {
    /// The latest frame (colour, depth, class and instance ids, K, pose).
    pub frame: Frame,
    /// The latest free-floor mask (ground-truth labels or the model's output).
    pub floor: Mask,
    scratch: Vec<f32>,
}

/// Serialises opening and closing render devices across threads. Mesa's EGL display
/// set-up and tear-down are not reliably thread-safe: a batch of parallel runs crashed
/// once, rarely, while devices came and went. Rendering itself runs unlocked.
static DEVICE_LIFECYCLE: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The renderer and per-robot camera outputs of a run.
pub struct SensorRig {
    /// Always `Some` until the rig is dropped (under [`DEVICE_LIFECYCLE`]).
    renderer: Option<Renderer>,
    view: SceneView,
    /// Indexed like the model's robots; `None` for robots without a camera.
    pub outputs: Vec<Option<CameraOutput>>,
    /// The navigation pipeline's buffers, for robots that run it (it needs a camera, so
    /// it lives here with the camera outputs).
    pub nav: Vec<Option<NavScratch>>,
}

impl SensorRig {
    /// The rig for `model`, or `None` when no robot has a camera.
    pub fn new(
        model: &Model,
        state: &RunState,
        backend: BackendChoice,
    ) -> Result<Option<Self>, Error> {
        if model.robots.iter().all(|r| r.camera.is_none()) {
            return Ok(None);
        }
        let mut renderer = {
            let _guard = DEVICE_LIFECYCLE
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            Renderer::new(backend)?
        };
        let lights: Vec<LightSpec> = model
            .lights
            .directional
            .iter()
            .map(|l| LightSpec {
                travel_direction: l.direction,
                color: l.color,
                intensity: l.intensity,
            })
            .collect();
        let view = SceneView::new(&mut renderer, &state.world, model.lights.ambient, &lights)?;
        let outputs = model
            .robots
            .iter()
            .map(|r| {
                r.camera.as_ref().map(|_| CameraOutput {
                    frame: Frame::new(),
                    floor: Mask::default(),
                    scratch: Vec::new(),
                })
            })
            .collect();
        let nav = model
            .robots
            .iter()
            .zip(&state.robots)
            .map(|(r, robot)| match (&r.controller, &robot.nav) {
                (Controller::Navigation(n), Some(nav_state)) => {
                    NavScratch::new(r, n, nav_state).map(Some)
                }
                _ => Ok(None),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Some(Self {
            renderer: Some(renderer),
            view,
            outputs,
            nav,
        }))
    }

    /// What the renderer runs on.
    pub fn adapter(&self) -> Option<render::AdapterSummary> {
        self.renderer.as_ref().map(Renderer::adapter_info)
    }

    /// Takes a frame with every camera that is due at step `n`, then applies its sensor
    /// effects (noise drawn from the robot's camera stream in `state`).
    pub fn capture(&mut self, model: &Model, state: &mut RunState, n: u64) -> Result<(), Error> {
        let mut posed = false;
        for (i, r) in model.robots.iter().enumerate() {
            let (Some(camera), Some(Some(out))) = (&r.camera, self.outputs.get_mut(i)) else {
                continue;
            };
            if !n.is_multiple_of(camera.period) {
                continue;
            }
            if !posed {
                self.view.update(&state.world);
                posed = true;
            }
            let robot = &mut state.robots[i];
            let world_from_robot = state
                .world
                .body_pose(robot.body.chassis)
                .unwrap_or_else(nalgebra::Isometry3::identity);
            let spec = &camera.spec;
            let render_camera = render::CameraSpec {
                width: spec.width_px,
                height: spec.height_px,
                fov_x_rad: spec.fov_deg.to_radians() as f32,
                near_m: spec.near_m as f32,
                far_m: spec.far_m as f32,
                world_from_camera: world_from_robot
                    * robot_from_camera(spec.mount_position_m, spec.tilt_down_deg.to_radians()),
            };
            if let Some(renderer) = self.renderer.as_mut() {
                renderer.render(self.view.scene(), &render_camera, &mut out.frame)?;
            }
            let effects = SensorEffects {
                noise_std: camera.noise_std as f32,
                blur_sigma_px: spec.blur_sigma_px as f32,
                exposure: camera.exposure as f32,
                brightness: camera.brightness as f32,
            };
            render::apply_sensor_effects(
                &mut out.frame,
                &effects,
                &mut robot.camera_rng,
                &mut out.scratch,
            );
            robot.metrics.camera_frames += 1;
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
