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
    ARM_DOF, DifferentialIk, HoleEstimate, HoleOutcome, InsertionCriterion, JointVector,
    LowPassFilter, PegInHoleController, PegInHoleInput, PegInHoleParams, PegPhase,
};
use roboloop_sim::{Panda, SimWorld, Workpiece};
use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::robots::camera::{CameraModel, CameraOutput, Perception, Shooter};
use crate::robots::{KindScratch, Robot, RobotReport, StepContext, TaskStatus, task_report};
use crate::scenario::ArmTaskSpec;

mod report;
pub mod scan;

pub use report::{TRACE_COLUMNS, metrics, trace_values};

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
    })
}

/// The peg against the true hole `base_from_hole`: (tip depth below the entry plane,
/// largest lateral distance of the peg axis from the hole axis at the tip and at the entry
/// plane), metres.
pub fn peg_vs_hole(panda: &Panda, world: &SimWorld, base_from_hole: &Isometry3<f64>) -> (f64, f64) {
    let hole_from_tip = base_from_hole.inverse() * panda.peg_tip_pose(world);
    let p = hole_from_tip.translation.vector;
    let axis = hole_from_tip.rotation * Vector3::z();
    let lateral_tip = p.xy().norm();
    let lateral_entry = if axis.z.abs() > 1e-6 {
        (p + axis * (-p.z / axis.z)).xy().norm()
    } else {
        f64::INFINITY
    };
    (-p.z, lateral_tip.max(lateral_entry))
}

/// The median of `values` (the mean of the middle two for an even count); NaN-free input.
fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => f64::INFINITY,
        _ if n % 2 == 1 => values[n / 2],
        _ => 0.5 * (values[n / 2 - 1] + values[n / 2]),
    }
}

/// Control at step `n`: the state machine from the measured flange pose and wrist force,
/// the IK to its desired flange pose. At the end of each insertion the peg is judged
/// against the true hole.
fn control(m: &ArmModel, st: &mut ArmState, world: &SimWorld, n: u64, dt_secs: f64) {
    let t = n as f64 * dt_secs;
    if st.status != TaskStatus::Running {
        st.qd_cmd = [0.0; ARM_DOF];
        return;
    }
    if let (Some(plan), Some(scan)) = (&m.scan, st.scan.as_mut()) {
        if !scan.done() {
            let measured = st.panda.flange_pose(world);
            if let Some(desired) = scan.desired(plan, &measured, t) {
                let seed = JointVector::from(st.q_cmd);
                let sol = m.ik.solve(&desired, &seed);
                if sol.q.iter().all(|v| v.is_finite()) {
                    st.qd_cmd = ((sol.q - seed) / dt_secs.max(1e-9)).into();
                    st.q_cmd = sol.q.into();
                }
            } else {
                st.qd_cmd = [0.0; ARM_DOF];
            }
            return;
        }
        if scan.result.done_secs.is_none() {
            // The estimates are final: the insertion starts from here.
            scan.result.done_secs = Some(t);
            st.estimates.clone_from(&scan.estimates);
            st.metrics.estimate_errors_m = if scan.result.refined_errors_m.is_empty() {
                scan.result.coarse_errors_m.clone()
            } else {
                scan.result.refined_errors_m.clone()
            };
            st.controller = PegInHoleController::new(m.peg_in_hole.clone(), st.estimates.clone());
        }
    }
    let wrench = st.panda.wrist_wrench(world);
    let input = PegInHoleInput {
        time_secs: t,
        base_from_flange: st.panda.flange_pose(world),
        wrist_force_n: wrench.force_n,
    };
    let hole = st.controller.current_hole();
    let desired = st.controller.step(&input, dt_secs);
    let phase = st.controller.phase();
    if st.phase != PegPhase::Insert && phase == PegPhase::Insert {
        st.metrics.insertion_start_secs = t;
        st.metrics.insertion_force = (0.0, 0.0, 0);
        st.metrics.insertion_offsets_m.clear();
    }
    if st.phase == PegPhase::Insert && phase == PegPhase::Retract {
        let (depth, now) = st
            .truth
            .get(hole)
            .map_or((0.0, f64::INFINITY), |h| peg_vs_hole(&st.panda, world, h));
        let window = &mut st.metrics.insertion_offsets_m;
        if window.is_empty() {
            window.push_back(now);
        }
        let peak_offset = window.iter().copied().fold(0.0, f64::max);
        let lateral = median(window.make_contiguous());
        let (peak, sum, count) = st.metrics.insertion_force;
        st.metrics.holes.push(HoleResult {
            hole,
            // Replaced by the controller's report once the retract ends.
            outcome: HoleOutcome::Inserted,
            inserted: m.criterion.inserted(depth, lateral),
            depth_m: depth,
            axis_offset_m: lateral,
            axis_offset_peak_m: peak_offset,
            search_secs: 0.0,
            insertion_secs: t - st.metrics.insertion_start_secs,
            insertion_force_peak_n: peak,
            insertion_force_mean_n: sum / count.max(1) as f64,
        });
    }
    // Reports of holes just finished: the outcome and search time, and a result for holes
    // that never reached the insertion.
    for report in st.controller.reports() {
        match st.metrics.holes.iter_mut().find(|r| r.hole == report.hole) {
            Some(r) => {
                r.outcome = report.outcome;
                r.search_secs = report.search_time_secs;
            }
            None => st.metrics.holes.push(HoleResult {
                hole: report.hole,
                outcome: report.outcome,
                inserted: false,
                depth_m: 0.0,
                axis_offset_m: f64::INFINITY,
                axis_offset_peak_m: f64::INFINITY,
                search_secs: report.search_time_secs,
                insertion_secs: 0.0,
                insertion_force_peak_n: 0.0,
                insertion_force_mean_n: 0.0,
            }),
        }
    }
    st.phase = phase;
    if phase == PegPhase::Done {
        st.qd_cmd = [0.0; ARM_DOF];
        if st.metrics.done_secs.is_none() {
            st.metrics.done_secs = Some(t);
        }
        return;
    }
    let seed = JointVector::from(st.q_cmd);
    let sol = m.ik.solve(&desired, &seed);
    if sol.q.iter().all(|v| v.is_finite()) {
        st.qd_cmd = ((sol.q - seed) / dt_secs.max(1e-9)).into();
        st.q_cmd = sol.q.into();
    }
}

/// Plan: the scan's registration, once every view is in. A registration that fails ends
/// the task with the reason.
fn plan(m: &ArmModel, st: &mut ArmState, t_secs: f64) {
    let (Some(plan), Some(scan)) = (&m.scan, st.scan.as_mut()) else {
        return;
    };
    if scan.task != scan::ScanTask::Register || st.status != TaskStatus::Running {
        return;
    }
    if let Err(e) = scan::register(plan, scan, &st.truth) {
        st.status = TaskStatus::Failed(format!("{e} (t={t_secs:.3} s)"));
    }
}

/// Actuate every physics step: the joint motors' targets.
fn actuate(st: &mut ArmState, world: &mut SimWorld) {
    st.panda.set_joint_targets(world, &st.q_cmd, &st.qd_cmd);
}

/// Evaluate after the physics step: the force metrics and the task (all holes inserted:
/// success when the controller is done; failure on a missed hole or the time limit).
fn evaluate(m: &ArmModel, st: &mut ArmState, world: &SimWorld, step: u64, dt_secs: f64) {
    let t = step as f64 * dt_secs;
    let force = st.panda.wrist_wrench(world).force_n.norm();
    let f = st.force_filter.update(force, dt_secs);
    let metrics = &mut st.metrics;
    if matches!(st.phase, PegPhase::Search | PegPhase::Insert) {
        metrics.contact_force_peak_n = metrics.contact_force_peak_n.max(f);
    }
    if st.phase == PegPhase::Insert {
        let (peak, sum, count) = metrics.insertion_force;
        metrics.insertion_force = (peak.max(f), sum + f, count + 1);
        if let Some(h) = st.truth.get(st.controller.current_hole()) {
            let (_, offset) = peg_vs_hole(&st.panda, world, h);
            let window = &mut metrics.insertion_offsets_m;
            window.push_back(offset);
            while window.len() > m.judge_window_steps.max(1) {
                window.pop_front();
            }
        }
    }
    if st.status != TaskStatus::Running {
        return;
    }
    let n = st.truth.len();
    if metrics.done_secs.is_some() {
        let inserted = metrics.holes.iter().filter(|r| r.inserted).count();
        st.status = if inserted == n {
            TaskStatus::Succeeded(t)
        } else {
            TaskStatus::Failed(format!("inserted {inserted} of {n} pegs"))
        };
    } else if step >= m.time_limit_steps {
        let inserted = metrics.holes.iter().filter(|r| r.inserted).count();
        st.status = TaskStatus::Failed(format!(
            "inserted {inserted} of {n} pegs within {t:.3} s (hole {} unfinished)",
            st.controller.current_hole()
        ));
    }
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
}

impl Robot for ArmModel {
    type State = ArmState;
    type Scratch = ArmScratch;

    fn name(&self) -> &str {
        &self.name
    }

    fn camera(&self) -> Option<&CameraModel> {
        self.camera.as_ref()
    }

    fn spawn(&self, world: &mut SimWorld, index: usize, seed: u64) -> Result<ArmState, Error> {
        initial_state(world, self, index, seed)
    }

    /// Only an arm that scans takes frames.
    fn positive_classes(&self) -> &[u8] {
        &self.positive_classes
    }

    fn camera_on_demand(&self) -> bool {
        true
    }

    fn scratch(&self, _state: &ArmState) -> Result<Option<ArmScratch>, Error> {
        match (&self.camera, &self.scan) {
            (Some(c), Some(_)) => Ok(Some(ArmScratch {
                out: CameraOutput::new(c, &self.perception)?,
            })),
            _ => Ok(None),
        }
    }

    fn wants_frame(&self, state: &ArmState, _n: u64) -> bool {
        state.scan.as_ref().is_some_and(|s| s.wants_frame)
    }

    /// The scan asks for a frame once the arm has settled at a view; the camera's true
    /// mount (with the hand-eye error) takes it, perception assumes the nominal one.
    fn capture(
        &self,
        state: &mut ArmState,
        scratch: &mut ArmScratch,
        shooter: &mut Shooter<'_>,
        world: &SimWorld,
        _n: u64,
    ) -> Result<(), Error> {
        let (Some(camera), Some(plan), Some(scan)) =
            (&self.camera, &self.scan, state.scan.as_mut())
        else {
            return Ok(());
        };
        if !scan.wants_frame {
            return Ok(());
        }
        let base_from_flange = state.panda.flange_pose(world);
        let world_from_camera =
            self.world_from_base * base_from_flange * scan.true_flange_from_camera;
        scan.believed_base_from_camera = base_from_flange * plan.flange_from_camera;
        shooter.shoot(
            camera,
            world_from_camera,
            &mut scratch.out,
            &mut state.camera_rng,
        )?;
        scan.wants_frame = false;
        scan.frame_ready = true;
        Ok(())
    }

    fn perceive(
        &self,
        state: &mut ArmState,
        scratch: &mut ArmScratch,
        _ctx: &StepContext<'_>,
    ) -> Result<(), Error> {
        if let (Some(plan), Some(scan)) = (&self.scan, state.scan.as_mut())
            && scan.frame_ready
        {
            scan::take_frame(
                plan,
                scan,
                &mut scratch.out,
                &self.positive_classes,
                &state.truth,
                &mut state.camera_rng,
            )?;
        }
        Ok(())
    }

    fn plan(&self, state: &mut ArmState, _scratch: Option<&mut ArmScratch>, ctx: &StepContext<'_>) {
        plan(self, state, ctx.t_secs());
    }

    fn control(
        &self,
        state: &mut ArmState,
        _scratch: Option<&mut ArmScratch>,
        world: &SimWorld,
        ctx: &StepContext<'_>,
    ) -> Result<(), String> {
        control(self, state, world, ctx.n, ctx.dt_secs);
        Ok(())
    }

    fn actuate(&self, state: &mut ArmState, world: &mut SimWorld, _ctx: &StepContext<'_>) {
        actuate(state, world);
    }

    fn evaluate(&self, state: &mut ArmState, world: &SimWorld, ctx: &StepContext<'_>) {
        evaluate(self, state, world, ctx.n, ctx.dt_secs);
    }

    fn status<'s>(&self, state: &'s ArmState) -> &'s TaskStatus {
        &state.status
    }

    fn report(&self, state: &ArmState, _world: &SimWorld) -> RobotReport {
        task_report(&state.status, "every hole filled", metrics(state))
    }

    /// The scan's registration (inside plan): wall time, so here and not among the
    /// metrics, which stay bit-identical between runs.
    fn wall_timings(&self, state: &ArmState) -> Vec<(String, f64)> {
        state
            .scan
            .as_ref()
            .map(|s| s.result.registration_wall_secs)
            .filter(|&secs| secs > 0.0)
            .map(|secs| vec![(format!("{}/registration", self.name), secs)])
            .unwrap_or_default()
    }

    fn trace_columns(&self) -> &'static [&'static str] {
        &TRACE_COLUMNS
    }

    fn trace_values(&self, state: &ArmState, world: &SimWorld, out: &mut Vec<f64>) {
        out.extend(trace_values(state, world));
    }

    fn body_pose(&self, state: &ArmState, world: &SimWorld) -> Option<Isometry3<f64>> {
        Some(self.world_from_base * state.panda.flange_pose(world))
    }

    fn command_json(&self, state: &ArmState) -> serde_json::Value {
        serde_json::json!({ "q_cmd_rad": state.q_cmd, "qd_cmd_radps": state.qd_cmd })
    }

    fn metrics_json(&self, state: &ArmState) -> serde_json::Value {
        let m = &state.metrics;
        serde_json::json!({
            "holes_done": m.holes.len(),
            "contact_force_peak_n": m.contact_force_peak_n,
        })
    }
}

#[cfg(test)]
mod tests;
