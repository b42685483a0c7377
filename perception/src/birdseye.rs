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
        Ok(Self {
            spec,
            image_width,
            image_height,
            lookup,
            rays,
        })
    }

    /// The grid geometry and rules.
    pub fn spec(&self) -> &BevSpec {
        &self.spec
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
        match self.spec.obstacles {
            ObstacleMode::Footprint => {
                for (cell, &p) in out.cells.iter_mut().zip(&self.lookup) {
                    *cell = if p == NO_PIXEL {
                        CellObservation::Unknown
                    } else if floor.data[p as usize] == 0 {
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
                    let samples = &rays.samples[r.first as usize..(r.first + r.len) as usize];
                    let k = samples.iter().position(|&p| floor.data[p as usize] == 0);
                    // The first sample in the first obstacle pixel: the near edge of that
                    // pixel's floor footprint, so the obstacle is placed at most that
                    // footprint short of its base (never beyond it).
                    *hit = k.map_or(f64::INFINITY, |k| {
                        f64::from(r.start + k as u32) * rays.step_m
                    });
                    *row = k.map_or(NO_PIXEL, |k| samples[k] / w);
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
                for ((cell, &ray), (&p, &range)) in out
                    .cells
                    .iter_mut()
                    .zip(&rays.cell_ray)
                    .zip(self.lookup.iter().zip(&rays.cell_range_m))
                {
                    *cell = if p == NO_PIXEL || ray == NO_RAY {
                        CellObservation::Unknown
                    } else {
                        let boundary = rays.boundary_m[ray as usize];
                        if range + half < boundary {
                            CellObservation::Free
                        } else if range - half <= boundary {
                            CellObservation::Obstacle
                        } else {
                            CellObservation::Unknown
                        }
                    };
                }
            }
        }
        Ok(())
    }
}

/// The ground rays of [`ObstacleMode::NearestBoundary`]: straight lines from the viewpoint,
/// at azimuths close enough that neighbours are at most half a cell apart at the view
/// range, each sampled every half cell at the pixel its ground point maps to, as far as it
/// stays in the image. A frame's obstacle boundary on a ray is the range of its first
/// non-floor sample; a cell takes the boundary of the ray nearest its centre's azimuth and
/// compares it with its centre's range. A ray that grazes an obstacle's edge takes the
/// hits of the rays beside it into account (see [`BevProjector::project`]).
///
/// The rays are explicit (not chains of cells, each a cell nearer the viewpoint): a chain
/// snaps to cell centres at every step, so its azimuth drifts (by up to 0.7 cells over the
/// range per step, which adds up near the viewpoint), and a chain that drifts past an
/// obstacle's corner sees the floor beside it and then the obstacle's top far behind it.
#[derive(Clone, Debug, Default)]
struct Rays {
    /// Sample spacing along a ray, metres.
    step_m: f64,
    /// Per ray, where its visible samples lie in `samples`.
    spans: Vec<RaySpan>,
    /// Pixel indices of the visible samples, ray after ray.
    samples: Vec<u32>,
    /// Per cell, the ray nearest its centre's azimuth, or [`NO_RAY`].
    cell_ray: Vec<u32>,
    /// Per cell, its centre's distance from the viewpoint, metres.
    cell_range_m: Vec<f64>,
    /// Per ray, the range of the last frame's first non-floor sample (infinite if none).
    first_hit_m: Vec<f64>,
    /// Per ray, the image row of that sample ([`NO_PIXEL`] if none).
    hit_row: Vec<u32>,
    /// Per ray, whether its hit is solid (see [`BevProjector::project`]).
    solid: Vec<bool>,
    /// Per ray that hits, its boundary (see [`BevProjector::project`]); infinite if none.
    boundary_m: Vec<f64>,
    /// Rays in a pixel's width (the median over the rays at their nearest sample).
    rays_per_pixel: usize,
}

/// One ray's visible samples: sample `start + k` (at range `(start + k) * step_m`) is
/// `samples[first + k]` for `k < len`.
#[derive(Clone, Copy, Debug, Default)]
struct RaySpan {
    start: u32,
    first: u32,
    len: u32,
}

impl Rays {
    fn new(
        spec: &BevSpec,
        lookup: &[u32],
        image_width: u32,
        image_height: u32,
        ground_to_pixel: &Homography,
    ) -> Self {
        let v = spec.viewpoint_m;
        let cells = (0..lookup.len()).map(|i| {
            let (ix, iy) = (i % spec.cells_x as usize, i / spec.cells_x as usize);
            spec.cell_center(ix as u32, iy as u32) - v
        });
        let cell_range_m: Vec<f64> = cells.clone().map(|d| d.norm()).collect();
        let azimuths: Vec<f64> = cells.map(|d| d.y.atan2(d.x)).collect();
        // The rays span the azimuths of the seen cells.
        let seen = || (0..lookup.len()).filter(|&i| lookup[i] != NO_PIXEL);
        let lo = seen().map(|i| azimuths[i]).fold(f64::INFINITY, f64::min);
        let hi = seen()
            .map(|i| azimuths[i])
            .fold(f64::NEG_INFINITY, f64::max);
        let max_range = seen().map(|i| cell_range_m[i]).fold(0.0, f64::max) + spec.cell_m;
        if seen().next().is_none() {
            return Self::default();
        }
        let spacing = (0.5 * spec.cell_m / max_range).min(0.01);
        let count = ((hi - lo) / spacing).ceil() as usize + 1;
        let step_m = 0.5 * spec.cell_m;
        let steps = (max_range / step_m).ceil() as u32;
        let (mut spans, mut samples) = (Vec::with_capacity(count), Vec::new());
        for k in 0..count {
            let azimuth = lo + k as f64 * spacing;
            let dir = nalgebra::Vector2::new(azimuth.cos(), azimuth.sin());
            let pixel = |j: u32| {
                let p = v + dir * (f64::from(j) * step_m);
                ground_to_pixel
                    .apply_in_front(&p)
                    .and_then(|q| pixel_index(&q, image_width, image_height))
            };
            // The visible stretch: from the first sample in the image to the last one
            // before it leaves the image again.
            let first = samples.len() as u32;
            let start = (0..steps).find(|&j| pixel(j).is_some()).unwrap_or(steps);
            samples.extend((start..steps).map_while(pixel));
            spans.push(RaySpan {
                start,
                first,
                len: samples.len() as u32 - first,
            });
        }
        // Pixels per ray: the image distance between neighbouring rays at their first
        // visible sample, the median over the rays.
        let image_point = |k: usize, j: u32| {
            let azimuth = lo + k as f64 * spacing;
            let p =
                v + nalgebra::Vector2::new(azimuth.cos(), azimuth.sin()) * (f64::from(j) * step_m);
            ground_to_pixel.apply_in_front(&p)
        };
        let mut gaps: Vec<f64> = (1..count)
            .filter(|&k| spans[k].len > 0)
            .filter_map(|k| {
                let j = spans[k].start;
                Some((image_point(k, j)? - image_point(k - 1, j)?).norm())
            })
            .collect();
        gaps.sort_by(f64::total_cmp);
        let pixels_per_ray = gaps.get(gaps.len() / 2).copied().unwrap_or(0.0);
        let rays_per_pixel = if pixels_per_ray.is_finite() && pixels_per_ray > 0.0 {
            (1.0 / pixels_per_ray).ceil().min(count as f64) as usize
        } else {
            0
        };
        let cell_ray = (0..lookup.len())
            .map(|i| {
                let k = ((azimuths[i] - lo) / spacing).round();
                if lookup[i] == NO_PIXEL || !(0.0..count as f64).contains(&k) {
                    NO_RAY
                } else {
                    k as u32
                }
            })
            .collect();
        Self {
            step_m,
            first_hit_m: vec![f64::INFINITY; spans.len()],
            hit_row: vec![NO_PIXEL; spans.len()],
            solid: vec![false; spans.len()],
            boundary_m: vec![f64::INFINITY; spans.len()],
            rays_per_pixel,
            spans,
            samples,
            cell_ray,
            cell_range_m,
        }
    }
}

/// Index of the pixel containing `p` (pixel (i, j) covers [i, i+1) x [j, j+1)).
fn pixel_index(p: &Point2<f64>, width: u32, height: u32) -> Option<u32> {
    let inside = p.x >= 0.0 && p.y >= 0.0 && p.x < f64::from(width) && p.y < f64::from(height);
    inside.then(|| p.y.floor() as u32 * width + p.x.floor() as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::robot_camera;

    /// A mask that is 1 where the pixel centre's ground point satisfies `floor`.
    fn mask_of(h: &Homography, w: u32, ht: u32, floor: impl Fn(&Point2<f64>) -> bool) -> Mask {
        let inv = h.inverse().expect("invertible");
        Mask::from_fn(w, ht, |i, j| {
            let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
            inv.apply_in_front(&p).is_some_and(|g| floor(&g))
        })
    }

    fn spec(obstacles: ObstacleMode) -> BevSpec {
        BevSpec {
            max_range_m: 3.0,
            obstacles,
            ..BevSpec::default()
        }
    }

    #[test]
    fn a_floor_rectangle_lands_in_its_cells() {
        // 160x120, 1.2 rad, 0.5 m high, pitched 0.5 rad: the floor is visible from 0.34 m.
        let (_, _, h) = robot_camera(160, 120);
        let rect = |g: &Point2<f64>| (0.8..1.6).contains(&g.x) && (-0.3..0.3).contains(&g.y);
        let mask = mask_of(&h, 160, 120, rect);
        let mut projector =
            BevProjector::new(spec(ObstacleMode::Footprint), 160, 120, &h).expect("valid");
        let mut grid = projector.new_grid();
        projector.project(&mask, &mut grid).expect("sizes agree");
        // Pixel footprints at 1.6 m: about 5 cm along the ray, 1.5 cm across.
        let (mx, my) = (0.05, 0.03);
        let (mut checked_free, mut checked_obstacle) = (0, 0);
        for iy in 0..200 {
            for ix in 0..200 {
                let c = grid.spec.cell_center(ix, iy);
                let cell = grid.get(ix, iy).expect("inside");
                let inner =
                    (0.8 + mx..1.6 - mx).contains(&c.x) && (-0.3 + my..0.3 - my).contains(&c.y);
                let outer = c.x < 0.8 - mx || c.x > 1.6 + mx || c.y.abs() > 0.3 + my;
                if inner {
                    assert_eq!(cell, CellObservation::Free, "cell at {c}");
                    checked_free += 1;
                } else if outer && cell != CellObservation::Unknown {
                    assert_eq!(cell, CellObservation::Obstacle, "cell at {c}");
                    checked_obstacle += 1;
                }
                if c.x < 0.3 || c.coords.norm() > 3.0 || (c.x < 1.0 && c.y.abs() > 1.0) {
                    assert_eq!(cell, CellObservation::Unknown, "unseen cell at {c}");
                }
            }
        }
        assert!(checked_free > 900 && checked_obstacle > 5000);
        // The free area matches the rectangle's 0.48 m^2 (1200 cells) to a few percent.
        let free = grid.count(CellObservation::Free) as f64;
        assert!((free - 1200.0).abs() < 60.0, "free cells {free}");
    }

    #[test]
    fn nearest_boundary_mode_hides_what_lies_beyond_an_obstacle() {
        // Floor up to a wall base at x = 1.2 m, wall pixels above it, but a floor patch at
        // x in [2.0, 2.5) visible (say over a low obstacle).
        let (_, _, h) = robot_camera(160, 120);
        let floor = |g: &Point2<f64>| g.x < 1.2 || (2.0..2.5).contains(&g.x);
        let mask = mask_of(&h, 160, 120, floor);
        let mut footprint =
            BevProjector::new(spec(ObstacleMode::Footprint), 160, 120, &h).expect("valid");
        let mut boundary =
            BevProjector::new(spec(ObstacleMode::NearestBoundary), 160, 120, &h).expect("valid");
        let (mut a, mut b) = (footprint.new_grid(), boundary.new_grid());
        footprint.project(&mask, &mut a).expect("ok");
        boundary.project(&mask, &mut b).expect("ok");
        let at = |g: &BevGrid, x: f64, y: f64| {
            let (ix, iy) = g.spec.cell_of(&Point2::new(x, y)).expect("in grid");
            g.get(ix, iy).expect("in grid")
        };
        for y in [-0.3, 0.0, 0.25] {
            assert_eq!(at(&a, 1.0, y), CellObservation::Free);
            assert_eq!(at(&b, 1.0, y), CellObservation::Free);
            assert_eq!(at(&a, 1.6, y), CellObservation::Obstacle);
            assert_eq!(at(&b, 1.6, y), CellObservation::Unknown);
            assert_eq!(at(&a, 2.25, y), CellObservation::Free);
            assert_eq!(at(&b, 2.25, y), CellObservation::Unknown);
        }
        // The boundary band: obstacle cells only just beyond x = 1.2 m.
        let obstacle_x: Vec<f64> = (0..200)
            .flat_map(|iy| (0..200).map(move |ix| (ix, iy)))
            .filter(|&(ix, iy)| b.get(ix, iy) == Some(CellObservation::Obstacle))
            .map(|(ix, iy)| b.spec.cell_center(ix, iy).x)
            .collect();
        assert!(!obstacle_x.is_empty());
        assert!(
            obstacle_x.iter().all(|&x| (1.15..1.3).contains(&x)),
            "{obstacle_x:?}"
        );
    }

    /// The mask of a `160 x 120`, 90-degree camera 0.2 m above the floor at `(0.12, 0)`,
    /// tilted down 30 degrees (the rover's), looking at the floor and at `boxes`
    /// (`[x0, y0, x1, y1, height]`, vertical boxes on the floor): 1 where a pixel centre's
    /// ray meets the floor before any box.
    fn rover_view(boxes: &[[f64; 5]]) -> (Mask, Homography) {
        use crate::test_support::floor_camera;
        let k = crate::Intrinsics::from_fov(160, 120, 90_f64.to_radians()).expect("valid");
        let world_from_camera = floor_camera(
            nalgebra::Vector3::new(0.12, 0.0, 0.2),
            0.0,
            30_f64.to_radians(),
        );
        let h = crate::analytic_ground_homography(&k.k_matrix(), &world_from_camera.inverse())
            .expect("above the floor");
        let k_inv = k.k_matrix().try_inverse().expect("invertible");
        let origin = world_from_camera.translation.vector;
        let mask = Mask::from_fn(160, 120, |i, j| {
            let pixel = nalgebra::Vector3::new(f64::from(i) + 0.5, f64::from(j) + 0.5, 1.0);
            let d = world_from_camera.rotation * (k_inv * pixel);
            if d.z >= 0.0 {
                return false;
            }
            let t_floor = -origin.z / d.z;
            !boxes.iter().any(|b| {
                // Slabs: the ray's parameter interval inside the box.
                let (mut lo, mut hi) = (0.0_f64, t_floor);
                for (axis, (min, max)) in [(0, (b[0], b[2])), (1, (b[1], b[3])), (2, (0.0, b[4]))] {
                    if d[axis].abs() < 1e-12 {
                        if origin[axis] < min || origin[axis] > max {
                            return false;
                        }
                        continue;
                    }
                    let (t0, t1) = (
                        (min - origin[axis]) / d[axis],
                        (max - origin[axis]) / d[axis],
                    );
                    lo = lo.max(t0.min(t1));
                    hi = hi.min(t0.max(t1));
                }
                lo <= hi
            })
        });
        (mask, h)
    }

    #[test]
    fn nearest_boundary_marks_the_base_of_a_tall_box_not_its_overhanging_top() {
        // Boxes taller than the camera, ahead and off to the sides of the view, where a
        // camera tilted down sees vertical edges lean outwards by many columns: every
        // obstacle cell must lie on a box's footprint (within two cells), none behind it.
        let layouts: [&[[f64; 5]]; 4] = [
            &[[0.6, 0.2, 0.8, 0.4, 0.3], [0.9, -0.5, 1.1, -0.25, 0.3]],
            &[[0.5, -0.1, 0.7, 0.1, 0.3], [1.2, 0.3, 1.4, 0.6, 0.3]],
            &[[0.7, -0.35, 0.8, -0.15, 0.4], [0.7, 0.15, 0.8, 0.35, 0.4]],
            &[[0.45, 0.3, 0.6, 0.45, 0.3], [1.3, -0.2, 1.45, 0.0, 0.3]],
        ];
        let mut phantoms = 0;
        for boxes in layouts {
            let (mask, h) = rover_view(boxes);
            let spec = BevSpec {
                cells_x: 100,
                cells_y: 200,
                origin_m: Point2::new(0.0, -2.0),
                max_range_m: 2.0,
                obstacles: ObstacleMode::NearestBoundary,
                viewpoint_m: Point2::new(0.12, 0.0),
                ..BevSpec::default()
            };
            let mut projector = BevProjector::new(spec, 160, 120, &h).expect("valid");
            let mut grid = projector.new_grid();
            projector.project(&mask, &mut grid).expect("sizes agree");
            let near_box = |c: &Point2<f64>, margin: f64| {
                boxes.iter().any(|b| {
                    (b[0] - margin..=b[2] + margin).contains(&c.x)
                        && (b[1] - margin..=b[3] + margin).contains(&c.y)
                })
            };
            let mut on_boxes = 0;
            for iy in 0..spec.cells_y {
                for ix in 0..spec.cells_x {
                    let c = spec.cell_center(ix, iy);
                    match grid.get(ix, iy).expect("inside") {
                        CellObservation::Obstacle => {
                            assert!(near_box(&c, 0.04), "phantom obstacle at {c}");
                            on_boxes += 1;
                        }
                        CellObservation::Free => {
                            assert!(!near_box(&c, -0.02), "free inside a box at {c}")
                        }
                        CellObservation::Unknown => {}
                    }
                }
            }
            assert!(
                on_boxes > 10,
                "the boxes' near faces are seen: {on_boxes} cells"
            );
            // The old rule, the first non-floor pixel of each image column, puts the tops'
            // overhang far behind the boxes: the scene does exercise the difference.
            let inv = h.inverse().expect("invertible");
            phantoms += (0..160u32)
                .filter_map(|u| (0..120u32).rev().find(|&v| !mask.get(u, v)).map(|v| (u, v)))
                .filter_map(|(u, v)| {
                    inv.apply_in_front(&Point2::new(f64::from(u) + 0.5, f64::from(v) + 0.5))
                })
                .filter(|g| g.coords.norm() < 2.0 && !near_box(g, 0.1))
                .count();
        }
        assert!(phantoms > 20, "column boundaries off the boxes: {phantoms}");
    }

    #[test]
    fn projection_reuses_buffers_and_checks_sizes() {
        let (_, _, h) = robot_camera(160, 120);
        let mut projector = BevProjector::new(BevSpec::default(), 160, 120, &h).expect("valid");
        let mut grid = projector.new_grid();
        let ptr = grid.cells.as_ptr();
        let mask = Mask::new(160, 120);
        projector.project(&mask, &mut grid).expect("ok");
        projector.project(&mask, &mut grid).expect("ok");
        assert_eq!(grid.cells.as_ptr(), ptr);
        assert!(projector.project(&Mask::new(80, 60), &mut grid).is_err());
        assert!(projector.sampled_pixel(100, 100).is_some());
        assert!(
            projector.sampled_pixel(0, 0).is_none(),
            "behind the image bottom"
        );
        let bad = BevSpec {
            cell_m: 0.0,
            ..BevSpec::default()
        };
        assert!(BevProjector::new(bad, 160, 120, &h).is_err());
    }
}
