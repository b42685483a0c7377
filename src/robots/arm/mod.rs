//! The arm's closed loop (`peg-in-hole-segmentation.txt`, Sections 7-8): hole estimates ->
//! approach -> touch search -> admittance insertion, for every hole of the workpiece.
//!
//! Pipeline per physics step (1 kHz; the Panda's own controller runs at 1 kHz too):
//! wrist wrench and flange pose (sensors) -> [`PegInHoleController`] (approach, descend,
//! search, insert, retract, next hole) -> desired flange pose -> differential IK -> joint
//! position-motor targets. The hole estimates come from one of two sources:
//! - `scan: Some(..)`: the eye-in-hand camera ([`scan`]): scan views -> workpiece mask
//!   (labels or the segmentation model) -> masked point clouds -> registration against
//!   the CAD cloud -> coarse estimates -> close-up rim refinement. The insertion starts
//!   once the estimates are final;
//! - `scan: None`: the workpiece's true hole frames perturbed by a seeded lateral error
//!   (`rng::stream(seed, "arm/estimate")`, Gaussian with `estimate_error_std_m` per axis of
//!   the hole's tangent plane), for experiments on the insertion alone.
//!
//! Physics this needs (measured in `sim/tests/peg_in_hole.rs`): dt <= 1/1000 s,
//! `contact_recycling = false` (checked by [`compile`]), contacts against fixed bodies at
//! ~300 Hz (`static_contact_hz`, checked), and rapier's `length_unit` at 0.01 so contact
//! prediction, slop and push-out speed are millimetre-sized (`physics.length_unit_m`,
//! checked: a setting of the whole world, which no robot changes).
//!
//! Success is judged against the true hole, never the controller's claim
//! ([`InsertionCriterion`]): the tip `required_depth_m` below the entry plane AND the peg
//! axis within the radial clearance plus `penetration_tolerance_m` of the hole axis, at the
//! tip and at the entry plane, checked when the controller ends the insertion. The axis
//! offset judged is its median over the insertion's last `judge_window_secs` (0.2 s, 200
//! steps): rapier's walls let a peg in the bore overlap them by up to 0.5 mm, with no
//! contact force, for ~0.1 s before pushing it back (measured in `sim/tests/peg_in_hole.rs`,
//! `probe_bore_radius`, and at 1 kHz in `peg_in_hole` runs), so a single step would judge
//! a solver transient. A peg squeezed past a rim it is misaligned with stays off-axis over
//! the whole window and still fails. `hole<i>_axis_offset_peak_mm` reports the window's
//! largest value.
//!
//! Metrics: `holes_inserted`, `holes_attempted`, `success_rate`, `search_time_mean_secs`,
//! `insertion_time_mean_secs`, `contact_force_peak_n` (20 Hz filtered wrist force, search
//! and insertion), `insertion_force_peak_n` / `insertion_force_mean_n` (insertion only),
//! `axis_offset_max_mm` (of the inserted pegs), `hole_estimate_error_mm_mean`,
//! `task_time_secs`.

use nalgebra::{Isometry3, Translation3, Unit, Vector3};
use rand::Rng;
use roboloop_control::arm::{
    ARM_DOF, AdmittanceAxis, DifferentialIk, HoleEstimate, HoleOutcome, IkMethod,
    InsertionCriterion, JointVector, LowPassFilter, PegInHoleController, PegInHoleInput,
    PegInHoleParams, PegPhase,
};
use roboloop_sim::{Panda, SimWorld, Workpiece};
use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::robots::camera::{CameraModel, CameraOutput, Perception, Shooter};
use crate::robots::{
    Command, KindScratch, Observation, Robot, RobotReport, StepContext, TaskStatus, no_command,
    task_report,
};
use crate::scenario::ArmTaskSpec;

mod report;
mod robot;
pub mod scan;
mod stages;

pub use report::{TRACE_COLUMNS, metrics, trace_values};
pub use stages::peg_vs_hole;
use stages::{actuate, control, evaluate, plan};

use scan::{ScanPlan, ScanState};

/// The arm's URDF (`assets/robots/panda.urdf`).
pub const PANDA_URDF: &str = include_str!("../../../assets/robots/panda.urdf");

/// The compiled description of one arm and its workpiece.
#[derive(Clone, Debug)]
pub struct ArmModel {
    /// Unique name.
    pub name: String,
    /// The scenario's description (workpiece placement before the random shift).
    pub spec: ArmTaskSpec,
    /// `world_from_base`.
    pub world_from_base: Isometry3<f64>,
    /// The controller's tuning, with the arm's `flange_from_tip`.
    pub peg_in_hole: PegInHoleParams,
    /// The IK (kinematics plus tuning; stateless).
    pub ik: DifferentialIk,
    /// What counts as inserted.
    pub criterion: InsertionCriterion,
    /// The URDF text.
    pub urdf: String,
    /// Steps in the window over which a peg's axis offset is judged.
    pub judge_window_steps: usize,
    /// Failure when the task is not done by this step.
    pub time_limit_steps: u64,
    /// The eye-in-hand camera.
    pub camera: Option<CameraModel>,
    /// Where its masks come from.
    pub perception: Perception,
    /// The mask's classes (the workpiece).
    pub positive_classes: Vec<u8>,
    /// The scan's views and CAD model, with `scan`.
    pub scan: Option<ScanPlan>,
    /// With controller `External`: the caller's twist is taken every this many steps
    /// (after the scan, when the arm scans), in place of the peg-in-hole controller.
    pub external_period: Option<u64>,
}

/// Compiles the arm `name` from `spec`, for physics steps of `dt_secs` and a scenario of
/// `duration_secs`. Checks the physics the insertion needs (`physics`: dt, contact
/// recycling, contact stiffness) and the workpiece's geometry.
///
/// Spawn order matters (measured): [`initial_state`] spawns the arm before the workpiece.
/// `camera` is mounted on the flange at its `mount_position_m` (flange frame), looking
/// along the flange's z axis (its `tilt_down_deg` does not apply to the arm).
pub fn compile(
    name: &str,
    spec: &ArmTaskSpec,
    physics: &roboloop_sim::PhysicsSettings,
    duration_secs: f64,
    camera: Option<CameraModel>,
    perception: Perception,
    positive_classes: Vec<u8>,
) -> Result<ArmModel, Error> {
    let dt = physics.dt_secs;
    let unsupported = |m: String| Err(Error::Unsupported(format!("arm '{name}': {m}")));
    if !(dt > 0.0 && dt <= 1.0 / 500.0 + 1e-12) {
        return unsupported(format!(
            "peg-in-hole needs physics.dt_secs <= 1/500 s (1/1000 measured), not {dt}"
        ));
    }
    if physics.contact_recycling {
        return unsupported(
            "peg-in-hole needs physics.contact_recycling = false (a recycled manifold \
             normal holds the peg on the rim)"
                .into(),
        );
    }
    if physics.static_contact_hz < 200.0 {
        return unsupported(format!(
            "peg-in-hole needs physics.static_contact_hz >= 200 (300 measured; at {} the \
             peg sinks into the rim by more than the clearance)",
            physics.static_contact_hz
        ));
    }
    if physics.length_unit_m > 0.01 + 1e-12 {
        return unsupported(format!(
            "peg-in-hole needs physics.length_unit_m <= 0.01 (millimetre contact \
             tolerances for a sub-millimetre clearance), not {}",
            physics.length_unit_m
        ));
    }
    if !(spec.judge_window_secs.is_finite() && spec.judge_window_secs >= 0.0) {
        return unsupported("judge_window_secs must be finite and >= 0".into());
    }
    if let IkMethod::Clik(gains) = &spec.ik.method
        && let Err(e) = gains.validate(dt)
    {
        return unsupported(format!("ik.method.Clik: {e}"));
    }
    spec.workpiece.validate()?;
    if (spec.workpiece.peg_radius_m - spec.arm.peg_radius_m).abs() > 1e-9 {
        return unsupported(format!(
            "the holes are made for a {} m peg, the arm holds a {} m one",
            spec.workpiece.peg_radius_m, spec.arm.peg_radius_m
        ));
    }
    let peg_in_hole = PegInHoleParams {
        flange_from_tip: spec.arm.flange_from_tip(),
        ..spec.peg_in_hole.clone()
    };
    let time_limit = spec.time_limit_secs.unwrap_or(duration_secs);
    let scan = match (&spec.scan, &camera) {
        (None, _) => None,
        (Some(_), None) => {
            return unsupported(
                "scan needs an eye-in-hand camera: add sensors: (camera: Some((..)))".into(),
            );
        }
        (Some(s), Some(c)) => {
            s.validate(name)?;
            Some(ScanPlan::new(
                s,
                &spec.workpiece,
                &spec.arm.base_pose(),
                c.spec.mount_position_m,
            )?)
        }
    };
    Ok(ArmModel {
        name: name.to_string(),
        // Set by the model once every robot is compiled.
        spec: spec.clone(),
        world_from_base: spec.arm.base_pose(),
        peg_in_hole,
        ik: DifferentialIk::new(roboloop_control::arm::ArmModel::panda(), spec.ik.clone()),
        criterion: InsertionCriterion {
            depth_m: spec.required_depth_m,
            clearance_m: spec.workpiece.radial_clearance_m,
            penetration_tolerance_m: spec.penetration_tolerance_m,
        },
        urdf: PANDA_URDF.to_string(),
        judge_window_steps: ((spec.judge_window_secs / dt).round() as usize).max(1),
        time_limit_steps: ((time_limit / dt).round() as u64)
            .min((duration_secs / dt).round() as u64),
        camera,
        perception,
        positive_classes,
        scan,
        external_period: None,
    })
}

/// The outcome of one hole, judged against the truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HoleResult {
    /// Hole index.
    pub hole: usize,
    /// How the controller ended it.
    pub outcome: HoleOutcome,
    /// Whether the peg really is in ([`InsertionCriterion`]).
    pub inserted: bool,
    /// Tip depth below the true entry plane at the end of the insertion, metres.
    pub depth_m: f64,
    /// Distance of the peg axis from the true hole axis (the larger of tip and entry
    /// plane), median over the judging window, metres: what the criterion judges.
    pub axis_offset_m: f64,
    /// The same distance's largest value in the judging window, metres.
    pub axis_offset_peak_m: f64,
    /// Search time, seconds.
    pub search_secs: f64,
    /// Insertion time, seconds.
    pub insertion_secs: f64,
    /// Filtered wrist force during the insertion: peak and mean, N.
    pub insertion_force_peak_n: f64,
    /// See `insertion_force_peak_n`.
    pub insertion_force_mean_n: f64,
}

/// Running metrics of one arm.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ArmMetrics {
    /// Finished holes.
    pub holes: Vec<HoleResult>,
    /// Lateral error of each hole estimate, metres.
    pub estimate_errors_m: Vec<f64>,
    /// Peak filtered wrist force in search and insertion, N.
    pub contact_force_peak_n: f64,
    /// Time the current insertion began, seconds.
    pub insertion_start_secs: f64,
    /// Current insertion: peak, sum and count of the filtered force.
    pub insertion_force: (f64, f64, u64),
    /// Current insertion: the peg's axis offset from the true hole axis over the last
    /// `judge_window_secs`, metres, oldest first.
    pub insertion_offsets_m: std::collections::VecDeque<f64>,
    /// Time the controller finished, seconds.
    pub done_secs: Option<f64>,
}

/// The mutable state of one arm.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ArmState {
    /// The arm's handles into the world.
    pub panda: Panda,
    /// The workpiece's handles and geometry (after the random placement).
    pub workpiece: Workpiece,
    /// `base_from_hole` of every true hole.
    pub truth: Vec<Isometry3<f64>>,
    /// The estimates the controller works from.
    pub estimates: Vec<HoleEstimate>,
    /// The task state machine.
    pub controller: PegInHoleController,
    /// Commanded joint angles (the IK's state), radians.
    pub q_cmd: [f64; ARM_DOF],
    /// Commanded joint rates, rad/s.
    pub qd_cmd: [f64; ARM_DOF],
    /// The controller's phase after the last control step.
    pub phase: PegPhase,
    /// Filtered wrist-force magnitude, N.
    pub force_filter: LowPassFilter,
    /// Running metrics.
    pub metrics: ArmMetrics,
    /// Task status.
    pub status: TaskStatus,
    /// The camera pipeline's state, with `scan` (the insertion waits until it is done).
    pub scan: Option<ScanState>,
    /// The camera's noise stream.
    pub camera_rng: rand_chacha::ChaCha8Rng,
    /// The caller's twist for the next command instant (controller `External`).
    pub external: Option<Command>,
    /// The flange target the caller's twists move (base frame), once it has sent one.
    pub external_target: Option<Isometry3<f64>>,
    /// Controller `External`: the compliance around the target, one admittance per base
    /// axis (`AdmittanceParams::lateral`: 1000 N/m, at most 5 mm), driven by the wrist
    /// force.
    pub external_admittance: [AdmittanceAxis; 3],
    /// `IkMethod::Clik`: the last tick's target position (base frame), for the
    /// feed-forward velocity of Eq. 5.
    pub clik_previous_target_m: Option<Vector3<f64>>,
}

/// The state at t = 0: places the workpiece
/// (seeded shift and yaw, `rng::stream(seed, "arm/placement")`), spawns the arm and then
/// the workpiece (the order matters, see the code), draws the hole estimates
/// (`rng::stream(seed, "arm/estimate")`) and, with `start_above_first_hole`, teleports the
/// arm to rest above the first estimate.
fn initial_state(
    world: &mut SimWorld,
    m: &ArmModel,
    index: usize,
    seed: u64,
) -> Result<ArmState, Error> {
    let mut placement = crate::rng::stream(seed, "arm/placement");
    let mut spec = m.spec.workpiece.clone();
    if m.spec.placement_offset_m > 0.0 {
        let r = m.spec.placement_offset_m * placement.random::<f64>().sqrt();
        let a = std::f64::consts::TAU * placement.random::<f64>();
        spec.position_m[0] += r * a.cos();
        spec.position_m[1] += r * a.sin();
    }
    if m.spec.placement_yaw_rad > 0.0 {
        spec.yaw_rad += m.spec.placement_yaw_rad * (2.0 * placement.random::<f64>() - 1.0);
    }
    // The arm before the workpiece: with the workpiece first (so the plate is collider 1
    // of the peg's contact pairs and comes first in the solver) the peg jammed at 5-12 mm
    // in 4 of 5 insertions; arm first, as in `sim/tests/peg_in_hole.rs`, 3 of 3 went in.
    let panda = Panda::spawn(
        world,
        &m.name,
        index,
        &m.urdf,
        m.world_from_base,
        &m.spec.arm,
    )?;
    let workpiece = spec.spawn(world)?;
    let base_from_world = m.world_from_base.inverse();
    let truth: Vec<Isometry3<f64>> = spec
        .hole_frames_world()
        .iter()
        .map(|h| base_from_world * h)
        .collect();
    let mut rng = crate::rng::stream(seed, "arm/estimate");
    let mut errors = Vec::new();
    let seeded = truth
        .iter()
        .map(|h| {
            let e = [
                m.spec.estimate_error_std_m * crate::rng::standard_normal(&mut rng),
                m.spec.estimate_error_std_m * crate::rng::standard_normal(&mut rng),
            ];
            errors.push(e[0].hypot(e[1]));
            let f = h * Translation3::new(e[0], e[1], 0.0);
            HoleEstimate {
                position_m: f.translation.vector,
                normal: Unit::new_normalize(f.rotation * Vector3::z()),
            }
        })
        .collect::<Vec<_>>();
    // With a scan the estimates come later; the seeded draw above still happens, so the
    // random streams do not depend on the choice.
    let (estimates, scan) = match &m.scan {
        Some(plan) => {
            errors.clear();
            let mut hand_eye = crate::rng::stream(seed, "arm/hand_eye");
            (Vec::new(), Some(ScanState::new(plan, &mut hand_eye)))
        }
        None => (seeded, None),
    };
    let first_target = match (&m.scan, estimates.first()) {
        (Some(plan), _) => plan.views.first().copied(),
        (None, Some(first)) => Some(
            first.frame()
                * Isometry3::from_parts(
                    Translation3::new(0.0, 0.0, m.peg_in_hole.approach_height_m),
                    nalgebra::UnitQuaternion::from_axis_angle(
                        &Vector3::x_axis(),
                        std::f64::consts::PI,
                    ),
                )
                * m.peg_in_hole.flange_from_tip.inverse(),
        ),
        (None, None) => None,
    };
    if let (true, Some(flange)) = (m.spec.start_above_first_hole, first_target) {
        let seed_q = JointVector::from(panda.joint_positions(world));
        let sol = m.ik.solve(&flange, &seed_q);
        if !sol.converged {
            return Err(Error::Unsupported(format!(
                "arm '{}': no IK solution at the first target ({:.4} m off)",
                m.name, sol.position_error_m
            )));
        }
        let q: [f64; ARM_DOF] = sol.q.into();
        panda.set_joint_positions(world, &q)?;
        panda.set_joint_targets(world, &q, &[0.0; ARM_DOF]);
    }
    let q_cmd = panda.joint_positions(world);
    Ok(ArmState {
        controller: PegInHoleController::new(m.peg_in_hole.clone(), estimates.clone()),
        panda,
        workpiece,
        truth,
        estimates,
        q_cmd,
        qd_cmd: [0.0; ARM_DOF],
        phase: PegPhase::Approach,
        force_filter: LowPassFilter::new(m.spec.force_filter_hz),
        metrics: ArmMetrics {
            estimate_errors_m: errors,
            ..ArmMetrics::default()
        },
        status: TaskStatus::Running,
        scan,
        camera_rng: crate::rng::stream(seed, &format!("camera/{}", m.name)),
        external: None,
        external_target: None,
        external_admittance: std::array::from_fn(|_| {
            AdmittanceAxis::new(roboloop_control::arm::AdmittanceParams::lateral())
        }),
        clik_previous_target_m: None,
    })
}

/// The rig-side buffers of one arm that scans: its eye-in-hand camera output.
pub struct ArmScratch {
    /// The camera's latest frame and masks.
    pub out: CameraOutput,
}

impl KindScratch for ArmScratch {
    fn camera_output(&self) -> Option<&CameraOutput> {
        Some(&self.out)
    }

    fn camera_output_mut(&mut self) -> Option<&mut CameraOutput> {
        Some(&mut self.out)
    }
}

#[cfg(test)]
mod tests;
