//! Geometric perception for roboloop: what a camera's images say about the floor.
//!
//! This crate knows images and tensors only: no physics engine, no renderer (a test in the
//! root package checks the dependency graph). It takes the plain buffers a camera frame
//! carries (class ids, grey levels, z-depth) and returns plain messages.
//!
//! The pipeline, stage by stage:
//! - [`mask`]: a class-id image becomes a binary [`Mask`] (1 = floor, road, workpiece...).
//! - [`morphology`]: the mask is cleaned by closing/opening ([`Morphology`]), O(pixels).
//! - [`components`]: connected components with areas, to drop specks ([`Components`]).
//! - [`metrics`]: IoU, Dice, accuracy, precision, recall against ground truth ([`Confusion`]).
//! - [`homography`]: ground plane <-> image maps, analytic (H = K [r1 r2 t]) or estimated by
//!   DLT ([`Homography`]).
//! - [`checkerboard`]: calibrating that map from a checkerboard on the floor.
//! - [`birdseye`]: the mask projected onto a metric ground grid of free / obstacle / unknown
//!   cells ([`BevProjector`], [`BevGrid`]).
//! - [`pointcloud`]: a masked depth image back-projected to 3-D points.
//! - [`icp`]: point-to-point / point-to-plane ICP and hole frames from a registered model.
//! - [`visual_odometry`]: ORB features on the floor, matched between frames, and the
//!   planar motion between them.
//!
//! Conventions ([`camera`]): OpenCV camera frame (+z forward, +x right, +y down), pixel
//! (i, j) centred at (i + 0.5, j + 0.5), world Z up in metres, transforms named
//! `world_from_camera` and applied as `world_from_camera * point_in_camera`. The ground
//! plane is z = 0 of the world, or of the robot base frame for robot-centred maps.

pub mod birdseye;
pub mod boundary_score;
pub mod camera;
pub mod checkerboard;
pub mod components;
pub mod error;
pub mod homography;
pub mod icp;
pub mod mask;
pub mod metrics;
pub mod morphology;
pub mod pointcloud;
pub mod rena;
pub mod segnet;
#[cfg(test)]
mod test_support;
pub mod visual_odometry;

pub use birdseye::{BevGrid, BevProjector, BevSpec, CellObservation, ObstacleMode};
pub use boundary_score::bf_score;
pub use camera::{GrayImage, Intrinsics};
pub use checkerboard::{
    CheckerboardSpec, CornerParams, GroundCalibration, calibrate_ground_homography,
    checkerboard_corners, refine_corners,
};
pub use components::{Components, Connectivity};
pub use error::{PerceptionError, Result};
pub use homography::{Homography, ReprojectionError, analytic_ground_homography};
pub use icp::global::{
    Registration, RegistrationParams, RunnerUp, planar_hypotheses, points_in_holes,
    register_to_model,
};
pub use icp::holes::{HoleSlide, HoleSlideParams, slide_to_empty_holes};
pub use icp::{
    IcpError, IcpMethod, IcpParams, IcpResult, IcpTarget, RimFit, RimParams,
    hole_frames_from_registration, icp, refine_hole_centre,
};
pub use mask::Mask;
pub use metrics::{Confusion, SegmentationScores};
pub use morphology::{Morphology, StructuringElement};
pub use pointcloud::{backproject_depth, backproject_depth_world, centroid, voxel_downsample};
pub use rena::{
    BoundaryFit, CentreSource, NoRoad, Rena, RenaParams, RenaResult, RoadEstimate, rena,
};
