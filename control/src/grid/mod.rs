//! Occupancy grid, exact distance transform and inflated cost grid (the papers' "risk areas").
//!
//! Inputs: per-cell occupancy observations (for example a bird's-eye projection of the
//! segmentation mask, one probability per cell) or obstacles set directly.
//! Outputs: a [`GridMap`] of fused log-odds, and a [`CostGrid`] that holds, per cell, the
//! distance to the nearest obstacle and a `u8` traversal cost.
//!
//! Frames: the grid lies in the world XY plane (Z up). `origin_m` is the world position of
//! the outer corner of cell (0, 0); cell `(ix, iy)` covers
//! `[origin + ix * res, origin + (ix + 1) * res)` along x and likewise along y; row-major
//! storage, index `iy * width + ix`. Binary-SegNet Section 4.4 plans on 200 x 200 cells.
//!
//! Costs follow ROS `costmap_2d`'s inflation layer: [`LETHAL_COST`] on obstacle cells,
//! [`INSCRIBED_COST`] where the robot's centre would put its disc into an obstacle, and a
//! cost decaying as `252 * exp(-k (d - r))` out to the inflation radius: the "additional
//! risk areas around obstacles" of Binary-SegNet Figure 11. This module does not ray-cast
//! sensor beams (the observation arrives already projected onto the grid).

mod costs;
mod distance;
mod geometry;
mod occupancy;
#[cfg(test)]
mod tests;

pub use costs::*;
pub use distance::*;
pub use geometry::*;
pub use occupancy::*;

/// Cost of a cell that holds an obstacle.
pub const LETHAL_COST: u8 = 254;
/// Cost of a cell closer to an obstacle than the robot radius: the robot's centre must not
/// enter it.
pub const INSCRIBED_COST: u8 = 253;
/// Largest cost of a cell the robot's centre may enter (the start of the decaying band).
pub const MAX_SAFETY_COST: u8 = 252;
