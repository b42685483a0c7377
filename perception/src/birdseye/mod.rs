//! Bird's-eye view: a floor mask projected onto a metric ground grid.
//!
//! Input: a [`Mask`] (1 = floor) from a camera whose ground homography (ground -> pixels,
//! [`crate::homography`]) is known. Output: a [`BevGrid`] of per-cell observations, free,
//! obstacle or unknown, for the planner (IRDC-Net Fig. 18-19, Binary-SegNet Fig. 10-11, which
//! plans on a 200 x 200 grid).
//!
//! Grid: cells_x x cells_y square cells of side `cell_m` on the ground plane (robot base frame
//! for a robot-centred map: x forward, y left), cell (ix, iy) covering
//! `origin_m + [ix, ix + 1) x [iy, iy + 1) * cell_m`, stored at `iy * cells_x + ix`.
//!
//! Each cell samples the mask at the pixel its centre maps to (nearest pixel; one sample
//! per cell). A cell is unknown when that pixel is outside the image, the centre is behind
//! the camera or farther than `max_range_m` from the ground origin. The cell -> pixel table
//! is built once per camera in [`BevProjector::new`]; [`BevProjector::project`] only reads
//! it and allocates nothing.
//!
//! Obstacles: the mask says only "floor / not floor", and the homography is exact only for
//! points on the floor, so a non-floor pixel is placed as if it lay on the floor. An
//! obstacle's pixels therefore project to a "shadow" that starts at its true footprint, the
//! first non-floor pixel of each image column counted from the bottom (the obstacle boundary
//! of the papers), and stretches away from the camera. [`ObstacleMode::Footprint`] keeps that
//! shadow; [`ObstacleMode::NearestBoundary`] marks only the nearest non-floor cell along each
//! ground ray from the camera's foot ([`BevSpec::viewpoint_m`]) as obstacle and the ray
//! beyond it unknown (occluded).
//!
//! Why rays and not image columns: the ground rays from the camera's foot are the images of
//! the vertical planes through the camera, so the first non-floor sample along one is the
//! base of whatever vertical obstacle stands in that plane. Image columns are not vertical
//! planes once the camera is tilted: vertical edges converge towards a vanishing point
//! below the image, so an obstacle's top overhangs its base in the image, and a column just
//! outside the base meets the overhanging top first. Its "boundary" then projects far
//! behind the obstacle. With a 90-degree lens tilted down 30 degrees, the top of a 0.3 m box
//! at the image's side overhangs its base by about 25 columns, and those phantom obstacles
//! closed the free gaps of `mr_scenario2.ron` in 4 runs of 50.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::error::{PerceptionError, Result};
use crate::homography::Homography;
use crate::mask::Mask;

mod rays;
use rays::Rays;

/// What one grid cell is believed to hold.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum CellObservation {
    /// Not seen this frame.
    #[default]
    Unknown = 0,
    /// Floor.
    Free = 1,
    /// Not floor.
    Obstacle = 2,
}

/// How non-floor pixels become obstacle cells (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ObstacleMode {
    /// Every non-floor pixel marks its floor-plane cell an obstacle.
    #[default]
    Footprint,
    /// Only the nearest non-floor cell along each ground ray from the viewpoint is an
    /// obstacle; the ray beyond it is unknown.
    NearestBoundary,
}

/// Size, placement and rules of the bird's-eye grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BevSpec {
    /// Cells along ground x (200 in Binary-SegNet).
    pub cells_x: u32,
    /// Cells along ground y.
    pub cells_y: u32,
    /// Side of one cell in metres (e.g. 0.02).
    pub cell_m: f64,
    /// Ground coordinates of the grid's minimum corner, metres.
    pub origin_m: Point2<f64>,
    /// Cells whose centre is farther than this from the ground origin are unknown, metres
    /// (e.g. 3.0; may be infinite).
    pub max_range_m: f64,
    /// How obstacles are marked.
    pub obstacles: ObstacleMode,
    /// The camera's foot (the ground point below its centre) in grid coordinates, metres:
    /// where the rays of [`ObstacleMode::NearestBoundary`] start.
    pub viewpoint_m: Point2<f64>,
}

impl Default for BevSpec {
    /// 200 x 200 cells of 2 cm: 4 m ahead of the ground origin, 2 m to either side.
    fn default() -> Self {
        Self {
            cells_x: 200,
            cells_y: 200,
            cell_m: 0.02,
            origin_m: Point2::new(0.0, -2.0),
            max_range_m: 4.0,
            obstacles: ObstacleMode::Footprint,
            viewpoint_m: Point2::origin(),
        }
    }
}

impl BevSpec {
    /// Checks sizes, cell side and range.
    pub fn validate(&self) -> Result<()> {
        if self.cells_x == 0 || self.cells_y == 0 {
            return Err(PerceptionError::InvalidParameter(format!(
                "BEV grid {}x{} has a zero side",
                self.cells_x, self.cells_y
            )));
        }
        if !(self.cell_m.is_finite() && self.cell_m > 0.0) {
            return Err(PerceptionError::InvalidParameter(format!(
                "BEV cell_m {} must be positive",
                self.cell_m
            )));
        }
        if !(self.origin_m.x.is_finite() && self.origin_m.y.is_finite()) {
            return Err(PerceptionError::NonFinite("BEV origin_m".into()));
        }
        if !(self.viewpoint_m.x.is_finite() && self.viewpoint_m.y.is_finite()) {
            return Err(PerceptionError::NonFinite("BEV viewpoint_m".into()));
        }
        if self.max_range_m.is_nan() || self.max_range_m <= 0.0 {
            return Err(PerceptionError::InvalidParameter(format!(
                "BEV max_range_m {} must be positive",
                self.max_range_m
            )));
        }
        Ok(())
    }

    /// Number of cells.
    pub fn cell_count(&self) -> usize {
        self.cells_x as usize * self.cells_y as usize
    }

    /// Ground coordinates of the centre of cell (ix, iy), metres.
    pub fn cell_center(&self, ix: u32, iy: u32) -> Point2<f64> {
        self.origin_m
            + nalgebra::Vector2::new(f64::from(ix) + 0.5, f64::from(iy) + 0.5) * self.cell_m
    }

    /// The cell containing ground point `p`, or `None` outside the grid.
    pub fn cell_of(&self, p: &Point2<f64>) -> Option<(u32, u32)> {
        let ix = ((p.x - self.origin_m.x) / self.cell_m).floor();
        let iy = ((p.y - self.origin_m.y) / self.cell_m).floor();
        let inside =
            ix >= 0.0 && iy >= 0.0 && ix < f64::from(self.cells_x) && iy < f64::from(self.cells_y);
        inside.then_some((ix as u32, iy as u32))
    }
}

/// One frame's bird's-eye observations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BevGrid {
    /// The grid's geometry.
    pub spec: BevSpec,
    /// `cells_x * cells_y` observations, index `iy * cells_x + ix`.
    pub cells: Vec<CellObservation>,
}

impl BevGrid {
    /// An all-unknown grid.
    pub fn new(spec: BevSpec) -> Self {
        Self {
            spec,
            cells: vec![CellObservation::Unknown; spec.cell_count()],
        }
    }

    /// Observation of cell (ix, iy), or `None` outside the grid.
    pub fn get(&self, ix: u32, iy: u32) -> Option<CellObservation> {
        (ix < self.spec.cells_x && iy < self.spec.cells_y)
            .then(|| self.cells[iy as usize * self.spec.cells_x as usize + ix as usize])
    }

    /// Number of cells holding `observation`.
    pub fn count(&self, observation: CellObservation) -> usize {
        self.cells.iter().filter(|&&c| c == observation).count()
    }
}

/// Marks a cell that maps to no pixel.
const NO_PIXEL: u32 = u32::MAX;
/// Marks a cell on no ray.
const NO_RAY: u32 = u32::MAX;

/// Projects masks from one fixed camera into a bird's-eye grid.
#[derive(Clone, Debug)]
pub struct BevProjector {
    spec: BevSpec,
    image_width: u32,
    image_height: u32,
    /// Per cell, the index of the pixel its centre maps to, or [`NO_PIXEL`].
    lookup: Vec<u32>,
    /// The rays of [`ObstacleMode::NearestBoundary`].
    rays: Rays,
    /// The cells [`BevProjector::project`] can mark other than unknown, in increasing
    /// order: those with a pixel (and, for [`ObstacleMode::NearestBoundary`], a ray).
    visible: Vec<u32>,
    /// See [`BevProjector::with_overhang_m`].
    overhang_m: f64,
}

impl BevProjector {
    /// Builds the cell -> pixel table for an `image_width x image_height` camera whose
    /// ground homography (ground metres -> pixels, `w > 0` in front, as
    /// [`crate::analytic_ground_homography`] and [`Homography::estimate`] give) is
    /// `ground_to_pixel`.
    pub fn new(
        spec: BevSpec,
        image_width: u32,
        image_height: u32,
        ground_to_pixel: &Homography,
    ) -> Result<Self> {
        spec.validate()?;
        if image_width == 0 || image_height == 0 {
            return Err(PerceptionError::InvalidParameter(format!(
                "image size {image_width}x{image_height} has a zero side"
            )));
        }
        let mut lookup = Vec::with_capacity(spec.cell_count());
        for iy in 0..spec.cells_y {
            for ix in 0..spec.cells_x {
                let centre = spec.cell_center(ix, iy);
                let pixel = (centre.coords.norm() <= spec.max_range_m)
                    .then(|| ground_to_pixel.apply_in_front(&centre))
                    .flatten()
                    .and_then(|p| pixel_index(&p, image_width, image_height));
                lookup.push(pixel.unwrap_or(NO_PIXEL));
            }
        }
        let rays = Rays::new(&spec, &lookup, image_width, image_height, ground_to_pixel);
        let visible = (0..lookup.len())
            .filter(|&i| {
                lookup[i] != NO_PIXEL
                    && (spec.obstacles == ObstacleMode::Footprint || rays.cell_ray[i] != NO_RAY)
            })
            .map(|i| i as u32)
            .collect();
        Ok(Self {
            spec,
            image_width,
            image_height,
            lookup,
            rays,
            visible,
            overhang_m: 0.0,
        })
    }

    /// With [`ObstacleMode::NearestBoundary`], each ray's obstacle boundary is extended
    /// `overhang_m` towards the camera: the cells within that distance in front of it are
    /// obstacles, not free. The boundary is where the floor ends in the image, which for
    /// an obstacle whose widest part overhangs its floor contact (a ball, a capsule lying
    /// down) is the ground point behind the overhang that the silhouette's lower edge
    /// projects to: the floor under the overhang is hidden, so the overhang itself is
    /// never seen on the floor. A conservative rule, not a measurement: 0 (the default)
    /// places obstacles at the boundary. Fails on a negative or non-finite distance.
    pub fn with_overhang_m(mut self, overhang_m: f64) -> Result<Self> {
        if !(overhang_m.is_finite() && overhang_m >= 0.0) {
            return Err(PerceptionError::InvalidParameter(format!(
                "overhang {overhang_m} m must be finite and not negative"
            )));
        }
        self.overhang_m = overhang_m;
        Ok(self)
    }

    /// The grid geometry and rules.
    pub fn spec(&self) -> &BevSpec {
        &self.spec
    }

    /// The indices of the cells [`BevProjector::project`] can observe (every other cell
    /// is always [`CellObservation::Unknown`]), in increasing order.
    pub fn visible_cells(&self) -> &[u32] {
        &self.visible
    }

    /// A grid of the right size for [`BevProjector::project`].
    pub fn new_grid(&self) -> BevGrid {
        BevGrid::new(self.spec)
    }

    /// Per cell, the image pixel index (`v * width + u`) it samples, or `None` where the
    /// cell is never seen.
    pub fn sampled_pixel(&self, ix: u32, iy: u32) -> Option<u32> {
        let i = iy as usize * self.spec.cells_x as usize + ix as usize;
        self.lookup.get(i).copied().filter(|&p| p != NO_PIXEL)
    }

    /// Writes the observations of `floor` (1 = floor) into `out`, reusing its buffer.
    pub fn project(&mut self, floor: &Mask, out: &mut BevGrid) -> Result<()> {
        floor.check_size()?;
        if (floor.width, floor.height) != (self.image_width, self.image_height) {
            return Err(PerceptionError::SizeMismatch {
                what: "floor mask vs BEV projector camera".into(),
                left_width: floor.width,
                left_height: floor.height,
                right_width: self.image_width,
                right_height: self.image_height,
            });
        }
        out.spec = self.spec;
        out.cells
            .resize(self.spec.cell_count(), CellObservation::Unknown);
        // Cells out of view stay unknown; only the visible ones are looked at.
        out.cells.fill(CellObservation::Unknown);
        match self.spec.obstacles {
            ObstacleMode::Footprint => {
                for &i in &self.visible {
                    let p = self.lookup[i as usize];
                    out.cells[i as usize] = if floor.data[p as usize] == 0 {
                        CellObservation::Obstacle
                    } else {
                        CellObservation::Free
                    };
                }
            }
            ObstacleMode::NearestBoundary => {
                let w = self.image_width;
                let rays = &mut self.rays;
                for ((r, hit), row) in rays
                    .spans
                    .iter()
                    .zip(&mut rays.first_hit_m)
                    .zip(&mut rays.hit_row)
                {
                    // The first non-floor sample is the first sample of the first run
                    // whose pixel is not floor (a run's samples share its pixel).
                    let runs = r.first as usize..(r.first + r.len) as usize;
                    let pixels = &rays.run_pixel[runs.clone()];
                    let run = pixels.iter().position(|&p| floor.data[p as usize] == 0);
                    let k = run.map(|i| rays.run_start[runs.start + i] as usize);
                    // The first sample in the first obstacle pixel: the near edge of that
                    // pixel's floor footprint, so the obstacle is placed at most that
                    // footprint short of its base (never beyond it).
                    *hit = k.map_or(f64::INFINITY, |k| {
                        f64::from(r.start + k as u32) * rays.step_m
                    });
                    *row = run.map_or(NO_PIXEL, |i| pixels[i] / w);
                }
                // A ray samples the pixel nearest its image, up to half a pixel off, so one
                // that grazes an obstacle's silhouette edge (itself the image of a vertical
                // line, so along the ray) can miss the obstacle's base and meet its upper
                // part, which projects far behind it. A hit is solid when every ray within a
                // pixel of it hits within two image rows of it (inside an obstacle's
                // silhouette, away from its edges); a ray that hits takes the nearest of its
                // own hit and those of the nearest solid rays on either side within two
                // pixels (the nearest, so a face seen at a slant, whose range changes fast
                // from ray to ray, is not pulled towards the camera by more than that). A ray
                // that meets no obstacle keeps its clear view.
                let (m, n) = (rays.rays_per_pixel, 2 * rays.rays_per_pixel);
                let count = rays.spans.len();
                let around =
                    |k: usize, reach: usize| k.saturating_sub(reach)..(k + reach + 1).min(count);
                for k in 0..count {
                    let row = rays.hit_row[k];
                    rays.solid[k] = row != NO_PIXEL
                        && around(k, m).all(|j| {
                            rays.hit_row[j] != NO_PIXEL && rays.hit_row[j].abs_diff(row) <= 2
                        });
                }
                for k in 0..count {
                    let own = rays.first_hit_m[k];
                    rays.boundary_m[k] = if own.is_finite() {
                        let below = (k.saturating_sub(n)..k).rev().find(|&j| rays.solid[j]);
                        let above = (k + 1..(k + n + 1).min(count)).find(|&j| rays.solid[j]);
                        [below, above]
                            .into_iter()
                            .flatten()
                            .map(|j| rays.first_hit_m[j])
                            .fold(own, f64::min)
                    } else {
                        f64::INFINITY
                    };
                }
                let half = 0.5 * self.spec.cell_m;
                for &i in &self.visible {
                    let i = i as usize;
                    let (ray, range) = (rays.cell_ray[i], rays.cell_range_m[i]);
                    let boundary = rays.boundary_m[ray as usize];
                    out.cells[i] = if range + half < boundary - self.overhang_m {
                        CellObservation::Free
                    } else if range - half <= boundary {
                        CellObservation::Obstacle
                    } else {
                        CellObservation::Unknown
                    };
                }
            }
        }
        Ok(())
    }
}

/// Index of the pixel containing `p` (pixel (i, j) covers [i, i+1) x [j, j+1)).
fn pixel_index(p: &Point2<f64>, width: u32, height: u32) -> Option<u32> {
    let inside = p.x >= 0.0 && p.y >= 0.0 && p.x < f64::from(width) && p.y < f64::from(height);
    inside.then(|| p.y.floor() as u32 * width + p.x.floor() as u32)
}

#[cfg(test)]
mod tests;
