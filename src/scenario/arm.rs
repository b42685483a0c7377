//! The arm's part of a scenario: the peg-in-hole task and the camera scan
//! (`kind: Arm(..)`). What the fields do is in the arm's module docs
//! (`robots::arm`).

use roboloop_control::arm::{CartesianLimits, IkParams, PegInHoleParams};
use roboloop_perception::{HoleSlideParams, RegistrationParams};
use roboloop_sim::{PandaParams, WorkpieceSpec};
use serde::{Deserialize, Serialize};

use crate::error::Error;

/// The scenario's description of the peg-in-hole task (what a scene file holds).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmTaskSpec {
    /// The arm and its peg (base pose, motors, peg size).
    pub arm: PandaParams,
    /// The workpiece: plate, holes, clearance, chamfer, placement.
    pub workpiece: WorkpieceSpec,
    /// The controller; its `flange_from_tip` is replaced by the arm's peg.
    pub peg_in_hole: PegInHoleParams,
    /// The differential IK.
    pub ik: IkParams,
    /// The camera pipeline that estimates the holes; `None`: the true holes plus a seeded
    /// error of `estimate_error_std_m`.
    pub scan: Option<ScanSpec>,
    /// Standard deviation of the hole estimates' lateral error, per axis, metres (without
    /// `scan` only).
    pub estimate_error_std_m: f64,
    /// Uniform random shift of the workpiece within this radius, metres (the paper: up to
    /// 0.26; keep the holes within the arm's reach). 0: placed as specified.
    pub placement_offset_m: f64,
    /// Uniform random yaw of the workpiece within +- this, radians.
    pub placement_yaw_rad: f64,
    /// Depth below the entry plane that counts as inserted, metres.
    pub required_depth_m: f64,
    /// Lateral slop allowed beyond the radial clearance, metres.
    pub penetration_tolerance_m: f64,
    /// The peg's lateral offset is judged as its median over the insertion's last this
    /// long, seconds (module docs).
    pub judge_window_secs: f64,
    /// Cutoff of the force filter behind the force metrics, Hz.
    pub force_filter_hz: f64,
    /// The task fails when not done by then, seconds (None: the scenario's duration).
    pub time_limit_secs: Option<f64>,
    /// Start at rest at the first target (the first scan view with `scan`, else the peg
    /// `approach_height_m` above the first estimate; the IK's solution from the initial
    /// posture), instead of at the initial posture.
    pub start_above_first_hole: bool,
}

impl Default for ArmTaskSpec {
    fn default() -> Self {
        Self {
            arm: PandaParams::default(),
            workpiece: WorkpieceSpec::default(),
            peg_in_hole: PegInHoleParams {
                descend_speed_mps: 0.02,
                search_timeout_secs: 20.0,
                ..PegInHoleParams::default()
            },
            ik: IkParams::default(),
            scan: None,
            estimate_error_std_m: 0.001,
            placement_offset_m: 0.0,
            placement_yaw_rad: 0.0,
            required_depth_m: 0.019,
            penetration_tolerance_m: 0.0002,
            judge_window_secs: 0.2,
            force_filter_hz: 20.0,
            time_limit_secs: None,
            start_above_first_hole: true,
        }
    }
}

/// How the arm scans the work cell for the workpiece (a scenario's `scan:`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScanSpec {
    /// Views of the scan (the paper: 8), on a ring above the nominal workpiece.
    pub views: usize,
    /// Camera height of the views above the nominal top face, metres.
    pub height_m: f64,
    /// Radius of the ring of views around the nominal centre, metres; every view looks
    /// at the nominal centre.
    pub ring_radius_m: f64,
    /// Mask the clouds with the perception's workpiece mask (labels or the model). Off:
    /// every pixel in the crop counts (the paper's ablation without segmentation).
    pub segmentation: bool,
    /// The mask is eroded by a disc of this radius before back-projection, pixels (0: no
    /// erosion). It keeps a learned mask's boundary errors (table points a plate thickness
    /// below the top face) out of the cloud, but also the plate's outline, which tells the
    /// right turn from the mirrored one. Measured with the shipped workpiece model, seeds
    /// 0..8: 0 px 39/40 holes (coarse error p50 3.2 mm), 2 px 27/40 (p50 1.5 mm, but 3
    /// runs registered the mirrored plate), 4 px 26/40.
    pub mask_erosion_px: u32,
    /// Points farther than this from the nominal centre, horizontally, are dropped (the
    /// work cell), metres.
    pub crop_radius_m: f64,
    /// Refine each hole from a close-up view (the paper's step 4).
    pub refine: bool,
    /// Camera height of the close-ups above the estimated hole, metres.
    pub closeup_height_m: f64,
    /// Wait this long at each view before the frame, seconds.
    pub settle_secs: f64,
    /// Speed limits of the moves between views.
    pub limits: CartesianLimits,
    /// Voxel of the fused cloud, metres.
    pub voxel_m: f64,
    /// Grid step of the CAD cloud, metres.
    pub model_spacing_m: f64,
    /// Registration tuning.
    pub registration: RegistrationParams,
    /// After the registration, the search along the part's surface for the pose whose
    /// holes are empty ([`roboloop_perception::slide_to_empty_holes`]); `None` skips it.
    pub hole_slide: Option<HoleSlideParams>,
    /// How far from its coarse estimate a hole is looked for in the close-up, metres.
    pub refine_search_radius_m: f64,
    /// A refined rim further than this from the rigid correction the other rims agree on
    /// is replaced by it (`consensus` in the arm's scan), metres.
    pub consensus_tolerance_m: f64,
    /// Depth noise of the RGB-D camera: standard deviation at 1 m, growing with the
    /// square of the depth (stereo and structured-light sensors), metres. 0.004 gives
    /// 0.6 mm at the scan height and 0.06 mm at the close-ups.
    pub depth_noise_at_1m_m: f64,
    /// Hand-eye calibration error: the camera's true mount differs from the one
    /// perception assumes by a seeded offset with this standard deviation per axis,
    /// metres...
    pub hand_eye_error_m: f64,
    /// ...and a seeded rotation with this standard deviation per axis, radians.
    pub hand_eye_error_rad: f64,
}

impl Default for ScanSpec {
    fn default() -> Self {
        Self {
            views: 8,
            height_m: 0.40,
            ring_radius_m: 0.10,
            segmentation: true,
            mask_erosion_px: 0,
            crop_radius_m: 0.40,
            refine: true,
            closeup_height_m: 0.12,
            settle_secs: 0.2,
            limits: CartesianLimits {
                max_speed_mps: 0.5,
                max_angular_speed_radps: 1.5,
                max_accel_mps2: 2.0,
                min_duration_secs: 0.2,
            },
            voxel_m: 0.002,
            model_spacing_m: 0.002,
            registration: RegistrationParams::default(),
            hole_slide: Some(HoleSlideParams::default()),
            refine_search_radius_m: 0.008,
            consensus_tolerance_m: 0.0025,
            depth_noise_at_1m_m: 0.004,
            hand_eye_error_m: 0.0005,
            hand_eye_error_rad: 0.00175,
        }
    }
}

impl ScanSpec {
    /// Checks ranges; `name` prefixes the message.
    pub fn validate(&self, name: &str) -> Result<(), Error> {
        let bad = |m: &str| Err(Error::Unsupported(format!("arm '{name}': scan.{m}")));
        if self.views == 0 || self.views > 64 {
            return bad("views must be in 1..=64");
        }
        let slide = self.hole_slide.clone().unwrap_or_default();
        let positive = [
            ("height_m", self.height_m),
            ("crop_radius_m", self.crop_radius_m),
            ("closeup_height_m", self.closeup_height_m),
            ("voxel_m", self.voxel_m),
            ("model_spacing_m", self.model_spacing_m),
            ("refine_search_radius_m", self.refine_search_radius_m),
            ("consensus_tolerance_m", self.consensus_tolerance_m),
            ("hole_slide.step_m", slide.step_m),
            ("hole_slide.fine_step_m", slide.fine_step_m),
        ];
        let non_negative = [
            ("depth_noise_at_1m_m", self.depth_noise_at_1m_m),
            ("hand_eye_error_m", self.hand_eye_error_m),
            ("hand_eye_error_rad", self.hand_eye_error_rad),
            ("hole_slide.reach_m", slide.reach_m),
            ("hole_slide.turn_deg", slide.turn_deg),
            ("hole_slide.turn_step_deg", slide.turn_step_deg),
        ];
        for (field, v) in non_negative {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(&format!("{field} must be non-negative and finite, not {v}"));
            }
        }
        for (field, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return bad(&format!("{field} must be positive and finite, not {v}"));
            }
        }
        if !(self.ring_radius_m >= 0.0 && self.settle_secs >= 0.0) {
            return bad("ring_radius_m and settle_secs must not be negative");
        }
        // The search visits (2 reach / step + 1)^2 shifts per turn: keep it bounded.
        if slide.reach_m / slide.step_m > 50.0 {
            return bad(&format!(
                "hole_slide.reach_m / hole_slide.step_m must be at most 50, not {}",
                slide.reach_m / slide.step_m
            ));
        }
        Ok(())
    }
}
