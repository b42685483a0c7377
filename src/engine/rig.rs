//! The sensor rig: the renderer, the scene it draws and each camera's latest frame.
//!
//! The rig holds what a run needs besides its model and state: a GPU (or llvmpipe)
//! device, uploaded meshes, frame buffers. None of it is simulation state: a frame is a
//! pure function of the world at the moment it is taken (plus the camera's noise stream,
//! which lives in the state), so the rig is rebuilt, not snapshotted. It is created only
//! when some robot has a camera.

use roboloop_perception::{Confusion, Mask};
use roboloop_sim::SceneView;
use roboloop_sim::render::{self, BackendChoice, Frame, Renderer, SensorEffects};
use roboloop_sim::scene_view::{LightSpec, robot_from_camera};

use crate::error::Error;
use crate::model::{CameraModel, Controller, Model, Perception};
use crate::navigation::NavScratch;
use crate::quadrotor::QuadScratch;
use crate::segmentation::Segmenter;
use crate::state::RunState;

/// One robot's camera output.
pub struct CameraOutput {
    /// The latest frame (colour, depth, class and instance ids, K, pose).
    pub frame: Frame,
    /// The latest mask of the task's positive classes (free floor, road, workpiece): the
    /// labels', or the model's output when the robot has one.
    pub floor: Mask,
    /// The latest mask from the labels (equal to `floor` without a model).
    pub truth: Mask,
    /// The robot's segmentation model, if it has one.
    pub segmenter: Option<Segmenter>,
    scratch: Vec<f32>,
}

impl CameraOutput {
    /// Empty buffers for `camera`, with a segmenter when `perception` has a model.
    pub fn new(camera: &CameraModel, perception: &Perception) -> Result<Self, Error> {
        let segmenter = match perception {
            Perception::GroundTruth => None,
            Perception::Model(m) => Some(Segmenter::new(
                m,
                camera.spec.width_px,
                camera.spec.height_px,
            )?),
        };
        Ok(Self {
            frame: Frame::new(),
            floor: Mask::default(),
            truth: Mask::default(),
            segmenter,
            scratch: Vec::new(),
        })
    }

    /// Fills `truth` from the latest frame's labels and `floor` from the segmenter (or the
    /// labels); with a segmenter, returns the frame's IoU against the labels (1 when
    /// neither has a positive pixel).
    pub fn segment(&mut self, positive_classes: &[u8]) -> Result<Option<f64>, Error> {
        let f = &self.frame;
        self.truth
            .set_from_class_ids(f.width, f.height, &f.class_id, positive_classes)?;
        match self.segmenter.as_mut() {
            None => {
                self.floor.width = self.truth.width;
                self.floor.height = self.truth.height;
                self.floor.data.clone_from(&self.truth.data);
            }
            Some(s) => {
                s.segment(&f.color_rgba, f.width, f.height, &mut self.floor)?;
                let c = Confusion::from_masks(&self.floor, &self.truth)?;
                return Ok(Some(c.iou_positive().unwrap_or(1.0)));
            }
        }
        Ok(None)
    }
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
    /// Each quadrotor's camera output and RENA buffers.
    pub quads: Vec<QuadScratch>,
    /// Each arm's eye-in-hand camera output (`None` without a camera).
    pub arms: Vec<Option<CameraOutput>>,
}

impl SensorRig {
    /// The rig for `model`, or `None` when no robot has a camera.
    pub fn new(
        model: &Model,
        state: &RunState,
        backend: BackendChoice,
    ) -> Result<Option<Self>, Error> {
        if model.robots.iter().all(|r| r.camera.is_none())
            && model.quadrotors.is_empty()
            && model.arms.iter().all(|a| a.scan.is_none())
        {
            return Ok(None);
        }
        let mut renderer = {
            let _guard = DEVICE_LIFECYCLE
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            Renderer::new(backend)?
        };
        let lights = light_specs(model);
        let view = SceneView::new(&mut renderer, &state.world, model.lights.ambient, &lights)?;
        let outputs = model
            .robots
            .iter()
            .map(|r| -> Result<Option<CameraOutput>, Error> {
                let Some(camera) = &r.camera else {
                    return Ok(None);
                };
                CameraOutput::new(camera, &r.perception).map(Some)
            })
            .collect::<Result<Vec<_>, _>>()?;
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
        let quads = model
            .quadrotors
            .iter()
            .map(|q| -> Result<QuadScratch, Error> {
                Ok(QuadScratch {
                    out: CameraOutput::new(&q.camera, &q.perception)?,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let arms = model
            .arms
            .iter()
            .map(|a| match (&a.camera, &a.scan) {
                (Some(c), Some(_)) => CameraOutput::new(c, &a.perception).map(Some),
                _ => Ok(None),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Some(Self {
            renderer: Some(renderer),
            view,
            outputs,
            nav,
            quads,
            arms,
        }))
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
            .filter_map(|r| r.camera.as_ref())
            .chain(model.quadrotors.iter().map(|q| &q.camera))
            .any(|c| n.is_multiple_of(c.period))
            || state
                .arms
                .iter()
                .any(|a| a.scan.as_ref().is_some_and(|s| s.wants_frame));
        if !due {
            return Ok(());
        }
        self.view.update(&state.world);
        let Some(renderer) = self.renderer.as_mut() else {
            return Ok(());
        };
        for (i, r) in model.robots.iter().enumerate() {
            let (Some(camera), Some(Some(out))) = (&r.camera, self.outputs.get_mut(i)) else {
                continue;
            };
            if !n.is_multiple_of(camera.period) {
                continue;
            }
            let robot = &mut state.robots[i];
            let world_from_body = state
                .world
                .body_pose(robot.body.chassis)
                .unwrap_or_else(nalgebra::Isometry3::identity);
            shoot(
                renderer,
                &self.view,
                camera,
                mounted(camera, world_from_body),
                out,
                &mut robot.camera_rng,
            )?;
            robot.metrics.camera_frames += 1;
        }
        for ((q, st), scratch) in model
            .quadrotors
            .iter()
            .zip(&mut state.quadrotors)
            .zip(&mut self.quads)
        {
            if !n.is_multiple_of(q.camera.period) {
                continue;
            }
            let world_from_body = st
                .body
                .pose(&state.world)
                .unwrap_or_else(nalgebra::Isometry3::identity);
            shoot(
                renderer,
                &self.view,
                &q.camera,
                mounted(&q.camera, world_from_body),
                &mut scratch.out,
                &mut st.camera_rng,
            )?;
            st.metrics.camera_frames += 1;
        }
        for ((a, st), out) in model.arms.iter().zip(&mut state.arms).zip(&mut self.arms) {
            let (Some(camera), Some(plan), Some(scan), Some(out)) =
                (&a.camera, &a.scan, st.scan.as_mut(), out.as_mut())
            else {
                continue;
            };
            if !scan.wants_frame {
                continue;
            }
            let base_from_flange = st.panda.flange_pose(&state.world);
            let world_from_camera =
                a.world_from_base * base_from_flange * scan.true_flange_from_camera;
            scan.believed_base_from_camera = base_from_flange * plan.flange_from_camera;
            shoot(
                renderer,
                &self.view,
                camera,
                world_from_camera,
                out,
                &mut st.camera_rng,
            )?;
            scan.wants_frame = false;
            scan.frame_ready = true;
        }
        Ok(())
    }
}

/// `world_from_camera` of `camera` mounted on a body at `world_from_body`: at the mount,
/// tilted down; a stabilised camera sees the body's yaw only.
fn mounted(
    camera: &CameraModel,
    world_from_body: nalgebra::Isometry3<f64>,
) -> nalgebra::Isometry3<f64> {
    let spec = &camera.spec;
    let world_from_mount = if spec.stabilized {
        let (_, _, yaw) = world_from_body.rotation.euler_angles();
        nalgebra::Isometry3::from_parts(
            world_from_body.translation,
            nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), yaw),
        )
    } else {
        world_from_body
    };
    world_from_mount * robot_from_camera(spec.mount_position_m, spec.tilt_down_deg.to_radians())
}

/// Renders `camera` at `world_from_camera` into `out` and applies its sensor effects.
fn shoot(
    renderer: &mut Renderer,
    view: &SceneView,
    camera: &CameraModel,
    world_from_camera: nalgebra::Isometry3<f64>,
    out: &mut CameraOutput,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Result<(), Error> {
    let spec = &camera.spec;
    let render_camera = render::CameraSpec {
        width: spec.width_px,
        height: spec.height_px,
        fov_x_rad: spec.fov_deg.to_radians() as f32,
        near_m: spec.near_m as f32,
        far_m: spec.far_m as f32,
        world_from_camera,
    };
    renderer.render(view.scene(), &render_camera, &mut out.frame)?;
    let effects = SensorEffects {
        noise_std: camera.noise_std as f32,
        blur_sigma_px: spec.blur_sigma_px as f32,
        exposure: camera.exposure as f32,
        brightness: camera.brightness as f32,
    };
    render::apply_sensor_effects(&mut out.frame, &effects, rng, &mut out.scratch);
    Ok(())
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
