//! A 7-DOF arm (the Franka Panda) and the peg-in-hole controllers of
//! `peg-in-hole-segmentation.txt` (Sections 7-8): pure control, no physics.
//!
//! - [`kinematics`]: modified-DH forward kinematics of every link and the flange, the 6x7
//!   geometric Jacobian, data-sheet joint limits.
//! - [`ik`]: damped-least-squares differential IK with a nullspace posture / joint-limit
//!   task, returning [`JointTargets`]; and the paper's two-task closed-loop IK (Eq. 5).
//! - [`trajectory`]: minimum-jerk Cartesian segments (position) with slerp (orientation),
//!   timed from speed and acceleration limits.
//! - [`lissajous`]: the paper's Lissajous search pattern (Eq. 6, Table 3) and a coverage
//!   measure.
//! - [`admittance`]: the per-axis admittance law `M x'' + D x' + K (x - x_ref) = F_ext -
//!   F_des` with a low-pass force filter, and the insertion success criterion.
//! - [`peg_in_hole`]: the task state machine (approach, descend, contact, search, insert,
//!   retract, next hole) from the measured flange pose and wrist force to a desired flange
//!   pose.
//!
//! Frames: `base_from_flange` reads "the flange pose in the base frame"; a point maps as
//! `base_from_flange * point_in_flange`.

pub mod admittance;
pub mod ik;
pub mod kinematics;
pub mod lissajous;
pub mod peg_in_hole;
pub mod trajectory;

pub use admittance::{AdmittanceAxis, AdmittanceParams, InsertionCriterion, LowPassFilter};
pub use ik::{ClikGains, DifferentialIk, IkMethod, IkParams, IkSolution, JointTargets, pose_error};
pub use kinematics::{ARM_DOF, ArmJacobian, ArmModel, ArmPoses, DhJoint, JointLimits, JointVector};
pub use lissajous::LissajousParams;
pub use peg_in_hole::{
    HoleEstimate, HoleOutcome, HoleReport, PegInHoleController, PegInHoleInput, PegInHoleParams,
    PegPhase, SearchMode,
};
pub use trajectory::{CartesianLimits, MinJerkSegment};
