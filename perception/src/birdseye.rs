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
//! shadow; [`ObstacleMode::NearestBoundary`] marks only the boundary pixel of each column as
//! obstacle and everything beyond it unknown (occluded).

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
    /// Only the nearest non-floor pixel of each image column is an obstacle; the column
    /// beyond it is unknown.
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

/// Projects masks from one fixed camera into a bird's-eye grid.
#[derive(Clone, Debug)]
pub struct BevProjector {
    spec: BevSpec,
    image_width: u32,
    image_height: u32,
    /// Per cell, the index of the pixel its centre maps to, or [`NO_PIXEL`].
    lookup: Vec<u32>,
    /// Per image column, the row of the nearest non-floor pixel, or [`NO_PIXEL`].
    boundary_row: Vec<u32>,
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
        Ok(Self {
            spec,
            image_width,
            image_height,
            lookup,
            boundary_row: vec![NO_PIXEL; image_width as usize],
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
                self.find_boundaries(floor);
                let w = self.image_width;
                for (cell, &p) in out.cells.iter_mut().zip(&self.lookup) {
                    *cell = if p == NO_PIXEL {
                        CellObservation::Unknown
                    } else {
                        let (u, v) = (p % w, p / w);
                        let b = self.boundary_row[u as usize];
                        match (b == NO_PIXEL || v > b, v == b) {
                            (true, _) => CellObservation::Free,
                            (false, true) => CellObservation::Obstacle,
                            (false, false) => CellObservation::Unknown,
                        }
                    };
                }
            }
        }
        Ok(())
    }

    /// Per column, the first non-floor row scanning up from the bottom of the image.
    fn find_boundaries(&mut self, floor: &Mask) {
        let w = self.image_width as usize;
        self.boundary_row.clear();
        self.boundary_row.resize(w, NO_PIXEL);
        for v in (0..self.image_height as usize).rev() {
            let row = &floor.data[v * w..(v + 1) * w];
            for (b, &m) in self.boundary_row.iter_mut().zip(row) {
                if *b == NO_PIXEL && m == 0 {
                    *b = v as u32;
                }
            }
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
