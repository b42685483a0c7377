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
//!    sensor). A tip more than `in_hole_depth_m` below the estimated surface, or a contact
//!    felt more than `entry_contact_depth_m` below it (past the chamfer), means the peg went
//!    in or caught in the hole's mouth (a force felt there is the chamfer, a wall or the
//!    bottom, not the surface): go to `Insert`, depth counted from the estimate. Searching
//!    from such a contact would take a height inside the mouth for the surface, and no
//!    touch would ever sink the 1 mm below it (measured: 1 in 10 holes lost at
//!    estimates within the clearance).
//! 3. `Search`, in one of two modes ([`SearchMode`]):
//!    - `Touch` (default): touch down on a sunflower spiral of points around the estimate,
//!      nearest first, `touch_spacing_m` apart (below the capture width, clearance +
//!      chamfer): lift `touch_lift_m` (laterally following the tip, so a peg caught on the
//!      rim comes free), move, descend until contact, press with `press_force_n` for
//!      `touch_press_secs`. The hole is found when the tip sinks `hole_found_drop_m`
//!      (about 1 mm, as in the paper) below the surface.
//!    - `Slide`: the paper's Lissajous pattern (Eq. 6) from the contact instant `t_c` while
//!      the axial admittance presses with `press_force_n` and the lateral axes stay
//!      compliant, found on the same 1 mm drop; a smaller dip (`dip_m`) pauses the pattern
//!      for `dwell_secs`. On rapier's compound hole the sliding peg chatters on the seams
//!      between convex pieces and on the rim (measured: 1-3 of 5 found at 1.5 mm error,
//!      against 5 of 5 touching), so it is kept for comparison only.
//!
//!    The surface height is the tip's height at the first contact, capped at the estimate's
//!    (an early force spike must not lift the reference the drop is measured from); each
//!    touch whose press the surface held can raise it to where the tip rests, up to
//!    `surface_above_estimate_m` above the estimate (a first contact in the chamfer lies
//!    below the surface).
//! 4. `Insert`: the axial admittance pushes with `insertion_force_n` until the tip is
//!    `insertion_depth_m` below the surface; the lateral reference follows the measured tip
//!    (within `in_hole_depth_m` of where the hole was found), so the walls centre the peg
//!    and the lateral axes do not preload it against one.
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
    /// A tip this far below the estimated surface during the descent is in the hole
    /// (contact or not), as is one that feels contact more than `hole_found_drop_m` below
    /// it: the controller skips the search and inserts, metres. Both must exceed the
    /// estimate's error along the normal and the contact's give.
    pub in_hole_depth_m: f64,
    /// A contact felt during the descent more than this below the estimated surface is
    /// the peg caught in the hole's mouth (past the chamfer), not the surface: insert,
    /// letting the walls centre the peg, instead of searching from a reference height
    /// that lies inside the hole, metres. Chamfer depth plus the estimate's error along
    /// the normal (default 0.5 + 0.2 mm).
    pub entry_contact_depth_m: f64,
    /// Axial force held during the search, N.
    pub press_force_n: f64,
    /// Axial force held during the insertion, N.
    pub insertion_force_n: f64,
    /// Drop below the contact height that ends the search, metres (paper: about 1 mm).
    pub hole_found_drop_m: f64,
    /// [`SearchMode::Touch`]: the surface height the search measures drops from is the
    /// highest tip height of its touches' held presses, but never more than this above
    /// the estimate's, metres
    /// (the estimate's height error bound). The first contact alone can lie in the
    /// chamfer: measured with a learned mask, a surface taken 0.9 mm too deep made every
    /// later touch drag across the rim below the surface and need a 1.9 mm drop.
    pub surface_above_estimate_m: f64,
    /// A smaller drop that pauses the pattern, metres: at the pattern's ~0.1 m/s the tip
    /// crosses a 1 mm capture zone in ~10 ms, too fast to sink 1 mm, so the search dwells
    /// on a dip and lets the pressing force and the chamfer pull the peg in (our addition).
    pub dip_m: f64,
    /// How long the pattern dwells on a dip before it resumes, seconds.
    pub dwell_secs: f64,
    /// Time constant with which the lateral reference follows the measured tip during the
    /// insertion, seconds (small: the peg is free to centre itself in the hole).
    pub insert_follow_secs: f64,
    /// Insertion depth below the contact height, metres.
    pub insertion_depth_m: f64,
    /// How the search moves: sliding along the Lissajous pattern, or touching down on a
    /// spiral of points.
    pub search_mode: SearchMode,
    /// The search pattern of [`SearchMode::Slide`].
    pub search: LissajousParams,
    /// [`SearchMode::Touch`]: distance between neighbouring touch points, metres (below the
    /// capture width, radial clearance + chamfer, so some touch lands on the chamfer).
    pub touch_spacing_m: f64,
    /// [`SearchMode::Touch`]: points are laid out to this distance from the estimate,
    /// metres; past it the spiral starts again, turned by half a step.
    pub touch_radius_m: f64,
    /// [`SearchMode::Touch`]: lift above the surface between touches, metres.
    pub touch_lift_m: f64,
    /// [`SearchMode::Touch`]: how long each touch presses, seconds.
    pub touch_press_secs: f64,
    /// [`SearchMode::Touch`]: lateral speed between touch points, m/s.
    pub touch_move_speed_mps: f64,
    /// Search gives up after this long, seconds.
    pub search_timeout_secs: f64,
    /// Insertion gives up after this long, seconds.
    pub insertion_timeout_secs: f64,
    /// An insertion whose tip is still less than `in_hole_depth_m` below the surface after
    /// this long is caught on the rim, not in the bore (a contact in the mouth can be the
    /// rim of a hole missed by more than the clearance): the search takes over, seconds.
    pub mouth_stall_secs: f64,
    /// An insertion in the bore that has not gone `JAM_PROGRESS_M` deeper for this long is
    /// jammed (measured: after a contact spike rapier's wall can hold the peg 0.3-0.5 mm
    /// inside it, sliding at ~0.1 mm/s): back off `jam_backoff_m` along the axis and push
    /// again, seconds.
    pub jam_secs: f64,
    /// How far a jammed peg backs off, metres.
    pub jam_backoff_m: f64,
    /// Admittance along the hole axis.
    pub axial: AdmittanceParams,
    /// Admittance across the hole axis (descent and search).
    pub lateral: AdmittanceParams,
    /// Admittance across the hole axis during the insertion, once the peg is in the bore.
    pub insert_lateral: AdmittanceParams,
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
            in_hole_depth_m: 0.002,
            entry_contact_depth_m: 0.0007,
            press_force_n: 5.0,
            insertion_force_n: 10.0,
            hole_found_drop_m: 0.001,
            surface_above_estimate_m: 0.001,
            dip_m: 0.0003,
            dwell_secs: 0.5,
            insert_follow_secs: 0.05,
            insertion_depth_m: 0.02,
            search_mode: SearchMode::Touch,
            search: LissajousParams::drifting(),
            touch_spacing_m: 0.0008,
            touch_radius_m: 0.004,
            touch_lift_m: 0.0005,
            touch_press_secs: 0.15,
            touch_move_speed_mps: 0.02,
            search_timeout_secs: 60.0,
            insertion_timeout_secs: 15.0,
            mouth_stall_secs: 1.0,
            jam_secs: 0.3,
            jam_backoff_m: 0.0015,
            axial: AdmittanceParams::axial(),
            lateral: AdmittanceParams::lateral(),
            insert_lateral: AdmittanceParams::in_bore(),
            limits: CartesianLimits::default(),
        }
    }
}

/// A touch's lift gives up waiting for the tip to clear the surface after this long,
/// seconds, and moves on.
const TOUCH_LIFT_TIMEOUT_SECS: f64 = 0.5;

/// How often one hole's insertion may fall back to the search (`mouth_stall_secs`).
const MAX_SEARCH_RESTARTS: usize = 2;

/// How often one hole's insertion may back off a jam (`jam_secs`).
const MAX_UNJAMS: usize = 4;

/// The depth an insertion must gain within `jam_secs` not to count as jammed, metres.
const JAM_PROGRESS_M: f64 = 0.0005;

/// How [`PegPhase::Search`] looks for the hole.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SearchMode {
    /// The paper's Eq. 6: slide along the Lissajous pattern while pressing, until the tip
    /// drops. On rapier's compound hole the sliding peg chatters on the seams between the
    /// convex pieces and on the rim (measured: 1-3 of 5 holes found at 1.5 mm error).
    Slide,
    /// Touch down on a sunflower spiral of points around the estimate (nearest first):
    /// lift, move, descend until contact, press for `touch_press_secs`; the hole is found
    /// when a touch sinks `hole_found_drop_m` below the surface. No sliding contact.
    Touch,
}

/// Stage of one touch of [`SearchMode::Touch`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
enum TouchStage {
    /// Rising to `touch_lift_m` above the surface.
    Lift,
    /// Moving to the next point at the lift height.
    Move,
    /// Descending until contact.
    Descend,
    /// Pressing with `press_force_n`.
    Press,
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

/// The task state machine. Serde: a snapshot resumes exactly.
#[derive(Clone, Debug, Serialize, Deserialize)]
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
    /// Where the search found the hole (hole frame xy), metres.
    found_xy: Vector2<f64>,
    /// Touch search: index of the current touch point.
    touch_index: usize,
    /// Touch search: what the current touch is doing.
    touch_stage: TouchStage,
    /// Touch search: when the current stage began, seconds.
    touch_stage_start_secs: f64,
    pending: Option<HoleOutcome>,
    reports: Vec<HoleReport>,
    /// Insertions of the current hole that fell back to the search.
    #[serde(default)]
    search_restarts: usize,
    /// Insertion: the deepest depth so far and when it was reached (NaN: not yet), for the
    /// jam detection.
    #[serde(default)]
    progress: (f64, f64),
    /// Insertion: how much of a jam's back-off is left, metres.
    #[serde(default)]
    backoff_left_m: f64,
    /// Jams the current hole's insertion backed off.
    #[serde(default)]
    unjams: usize,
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
            found_xy: Vector2::zeros(),
            touch_index: 0,
            touch_stage: TouchStage::Press,
            touch_stage_start_secs: 0.0,
            pending: None,
            reports: Vec::new(),
            search_restarts: 0,
            progress: (0.0, f64::NAN),
            backoff_left_m: 0.0,
            unjams: 0,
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
        self.progress = (0.0, f64::NAN);
        self.backoff_left_m = 0.0;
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
                // Below the estimated surface by more than `in_hole_depth_m`, or touching
                // something more than `hole_found_drop_m` below it, the peg can only be in
                // the hole (the surface is rigid): a force felt there is wall friction or
                // the bottom, not the surface, and a search from there would take a point
                // inside the hole for the surface.
                let in_hole = tip.z < -self.params.in_hole_depth_m
                    || (force.z > self.params.contact_force_n
                        && tip.z < -self.params.entry_contact_depth_m);
                if in_hole {
                    self.contact_height_m = 0.0;
                    self.axial_base_m = self.tip_cmd.z;
                    self.lateral_ref = tip.xy();
                    self.found_xy = tip.xy();
                    self.axial.reset();
                    self.reset_lateral(PegPhase::Insert);
                    self.max_force_n = force.z.max(0.0);
                    self.search_time_secs = 0.0;
                    self.enter(PegPhase::Insert, now);
                } else if force.z > self.params.contact_force_n {
                    // The surface is where the tip stopped, but never above the estimate:
                    // an early or spurious force spike (impact, a speculative contact) must
                    // not lift the reference the 1 mm drop is measured from.
                    self.contact_height_m = tip.z.min(0.0);
                    self.axial_base_m = self.tip_cmd.z;
                    self.lateral_ref = self.tip_cmd.xy();
                    self.axial.reset();
                    self.reset_lateral(PegPhase::Search);
                    self.max_force_n = force.z;
                    self.pattern_secs = 0.0;
                    self.dwell_left_secs = 0.0;
                    self.touch_index = 0;
                    self.touch_stage = TouchStage::Press;
                    self.touch_stage_start_secs = now;
                    self.enter(PegPhase::Search, now);
                }
                self.tip_pose()
            }
            PegPhase::Search => {
                self.max_force_n = self.max_force_n.max(force.z);
                let found = match self.params.search_mode {
                    SearchMode::Slide => self.slide_search(tip, &force, dt_secs),
                    SearchMode::Touch => self.touch_search(tip, &force, dt_secs, now),
                };
                if found {
                    // Freeze where the tip is (not where the pattern was heading), so the
                    // lateral axes do not load the hole wall.
                    self.search_time_secs = elapsed;
                    self.lateral_ref = tip.xy();
                    self.found_xy = tip.xy();
                    self.tip_cmd.x = tip.x;
                    self.tip_cmd.y = tip.y;
                    self.axial_base_m = self.tip_cmd.z;
                    self.axial.reset();
                    self.reset_lateral(PegPhase::Insert);
                    self.enter(PegPhase::Insert, now);
                } else if elapsed > self.params.search_timeout_secs {
                    self.search_time_secs = elapsed;
                    self.finish(HoleOutcome::SearchTimedOut, now);
                }
                self.tip_pose()
            }
            PegPhase::Insert => {
                self.max_force_n = self.max_force_n.max(force.z);
                let depth = self.contact_height_m - tip.z;
                if self.progress.1.is_nan() || depth > self.progress.0 + JAM_PROGRESS_M {
                    self.progress = (depth, now);
                }
                if self.backoff_left_m > 0.0 {
                    return base_from_hole
                        * self.back_off(tip, dt_secs, depth, now)
                        * self.params.flange_from_tip.inverse();
                }
                // In the hole the walls position the peg: the lateral reference follows the
                // measured tip (first order, `insert_follow_secs`), so the lateral axes do
                // not preload the peg against a wall once it has centred itself.
                let follow = (dt_secs / self.params.insert_follow_secs.max(dt_secs)).min(1.0);
                self.lateral_ref += (tip.xy() - self.lateral_ref) * follow;
                // ... but never further than `in_hole_depth_m` from where the hole was found.
                let shift = self.lateral_ref - self.found_xy;
                let limit = self.params.in_hole_depth_m;
                if shift.norm() > limit {
                    self.lateral_ref = self.found_xy + shift * (limit / shift.norm());
                }
                self.comply(
                    &force,
                    self.params.insertion_force_n,
                    dt_secs,
                    Vector2::zeros(),
                );
                if depth >= self.params.insertion_depth_m {
                    self.finish(HoleOutcome::Inserted, now);
                } else if depth >= self.params.in_hole_depth_m
                    && now - self.progress.1 > self.params.jam_secs
                    && self.unjams < MAX_UNJAMS
                {
                    self.unjams += 1;
                    self.backoff_left_m = self.params.jam_backoff_m;
                } else if elapsed > self.params.mouth_stall_secs
                    && depth < self.params.in_hole_depth_m
                    && self.search_restarts < MAX_SEARCH_RESTARTS
                {
                    // Caught on the rim: search from the estimate, the surface at its height
                    // (the tip rests below it, on the rim or chamfer).
                    self.search_restarts += 1;
                    self.contact_height_m = 0.0;
                    self.axial_base_m = self.tip_cmd.z;
                    self.lateral_ref = tip.xy();
                    self.axial.reset();
                    self.reset_lateral(PegPhase::Search);
                    self.touch_index = 0;
                    self.set_touch_stage(TouchStage::Lift, now);
                    self.enter(PegPhase::Search, now);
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

    /// The lateral axes at rest, tuned for `phase`: [`PegInHoleParams::insert_lateral`] in
    /// the insertion, [`PegInHoleParams::lateral`] otherwise.
    fn reset_lateral(&mut self, phase: PegPhase) {
        let params = if phase == PegPhase::Insert {
            &self.params.insert_lateral
        } else {
            &self.params.lateral
        };
        self.lateral = [
            AdmittanceAxis::new(params.clone()),
            AdmittanceAxis::new(params.clone()),
        ];
    }

    /// One tick of a jam's back-off: straight up along the axis at `descend_speed_mps`,
    /// laterally following the tip (nothing pushes it into the wall); at the end the
    /// admittance pushes again from there.
    fn back_off(
        &mut self,
        tip: Vector3<f64>,
        dt_secs: f64,
        depth: f64,
        now: f64,
    ) -> Isometry3<f64> {
        let p = &self.params;
        let step = (p.descend_speed_mps * dt_secs).min(self.backoff_left_m);
        self.backoff_left_m -= step;
        self.tip_cmd.z += step;
        let follow = (dt_secs / p.insert_follow_secs.max(dt_secs)).min(1.0);
        let xy = self.tip_cmd.xy() + (tip.xy() - self.tip_cmd.xy()) * follow;
        self.tip_cmd.x = xy.x;
        self.tip_cmd.y = xy.y;
        if self.backoff_left_m <= 0.0 {
            self.axial_base_m = self.tip_cmd.z;
            self.lateral_ref = self.tip_cmd.xy();
            self.axial.reset();
            self.reset_lateral(PegPhase::Insert);
            self.progress = (depth, now);
        }
        self.tip_pose()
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
        self.search_restarts = 0;
        self.unjams = 0;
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

mod search;

#[cfg(test)]
mod tests;
