//! The arm's eyes (`peg-in-hole-segmentation.txt`, Sections 4-6): an eye-in-hand RGB-D
//! scan of the work cell -> workpiece segmentation -> masked point clouds -> registration
//! against the CAD model -> hole estimates -> close-up refinement of each hole.
//!
//! The scan is a little state machine that runs before the insertion controller, through
//! the tick's stages:
//! - control: the flange follows a minimum-jerk segment to the current view, waits
//!   `settle_secs`, then asks for a frame ([`ScanState::wants_frame`]);
//! - sense: the rig renders the arm's camera at the measured flange pose;
//! - perceive ([`take_frame`]): the mask (labels or the segmentation model) selects the
//!   workpiece's pixels; their depths are back-projected into the base frame with the
//!   measured camera pose (forward kinematics, as a real arm would) and cropped to the
//!   work cell; a scan view's points join the fused cloud, a close-up refines its hole;
//! - plan ([`register`]): once every view is in, the fused cloud (voxel-filtered) is
//!   registered to the CAD cloud ([`roboloop_perception::register_to_model`]: principal-
//!   axis hypotheses, coarse point-to-point ICP, scoring, fine point-to-plane ICP); the
//!   CAD holes mapped through it are the coarse estimates;
//! - with `refine`, the camera then looks straight down each coarse estimate from
//!   `closeup_height_m`, and the rim of the hole in that close-up cloud (the largest empty
//!   disc of surface points, then a circle fit: [`roboloop_perception::refine_hole_centre`])
//!   moves the estimate to the rim's centre. Each refinement is measured against the truth
//!   next to the coarse estimate it refines.
//!
//!   The refined rims are then checked against each other ([`consensus`]): the
//!   registration's error is one rigid motion of the part, so a rim that disagrees with the
//!   correction the others agree on (or a hole without a rim) takes that correction.
//!
//! The consecutive views are not ICP-aligned to each other: their poses come from the
//! arm's kinematics, which are exact in the simulator (the Panda's FK matches rapier's link
//! poses to ~1e-7 m), and the simulated hand-eye error is one fixed mount offset shared by
//! every view, which view-to-view ICP cannot see either.
//!
//! The ablation of the paper (no networks): `segmentation: false` back-projects every pixel
//! in the work-cell crop, table included; `refine: false` inserts at the coarse estimates.

use nalgebra::{Isometry3, Point3, Vector3};
use roboloop_control::arm::{HoleEstimate, MinJerkSegment};
use roboloop_perception::{
    IcpTarget, Mask, Morphology, RimParams, StructuringElement, backproject_depth, points_in_holes,
    refine_hole_centre, register_to_model, slide_to_empty_holes, voxel_downsample,
};
use roboloop_sim::WorkpieceSpec;
use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::robots::camera::CameraOutput;
use crate::scenario::ScanSpec;

mod consensus;

pub use consensus::consensus;

/// What the camera is looking at now.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ScanTask {
    /// Scan view k.
    View(usize),
    /// Close-up of hole k.
    Closeup(usize),
    /// Every view is in: register (the plan stage).
    Register,
    /// The estimates are final.
    Done,
}

/// The scan's compiled geometry (from the model; never changes).
#[derive(Clone, Debug)]
pub struct ScanPlan {
    /// The scenario's scan.
    pub spec: ScanSpec,
    /// `base_from_flange` of each scan view.
    pub views: Vec<Isometry3<f64>>,
    /// `flange_from_camera` as perception believes it (the nominal mount; OpenCV axes,
    /// the optical axis along the flange's z). The true mount is in [`ScanState`].
    pub flange_from_camera: Isometry3<f64>,
    /// The nominal workpiece centre (top face), base frame.
    pub centre: Point3<f64>,
    /// `model_from_hole` of each CAD hole (the plate frame).
    pub model_holes: Vec<Isometry3<f64>>,
    /// The CAD cloud with normals, model frame (built once per model).
    pub model: std::sync::Arc<IcpTarget>,
    /// The close-up hole detector's tuning.
    pub rim: RimParams,
}

/// `base_from_camera` looking from `eye` at `target`, the camera's x as close to the
/// base's x as the optical axis allows (the frame a [`HoleEstimate`] builds about its axis).
fn look_at(eye: Point3<f64>, target: Point3<f64>) -> Isometry3<f64> {
    let z = (target - eye).try_normalize(1e-9).unwrap_or(-Vector3::z());
    HoleEstimate {
        position_m: eye.coords,
        normal: nalgebra::Unit::new_unchecked(z),
    }
    .frame()
}

impl ScanPlan {
    /// The views for a workpiece nominally at `workpiece` (before any random placement),
    /// with an arm based at `world_from_base` and a camera mounted at `mount_m` in the
    /// flange frame.
    pub fn new(
        spec: &ScanSpec,
        workpiece: &WorkpieceSpec,
        world_from_base: &Isometry3<f64>,
        mount_m: [f64; 3],
    ) -> Result<Self, Error> {
        let flange_from_camera = Isometry3::translation(mount_m[0], mount_m[1], mount_m[2]);
        let camera_from_flange = flange_from_camera.inverse();
        let centre = world_from_base.inverse() * Point3::from(workpiece.position_m);
        let views = (0..spec.views)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / spec.views as f64;
                let eye = centre
                    + Vector3::new(
                        spec.ring_radius_m * a.cos(),
                        spec.ring_radius_m * a.sin(),
                        spec.height_m,
                    );
                look_at(eye, centre) * camera_from_flange
            })
            .collect();
        let cad = workpiece.sample_surface(spec.model_spacing_m, true);
        let model = IcpTarget::new(cad.points, Some(cad.normals))
            .map_err(|e| Error::Unsupported(format!("the workpiece's CAD cloud: {e}")))?;
        Ok(Self {
            spec: spec.clone(),
            views,
            flange_from_camera,
            centre,
            model_holes: workpiece.hole_frames_plate(),
            model: std::sync::Arc::new(model),
            rim: RimParams {
                hole_radius_m: workpiece.hole_radius_m() + workpiece.chamfer_m,
                search_radius_m: spec.refine_search_radius_m,
                ..RimParams::default()
            },
        })
    }

    /// `base_from_flange` of the close-up of `estimate`.
    pub fn closeup(&self, estimate: &HoleEstimate) -> Isometry3<f64> {
        let p = Point3::from(estimate.position_m);
        let eye = p + estimate.normal.into_inner() * self.spec.closeup_height_m;
        look_at(eye, p) * self.flange_from_camera.inverse()
    }
}

/// The scan's outcome, for the metrics.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ScanResult {
    /// Points of the fused cloud (after the voxel filter).
    pub cloud_points: usize,
    /// Registration score (fraction of scene points on the model) and the runner-up's.
    pub score: f64,
    /// See `score`.
    pub runner_up_score: f64,
    /// RMSE of the fine registration, metres.
    pub rmse_m: f64,
    /// Wall time of the registration, seconds (a measurement, never simulation input).
    pub registration_wall_secs: f64,
    /// Lateral error of each coarse estimate against the true hole, metres.
    pub coarse_errors_m: Vec<f64>,
    /// Lateral error after refinement (the coarse error where the detector found no rim).
    pub refined_errors_m: Vec<f64>,
    /// Height error of each coarse estimate (along the true axis), metres.
    pub coarse_height_errors_m: Vec<f64>,
    /// Height error after refinement, metres.
    pub refined_height_errors_m: Vec<f64>,
    /// Angle between each estimated and true hole axis, radians.
    pub axis_errors_rad: Vec<f64>,
    /// Holes whose close-up found a rim.
    pub rims_found: usize,
    /// Holes whose refined estimate the consensus replaced (no rim, or a rim that
    /// disagreed with the others).
    pub consensus_replaced: usize,
    /// Scan points inside the kept registration's holes (near 0 when right).
    pub points_in_holes: usize,
    /// Scan points inside the other refined hypothesis' holes.
    pub runner_up_points_in_holes: usize,
    /// The slide to empty holes: shift along the surface, metres (0 when none), and scan
    /// points in the holes before it (`points_in_holes` is after).
    pub slide_m: f64,
    /// See `slide_m`.
    pub points_in_holes_before_slide: usize,
    /// Sum and count of the mask IoU over the frames (with a model).
    pub mask_iou_sum: f64,
    /// See `mask_iou_sum`.
    pub mask_frames: u64,
    /// Simulated time at which the estimates were final, seconds.
    pub done_secs: Option<f64>,
    /// Frames taken so far.
    pub frames: u64,
}

/// The scan's mutable state.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ScanState {
    /// The camera's true `flange_from_camera` (the nominal mount with the seeded hand-eye
    /// error): the rig renders from it, perception never sees it.
    pub true_flange_from_camera: Isometry3<f64>,
    /// `base_from_camera` as perception computes it for the frame just taken (measured
    /// flange pose times the nominal mount).
    pub believed_base_from_camera: Isometry3<f64>,
    /// What the camera is on now.
    pub task: ScanTask,
    /// The move to the current view and its start time, once started.
    pub segment: Option<(MinJerkSegment, f64)>,
    /// The control stage asks the rig for a frame.
    pub wants_frame: bool,
    /// The rig took the frame this step (for perceive).
    pub frame_ready: bool,
    /// The fused cloud, base frame.
    pub cloud: Vec<Point3<f64>>,
    /// The hole estimates (coarse, then refined).
    pub estimates: Vec<HoleEstimate>,
    /// The coarse estimates, as the registration gave them.
    #[serde(default)]
    pub coarse: Vec<HoleEstimate>,
    /// Per hole: whether its close-up found a rim.
    #[serde(default)]
    pub rim_found: Vec<bool>,
    /// The outcome so far.
    pub result: ScanResult,
    /// Scratch for back-projection.
    #[serde(skip)]
    points: Vec<Point3<f64>>,
    /// Scratch: the noisy depth image.
    #[serde(skip)]
    depth: Vec<f32>,
    /// Scratch: the eroded mask and the morphology buffers.
    #[serde(skip)]
    eroded: Mask,
    #[serde(skip)]
    morphology: Morphology,
}

impl ScanState {
    /// The state at t = 0: heading for the first view; the hand-eye error drawn from `rng`.
    pub fn new(plan: &ScanPlan, rng: &mut impl rand::Rng) -> Self {
        let mut n = || crate::rng::standard_normal(rng);
        let (t, r) = (plan.spec.hand_eye_error_m, plan.spec.hand_eye_error_rad);
        let error = Isometry3::new(
            Vector3::new(t * n(), t * n(), t * n()),
            Vector3::new(r * n(), r * n(), r * n()),
        );
        Self {
            true_flange_from_camera: plan.flange_from_camera * error,
            believed_base_from_camera: Isometry3::identity(),
            task: ScanTask::View(0),
            segment: None,
            wants_frame: false,
            frame_ready: false,
            cloud: Vec::new(),
            estimates: Vec::new(),
            coarse: Vec::new(),
            rim_found: Vec::new(),
            result: ScanResult::default(),
            points: Vec::new(),
            depth: Vec::new(),
            eroded: Mask::default(),
            morphology: Morphology::new(),
        }
    }

    /// Whether the estimates are final.
    pub fn done(&self) -> bool {
        self.task == ScanTask::Done
    }

    /// The flange target of the current task.
    fn target(&self, plan: &ScanPlan) -> Option<Isometry3<f64>> {
        match self.task {
            ScanTask::View(k) => plan.views.get(k).copied(),
            ScanTask::Closeup(h) => self.estimates.get(h).map(|e| plan.closeup(e)),
            ScanTask::Register | ScanTask::Done => None,
        }
    }

    /// The desired `base_from_flange` at `t_secs`, from the measured `base_from_flange`
    /// when a move starts; asks for a frame once the arm has settled at the view.
    pub fn desired(
        &mut self,
        plan: &ScanPlan,
        base_from_flange: &Isometry3<f64>,
        t_secs: f64,
    ) -> Option<Isometry3<f64>> {
        let target = self.target(plan)?;
        let (segment, start) = self.segment.get_or_insert_with(|| {
            (
                MinJerkSegment::new(*base_from_flange, target, &plan.spec.limits),
                t_secs,
            )
        });
        let elapsed = t_secs - *start;
        if elapsed >= segment.duration_secs + plan.spec.settle_secs && !self.frame_ready {
            self.wants_frame = true;
        }
        Some(segment.pose_at(elapsed))
    }
}

/// Lateral distance of `estimate` from the true `base_from_hole`, metres.
pub fn lateral_error(estimate: &HoleEstimate, base_from_hole: &Isometry3<f64>) -> f64 {
    let local = base_from_hole.inverse() * Point3::from(estimate.position_m);
    local.x.hypot(local.y)
}

/// `error` of each estimate against its true hole (`base_from_hole`).
fn errors_against(
    estimates: &[HoleEstimate],
    truth: &[Isometry3<f64>],
    error: fn(&HoleEstimate, &Isometry3<f64>) -> f64,
) -> Vec<f64> {
    estimates
        .iter()
        .zip(truth)
        .map(|(e, t)| error(e, t))
        .collect()
}

/// Distance of an estimate's entry centre from the true entry plane, along the true
/// axis, metres (what shifts the insertion depth).
pub fn height_error(estimate: &HoleEstimate, base_from_hole: &Isometry3<f64>) -> f64 {
    (base_from_hole.inverse() * Point3::from(estimate.position_m))
        .z
        .abs()
}

/// Perceive: the frame the rig just took: the mask, the depth with the sensor's noise
/// (drawn from `rng`), the back-projected points at the believed camera pose; a view's
/// points join the cloud, a close-up refines its hole. Advances to the next task.
pub fn take_frame(
    plan: &ScanPlan,
    st: &mut ScanState,
    out: &mut CameraOutput,
    positive_classes: &[u8],
    truth: &[Isometry3<f64>],
    rng: &mut impl rand::Rng,
) -> Result<(), Error> {
    st.frame_ready = false;
    st.result.frames += 1;
    if let Some(iou) = out.segment(positive_classes)? {
        st.result.mask_iou_sum += iou;
        st.result.mask_frames += 1;
    }
    let frame = &out.frame;
    let i = &frame.intrinsics;
    let k = roboloop_perception::Intrinsics {
        fx: i.fx,
        fy: i.fy,
        cx: i.cx,
        cy: i.cy,
        width: frame.width,
        height: frame.height,
    };
    let mask = if plan.spec.segmentation && plan.spec.mask_erosion_px > 0 {
        st.morphology.erode(
            &out.floor,
            StructuringElement::Disc {
                radius: plan.spec.mask_erosion_px,
            },
            &mut st.eroded,
        )?;
        Some(&st.eroded)
    } else {
        plan.spec.segmentation.then_some(&out.floor)
    };
    let sigma = plan.spec.depth_noise_at_1m_m;
    if sigma > 0.0 {
        // The noise goes into the depth image the camera hands over (a copy: the frame
        // stays as rendered for recordings).
        st.depth.clear();
        st.depth.extend(frame.depth_m.iter().map(|&z| {
            if z.is_finite() {
                let zf = f64::from(z);
                (zf + sigma * zf * zf * crate::rng::standard_normal(rng)) as f32
            } else {
                z
            }
        }));
        backproject_depth(&k, &st.depth, mask, &mut st.points)?;
    } else {
        backproject_depth(&k, &frame.depth_m, mask, &mut st.points)?;
    }
    let base_from_camera = st.believed_base_from_camera;
    let r2 = plan.spec.crop_radius_m * plan.spec.crop_radius_m;
    let centre = plan.centre;
    let in_cell = |p: &Point3<f64>| (p.xy() - centre.xy()).norm_squared() <= r2;
    match st.task {
        ScanTask::View(v) => {
            st.cloud.extend(
                st.points
                    .iter()
                    .map(|p| base_from_camera * p)
                    .filter(|p| in_cell(p)),
            );
            st.task = if v + 1 < plan.views.len() {
                ScanTask::View(v + 1)
            } else {
                ScanTask::Register
            };
        }
        ScanTask::Closeup(h) => {
            let scene: Vec<Point3<f64>> = st.points.iter().map(|p| base_from_camera * p).collect();
            let mut found = false;
            if let Some(e) = st.estimates.get_mut(h)
                && let Some(fit) = refine_hole_centre(&scene, &e.frame(), &plan.rim)
            {
                e.position_m = fit.scene_from_hole.translation.vector;
                st.result.rims_found += 1;
                found = true;
            }
            st.rim_found.push(found);
            st.task = if h + 1 < st.estimates.len() {
                ScanTask::Closeup(h + 1)
            } else {
                // Every hole seen: the rims that agree on one rigid correction of the
                // registration replace the others.
                let refined: Vec<Option<Vector3<f64>>> = st
                    .estimates
                    .iter()
                    .zip(&st.rim_found)
                    .map(|(e, &f)| f.then_some(e.position_m))
                    .collect();
                let (positions, replaced) =
                    consensus(&st.coarse, &refined, plan.spec.consensus_tolerance_m);
                for (e, p) in st.estimates.iter_mut().zip(positions) {
                    e.position_m = p;
                }
                st.result.consensus_replaced = replaced;
                st.result.refined_errors_m = errors_against(&st.estimates, truth, lateral_error);
                st.result.refined_height_errors_m =
                    errors_against(&st.estimates, truth, height_error);
                ScanTask::Done
            };
        }
        ScanTask::Register | ScanTask::Done => {}
    }
    st.segment = None;
    Ok(())
}

/// The holes are checked for scan points within this fraction of their opening's radius
/// (inside the chamfer, clear of the rim the mask may blur).
const HOLE_CHECK_RADIUS_FRACTION: f64 = 0.6;

/// Plan: registers the fused cloud to the CAD model; the coarse hole estimates follow.
/// `truth` (`base_from_hole`) only scores them.
pub fn register(
    plan: &ScanPlan,
    st: &mut ScanState,
    truth: &[Isometry3<f64>],
) -> Result<(), Error> {
    let start = std::time::Instant::now();
    let scene = voxel_downsample(&st.cloud, plan.spec.voxel_m);
    st.result.cloud_points = scene.len();
    let reg = register_to_model(&scene, &plan.model, &plan.spec.registration)
        .map_err(|e| Error::Unsupported(format!("registration of the scan failed: {e}")))?;
    // The holes tell the right turn from a mirrored one where the scores cannot: the
    // hypothesis whose holes hold fewer surface points wins (ties: the better score).
    let in_holes = |scene_from_model: &Isometry3<f64>| {
        points_in_holes(
            &scene,
            scene_from_model,
            &plan.model_holes,
            HOLE_CHECK_RADIUS_FRACTION * plan.rim.hole_radius_m,
            plan.rim.plane_tolerance_m,
        )
    };
    let best_in_holes = in_holes(&reg.scene_from_model);
    let (scene_from_model, score, runner_up_score, rmse_m, in_holes_kept, in_holes_other) =
        match &reg.runner_up {
            Some(r) if in_holes(&r.scene_from_model) < best_in_holes => (
                r.scene_from_model,
                r.score,
                reg.score,
                r.rmse_m,
                in_holes(&r.scene_from_model),
                best_in_holes,
            ),
            Some(r) => (
                reg.scene_from_model,
                reg.score,
                r.score,
                reg.rmse_m,
                best_in_holes,
                in_holes(&r.scene_from_model),
            ),
            None => (
                reg.scene_from_model,
                reg.score,
                0.0,
                reg.rmse_m,
                best_in_holes,
                0,
            ),
        };
    // A registration off along the surface has its holes on solid surface: slide it
    // until they are empty.
    let slide = plan.spec.hole_slide.as_ref().and_then(|p| {
        slide_to_empty_holes(
            &scene,
            &scene_from_model,
            &plan.model_holes,
            HOLE_CHECK_RADIUS_FRACTION * plan.rim.hole_radius_m,
            plan.rim.hole_radius_m,
            plan.rim.plane_tolerance_m,
            p,
        )
    });
    st.result.points_in_holes_before_slide = in_holes_kept;
    let (scene_from_model, in_holes_kept) = match &slide {
        Some(sl) => {
            st.result.slide_m = sl.shift_m;
            (sl.scene_from_model, sl.points_in_holes.1)
        }
        None => {
            st.result.slide_m = 0.0;
            (scene_from_model, in_holes_kept)
        }
    };
    st.result.registration_wall_secs = start.elapsed().as_secs_f64();
    st.result.score = score;
    st.result.runner_up_score = runner_up_score;
    st.result.rmse_m = rmse_m;
    st.result.points_in_holes = in_holes_kept;
    st.result.runner_up_points_in_holes = in_holes_other;
    st.estimates = plan
        .model_holes
        .iter()
        .map(|h| {
            let f = scene_from_model * h;
            HoleEstimate {
                position_m: f.translation.vector,
                normal: nalgebra::Unit::new_normalize(f.rotation * Vector3::z()),
            }
        })
        .collect();
    st.result.axis_errors_rad = st
        .estimates
        .iter()
        .zip(truth)
        .map(|(e, t)| e.normal.angle(&(t.rotation * Vector3::z())))
        .collect();
    st.result.coarse_errors_m = errors_against(&st.estimates, truth, lateral_error);
    st.result.coarse_height_errors_m = errors_against(&st.estimates, truth, height_error);
    st.coarse.clone_from(&st.estimates);
    st.rim_found.clear();
    st.task = if plan.spec.refine && !st.estimates.is_empty() {
        ScanTask::Closeup(0)
    } else {
        ScanTask::Done
    };
    st.segment = None;
    Ok(())
}
