//! What every kind's camera shares: its compiled model, where its masks come from, its
//! latest output, and how a frame is taken.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use roboloop_perception::{Confusion, Mask};
use roboloop_sim::SceneView;
use roboloop_sim::render::{self, Frame, Renderer, SensorEffects};
use roboloop_sim::scene_view::robot_from_camera;

use crate::error::Error;
use crate::robots::segmentation::{LoadedModel, Segmenter};
use rand::Rng;

use crate::scenario::{CameraSpec, RobotSpec, Scenario};

/// A compiled camera.
#[derive(Clone, Debug)]
pub struct CameraModel {
    /// The scenario's camera.
    pub spec: CameraSpec,
    /// A frame every this many physics steps.
    pub period: u64,
    /// Colour noise std after randomisation.
    pub noise_std: f64,
    /// Exposure gain after randomisation.
    pub exposure: f64,
    /// Brightness offset after randomisation.
    pub brightness: f64,
}

/// A robot's camera with its randomised sensor effects.
pub fn compile(scenario: &Scenario, r: &RobotSpec) -> Option<CameraModel> {
    let dt = scenario.physics.dt_secs;
    r.sensors.camera.as_ref().map(|spec| {
        let mut rng =
            crate::rng::stream(scenario.seed, &format!("randomization/camera/{}", r.name));
        let rz = &scenario.randomization;
        let mut draw = |range: Option<[f64; 2]>, own: f64| match range {
            Some([lo, hi]) => rng.random_range(lo..=hi),
            None => own,
        };
        CameraModel {
            spec: spec.clone(),
            period: crate::robots::period_steps(dt, spec.rate_hz),
            noise_std: draw(rz.camera_noise_std, spec.noise_std),
            exposure: draw(rz.camera_exposure, spec.exposure),
            brightness: draw(rz.camera_brightness, spec.brightness),
        }
    })
}

/// A compiled perception choice.
#[derive(Clone, Debug)]
pub enum Perception {
    /// The renderer's labels.
    GroundTruth,
    /// A trained model, shared read-only by every run in the process that loads it, and
    /// its decision threshold on the logit difference (0: the argmax).
    Model(std::sync::Arc<LoadedModel>, f32),
    /// The caller's masks ([`CameraOutput::set_external_mask`]).
    External,
}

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
    /// Frames taken into this output since the rig was built (the tools that save or
    /// record frames compare it with what they last saw).
    pub frames: u64,
    /// Whether the masks come from the caller (`perception: External`).
    pub external: bool,
    /// With `external`: the latest frame still waits for the caller's mask.
    pub mask_due: bool,
    scratch: Vec<f32>,
}

impl CameraOutput {
    /// Empty buffers for `camera`, with a segmenter when `perception` has a model.
    pub fn new(camera: &CameraModel, perception: &Perception) -> Result<Self, Error> {
        let segmenter = match perception {
            Perception::GroundTruth | Perception::External => None,
            Perception::Model(m, threshold) => Some(
                Segmenter::new(m, camera.spec.width_px, camera.spec.height_px)?
                    .with_threshold(*threshold),
            ),
        };
        Ok(Self {
            frame: Frame::new(),
            floor: Mask::default(),
            truth: Mask::default(),
            segmenter,
            frames: 0,
            external: matches!(perception, Perception::External),
            mask_due: false,
            scratch: Vec::new(),
        })
    }

    /// The caller's mask for the latest frame (`perception: External`): one byte per
    /// pixel, row-major, non-zero for the positive class, frame-sized.
    pub fn set_external_mask(&mut self, mask: &[u8]) -> Result<(), String> {
        if !self.external {
            return Err("its perception is not External, so it takes no masks".into());
        }
        let (w, h) = (self.frame.width as usize, self.frame.height as usize);
        if mask.len() != w * h {
            return Err(format!(
                "the mask has {} values; the frame is {w} x {h} = {} pixels",
                mask.len(),
                w * h
            ));
        }
        self.floor.width = self.frame.width;
        self.floor.height = self.frame.height;
        self.floor.data.clear();
        self.floor
            .data
            .extend(mask.iter().map(|&v| u8::from(v != 0)));
        self.mask_due = false;
        Ok(())
    }

    /// Fills `truth` from the latest frame's labels and `floor` from the segmenter (or the
    /// labels); with a segmenter, returns the frame's IoU against the labels (1 when
    /// neither has a positive pixel).
    pub fn segment(&mut self, positive_classes: &[u8]) -> Result<Option<f64>, Error> {
        let f = &self.frame;
        self.truth
            .set_from_class_ids(f.width, f.height, &f.class_id, positive_classes)?;
        if self.external {
            if self.mask_due {
                return Err(Error::Unsupported(
                    "its perception is External and no mask was given for its frame \
                     (External masks come through roboloop's library (session::Session) or \
                     its Python package, not the command line)"
                        .into(),
                ));
            }
            let c = Confusion::from_masks(&self.floor, &self.truth)?;
            return Ok(Some(c.iou_positive().unwrap_or(1.0)));
        }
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

/// The renderer and the scene it draws, lent to a robot while it takes its frame.
pub struct Shooter<'a> {
    /// The renderer.
    pub renderer: &'a mut Renderer,
    /// The scene, updated to the world of this step.
    pub view: &'a SceneView,
}

impl Shooter<'_> {
    /// Renders `camera` at `world_from_camera` into `out`, applies its sensor effects
    /// (noise drawn from `rng`, the robot's camera stream) and counts the frame.
    pub fn shoot(
        &mut self,
        camera: &CameraModel,
        world_from_camera: Isometry3<f64>,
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
        self.renderer
            .render(self.view.scene(), &render_camera, &mut out.frame)?;
        let effects = SensorEffects {
            noise_std: camera.noise_std as f32,
            blur_sigma_px: spec.blur_sigma_px as f32,
            exposure: camera.exposure as f32,
            brightness: camera.brightness as f32,
        };
        render::apply_sensor_effects(&mut out.frame, &effects, rng, &mut out.scratch);
        out.frames += 1;
        out.mask_due = out.external;
        Ok(())
    }
}

/// `world_from_camera` of `camera` mounted on a body at `world_from_body`: at the mount,
/// tilted down; a stabilised camera sees the body's yaw only.
pub fn mounted(camera: &CameraModel, world_from_body: Isometry3<f64>) -> Isometry3<f64> {
    let spec = &camera.spec;
    let world_from_mount = if spec.stabilized {
        let (_, _, yaw) = world_from_body.rotation.euler_angles();
        Isometry3::from_parts(
            world_from_body.translation,
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    } else {
        world_from_body
    };
    world_from_mount * robot_from_camera(spec.mount_position_m, spec.tilt_down_deg.to_radians())
}
