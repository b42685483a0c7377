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

use serde::{Deserialize, Serialize};

/// Cost of a cell that holds an obstacle.
pub const LETHAL_COST: u8 = 254;
/// Cost of a cell closer to an obstacle than the robot radius: the robot's centre must not
/// enter it.
pub const INSCRIBED_COST: u8 = 253;
/// Largest cost of a cell the robot's centre may enter (the start of the decaying band).
pub const MAX_SAFETY_COST: u8 = 252;

/// Errors from building grids and fusing observations.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// The cell size is not a positive finite number.
    #[error("grid resolution must be positive and finite, got {resolution_m} m")]
    Resolution {
        /// The rejected value, metres.
        resolution_m: f64,
    },
    /// The origin is not finite.
    #[error("grid origin must be finite, got {origin_m:?}")]
    Origin {
        /// The rejected value, metres.
        origin_m: [f64; 2],
    },
    /// Zero cells, or more than `u32::MAX - 1` of them.
    #[error("grid size {width} x {height} is empty or too large")]
    Size {
        /// Cells along x.
        width: usize,
        /// Cells along y.
        height: usize,
    },
    /// An observation or stored cell array whose length does not match the grid.
    #[error("cell array has {actual} values, the grid has {expected} cells")]
    Cells {
        /// Cells in the grid.
        expected: usize,
        /// Values given.
        actual: usize,
    },
}

/// A cell index: `ix` along world x, `iy` along world y.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Column, along world x.
    pub ix: usize,
    /// Row, along world y.
    pub iy: usize,
}

/// Placement and size of a grid in the world frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridGeometry {
    /// World xy of the outer corner of cell (0, 0), metres.
    pub origin_m: [f64; 2],
    /// Cell edge length, metres (the papers' 200 x 200 grids: typically 0.01-0.05).
    pub resolution_m: f64,
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
}

impl GridGeometry {
    /// A validated geometry.
    pub fn new(
        origin_m: [f64; 2],
        resolution_m: f64,
        width: usize,
        height: usize,
    ) -> Result<Self, GridError> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(GridError::Resolution { resolution_m });
        }
        if !(origin_m[0].is_finite() && origin_m[1].is_finite()) {
            return Err(GridError::Origin { origin_m });
        }
        let cells = width.saturating_mul(height);
        if cells == 0 || cells >= u32::MAX as usize {
            return Err(GridError::Size { width, height });
        }
        Ok(Self {
            origin_m,
            resolution_m,
            width,
            height,
        })
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Always false for a validated geometry (kept for clippy's `len_without_is_empty`).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row-major index of a cell (the caller keeps `cell` inside the grid).
    pub fn index(&self, cell: Cell) -> usize {
        cell.iy * self.width + cell.ix
    }

    /// The cell at a row-major index.
    pub fn cell(&self, index: usize) -> Cell {
        Cell {
            ix: index % self.width,
            iy: index / self.width,
        }
    }

    /// Whether a cell lies inside the grid.
    pub fn contains(&self, cell: Cell) -> bool {
        cell.ix < self.width && cell.iy < self.height
    }

    /// The cell containing a world point, or `None` outside the grid (or non-finite input).
    pub fn world_to_cell(&self, point_m: [f64; 2]) -> Option<Cell> {
        let fx = (point_m[0] - self.origin_m[0]) / self.resolution_m;
        let fy = (point_m[1] - self.origin_m[1]) / self.resolution_m;
        // NaN fails both comparisons, so it lands in `None` too.
        let inside = fx >= 0.0 && fy >= 0.0 && fx < self.width as f64 && fy < self.height as f64;
        inside.then_some(Cell {
            ix: fx as usize,
            iy: fy as usize,
        })
    }

    /// World xy of a cell's centre, metres.
    pub fn cell_to_world(&self, cell: Cell) -> [f64; 2] {
        [
            self.origin_m[0] + (cell.ix as f64 + 0.5) * self.resolution_m,
            self.origin_m[1] + (cell.iy as f64 + 0.5) * self.resolution_m,
        ]
    }
}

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
    fn occupied_at(&self, index: usize) -> bool {
        let p = self.params.occupied_probability.clamp(1e-6, 1.0 - 1e-6);
        self.log_odds[index] > (p / (1.0 - p)).ln()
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
        for (l, &p) in self.log_odds.iter_mut().zip(probabilities) {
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

/// Tuning of the inflation that turns obstacles into a cost grid (ROS `costmap_2d`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InflationParams {
    /// Robot disc radius, metres: cells nearer an obstacle get [`INSCRIBED_COST`]
    /// (default 0.2).
    pub robot_radius_m: f64,
    /// Safety band outer radius, metres: beyond it the cost is 0 (default 0.6).
    pub inflation_radius_m: f64,
    /// Decay rate of the safety cost with distance beyond the robot radius, 1/m
    /// (default 5.0: the cost halves every 0.14 m).
    pub cost_scaling_per_m: f64,
}

impl Default for InflationParams {
    fn default() -> Self {
        Self {
            robot_radius_m: 0.2,
            inflation_radius_m: 0.6,
            cost_scaling_per_m: 5.0,
        }
    }
}

/// Per-cell traversal cost and obstacle distance, derived from a [`GridMap`].
#[derive(Clone, Debug, Serialize)]
pub struct CostGrid {
    geometry: GridGeometry,
    costs: Vec<u8>,
    distance_m: Vec<f64>,
    #[serde(skip)]
    scratch: EdtScratch,
}

/// Per-metre step weight of a cell: `1 + safety_weight * cost / 252`. A* and the path
/// smoother integrate it along the path, so with weight 1 a metre through the highest
/// safety cost counts as two metres of free floor.
pub fn safety_cost_per_m(cost: u8, safety_weight: f64) -> f64 {
    1.0 + safety_weight * f64::from(cost) / f64::from(MAX_SAFETY_COST)
}

impl CostGrid {
    /// An all-free cost grid (no obstacle, infinite clearance).
    pub fn new(geometry: GridGeometry) -> Self {
        Self {
            geometry,
            costs: vec![0; geometry.len()],
            distance_m: vec![f64::INFINITY; geometry.len()],
            scratch: EdtScratch::default(),
        }
    }

    /// Recomputes costs and distances from a map, reusing this grid's buffers (no
    /// allocation when the geometry is unchanged). Cost of a cell at centre distance `d`
    /// from the nearest obstacle: lethal at 0, inscribed up to the robot radius,
    /// `252 * exp(-k (d - r))` up to the inflation radius, 0 beyond.
    pub fn update(&mut self, map: &GridMap, params: &InflationParams) {
        self.geometry = map.geometry;
        distance_transform_into(
            &self.geometry,
            |i| map.occupied_at(i),
            &mut self.distance_m,
            &mut self.scratch,
        );
        self.costs.resize(self.geometry.len(), 0);
        for (cost, &d) in self.costs.iter_mut().zip(&self.distance_m) {
            *cost = if d <= 0.0 {
                LETHAL_COST
            } else if d <= params.robot_radius_m {
                INSCRIBED_COST
            } else if d <= params.inflation_radius_m {
                let decay = (-params.cost_scaling_per_m * (d - params.robot_radius_m)).exp();
                (f64::from(MAX_SAFETY_COST) * decay)
                    .round()
                    .clamp(0.0, 252.0) as u8
            } else {
                0
            };
        }
    }

    /// Placement and size.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Costs, row-major (for rendering and recording).
    pub fn costs(&self) -> &[u8] {
        &self.costs
    }

    /// Cost of a cell; [`LETHAL_COST`] outside the grid.
    pub fn cost(&self, cell: Cell) -> u8 {
        if self.geometry.contains(cell) {
            self.costs[self.geometry.index(cell)]
        } else {
            LETHAL_COST
        }
    }

    /// Whether the robot's centre may occupy a cell (inside and below [`INSCRIBED_COST`]).
    pub fn is_traversable(&self, cell: Cell) -> bool {
        self.cost(cell) < INSCRIBED_COST
    }

    /// Centre distance from a cell to the nearest obstacle cell, metres (0 outside).
    pub fn distance_m(&self, cell: Cell) -> f64 {
        if self.geometry.contains(cell) {
            self.distance_m[self.geometry.index(cell)]
        } else {
            0.0
        }
    }

    /// Approximate distance from a world point to the nearest obstacle cell's boundary,
    /// metres: the bilinear interpolation of the centre distances minus half a cell
    /// (exact next to an axis-aligned obstacle face). 0 outside the grid.
    pub fn clearance_m(&self, point_m: [f64; 2]) -> f64 {
        let g = &self.geometry;
        let fx = (point_m[0] - g.origin_m[0]) / g.resolution_m - 0.5;
        let fy = (point_m[1] - g.origin_m[1]) / g.resolution_m - 0.5;
        if g.world_to_cell(point_m).is_none() {
            return 0.0;
        }
        let x0 = fx.floor().clamp(0.0, (g.width - 1) as f64);
        let y0 = fy.floor().clamp(0.0, (g.height - 1) as f64);
        let (ix, iy) = (x0 as usize, y0 as usize);
        let (ix1, iy1) = ((ix + 1).min(g.width - 1), (iy + 1).min(g.height - 1));
        let (tx, ty) = ((fx - x0).clamp(0.0, 1.0), (fy - y0).clamp(0.0, 1.0));
        let d = |ix, iy| self.distance_m[iy * g.width + ix];
        let (d00, d10, d01, d11) = (d(ix, iy), d(ix1, iy), d(ix, iy1), d(ix1, iy1));
        if !(d00.is_finite() && d10.is_finite() && d01.is_finite() && d11.is_finite()) {
            return d00.min(d10).min(d01).min(d11).max(0.0);
        }
        let top = d00 + (d10 - d00) * tx;
        let bottom = d01 + (d11 - d01) * tx;
        (top + (bottom - top) * ty - 0.5 * g.resolution_m).max(0.0)
    }

    /// Integrated cost of the straight segment `a -> b`: the sum over every cell it passes
    /// through (Amanatides-Woo traversal, so no cell is skipped, corners included) of the
    /// length inside the cell times [`safety_cost_per_m`]. `None` when the segment leaves
    /// the grid or touches a cell the robot's centre must not enter.
    pub fn segment_cost(&self, a: [f64; 2], b: [f64; 2], safety_weight: f64) -> Option<f64> {
        let g = &self.geometry;
        let start = g.world_to_cell(a)?;
        let end = g.world_to_cell(b)?;
        let length = (b[0] - a[0]).hypot(b[1] - a[1]);
        let (mut ix, mut iy) = (start.ix as i64, start.iy as i64);
        let axis = |p: f64, q: f64, o: f64, i: i64| {
            let d = q - p;
            if d.abs() < 1e-15 {
                return (0, f64::INFINITY, f64::INFINITY);
            }
            let step = if d > 0.0 { 1 } else { -1 };
            let edge = o + (i + i64::from(d > 0.0)) as f64 * g.resolution_m;
            (step, (edge - p) / d, g.resolution_m / d.abs())
        };
        let (sx, mut tmx, tdx) = axis(a[0], b[0], g.origin_m[0], ix);
        let (sy, mut tmy, tdy) = axis(a[1], b[1], g.origin_m[1], iy);
        let (mut t, mut total) = (0.0_f64, 0.0);
        let max_steps = start.ix.abs_diff(end.ix) + start.iy.abs_diff(end.iy) + 1;
        for _ in 0..=max_steps {
            let cost = self.cost(Cell {
                ix: ix as usize,
                iy: iy as usize,
            });
            if cost >= INSCRIBED_COST {
                return None;
            }
            let done = ix == end.ix as i64 && iy == end.iy as i64;
            let t_next = if done { 1.0 } else { tmx.min(tmy).min(1.0) };
            total += (t_next - t).max(0.0) * length * safety_cost_per_m(cost, safety_weight);
            if done {
                return Some(total);
            }
            t = t_next;
            if tmx < tmy {
                (ix, tmx) = (ix + sx, tmx + tdx);
            } else {
                (iy, tmy) = (iy + sy, tmy + tdy);
            }
            if ix < 0 || iy < 0 {
                return None;
            }
        }
        // Rounding stopped the walk short of the end cell: check that cell too.
        (self.cost(end) < INSCRIBED_COST).then_some(total)
    }
}

/// Scratch buffers of the distance transform, kept between updates.
#[derive(Clone, Debug, Default)]
pub struct EdtScratch {
    f: Vec<f64>,
    d: Vec<f64>,
    v: Vec<usize>,
    z: Vec<f64>,
}

/// Squared distance standing for "no obstacle on this line" (finite, so the parabola
/// intersections below never compute `inf - inf`).
const FAR_CELLS2: f64 = 1e20;

impl EdtScratch {
    /// One-dimensional squared distance transform of `f[..n]` into `d[..n]`: the lower
    /// envelope of parabolas (Felzenszwalb and Huttenlocher 2012, Algorithm 1).
    fn transform_1d(&mut self, n: usize) {
        let Self { f, d, v, z } = self;
        d.resize(n, 0.0);
        v.resize(n, 0);
        z.resize(n + 1, 0.0);
        let mut k = 0;
        v[0] = 0;
        z[0] = f64::NEG_INFINITY;
        z[1] = f64::INFINITY;
        let sq = |q: usize| (q * q) as f64;
        for q in 1..n {
            loop {
                let p = v[k];
                let s = ((f[q] + sq(q)) - (f[p] + sq(p))) / (2.0 * (q - p) as f64);
                if k > 0 && s <= z[k] {
                    k -= 1;
                    continue;
                }
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
                break;
            }
        }
        k = 0;
        for (q, dq) in d.iter_mut().enumerate().take(n) {
            while z[k + 1] < q as f64 {
                k += 1;
            }
            let p = v[k];
            *dq = sq(q.abs_diff(p)) + f[p];
        }
    }
}

/// Exact Euclidean distance transform: for each cell (row-major) the distance from its
/// centre to the nearest cell where `occupied(index)` holds, metres, written into `out`
/// (`f64::INFINITY` when no cell is occupied). Two separable passes of the 1D transform
/// (Felzenszwalb and Huttenlocher 2012); no allocation once `out` and `scratch` have grown.
pub fn distance_transform_into(
    geometry: &GridGeometry,
    occupied: impl Fn(usize) -> bool,
    out: &mut Vec<f64>,
    scratch: &mut EdtScratch,
) {
    let (w, h) = (geometry.width, geometry.height);
    out.clear();
    out.resize(w * h, 0.0);
    for row in 0..h {
        scratch.f.clear();
        scratch.f.extend((0..w).map(|x| {
            if occupied(row * w + x) {
                0.0
            } else {
                FAR_CELLS2
            }
        }));
        scratch.transform_1d(w);
        out[row * w..(row + 1) * w].copy_from_slice(&scratch.d[..w]);
    }
    for col in 0..w {
        scratch.f.clear();
        scratch.f.extend((0..h).map(|y| out[y * w + col]));
        scratch.transform_1d(h);
        for y in 0..h {
            out[y * w + col] = scratch.d[y];
        }
    }
    for d2 in out.iter_mut() {
        *d2 = if *d2 >= 0.5 * FAR_CELLS2 {
            f64::INFINITY
        } else {
            d2.sqrt() * geometry.resolution_m
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(width: usize, height: usize) -> GridMap {
        GridMap::new([-1.0, 2.0], 0.1, width, height).expect("valid grid")
    }

    #[test]
    fn world_and_cell_round_trip_through_the_centre() {
        let m = map(20, 10);
        let cell = m.world_to_cell([-0.05, 2.95]).expect("inside");
        assert_eq!(cell, Cell { ix: 9, iy: 9 });
        let [x, y] = m.cell_to_world(cell);
        assert!((x + 0.05).abs() < 1e-12 && (y - 2.95).abs() < 1e-12);
        assert_eq!(m.world_to_cell([-1.01, 2.5]), None);
        assert_eq!(m.world_to_cell([1.0, 2.5]), None, "upper edge is exclusive");
        assert_eq!(m.world_to_cell([f64::NAN, 2.5]), None);
    }

    #[test]
    fn bad_geometry_is_an_error() {
        assert!(matches!(
            GridMap::new([0.0, 0.0], 0.0, 10, 10),
            Err(GridError::Resolution { .. })
        ));
        assert!(matches!(
            GridMap::new([f64::NAN, 0.0], 0.1, 10, 10),
            Err(GridError::Origin { .. })
        ));
        assert!(matches!(
            GridMap::new([0.0, 0.0], 0.1, 0, 10),
            Err(GridError::Size { .. })
        ));
    }

    #[test]
    fn fusion_accumulates_log_odds_and_decays() {
        let mut m = map(2, 1);
        let hit = [0.8_f32, 0.5];
        m.fuse_observation(&hit).expect("sizes match");
        let c0 = Cell { ix: 0, iy: 0 };
        assert!(
            (m.probability(c0) - 0.8).abs() < 1e-5,
            "one hit from unknown"
        );
        assert!(m.is_occupied(c0), "0.8 > 0.65");
        m.fuse_observation(&hit).expect("sizes match");
        // logit(0.8) * 2 = ln(16): p = 16 / 17.
        assert!((m.probability(c0) - 16.0 / 17.0).abs() < 1e-5);
        assert!(m.is_free(Cell { ix: 1, iy: 0 }), "0.5 means not observed");
        m.decay(0.0);
        assert!((m.probability(c0) - 0.5).abs() < 1e-6);
        assert!(m.fuse_observation(&[0.1]).is_err());
        for _ in 0..50 {
            m.fuse_observation(&[1.0, f32::NAN]).expect("sizes match");
        }
        let l_max = 1.0 / (1.0 + (-3.5_f32).exp());
        assert!(
            (m.probability(c0) - l_max).abs() < 1e-5,
            "clamped at max log-odds"
        );
    }

    #[test]
    fn distance_transform_matches_brute_force() {
        let mut m = map(23, 17);
        for (ix, iy) in [(3, 4), (20, 1), (11, 11), (12, 11), (0, 16)] {
            m.set_obstacle(Cell { ix, iy });
        }
        let dt = m.distance_transform();
        let g = *m.geometry();
        for (i, &d) in dt.iter().enumerate() {
            let c = g.cell(i);
            let brute = (0..g.len())
                .filter(|&j| m.is_occupied(g.cell(j)))
                .map(|j| {
                    let o = g.cell(j);
                    (c.ix.abs_diff(o.ix) as f64).hypot(c.iy.abs_diff(o.iy) as f64) * 0.1
                })
                .fold(f64::INFINITY, f64::min);
            assert!((d - brute).abs() < 1e-9, "cell {c:?}: {d} vs {brute}");
        }
        assert!(
            map(5, 5)
                .distance_transform()
                .iter()
                .all(|d| d.is_infinite())
        );
    }

    #[test]
    fn inflation_bands_follow_the_costmap_rule() {
        let mut m = GridMap::new([0.0, 0.0], 0.05, 40, 1).expect("valid grid");
        m.set_obstacle(Cell { ix: 0, iy: 0 });
        let params = InflationParams::default();
        let costs = m.inflate(&params);
        let at = |ix| costs.cost(Cell { ix, iy: 0 });
        assert_eq!(at(0), LETHAL_COST);
        assert_eq!(at(4), INSCRIBED_COST, "0.20 m: on the robot radius");
        let expected = (252.0 * (-5.0_f64 * 0.05).exp()).round() as u8;
        assert_eq!(at(5), expected, "0.25 m");
        assert!(at(6) < at(5) && at(11) > 0, "decays out to 0.6 m");
        assert_eq!(at(13), 0, "0.65 m: outside the band");
        assert_eq!(
            costs.cost(Cell { ix: 99, iy: 0 }),
            LETHAL_COST,
            "outside the grid"
        );
    }

    #[test]
    fn clearance_is_the_distance_to_an_obstacle_face() {
        let mut m = GridMap::new([0.0, 0.0], 0.05, 60, 60).expect("valid grid");
        m.set_obstacle_rect_m([1.0, 0.0], [3.0, 3.0]);
        let costs = m.inflate(&InflationParams::default());
        for x in [0.3, 0.55, 0.8, 0.93] {
            let clearance = costs.clearance_m([x, 1.5]);
            assert!((clearance - (1.0 - x)).abs() < 1e-9, "x {x}: {clearance}");
        }
        assert_eq!(costs.clearance_m([1.2, 1.5]), 0.0, "inside the obstacle");
    }

    #[test]
    fn segment_cost_integrates_length_and_stops_at_inscribed_cells() {
        let mut m = GridMap::new([0.0, 0.0], 0.1, 30, 30).expect("valid grid");
        let free = m.inflate(&InflationParams::default());
        let cost = free
            .segment_cost([0.05, 0.05], [2.05, 1.55], 3.0)
            .expect("free");
        assert!(
            (cost - 2.0_f64.hypot(1.5)).abs() < 1e-9,
            "free floor costs its length"
        );
        m.set_obstacle(Cell { ix: 10, iy: 10 });
        let costs = m.inflate(&InflationParams::default());
        assert!(
            costs
                .segment_cost([0.05, 0.05], [2.05, 2.05], 1.0)
                .is_none()
        );
        let far = costs
            .segment_cost([0.05, 2.85], [2.85, 2.85], 1.0)
            .expect("clear");
        let near = costs
            .segment_cost([0.05, 1.45], [2.85, 1.45], 1.0)
            .expect("clear");
        assert!(
            near > far + 0.1,
            "the safety band adds cost: {near} vs {far}"
        );
        assert!(costs.segment_cost([0.05, 0.05], [3.5, 0.05], 1.0).is_none());
    }

    #[test]
    fn diagonal_segment_through_a_corner_checks_the_side_cells() {
        let mut m = GridMap::new([0.0, 0.0], 1.0, 4, 4).expect("valid grid");
        m.set_obstacle(Cell { ix: 1, iy: 0 });
        m.set_obstacle(Cell { ix: 0, iy: 1 });
        let params = InflationParams {
            robot_radius_m: 0.1,
            inflation_radius_m: 0.1,
            cost_scaling_per_m: 1.0,
        };
        let costs = m.inflate(&params);
        assert!(costs.segment_cost([0.5, 0.5], [1.5, 1.5], 0.0).is_none());
    }
}
