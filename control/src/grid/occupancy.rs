//! The occupancy grid: fused log-odds per cell.
//!
//! Why `GridMap::decay_unseen` exists: obstacle cells that leave the camera's view before a
//! moving obstacle vacates them are never observed free again, so without it they stay for
//! the rest of the run (in `mr_moving_obstacle` seed 1, 6 cells were left in the
//! intersection at the end, and six runs drove a loop there after the walker passed). With
//! a 2 s time constant a certain obstacle unseen turns free after about 3.5 s. It is off by
//! default, as in nav2's obstacle layer, because static obstacles out of view fade too and
//! are remapped when seen again (docs/logs/2026-12-navigation-tuning.md).

use serde::{Deserialize, Serialize};

use super::*;

/// Tuning of occupancy fusion in [`GridMap`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OccupancyParams {
    /// A cell counts as occupied above this probability (default 0.65).
    pub occupied_probability: f32,
    /// Lower clamp on a cell's log-odds (default -2.0, as OctoMap), so a cell seen free many
    /// times still turns occupied after a few hits (a dynamic obstacle).
    pub min_log_odds: f32,
    /// Upper clamp on a cell's log-odds (default 3.5, as OctoMap).
    pub max_log_odds: f32,
    /// One observation's probability is clamped to `[1 - p, p]` (default 0.9) so a single
    /// frame adds at most `logit(p)` (2.2) and never an infinite amount.
    pub max_observation_probability: f32,
}

impl Default for OccupancyParams {
    fn default() -> Self {
        Self {
            occupied_probability: 0.65,
            min_log_odds: -2.0,
            max_log_odds: 3.5,
            max_observation_probability: 0.9,
        }
    }
}

/// Raw serialized form of [`GridMap`], validated on the way in.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GridMapData {
    geometry: GridGeometry,
    params: OccupancyParams,
    log_odds: Vec<f32>,
}

/// A 2D occupancy grid storing the log-odds of occupancy per cell (`0` = unknown, p = 0.5).
///
/// Unknown cells count as free (optimistic planning in an unexplored room); obstacles are
/// the cells whose probability exceeds [`OccupancyParams::occupied_probability`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GridMapData")]
pub struct GridMap {
    geometry: GridGeometry,
    /// Fusion tuning.
    pub params: OccupancyParams,
    log_odds: Vec<f32>,
}

impl TryFrom<GridMapData> for GridMap {
    type Error = GridError;
    fn try_from(data: GridMapData) -> Result<Self, GridError> {
        let g = data.geometry;
        let geometry = GridGeometry::new(g.origin_m, g.resolution_m, g.width, g.height)?;
        if data.log_odds.len() != geometry.len() {
            return Err(GridError::Cells {
                expected: geometry.len(),
                actual: data.log_odds.len(),
            });
        }
        Ok(Self {
            geometry,
            params: data.params,
            log_odds: data.log_odds,
        })
    }
}

impl GridMap {
    /// An all-unknown grid.
    pub fn new(
        origin_m: [f64; 2],
        resolution_m: f64,
        width: usize,
        height: usize,
    ) -> Result<Self, GridError> {
        let geometry = GridGeometry::new(origin_m, resolution_m, width, height)?;
        Ok(Self {
            geometry,
            params: OccupancyParams::default(),
            log_odds: vec![0.0; geometry.len()],
        })
    }

    /// Placement and size.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// The cell containing a world point (see [`GridGeometry::world_to_cell`]).
    pub fn world_to_cell(&self, point_m: [f64; 2]) -> Option<Cell> {
        self.geometry.world_to_cell(point_m)
    }

    /// World xy of a cell's centre (see [`GridGeometry::cell_to_world`]).
    pub fn cell_to_world(&self, cell: Cell) -> [f64; 2] {
        self.geometry.cell_to_world(cell)
    }

    /// Probability of occupancy of a cell; 0.5 outside the grid (unknown).
    pub fn probability(&self, cell: Cell) -> f32 {
        if !self.geometry.contains(cell) {
            return 0.5;
        }
        let l = self.log_odds[self.geometry.index(cell)];
        1.0 / (1.0 + (-l).exp())
    }

    /// Whether the cell at a row-major index is an obstacle.
    pub(super) fn occupied_at(&self, index: usize) -> bool {
        self.log_odds[index] > self.occupied_log_odds()
    }

    /// The log-odds above which a cell is an obstacle.
    pub(super) fn occupied_log_odds(&self) -> f32 {
        let p = self.params.occupied_probability.clamp(1e-6, 1.0 - 1e-6);
        (p / (1.0 - p)).ln()
    }

    /// Log-odds per cell, row-major.
    pub(super) fn log_odds(&self) -> &[f32] {
        &self.log_odds
    }

    /// Whether a cell is an obstacle (false outside the grid).
    pub fn is_occupied(&self, cell: Cell) -> bool {
        self.geometry.contains(cell) && self.occupied_at(self.geometry.index(cell))
    }

    /// Whether a cell is inside the grid and not an obstacle (unknown counts as free).
    pub fn is_free(&self, cell: Cell) -> bool {
        self.geometry.contains(cell) && !self.occupied_at(self.geometry.index(cell))
    }

    /// Marks a cell as a certain obstacle (log-odds at the upper clamp); ignored outside.
    pub fn set_obstacle(&mut self, cell: Cell) {
        if self.geometry.contains(cell) {
            let i = self.geometry.index(cell);
            self.log_odds[i] = self.params.max_log_odds;
        }
    }

    /// Marks every cell whose centre lies in the world rectangle `[min_m, max_m]` as an
    /// obstacle. A rectangle whose edges lie on cell edges is covered exactly.
    pub fn set_obstacle_rect_m(&mut self, min_m: [f64; 2], max_m: [f64; 2]) {
        for index in 0..self.geometry.len() {
            let [x, y] = self.geometry.cell_to_world(self.geometry.cell(index));
            if x >= min_m[0] && x <= max_m[0] && y >= min_m[1] && y <= max_m[1] {
                self.log_odds[index] = self.params.max_log_odds;
            }
        }
    }

    /// Fuses one observation: a probability of occupancy per cell, row-major, with 0.5
    /// where the cell was not observed (it adds nothing). Bayesian log-odds update with a
    /// uniform prior, `l += logit(p)`, clamped; non-finite values are skipped.
    pub fn fuse_observation(&mut self, probabilities: &[f32]) -> Result<(), GridError> {
        self.fuse(0..self.log_odds.len(), probabilities)
    }

    /// [`GridMap::fuse_observation`] for the listed cells only (the others' observations
    /// are 0.5 and add nothing): the same result at a cost proportional to the view, not
    /// to the map.
    pub fn fuse_observation_at(
        &mut self,
        indices: &[usize],
        probabilities: &[f32],
    ) -> Result<(), GridError> {
        self.fuse(indices.iter().copied(), probabilities)
    }

    fn fuse(
        &mut self,
        indices: impl Iterator<Item = usize>,
        probabilities: &[f32],
    ) -> Result<(), GridError> {
        if probabilities.len() != self.log_odds.len() {
            return Err(GridError::Cells {
                expected: self.log_odds.len(),
                actual: probabilities.len(),
            });
        }
        let p_max = self
            .params
            .max_observation_probability
            .clamp(0.5, 1.0 - 1e-6);
        let (lo, hi) = (self.params.min_log_odds, self.params.max_log_odds);
        for i in indices {
            let (Some(l), Some(&p)) = (self.log_odds.get_mut(i), probabilities.get(i)) else {
                continue;
            };
            if p.is_finite() {
                let p = p.clamp(1.0 - p_max, p_max);
                *l = (*l + (p / (1.0 - p)).ln()).clamp(lo.min(hi), hi.max(lo));
            }
        }
        Ok(())
    }

    /// Forgets old evidence: every log-odds is multiplied by `retain` in [0, 1] (1 keeps
    /// everything, 0 resets to unknown), so obstacles that moved away fade out.
    pub fn decay(&mut self, retain: f32) {
        let retain = if retain.is_finite() {
            retain.clamp(0.0, 1.0)
        } else {
            1.0
        };
        self.log_odds.iter_mut().for_each(|l| *l *= retain);
    }

    /// Whether an obstacle cell's centre lies within `radius_m` of a world point (false
    /// for a non-finite point or radius).
    pub fn any_obstacle_within(&self, point_m: [f64; 2], radius_m: f64) -> bool {
        let g = &self.geometry;
        if !(point_m.iter().all(|v| v.is_finite()) && radius_m.is_finite()) {
            return false;
        }
        let r = radius_m.max(0.0);
        // The cell range the disc's bounding box covers, clamped to the grid.
        let span = |centre: f64, origin: f64, cells: usize| {
            let lo = ((centre - r - origin) / g.resolution_m).floor().max(0.0) as usize;
            let hi = ((centre + r - origin) / g.resolution_m).floor();
            (lo, (hi.min(cells as f64 - 1.0)).max(-1.0) as i64)
        };
        let (x0, x1) = span(point_m[0], g.origin_m[0], g.width);
        let (y0, y1) = span(point_m[1], g.origin_m[1], g.height);
        (y0 as i64..=y1).any(|iy| {
            (x0 as i64..=x1).any(|ix| {
                let cell = Cell {
                    ix: ix as usize,
                    iy: iy as usize,
                };
                let [cx, cy] = g.cell_to_world(cell);
                (cx - point_m[0]).hypot(cy - point_m[1]) <= r && self.occupied_at(g.index(cell))
            })
        })
    }

    /// Forgets every obstacle: each cell with positive log-odds turns unknown (0); free
    /// evidence is kept. A navigation stack's recovery when its map has closed every
    /// passage (nav2's clear-costmap behaviour).
    pub fn forget_obstacles(&mut self) {
        self.log_odds.iter_mut().for_each(|l| *l = l.min(0.0));
    }

    /// Forgets old evidence of obstacles out of sight: the positive log-odds of every cell
    /// for which `seen(index)` is false is multiplied by `retain` in [0, 1], so that an
    /// obstacle which moved away while nobody looked fades out (free evidence is kept;
    /// cells in view are left to the observations). Called once per frame with
    /// `retain = exp(-frame period / time constant)`, an occupied cell at the upper clamp
    /// turns free after `ln(max_log_odds / occupied log-odds)` time constants unseen.
    pub fn decay_unseen(&mut self, retain: f32, seen: impl Fn(usize) -> bool) {
        let retain = if retain.is_finite() {
            retain.clamp(0.0, 1.0)
        } else {
            1.0
        };
        for (i, l) in self.log_odds.iter_mut().enumerate() {
            if *l > 0.0 && !seen(i) {
                *l *= retain;
            }
        }
    }

    /// Distance from each cell centre to the nearest obstacle cell centre, metres,
    /// row-major; `f64::INFINITY` everywhere when there is no obstacle. Exact Euclidean
    /// (Felzenszwalb and Huttenlocher 2012), O(cells).
    pub fn distance_transform(&self) -> Vec<f64> {
        let mut out = Vec::new();
        let mut scratch = EdtScratch::default();
        distance_transform_into(
            &self.geometry,
            |i| self.occupied_at(i),
            &mut out,
            &mut scratch,
        );
        out
    }

    /// The cost grid for a robot disc: see [`CostGrid::update`].
    pub fn inflate(&self, params: &InflationParams) -> CostGrid {
        let mut costs = CostGrid::new(self.geometry);
        costs.update(self, params);
        costs
    }
}
