//! The peg-in-hole task state machine (`peg-in-hole-segmentation.txt`, Section 7).
//!
//! Input per tick: [`PegInHoleInput`] (time, measured `base_from_flange`, wrist force on the
//! peg in the base frame). Output: the desired `base_from_flange`, for the IK. No physics.
//!
//! Per hole, in the hole frame (origin at the estimated entry centre, +z the outward normal):
//! 1. `Approach`: a minimum-jerk move ([`MinJerkSegment`]) to `approach_height_m` above the
//!    estimate with the peg axis along `-normal` (the paper's approach with alignment, Eq. 4-5,
//!    is realised here as a pose target; the closed-loop IK tracks it).
//! 2. `Descend`: straight down at `descend_speed_mps` until the axial force exceeds
//!    `contact_force_n` (contact detected; the paper uses a momentum observer, we a wrist
//!    sensor). Passing 1 cm below the estimate without contact means the peg went straight
//!    in: go to `Insert`.
//! 3. `Search`: the Lissajous pattern (Eq. 6) from the contact instant `t_c` while the axial
//!    admittance presses with `press_force_n` and the lateral axes stay compliant. The hole
//!    is found when the tip drops `hole_found_drop_m` (about 1 mm, as in the paper) below the
//!    contact height. A smaller dip (`dip_m`) pauses the pattern for `dwell_secs` so the peg
//!    can sink (our addition: at the paper's speeds the tip crosses the hole in ~10 ms).
//! 4. `Insert`: the pattern freezes; the axial admittance pushes with `insertion_force_n`
//!    until the tip is `insertion_depth_m` below the contact height.
//! 5. `Retract`: back to the approach height, then the next hole; `Done` after the last.
//!
//! The controller only knows its estimate: whether a peg is really in is the world's call
//! ([`super::InsertionCriterion`] against the true hole).

use nalgebra::{Isometry3, Rotation3, Translation3, Unit, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::admittance::{AdmittanceAxis, AdmittanceParams};
use super::lissajous::LissajousParams;
use super::trajectory::{CartesianLimits, MinJerkSegment};

/// An estimated hole: entry centre and outward axis, base frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HoleEstimate {
    /// Centre of the hole's entry on the surface, metres, base frame.
    pub position_m: Vector3<f64>,
    /// Outward unit normal (the hole axis pointing out of the part), base frame.
    pub normal: Unit<Vector3<f64>>,
}

impl HoleEstimate {
    /// `base_from_hole`: origin at the entry centre, z along the normal, x as close to the
    /// base x as the normal allows.
    pub fn frame(&self) -> Isometry3<f64> {
        let z = self.normal.into_inner();
        let seed = if z.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let x = (seed - z * z.dot(&seed)).normalize();
        let y = z.cross(&x);
        let rot = Rotation3::from_basis_unchecked(&[x, y, z]);
        Isometry3::from_parts(
            Translation3::from(self.position_m),
            UnitQuaternion::from_rotation_matrix(&rot),
        )
    }
}

/// Tuning of [`PegInHoleController`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PegInHoleParams {
    /// `flange_from_tip`: the peg tip frame, z along the peg towards its tip.
    pub flange_from_tip: Isometry3<f64>,
    /// Height above the estimated surface where the approach ends, metres.
    pub approach_height_m: f64,
    /// Approach counts as done within this distance of its goal, metres.
    pub approach_tolerance_m: f64,
    /// Descent speed towards the surface, m/s.
    pub descend_speed_mps: f64,
    /// Axial force that signals contact, N.
    pub contact_force_n: f64,
    /// Axial force held during the search, N.
    pub press_force_n: f64,
    /// Axial force held during the insertion, N.
    pub insertion_force_n: f64,
    /// Drop below the contact height that ends the search, metres (paper: about 1 mm).
    pub hole_found_drop_m: f64,
    /// A smaller drop that pauses the pattern, metres: at the pattern's ~0.1 m/s the tip
    /// crosses a 1 mm capture zone in ~10 ms, too fast to sink 1 mm, so the search dwells
    /// on a dip and lets the pressing force and the chamfer pull the peg in (our addition).
    pub dip_m: f64,
    /// How long the pattern dwells on a dip before it resumes, seconds.
    pub dwell_secs: f64,
    /// Insertion depth below the contact height, metres.
    pub insertion_depth_m: f64,
    /// The search pattern.
    pub search: LissajousParams,
    /// Search gives up after this long, seconds.
    pub search_timeout_secs: f64,
    /// Insertion gives up after this long, seconds.
    pub insertion_timeout_secs: f64,
    /// Admittance along the hole axis.
    pub axial: AdmittanceParams,
    /// Admittance across the hole axis.
    pub lateral: AdmittanceParams,
    /// Speed limits of the approach and retract moves.
    pub limits: CartesianLimits,
}

impl Default for PegInHoleParams {
    fn default() -> Self {
        Self {
            flange_from_tip: Isometry3::translation(0.0, 0.0, 0.1),
            approach_height_m: 0.02,
            approach_tolerance_m: 0.001,
            descend_speed_mps: 0.01,
            contact_force_n: 3.0,
            press_force_n: 10.0,
            insertion_force_n: 10.0,
            hole_found_drop_m: 0.001,
            dip_m: 0.0003,
            dwell_secs: 0.5,
            insertion_depth_m: 0.02,
            search: LissajousParams::drifting(),
            search_timeout_secs: 60.0,
            insertion_timeout_secs: 15.0,
            axial: AdmittanceParams::axial(),
            lateral: AdmittanceParams::lateral(),
            limits: CartesianLimits::default(),
        }
    }
}

/// Phase of the task.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PegPhase {
    /// Moving above the current hole.
    Approach,
    /// Moving down until contact.
    Descend,
    /// Lissajous search under admittance.
    Search,
    /// Pushing to depth under admittance.
    Insert,
    /// Moving back up.
    Retract,
    /// All holes attempted.
    Done,
}

/// How one hole ended, as the controller saw it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum HoleOutcome {
    /// The tip reached the insertion depth.
    Inserted,
    /// The search found no hole in time.
    SearchTimedOut,
    /// The tip did not reach depth in time.
    InsertionTimedOut,
}

/// Record of one hole.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HoleReport {
    /// Index into the hole list.
    pub hole: usize,
    /// How it ended.
    pub outcome: HoleOutcome,
    /// From contact to hole found (or timeout), seconds.
    pub search_time_secs: f64,
    /// Largest measured axial force while in contact, N.
    pub max_axial_force_n: f64,
}

/// One tick's measurements.
#[derive(Clone, Debug, PartialEq)]
pub struct PegInHoleInput {
    /// Time, seconds.
    pub time_secs: f64,
    /// Measured `base_from_flange`.
    pub base_from_flange: Isometry3<f64>,
    /// Force the environment exerts on the peg, N, base frame.
    pub wrist_force_n: Vector3<f64>,
}

/// The task state machine.
#[derive(Clone, Debug)]
pub struct PegInHoleController {
    params: PegInHoleParams,
    holes: Vec<HoleEstimate>,
    hole: usize,
    phase: PegPhase,
    phase_start_secs: f64,
    segment: Option<MinJerkSegment>,
    /// Commanded tip position in the hole frame, metres.
    tip_cmd: Vector3<f64>,
    contact_height_m: f64,
    axial_base_m: f64,
    lateral_ref: Vector2<f64>,
    axial: AdmittanceAxis,
    lateral: [AdmittanceAxis; 2],
    search_time_secs: f64,
    /// Time the pattern has run (it stops while dwelling), seconds.
    pattern_secs: f64,
    /// Remaining dwell, seconds (0 when the pattern runs).
    dwell_left_secs: f64,
    max_force_n: f64,
    pending: Option<HoleOutcome>,
    reports: Vec<HoleReport>,
}

impl PegInHoleController {
    /// A controller that will visit `holes` in order.
    pub fn new(params: PegInHoleParams, holes: Vec<HoleEstimate>) -> Self {
        let axial = AdmittanceAxis::new(params.axial.clone());
        let lateral = [
            AdmittanceAxis::new(params.lateral.clone()),
            AdmittanceAxis::new(params.lateral.clone()),
        ];
        let phase = if holes.is_empty() {
            PegPhase::Done
        } else {
            PegPhase::Approach
        };
        Self {
            params,
            holes,
            hole: 0,
            phase,
            phase_start_secs: f64::NAN,
            segment: None,
            tip_cmd: Vector3::zeros(),
            contact_height_m: 0.0,
            axial_base_m: 0.0,
            lateral_ref: Vector2::zeros(),
            axial,
            lateral,
            search_time_secs: 0.0,
            pattern_secs: 0.0,
            dwell_left_secs: 0.0,
            max_force_n: 0.0,
            pending: None,
            reports: Vec::new(),
        }
    }

    /// Current phase.
    pub fn phase(&self) -> PegPhase {
        self.phase
    }

    /// Index of the hole being worked on.
    pub fn current_hole(&self) -> usize {
        self.hole
    }

    /// Reports of the holes finished so far.
    pub fn reports(&self) -> &[HoleReport] {
        &self.reports
    }

    /// Desired tip orientation: tip z along `-normal`, in the hole frame.
    fn hole_from_tip_rotation() -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    }

    fn enter(&mut self, phase: PegPhase, now: f64) {
        self.phase = phase;
        self.phase_start_secs = now;
        self.segment = None;
    }

    /// Advances by `dt_secs`; returns the desired `base_from_flange`.
    pub fn step(&mut self, input: &PegInHoleInput, dt_secs: f64) -> Isometry3<f64> {
        if self.phase == PegPhase::Done || self.hole >= self.holes.len() {
            self.phase = PegPhase::Done;
            return input.base_from_flange;
        }
        let now = input.time_secs;
        if self.phase_start_secs.is_nan() {
            self.phase_start_secs = now;
        }
        let base_from_hole = self.holes[self.hole].frame();
        let hole_from_base = base_from_hole.inverse();
        let tip = (hole_from_base * input.base_from_flange * self.params.flange_from_tip)
            .translation
            .vector;
        let force = hole_from_base.rotation * input.wrist_force_n;
        let elapsed = now - self.phase_start_secs;

        let hole_from_tip = match self.phase {
            PegPhase::Approach | PegPhase::Retract => {
                self.track_segment(input, &hole_from_base, tip, elapsed, now)
            }
            PegPhase::Descend => {
                self.tip_cmd.z -= self.params.descend_speed_mps * dt_secs;
                if force.z > self.params.contact_force_n {
                    self.contact_height_m = tip.z;
                    self.axial_base_m = self.tip_cmd.z;
                    self.lateral_ref = self.tip_cmd.xy();
                    self.axial.reset();
                    self.lateral.iter_mut().for_each(AdmittanceAxis::reset);
                    self.max_force_n = force.z;
                    self.pattern_secs = 0.0;
                    self.dwell_left_secs = 0.0;
                    self.enter(PegPhase::Search, now);
                } else if tip.z < -0.01 {
                    // No surface where expected: the peg is already in the hole.
                    self.contact_height_m = 0.0;
                    self.axial_base_m = self.tip_cmd.z;
                    self.lateral_ref = self.tip_cmd.xy();
                    self.search_time_secs = 0.0;
                    self.enter(PegPhase::Insert, now);
                }
                self.tip_pose()
            }
            PegPhase::Search => {
                self.max_force_n = self.max_force_n.max(force.z);
                let depth_m = self.contact_height_m - tip.z;
                if self.dwell_left_secs > 0.0 {
                    self.dwell_left_secs -= dt_secs;
                } else if depth_m > self.params.dip_m {
                    self.dwell_left_secs = self.params.dwell_secs;
                } else {
                    self.pattern_secs += dt_secs;
                }
                let pattern = self.params.search.offset_at(self.pattern_secs);
                self.comply(&force, self.params.press_force_n, dt_secs, pattern);
                if tip.z < self.contact_height_m - self.params.hole_found_drop_m {
                    // Freeze where the tip is (not where the pattern was heading), so the
                    // lateral axes do not load the hole wall.
                    self.search_time_secs = elapsed;
                    self.lateral_ref = tip.xy();
                    self.lateral.iter_mut().for_each(AdmittanceAxis::reset);
                    self.enter(PegPhase::Insert, now);
                } else if elapsed > self.params.search_timeout_secs {
                    self.search_time_secs = elapsed;
                    self.finish(HoleOutcome::SearchTimedOut, now);
                }
                self.tip_pose()
            }
            PegPhase::Insert => {
                self.max_force_n = self.max_force_n.max(force.z);
                self.comply(
                    &force,
                    self.params.insertion_force_n,
                    dt_secs,
                    Vector2::zeros(),
                );
                if self.contact_height_m - tip.z >= self.params.insertion_depth_m {
                    self.finish(HoleOutcome::Inserted, now);
                } else if elapsed > self.params.insertion_timeout_secs {
                    self.finish(HoleOutcome::InsertionTimedOut, now);
                }
                self.tip_pose()
            }
            PegPhase::Done => return input.base_from_flange,
        };
        base_from_hole * hole_from_tip * self.params.flange_from_tip.inverse()
    }

    /// Approach and retract: follow a minimum-jerk segment to `approach_height_m` above the
    /// estimate, planned from the measured pose on the first tick of the phase.
    fn track_segment(
        &mut self,
        input: &PegInHoleInput,
        hole_from_base: &Isometry3<f64>,
        tip: Vector3<f64>,
        elapsed: f64,
        now: f64,
    ) -> Isometry3<f64> {
        let goal_xy = if self.phase == PegPhase::Retract {
            tip.xy()
        } else {
            Vector2::zeros()
        };
        let goal = Isometry3::from_parts(
            Translation3::new(goal_xy.x, goal_xy.y, self.params.approach_height_m),
            Self::hole_from_tip_rotation(),
        );
        let segment = self.segment.get_or_insert_with(|| {
            let start = hole_from_base * input.base_from_flange * self.params.flange_from_tip;
            MinJerkSegment::new(start, goal, &self.params.limits)
        });
        let pose = segment.pose_at(elapsed);
        let done = segment.finished(elapsed);
        let settled =
            (tip - segment.goal.translation.vector).norm() < self.params.approach_tolerance_m;
        let goal_at = segment.goal.translation.vector;
        if done && (settled || elapsed > segment.duration_secs + 2.0) {
            self.tip_cmd = goal_at;
            if self.phase == PegPhase::Approach {
                self.enter(PegPhase::Descend, now);
            } else {
                self.next_hole(now);
            }
        }
        pose
    }

    /// Admittance in contact: axial force regulation plus lateral compliance around
    /// `lateral_ref + pattern`.
    fn comply(&mut self, force: &Vector3<f64>, f_des_n: f64, dt_secs: f64, pattern: Vector2<f64>) {
        let dz = self.axial.step(force.z, f_des_n, dt_secs);
        let dx = self.lateral[0].step(force.x, 0.0, dt_secs);
        let dy = self.lateral[1].step(force.y, 0.0, dt_secs);
        self.tip_cmd = Vector3::new(
            self.lateral_ref.x + pattern.x + dx,
            self.lateral_ref.y + pattern.y + dy,
            self.axial_base_m + dz,
        );
    }

    fn tip_pose(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.tip_cmd),
            Self::hole_from_tip_rotation(),
        )
    }

    fn finish(&mut self, outcome: HoleOutcome, now: f64) {
        self.pending = Some(outcome);
        self.enter(PegPhase::Retract, now);
    }

    fn next_hole(&mut self, now: f64) {
        let outcome = self.pending.take().unwrap_or(HoleOutcome::SearchTimedOut);
        self.reports.push(HoleReport {
            hole: self.hole,
            outcome,
            search_time_secs: self.search_time_secs,
            max_axial_force_n: self.max_force_n,
        });
        self.hole += 1;
        self.search_time_secs = 0.0;
        self.max_force_n = 0.0;
        let next = if self.hole < self.holes.len() {
            PegPhase::Approach
        } else {
            PegPhase::Done
        };
        self.enter(next, now);
    }
}
